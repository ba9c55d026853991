"""Joint planes into sets: the count found without K, stray planes left out, nearest-set rule."""

import numpy as np

from aras.orientation import axial_angle_deg, axial_mean, normal_from_dip, unit
from aras.sets import dbscan_sin2, reassign_to_nearest_set, watson_mixture
from aras.synthetic.slope import _fisher_sample

SETS = [(65.0, 20.0, 60.0), (80.0, 130.0, 80.0), (10.0, 250.0, 100.0)]  # dip, dd, kappa


def _planes(n_per_set: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    normals, truth = [], []
    for s, (dip, dd, kappa) in enumerate(SETS):
        normals.append(_fisher_sample(normal_from_dip(dip, dd), kappa, n_per_set, rng))
        truth += [s] * n_per_set
    return np.vstack(normals), np.array(truth)


def _matched_errors(normals, labels, truth) -> list[float]:
    errors = []
    for s, (dip, dd, _) in enumerate(SETS):
        found = max(set(labels[truth == s]) - {-1}, key=lambda k: np.sum(labels[truth == s] == k))
        errors.append(float(axial_angle_deg(axial_mean(normals[labels == found]),
                                            normal_from_dip(dip, dd))))
    return errors


def test_watson_mixture_finds_three_sets_without_being_told():
    normals, truth = _planes(25, seed=1)
    labels = watson_mixture(normals, seed=0)
    assert labels.max() + 1 == 3
    assert max(_matched_errors(normals, labels, truth)) < 3.0


def test_stray_planes_fall_to_the_background_not_a_new_set():
    normals, truth = _planes(25, seed=2)
    strays = unit(np.random.default_rng(3).normal(size=(4, 3)))
    labels = watson_mixture(np.vstack([normals, strays]), seed=0)
    assert labels.max() + 1 == 3
    means = np.array([normal_from_dip(dip, dd) for dip, dd, _ in SETS])
    far = np.array([axial_angle_deg(means, s).min() > 30.0 for s in strays])
    assert far.sum() >= 3  # the draw holds strays far from every set ...
    assert (labels[-4:][far] == -1).all()  # ... and those join none
    own = labels[:-4]  # the sets' own planes keep their sets
    assert all(len(set(own[truth == s])) == 1 and -1 not in own[truth == s] for s in range(3))


def test_steep_set_whose_poles_straddle_the_horizontal_is_one_set():
    rng = np.random.default_rng(4)
    normals = _fisher_sample(normal_from_dip(89.0, 90.0), 80.0, 40, rng)
    normals[normals[:, 2] < 0] *= -1  # upward normals point both east and west
    assert (watson_mixture(normals, seed=0) == 0).all()
    assert (dbscan_sin2(normals) == 0).all()


def test_a_plane_between_two_sets_joins_the_one_its_neighbours_define():
    """Seven planes of set A, two of set B, and a plane 12 deg from A's mean and 19 deg from
    B's mean that started in B: measured against B's other planes alone it belongs to A."""
    a, b = normal_from_dip(74.0, 243.0), normal_from_dip(77.0, 207.0)
    rng = np.random.default_rng(5)
    set_a = _fisher_sample(a, 300.0, 7, rng)
    set_b = _fisher_sample(b, 300.0, 2, rng)
    between = normal_from_dip(76.0, 230.5)
    assert 10 < axial_angle_deg(between, a) < axial_angle_deg(between, b)
    normals = np.vstack([set_a, set_b, between])
    labels = np.array([0] * 7 + [1] * 3)
    out = reassign_to_nearest_set(normals, labels)
    assert out[-1] == out[0]
    assert (out[7:9] == 1).all() and (out[:7] == 0).all()


def test_background_planes_stay_out_and_sets_stay_numbered_from_zero():
    normals, truth = _planes(10, seed=6)
    labels = truth.copy()
    labels[:10] = -1  # a whole set sent to the background by the caller
    out = reassign_to_nearest_set(normals, labels)
    assert (out[:10] == -1).all()
    assert sorted(set(out[10:])) == [0, 1]


def _plane_table(rmse_of_set: dict[int, float], seed: int = 0):
    """Planes of the three SETS as the plane stage leaves them, each set's planes scattering
    by `rmse_of_set` about their own fits (apart in space: no two coplanar)."""
    import pandas as pd

    normals, truth = _planes(12, seed)
    rng = np.random.default_rng(seed)
    centroids = rng.uniform(0, 40, (len(normals), 3))
    return pd.DataFrame({
        "normal": list(normals), "d": -np.sum(normals * centroids, axis=1),
        "centroid": list(centroids), "n_points": rng.integers(800, 3000, len(normals)),
        "rmse_m": [rmse_of_set[s] for s in truth], "area_m2": rng.uniform(1.0, 4.0, len(normals)),
    }), truth


def test_a_rough_set_along_the_excavated_face_is_its_broken_rock():
    """A set parallel to the face whose planes scatter 30 % more than the joints' is patches
    of the face's broken rock (hard_3004 reported one as a fourth set, 5 deg off its face;
    photo clouds too): its planes go. Smooth, it is a set the face was cut along and stays;
    rough but across the face, the per-set rule leaves it too."""
    from aras.pipeline import ExtractParams, face_rock_planes

    params = ExtractParams()
    face = normal_from_dip(*SETS[1][:2])  # the face cut along set 1's orientation
    planes, truth = _plane_table({0: 0.010, 1: 0.013, 2: 0.010})
    assert (face_rock_planes(planes, face, params) == (truth == 1)).all()
    smooth, _ = _plane_table({0: 0.010, 1: 0.0105, 2: 0.010})
    assert not face_rock_planes(smooth, face, params).any()
    elsewhere = normal_from_dip(45.0, 300.0)  # no set within 15 deg of this face
    assert not face_rock_planes(planes, elsewhere, params).any()
    assert not face_rock_planes(planes, None, params).any()  # no face seen: nothing dropped


def test_a_rough_plane_of_no_set_is_broken_rock():
    """A plane far from every set that scatters 40 % more than the joints is a patch of broken
    rock (on medium_d such planes held 4,180 points of other classes and 195 joint points); a
    smooth plane of no set is a random joint and stays, and so does a rough plane of a set."""
    import pandas as pd

    from aras.pipeline import ExtractParams, plane_sets, rough_strays

    params = ExtractParams()
    planes, truth = _plane_table({0: 0.010, 1: 0.010, 2: 0.010})
    strays = [normal_from_dip(45.0, 300.0), normal_from_dip(40.0, 90.0)]
    assert min(axial_angle_deg(normal_from_dip(dip, dd), n)
               for dip, dd, _ in SETS for n in strays) > 35  # far from every set
    rows = pd.DataFrame({"normal": strays, "d": [-5.0, -60.0],
                         "centroid": [strays[0] * 5.0, strays[1] * 60.0], "n_points": [900, 900],
                         "rmse_m": [0.014, 0.010], "area_m2": [1.2, 1.2]})
    planes = pd.concat([planes, rows], ignore_index=True)
    planes.loc[0, "rmse_m"] = 0.014  # a rough joint of set truth[0]
    sets = plane_sets(planes, params)[3]
    assert (sets[-2:] == -1).all() and (sets[:-2] >= 0).all()
    marked = rough_strays(planes, params, sets)
    assert marked.tolist() == [False] * len(truth) + [True, False]
    assert not rough_strays(planes, ExtractParams(max_rmse_ratio=0.0), sets).any()


def test_planes_a_few_degrees_off_a_tight_set_stay_in_it():
    """25 planes within 3 deg of their mean and 8 more 10 deg off it, a waviness or a fit
    apart: one set, as a joint set scatters by that much. With the concentration allowed up
    to 4 deg rms the tight core left the 8 as a set of their own."""
    for seed in range(3):
        rng = np.random.default_rng(seed)
        core = _fisher_sample(normal_from_dip(60.0, 120.0), 400.0, 25, rng)
        off = _fisher_sample(normal_from_dip(70.0, 124.0), 400.0, 8, rng)
        other = _fisher_sample(normal_from_dip(80.0, 250.0), 100.0, 20, rng)
        labels = watson_mixture(np.vstack([core, off, other]))
        assert labels.max() + 1 == 2 and len(set(labels[:33])) == 1


def test_six_sets_are_found_whatever_the_seed():
    """Four EM restarts per number of sets left some seeds in a poor optimum: a generated
    six-set scene came out as 2 sets under the default seed, 70 of its 100 joints in none
    (and these 60 planes as 7 sets under seed 2)."""
    from aras.orientation import normal_from_dip

    rng = np.random.default_rng(42)
    truth = [(64, 106), (45, 12), (55, 155), (74, 23), (73, 307), (38, 252)]
    for per in (4, 6):  # the draws before those of this set, as the review drew them
        for dip, dd in truth:
            normal_from_dip(dip + rng.normal(0, 5, per), dd + rng.normal(0, 6, per))
    normals = np.vstack([normal_from_dip(dip + rng.normal(0, 5, 10), dd + rng.normal(0, 6, 10))
                         for dip, dd in truth])
    for seed in range(12):
        labels = watson_mixture(normals, seed=seed)
        assert labels.max() + 1 == 6, seed
        # each found set is one true set's ten planes
        assert sorted(np.bincount(labels[labels >= 0])) == [10] * 6, seed
