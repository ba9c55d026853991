"""A joint seen at a grazing angle holds a point per several voxels: it is still a joint."""

import numpy as np

from aras.io import PointCloud
from aras.labelling import LabelResult
from aras.orientation import axial_angle_deg, normal_from_dip, plane_basis
from aras.pipeline import ExtractParams, extract_joints
from aras.synthetic.slope import FLOOR, JOINT, OTHER_ROCK


def _plane(normal, centre, size_u, size_v, density, rng, noise=0.004):
    u, v = plane_basis(normal)
    n = int(size_u * size_v * density)
    a = rng.uniform(-size_u / 2, size_u / 2, n)
    b = rng.uniform(-size_v / 2, size_v / 2, n)
    return centre + a[:, None] * u + b[:, None] * v + rng.normal(0, noise, n)[:, None] * normal


class AllJoint:
    """A labeller that calls every voxel joint, so the test is about segmentation alone."""

    name = "all-joint"

    def __call__(self, xyz, features):
        return LabelResult(np.full(len(xyz), JOINT, dtype=np.int32), self.name)


def _scene():
    rng = np.random.default_rng(5)
    dense_n, sparse_n = normal_from_dip(70.0, 120.0), normal_from_dip(55.0, 230.0)
    dense = _plane(dense_n, np.zeros(3), 3.0, 3.0, 1500, rng)
    # 25 points per m^2 over 6 x 2 m, 3 m away: what a face sampled at 600 shows of a joint
    # it meets at a few degrees
    sparse = _plane(sparse_n, np.array([4.0, 0.0, 0.0]), 6.0, 2.0, 25, rng)
    xyz = np.vstack([dense, sparse]) + [600000.0, 4100000.0, 900.0]
    return PointCloud(xyz), len(dense), dense_n, sparse_n


def test_a_sparse_joint_is_segmented_and_oriented():
    cloud, n_dense, dense_n, sparse_n = _scene()
    result = extract_joints(cloud, labeller=AllJoint())
    normals = result.joints[["normal_x", "normal_y", "normal_z"]].to_numpy()
    on_sparse = result.point_joint_id[n_dense:]
    assert (on_sparse >= 0).mean() > 0.8
    main = np.bincount(on_sparse[on_sparse >= 0]).argmax()
    assert axial_angle_deg(normals[main], sparse_n) < 3.0
    assert axial_angle_deg(normals, dense_n).min() < 1.0  # the dense joint as before


def test_without_sparse_surfaces_region_growing_alone_misses_it():
    """The same cloud with the extra step off: what the chain did before it."""
    cloud, n_dense, _, _ = _scene()
    result = extract_joints(cloud, ExtractParams(sparse_surfaces=False), labeller=AllJoint())
    assert (result.point_joint_id[n_dense:] >= 0).mean() < 0.2


class JointAndPatchyRock:
    """Joint for the joint plane (x < 3.5 m of the cloud's start), and for 30 % of the rock
    voxels beyond, at random: what a labeller does with rough rock it half takes for joint."""

    name = "patchy"

    def __call__(self, xyz, features):
        rock = xyz[:, 0] > xyz[:, 0].min() + 3.5
        joint = ~rock | (np.random.default_rng(0).random(len(xyz)) < 0.3)
        return LabelResult(np.where(joint, JOINT, OTHER_ROCK).astype(np.int32), self.name)


def test_dense_rough_rock_called_joint_gains_no_planes():
    """What region growing leaves on a dense surface is mostly rock the labeller called
    joint: the sparse-surface step must not turn it into planes (without its sparse-only
    rule it fitted 9 more planes on this rock)."""
    rng = np.random.default_rng(6)
    joint = _plane(normal_from_dip(70.0, 120.0), np.zeros(3), 3.0, 3.0, 1500, rng, noise=0.015)
    xy = rng.uniform(0, 4, (40000, 2))  # 2,500 points per m^2, waves of 8 cm over 1 m
    z = 0.08 * np.sin(2 * np.pi * xy[:, 0]) * np.cos(1.6 * np.pi * xy[:, 1]) + rng.normal(
        0, 0.015, len(xy))
    cloud = PointCloud(np.vstack([joint, np.column_stack([xy + [4.0, 0.0], z])])
                       + [600000.0, 4100000.0, 900.0])
    with_step = extract_joints(cloud, labeller=JointAndPatchyRock())
    without = extract_joints(cloud, ExtractParams(sparse_surfaces=False),
                             labeller=JointAndPatchyRock())
    assert len(without.joints) >= 1  # the dense plane itself is found ...
    assert len(with_step.joints) == len(without.joints)  # ... and the step adds none


