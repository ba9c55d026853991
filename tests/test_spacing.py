"""Spacing per set: close parallel joints are two planes, not one exposure of a plane, and a
small exposure tilted by the joint's waviness is still an exposure of its plane."""

import numpy as np
import pandas as pd
import pytest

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


def test_a_set_s_fisher_statistics_count_its_planes_not_their_exposures():
    """Three joints, each seen in four pieces along strike: K and the 95 % cone are those of
    three planes. Counted by exposure the cone came out three times tighter than three
    planes allow."""
    from aras.orientation import fisher_statistics

    rng = np.random.default_rng(3)
    base = normal_from_dip(60.0, 120.0)
    along = np.cross([0.0, 0.0, 1.0], base)
    along /= np.linalg.norm(along)
    tilts = [_tilted(base, a) for a in (0.0, 6.0, -5.0)]  # the three joints' own normals
    exposures, sizes = [], []
    for k, n in enumerate(tilts):
        for piece in range(4):
            exposures.append(_exposure(n, 1.5 * k, piece * 3.0 * along))
            sizes.append(int(rng.integers(3000, 6000)))
    planes = pd.DataFrame({"normal": [e[0] for e in exposures], "d": [e[1] for e in exposures],
                           "centroid": [e[2] for e in exposures], "n_points": sizes,
                           "rmse_m": [0.005] * 12, "area_m2": [3.0] * 12})
    jp = JointPlanes(planes, np.zeros(0, dtype=np.int32), np.zeros(0, dtype=np.uint8))
    sets = group_sets(jp, np.zeros(3), ExtractParams()).sets
    _, kappa, a95 = fisher_statistics(np.array(tilts))
    assert len(sets) == 1 and sets["n_joints"].iloc[0] == 12
    assert sets["fisher_k"].iloc[0] == pytest.approx(kappa, rel=1e-6)
    assert sets["alpha95_deg"].iloc[0] == pytest.approx(a95, rel=1e-6)


def test_the_spacing_mode_is_where_the_spacings_are():
    """Spacings that (nearly) coincide had a density of zero everywhere and a mode of 0;
    one long gap made the grid too coarse to place the mode of the rest."""
    from aras.spacing import kde_mode

    assert kde_mode(np.array([0.5, 0.5, 0.5, 0.500001])) == pytest.approx(0.5, abs=1e-3)
    rest = np.random.default_rng(0).normal(0.1, 0.01, 30)
    assert kde_mode(np.r_[rest, 20.0]) == pytest.approx(0.1, abs=0.01)


def test_non_persistent_spacing_is_measured_where_the_joints_are():
    """Two joints 1 m apart, 20 m along strike from the rest of the set, each 4 deg off the
    mean about the dip axis: extended to the set's reference they crossed it metres apart,
    and their NP gap came out as that. Measured at their centroids it is their 1 m."""
    n = normal_from_dip(60.0, 120.0)
    strike = np.cross([0.0, 0.0, 1.0], n)
    strike /= np.linalg.norm(strike)
    far = 20.0 * strike
    dip_axis = np.cross(n, strike)  # in the plane, down or up its dip

    def turned(degrees):  # about the dip axis: the strike swings
        a = np.radians(degrees)
        return n * np.cos(a) + np.cross(dip_axis, n) * np.sin(a)

    exposures = [_exposure(n, 0.0, [0, 0, 0]), _exposure(n, 3.0, [0, 0, 0]),
                 _piece(turned(4.0), far + 6.0 * n), _piece(turned(-4.0), far + 7.0 * n)]
    normals, d, centroids = _set_of_planes(exposures)
    assert abs(np.degrees(np.arccos(normals[2] @ n)) - 4.0) < 1e-6
    groups = np.arange(4)
    _, np_, _ = set_spacing(normals, d, centroids, np.full(4, 1000.0), n,
                            centroids[:2].mean(axis=0), groups)
    assert np.any(np.abs(np_.values - 1.0) < 0.05)


