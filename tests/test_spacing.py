"""Spacing per set: close parallel joints are two planes, not one exposure of a plane, and a
small exposure tilted by the joint's waviness is still an exposure of its plane."""

import numpy as np

from aras.orientation import normal_from_dip
from aras.planes import attach_to_larger_planes, coplanar_groups
from aras.spacing import set_spacing


def _exposure(normal, offset_m, centre):
    """A plane `offset_m` along `normal`, exposed around `centre` (moved onto the plane)."""
    centre = np.asarray(centre, float)
    centre = centre - (centre @ normal - offset_m) * normal
    return normal, -offset_m, centre


def _set_of_planes(exposures):
    normals = np.array([e[0] for e in exposures])
    d = np.array([e[1] for e in exposures])
    centroids = np.array([e[2] for e in exposures])
    return normals, d, centroids


def _fp_spacing(normals, d, centroids, sizes, areas=None):
    groups = coplanar_groups(normals, d, centroids)
    if areas is not None:  # as the pipeline does once the set is known
        groups = attach_to_larger_planes(groups, normals, d, centroids, areas, max_gap_m=0.1,
                                         set_ids=np.zeros(len(normals), dtype=int))
    mean = normals[np.argmax(sizes)]
    fp, _, _ = set_spacing(normals, d, centroids, sizes.astype(float), mean,
                           centroids.mean(axis=0), groups)
    return fp.values


def test_close_parallel_joints_stay_two_planes():
    n = normal_from_dip(55.0, 300.0)
    exposures = [_exposure(n, off, [0.5 * k, 0, 0]) for k, off in enumerate([0.0, 0.3, 1.3])]
    normals, d, centroids = _set_of_planes(exposures)
    spacing = np.sort(_fp_spacing(normals, d, centroids, np.array([800, 200, 800])))
    assert np.allclose(spacing, [0.3, 1.0], atol=0.01)


def _tilted(normal, degrees):
    """`normal` turned by `degrees` about a horizontal axis in its plane."""
    strike = np.cross([0.0, 0.0, 1.0], normal)
    strike /= np.linalg.norm(strike)
    a = np.radians(degrees)
    return normal * np.cos(a) + np.cross(strike, normal) * np.sin(a)


def _piece(normal, centre):
    """An exposure centred at `centre` with its own (tilted) normal."""
    return normal, -float(normal @ centre), np.asarray(centre, float)


def test_small_tilted_exposure_on_a_plane_counts_with_it():
    n = normal_from_dip(60.0, 120.0)
    along = np.cross([0.0, 0.0, 1.0], n)
    along /= np.linalg.norm(along)
    big = [_exposure(n, 0.0, [0, 0, 0]), _exposure(n, 1.5, [0, 0, 0])]
    # 6 m along strike on the first plane, its own fitted normal 8 deg off
    normals, d, centroids = _set_of_planes(big + [_piece(_tilted(n, 8.0), 6 * along)])
    sizes, areas = np.array([20000, 20000, 400]), np.array([20.0, 20.0, 0.4])
    assert len(_fp_spacing(normals, d, centroids, sizes)) == 2  # the symmetric rule alone
    assert np.allclose(_fp_spacing(normals, d, centroids, sizes, areas), [1.5], atol=0.01)


def test_tilted_exposure_off_the_plane_or_too_large_stays_apart():
    n = normal_from_dip(60.0, 120.0)
    along = np.cross([0.0, 0.0, 1.0], n)
    along /= np.linalg.norm(along)
    big = [_exposure(n, 0.0, [0, 0, 0]), _exposure(n, 1.5, [0, 0, 0])]
    tilt = _tilted(n, 8.0)
    for centre, area in ((6 * along + 0.3 * n, 0.4), (6 * along, 10.0)):
        normals, d, centroids = _set_of_planes(big + [_piece(tilt, centre)])
        spacing = _fp_spacing(normals, d, centroids, np.array([20000, 20000, 400]),
                              np.array([20.0, 20.0, area]))
        assert len(spacing) == 2