def _floor_and_joints(floor_m, floor_density, floor_noise, joint_noise, n_joints=2):
    rng = np.random.default_rng(1)
    floor = _plane(np.array([0.0, 0.0, 1.0]), np.zeros(3), floor_m, floor_m, floor_density,
                   rng, noise=floor_noise)
    joints = [_plane(normal_from_dip(70.0, a), np.array(c), 2.0, 2.0, 1500, rng, noise=joint_noise)
              for a, c in [(120.0, [0.0, -6.0, 2.0]), (250.0, [6.0, 0.0, 2.0]),
                           (10.0, [-6.0, 0.0, 2.0])][:n_joints]]
    xyz = np.vstack([floor, *joints]) + [600000.0, 4100000.0, 900.0]
    return extract_joints(PointCloud(xyz), labeller=AllJoint()), len(floor)


def test_a_smooth_bench_floor_does_not_make_every_joint_broken_rock():
    """The floor is the largest and smoothest plane; joints are judged against joints."""
    result, _ = _floor_and_joints(7.0, 600, floor_noise=0.002, joint_noise=0.004)
    assert sorted(result.joints["dip_direction_deg"].round()) == [120.0, 250.0]


def test_a_rough_bench_floor_is_still_a_floor():
    """A road rougher than the joints, with fewer points than they have together."""
    result, n_floor = _floor_and_joints(6.0, 400, floor_noise=0.006, joint_noise=0.003,
                                        n_joints=3)
    assert (result.point_class[:n_floor] == FLOOR).mean() > 0.95
    assert len(result.joints) == 3


class GentleIsRoad:
    """Road for every voxel within 15 deg of level, joint for the rest: what a network does
    with a gently dipping joint, which looks like road voxel by voxel."""

    name = "gentle-is-road"

    def __call__(self, xyz, features):
        gentle = np.abs(features.normals[:, 2]) > np.cos(np.radians(15.0))
        return LabelResult(np.where(gentle, FLOOR, JOINT).astype(np.int32), self.name)


def test_what_the_labeller_calls_road_is_judged_by_the_plane_stage():
    """A joint dipping 4 deg and one dipping 12 deg that the labeller takes for road are
    joints, a 7 x 7 m road stays road: the floor rule (level and at least 25 m^2 over its
    coplanar pieces) decides, not the labeller."""
    rng = np.random.default_rng(3)
    road = _plane(np.array([0.0, 0.0, 1.0]), np.zeros(3), 7.0, 7.0, 600, rng, noise=0.003)
    joints_n = [normal_from_dip(4.0, 135.0), normal_from_dip(12.0, 135.0)]
    low = [_plane(n, np.array(c), 2.5, 2.5, 1500, rng)
           for n, c in zip(joints_n, [[0.0, -6.0, 6.0], [12.0, 0.0, 3.0]], strict=True)]
    steep = [_plane(normal_from_dip(70.0, a), np.array(c), 2.0, 2.0, 1500, rng)
             for a, c in [(120.0, [0.0, -6.0, 2.0]), (250.0, [-6.0, 0.0, 2.0])]]
    xyz = np.vstack([road, *low, *steep]) + [600000.0, 4100000.0, 900.0]
    result = extract_joints(PointCloud(xyz), labeller=GentleIsRoad())
    on_low = slice(len(road), len(road) + len(low[0]) + len(low[1]))
    assert (result.point_class[:len(road)] == FLOOR).mean() > 0.95
    assert (result.point_class[on_low] == JOINT).mean() > 0.9
    normals = result.joints[["normal_x", "normal_y", "normal_z"]].to_numpy()
    for n in joints_n:
        assert axial_angle_deg(normals, n).min() < 1.0