def test_a_sets_full_persistent_spacing_does_not_depend_on_where_other_sets_are():
    """FP was measured through one point for every set, the centroid of all planes: with two
    sets exposed 150 m along the face, a set of joints 1 m apart, each a degree or two off
    its mean, came out 1.7 m apart here, and 3.9 m in a review's scene (the planes extended
    100 m before being compared)."""
    rng = np.random.default_rng(5)
    base = normal_from_dip(60.0, 135.0)
    along = np.cross([0.0, 0.0, 1.0], base)
    along /= np.linalg.norm(along)
    tilted = base + rng.normal(0.0, 0.03, (6, 3))  # about 2 deg each way
    exposures = [_exposure(n / np.linalg.norm(n), 1.0 * k, rng.normal(0, 0.5, 3))
                 for k, n in enumerate(tilted)]
    for j, (dip, dd) in enumerate(((30.0, 300.0), (80.0, 40.0))):
        n = normal_from_dip(dip, dd)
        exposures += [_exposure(n, 2.0 * k, (150.0 + 10 * k) * along + 3 * j) for k in range(6)]
    planes = pd.DataFrame({"normal": [e[0] for e in exposures], "d": [e[1] for e in exposures],
                           "centroid": [e[2] for e in exposures], "n_points": [4000] * 18,
                           "rmse_m": [0.005] * 18, "area_m2": [9.0] * 18})
    jp = JointPlanes(planes, np.zeros(0, dtype=np.int32), np.zeros(0, dtype=np.uint8))
    js = group_sets(jp, np.zeros(3), ExtractParams())
    first = js.joints["set_id"].iloc[0]
    assert (js.joints["set_id"].iloc[:6] == first).all() and len(js.sets) == 3
    fp = js.spacing[(js.spacing["set_id"] == first) & (js.spacing["kind"] == "FP")]
    assert fp["mean_m"].iloc[0] == pytest.approx(1.0, rel=0.05)


def test_non_persistent_spacing_looks_among_planes_of_larger_d():
    """DOMAIN.md: planes sorted by d; for each, the nearest (by centroid) among those of
    larger d. The search ran the other way along the normal, which pairs other planes."""
    n = np.array([0.0, 0.0, 1.0])
    exposures = [_exposure(n, z, [x, 0.0, 0.0]) for z, x in ((0.0, 0.0), (1.0, 5.0), (1.5, 0.0))]
    normals, d, centroids = _set_of_planes(exposures)
    _, np_, _ = set_spacing(normals, d, centroids, np.full(3, 1000.0), n,
                            centroids.mean(axis=0), np.arange(3))
    # d = -z: from z 1.5 (d -1.5) the nearer of the two below is z 0 (1.5 m); from z 1
    # (d -1) only z 0 is left (1 m). Searching upwards gave 1.5 and 0.5.
    assert sorted(np_.values) == pytest.approx([1.0, 1.5])


def test_the_spacing_summary_is_of_the_gaps_themselves():
    """mean, population std, min and max of the gaps; n the number of gaps."""
    from aras.spacing import SpacingStats

    s = SpacingStats("FP", np.array([1.0, 2.0, 4.0])).summary()
    assert (s["mean_m"], s["min_m"], s["max_m"], s["n"]) == (pytest.approx(7 / 3), 1.0, 4.0, 3)
    assert s["std_m"] == pytest.approx(np.sqrt(((1 - 7 / 3) ** 2 + (2 - 7 / 3) ** 2
                                                + (4 - 7 / 3) ** 2) / 3))


def test_a_sets_mean_and_size_are_weighted_by_its_joints_points():
    """A set of a large joint and two small ones tilted 6 deg the other way: its mean lies
    near the large one (point weighted, as the evaluation truth's mean is), and n_points
    is the points of its joints, not their number."""
    base = normal_from_dip(60.0, 120.0)
    tilts, sizes = (4.0, -6.0, -6.0), (20000, 1000, 1000)
    exposures = [_exposure(_tilted(base, t), 2.0 * k, [0.0, 0.0, 0.0]) for k, t in enumerate(tilts)]
    planes = pd.DataFrame({"normal": [e[0] for e in exposures], "d": [e[1] for e in exposures],
                           "centroid": [e[2] for e in exposures], "n_points": list(sizes),
                           "rmse_m": [0.005] * 3, "area_m2": [9.0] * 3})
    jp = JointPlanes(planes, np.zeros(0, dtype=np.int32), np.zeros(0, dtype=np.uint8))
    sets = group_sets(jp, np.zeros(3), ExtractParams()).sets
    assert len(sets) == 1 and sets["n_points"].iloc[0] == 22000
    mean = sets[["normal_x", "normal_y", "normal_z"]].to_numpy()[0]
    angle = np.degrees(np.arccos(min(1.0, abs(mean @ _tilted(base, 4.0)))))
    assert angle < 1.5, angle  # the plain mean of the three lies 6.7 deg from the large one
