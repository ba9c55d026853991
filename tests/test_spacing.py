"""Spacing per set: close parallel joints are two planes, not one exposure of a plane, and a
small exposure tilted by the joint's waviness is still an exposure of its plane."""

import numpy as np
import pandas as pd

from aras.orientation import normal_from_dip
from aras.pipeline import ExtractParams, JointPlanes, group_sets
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


def test_a_set_counts_a_joint_once_with_its_small_tilted_exposure():
    """Through the sets stage: two parallel joints 1.5 m apart and a small exposure of the
    first, 6 m along strike, its fitted normal 8 deg off: one gap of 1.5 m."""
    n = normal_from_dip(60.0, 120.0)
    along = np.cross([0.0, 0.0, 1.0], n)
    along /= np.linalg.norm(along)
    exposures = [_exposure(n, 0.0, [0, 0, 0]), _exposure(n, 1.5, [0, 0, 0]),
                 _piece(_tilted(n, 8.0), 6 * along)]
    planes = pd.DataFrame({"normal": [e[0] for e in exposures], "d": [e[1] for e in exposures],
                           "centroid": [e[2] for e in exposures], "n_points": [20000, 20000, 400],
                           "rmse_m": [0.005] * 3, "area_m2": [20.0, 20.0, 0.4]})
    jp = JointPlanes(planes, np.zeros(0, dtype=np.int32), np.zeros(0, dtype=np.uint8))
    sets = group_sets(jp, np.zeros(3), ExtractParams())
    fp = sets.spacing[sets.spacing["kind"] == "FP"]
    assert len(sets.sets) == 1 and (sets.joints["set_id"] == 0).all()
    assert fp["n"].tolist() == [1] and abs(fp["mean_m"].iloc[0] - 1.5) < 0.01


def test_an_exposure_joins_a_plane_of_its_own_set_only():
    """A piece that lies on the planes of two larger groups joins the one of its own set, even
    where the other set's plane lies closer; an equal-sized group is no host."""
    n = normal_from_dip(60.0, 120.0)
    along = np.cross([0.0, 0.0, 1.0], n)
    along /= np.linalg.norm(along)
    own = _exposure(n, 0.0, [0, 0, 0])
    other = _exposure(n, 0.04, 3 * along)  # another set's plane, 4 cm off (a test's liberty)
    piece = _exposure(n, 0.03, 6 * along)
    normals, d, centroids = _set_of_planes([own, other, piece])
    groups = np.arange(3)
    joined = attach_to_larger_planes(groups, normals, d, centroids, np.array([20.0, 30.0, 0.4]),
                                     max_gap_m=0.1, set_ids=np.array([0, 1, 0]))
    assert joined[2] == joined[0] != joined[1]
    alone = attach_to_larger_planes(groups, normals, d, centroids, np.array([0.4, 0.4, 0.4]),
                                    max_gap_m=0.1, set_ids=np.array([0, 0, 0]))
    assert len(set(alone.tolist())) == 3


def test_a_small_exposure_crossing_a_plane_steeply_is_not_an_exposure_of_it():
    """A sliver of another surface whose centre lies on a joint's plane, crossing it at
    60 deg, is not part of it, however small (a disc of its area would fit the band)."""
    n = normal_from_dip(60.0, 120.0)
    along = np.cross([0.0, 0.0, 1.0], n)
    along /= np.linalg.norm(along)
    normals, d, centroids = _set_of_planes([_exposure(n, 0.0, [0, 0, 0]),
                                            _piece(_tilted(n, 60.0), 6 * along)])
    joined = attach_to_larger_planes(np.arange(2), normals, d, centroids, np.array([20.0, 0.02]),
                                     max_gap_m=0.1)
    assert joined[0] != joined[1]