def test_a_flat_rough_piece_that_is_no_floor_is_not_a_joint():
    """3 x 3 m of rough ground (12 mm) beside two joints: too small for a floor, too rough
    for a joint."""
    rng = np.random.default_rng(2)
    joints = [_plane(normal_from_dip(70.0, a), np.array(c), 3.0, 3.0, 1500, rng, noise=0.003)
              for a, c in [(180.0, [0.0, -2.0, 1.5]), (60.0, [8.0, -4.0, 1.5])]]
    ground = _plane(np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.5, 0.0]), 3.0, 3.0, 1500, rng,
                    noise=0.012)
    xyz = np.vstack([*joints, ground]) + [600000.0, 4100000.0, 900.0]
    result = extract_joints(PointCloud(xyz), labeller=AllJoint())
    assert (result.joints["dip_deg"] > 10.0).all()
    assert (result.point_class[-len(ground):] == JOINT).mean() < 0.05


class _FirstExposureOnly:
    """Joint within 2 m of the first exposure along the strike, rock beyond: the second
    exposure is left to the claims."""

    name = "first-exposure"

    def __init__(self, strike):
        self.strike = strike

    def __call__(self, xyz, features):
        along = (xyz - xyz.mean(axis=0)) @ self.strike
        joint = along - along.min() < 2.0
        return LabelResult(np.where(joint, JOINT, OTHER_ROCK).astype(np.int32), self.name)


def test_a_second_exposure_of_a_noise_free_plane_is_claimed():
    """Noise-free planes fit with a residual of round-off: the exposure claim still takes
    an exposure 6 m along the strike that lies exactly on the plane."""
    rng = np.random.default_rng(6)
    normal = normal_from_dip(60.0, 90.0)
    u, _ = plane_basis(normal)
    first = _plane(normal, np.zeros(3), 1.5, 1.5, 1500, rng, noise=0.0)
    second = _plane(normal, 6.0 * u, 1.0, 1.0, 1500, rng, noise=0.0)
    xyz = np.vstack([first, second]) + [600000.0, 4100000.0, 900.0]
    result = extract_joints(PointCloud(xyz), labeller=_FirstExposureOnly(u))
    assert len(result.joints) == 1
    assert (result.point_joint_id[len(first):] == 0).mean() > 0.9


def test_on_a_low_noise_scan_a_piece_three_times_rougher_is_still_broken_rock():
    """Laser-scanner noise (0.5 mm) on the joints: the rough rule judges against it, not
    against some floor of its own."""
    rng = np.random.default_rng(2)
    joints = [_plane(normal_from_dip(70.0, a), np.array(c), 3.0, 3.0, 1500, rng, noise=0.0005)
              for a, c in [(180.0, [0.0, -2.0, 1.5]), (60.0, [8.0, -4.0, 1.5])]]
    rough = _plane(normal_from_dip(65.0, 300.0), np.array([4.0, 3.0, 1.5]), 2.0, 2.0, 1500, rng,
                   noise=0.0015)
    xyz = np.vstack([*joints, rough]) + [600000.0, 4100000.0, 900.0]
    result = extract_joints(PointCloud(xyz), labeller=AllJoint())
    assert len(result.joints) == 2
    assert (result.point_joint_id[-len(rough):] < 0).all()


# joints undulate gently (1 cm over 1.2 m), broken rock more (1.8 cm over 0.6 m)
WAVE_M, JOINT_AMPLITUDE_M, ROCK_AMPLITUDE_M = 1.2, 0.01, 0.018


def test_a_noisy_joint_stays_and_broken_rock_goes_however_much_each_scatters():
    """On a photogrammetric cloud the noise differs from surface to surface, so a joint seen
    obliquely scatters as much as broken rock. Noise leaves the neighbourhoods' normals on
    the plane and rock's undulations tilt them: of two patches that both scatter beyond the
    limit, about as much, the noisy joint is kept and the rock dropped (the rule on scatter
    alone dropped both)."""
    from aras.pipeline import (
        ExtractParams,
        analyse_geometry,
        drop_rough,
        fit_segments,
        joint_residual,
        normal_deviation,
        rough_limit,
    )

    rng = np.random.default_rng(0)
    patches, seg = [], []
    for k in range(6):  # patches 4 x 4 m, 4 m apart, on vertical planes
        uv = rng.uniform(0, 4, (6000, 2))
        phase = rng.uniform(0, 2 * np.pi, 2)
        wave = np.sin(uv[:, 0] / WAVE_M * 2 * np.pi + phase[0]) * np.sin(
            uv[:, 1] / WAVE_M * 2 * np.pi + phase[1])
        if k < 4:  # joints: a gentle waviness, 4 mm noise
            depth = JOINT_AMPLITUDE_M * wave + rng.normal(0, 0.004, 6000)
        elif k == 4:  # a joint seen obliquely: twice the noise
            depth = JOINT_AMPLITUDE_M * wave + rng.normal(0, 0.008, 6000)
        else:  # broken rock: undulations of 0.6 m
            rough = np.sin(uv[:, 0] / 0.6 * 2 * np.pi) * np.sin(uv[:, 1] / 0.6 * 2 * np.pi)
            depth = ROCK_AMPLITUDE_M * rough + rng.normal(0, 0.004, 6000)
        patches.append(np.c_[uv[:, 0] + 8.0 * k, depth, uv[:, 1]])
        seg.append(np.full(6000, k))
    local, point_seg = np.vstack(patches), np.concatenate(seg)
    params = ExtractParams()
    grid, feats = analyse_geometry(local, params)
    planes, point_joint = fit_segments(local, point_seg, 0.004, params)
    assert len(planes) == 6 and abs(planes["rmse_m"][4] / planes["rmse_m"][5] - 1) < 0.15
    planes["normal_dev_deg"], planes["points_per_voxel"] = normal_deviation(
        grid, feats, planes, point_joint)
    limit = rough_limit(joint_residual(planes, params), params)
    assert planes["rmse_m"][4] > limit and planes["rmse_m"][5] > limit  # both too rough by rmse
    kept, _ = drop_rough(planes, point_joint, params, limit)
    assert sorted(kept["segment"]) == [0, 1, 2, 3, 4]


def test_a_sparse_joint_is_judged_by_its_normals_at_a_typical_sampling():
    """A joint seen at a grazing angle holds fewer points per analysis voxel, so its voxel
    centres average fewer points and noise alone tilts its neighbourhood normals more than a
    densely sampled joint's. Of two patches that both scatter beyond the limit, with normals
    off the plane by about the same angle, the sparse joint stays; the dense rock goes."""
    import pandas as pd

    from aras.pipeline import ExtractParams, drop_rough

    params = ExtractParams()
    n = [6000, 6000, 6000, 6000, 1500, 6000]  # four joints, a sparse joint, rock
    planes = pd.DataFrame({
        "segment": range(6), "normal": [np.array([0.0, 1.0, 0.0])] * 6, "d": 0.0,
        "centroid": [np.zeros(3)] * 6, "n_points": n,
        "rmse_m": [0.004, 0.004, 0.004, 0.004, 0.006, 0.006],  # both beyond 1.15 x typical
        "normal_dev_deg": [2.0, 2.0, 2.0, 2.0, 3.6, 3.6],  # both beyond 1.5 x typical
        "points_per_voxel": [4.0, 4.0, 4.0, 4.0, 1.0, 4.0],  # noise alone: x 2 sparse
    })
    point_joint = np.repeat(np.arange(6, dtype=np.int32), n)
    kept, _ = drop_rough(planes, point_joint, params, max_rmse=1.15 * 0.004)
    assert sorted(kept["segment"]) == [0, 1, 2, 3, 4]
