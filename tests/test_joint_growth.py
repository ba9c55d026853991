"""The plane stage: every exposure and rim of a joint is that joint; rock and road beside it are not."""

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from aras.labelling import LabelResult
from aras.orientation import axial_angle_deg, normal_from_dip, plane_basis
from aras.pipeline import (
    ExtractParams,
    analyse_geometry,
    claim_coplanar_exposures,
    claim_facets,
    claim_noise_tails,
    claimable_voxels,
    drop_rough,
    fit_segments,
    grow_rim_points,
    joint_residual,
    rough_limit,
    surface_noise,
)
from aras.synthetic.slope import FLOOR, JOINT, OTHER_ROCK


def _patch(normal, centre, size, rng, density=1500, roughness=0.0):
    u, v = plane_basis(normal)
    n = int(size * size * density)
    a, b = rng.uniform(-size / 2, size / 2, (2, n))
    w = roughness * np.sin(a * 9.0) * np.cos(b * 7.0)
    return centre + a[:, None] * u + b[:, None] * v + (w + rng.normal(0, 0.002, n))[:, None] * normal


def _scene(parts, other_class=OTHER_ROCK):
    """The parts as one cloud: the first labelled joint and already that joint's (id 0),
    the others labelled `other_class`. Points, part per point, the analysis grid and its
    features, the claimable voxels and the joint id per point."""
    xyz = np.vstack(parts)
    part = np.repeat(np.arange(len(parts)), [len(p) for p in parts])
    grid, feats = analyse_geometry(xyz, ExtractParams())
    vox_part = np.zeros(len(grid.centres), dtype=int)
    vox_part[grid.inverse] = part
    labels = LabelResult(np.where(vox_part == 0, JOINT, other_class).astype(np.int32), "test")
    claimable = claimable_voxels(labels, feats, ExtractParams())
    return xyz, part, grid, feats, claimable, np.where(part == 0, 0, -1).astype(np.int32)


def _claim(parts, other_class, normal):
    """Claim on the one plane `normal . p = 0`: the first part labelled joint and already
    fitted, the others labelled `other_class`; returns the joint id per point and its part."""
    xyz, part, grid, feats, claimable, point_joint = _scene(parts, other_class)
    planes = pd.DataFrame({"normal": [normal], "d": [0.0]})
    out = claim_facets(xyz, grid, feats, claimable, point_joint, planes, threshold=0.015)
    return out, part


def test_second_exposure_of_a_plane_is_claimed_and_rough_rock_is_not():
    rng = np.random.default_rng(0)
    normal = normal_from_dip(60.0, 135.0)
    u, _ = plane_basis(normal)
    first = _patch(normal, np.zeros(3), 1.2, rng)  # labelled joint
    second = _patch(normal, 2.0 * u, 0.8, rng)  # same plane, 1.4 m of missing rock between
    # broken rock across the plane: a surface at 70 deg to it, wavy, through the plane
    rough = _patch(normal_from_dip(20.0, 300.0), -2.0 * u, 1.0, rng, roughness=0.05)
    out, part = _claim([first, second, rough], OTHER_ROCK, normal)

    assert (out[part == 1] == 0).mean() > 0.9
    assert (out[part == 2] == 0).mean() < 0.01


def test_rim_points_join_their_joint_and_rock_beside_it_does_not():
    rng = np.random.default_rng(1)
    normal = normal_from_dip(70.0, 200.0)
    u, v = plane_basis(normal)
    a, b = rng.uniform(0, 1.0, (2, 20000))
    plane = a[:, None] * u + b[:, None] * v + rng.normal(0, 0.002, len(a))[:, None] * normal
    inner = a < 0.8  # what the labeller and voxel growth gave the joint
    rock = (rng.uniform(0.8, 1.0, 3000)[:, None] * u + rng.uniform(0, 1, 3000)[:, None] * v
            + 0.06 * normal)  # broken rock standing 6 cm proud of the plane at the edge
    xyz = np.vstack([plane, rock])
    point_joint = np.r_[np.where(inner, 0, -1), np.full(len(rock), -1)].astype(np.int32)
    planes = pd.DataFrame({"normal": [normal], "d": [0.0]})

    out = grow_rim_points(xyz, point_joint, planes, np.ones(len(xyz), bool), threshold=0.015,
                          radius=0.12, iterations=2)

    rim = np.flatnonzero(~inner)
    near_edge = rim[a[rim] < 0.8 + 2 * 0.12]  # two steps of growth reach this far
    assert (out[near_edge] == 0).mean() > 0.95
    assert (out[len(plane):] == -1).all()


def test_a_segment_chained_across_two_joints_gives_both_planes():
    """Region growing can chain two joints through a rounded edge (photogrammetric clouds
    round them); neither joint holds half the segment, and both must still be fitted."""
    rng = np.random.default_rng(2)
    n1, n2 = normal_from_dip(70.0, 35.0), normal_from_dip(68.0, 124.0)
    pts = []
    for n, share in ((n1, 0.42), (n2, 0.38)):
        u, v = plane_basis(n)
        a, b = rng.uniform(-1.5, 1.5, (2, int(20000 * share)))
        pts.append(a[:, None] * u + b[:, None] * v + rng.normal(0, 0.003, len(a))[:, None] * n)
    pts.append(rng.uniform(-1.5, 1.5, (4000, 3)))  # the rounded edge and rough rock between
    xyz = np.vstack(pts)
    planes, point_joint = fit_segments(xyz, np.zeros(len(xyz), dtype=np.int64), 0.003,
                                       ExtractParams())
    found = np.vstack(planes["normal"])
    assert len(found) >= 2
    for n in (n1, n2):
        assert axial_angle_deg(found, n).min() < 1.0


def test_gently_dipping_joint_called_road_is_claimed_but_the_road_is_not():
    """The labeller may call a 12 deg joint 'road'; a horizontal road stays road even where
    the joint's plane runs into it."""
    rng = np.random.default_rng(3)
    normal = normal_from_dip(12.0, 110.0)
    u, _ = plane_basis(normal)
    first = _patch(normal, np.zeros(3), 1.2, rng)  # labelled joint
    second = _patch(normal, 2.0 * u, 1.0, rng)  # same joint, labelled road by the labeller
    road = _patch(np.array([0.0, 0.0, 1.0]), -2.2 * u, 1.6, rng)  # level, through the plane
    out, part = _claim([first, second, road], FLOOR, normal)

    assert (out[part == 1] == 0).mean() > 0.9
    assert (out[part == 2] == 0).mean() < 0.01


def test_noise_of_the_joints_is_not_taken_from_rock_the_labeller_called_joint():
    """The RANSAC band comes from the joints' scatter about their planes; when the labeller
    calls broken rock joint (over half the voxels here), the estimate must stay the joints'."""
    rng = np.random.default_rng(4)
    joints = [_patch(normal_from_dip(dip, dd), np.array([5.0 * k, 0.0, 0.0]), 2.0, rng, 600)
              for k, (dip, dd) in enumerate(((55, 30), (70, 160)))]
    rock = []
    for k, (dip, dd) in enumerate(((25, 300), (40, 90))):
        normal = normal_from_dip(dip, dd)
        patch = _patch(normal, np.array([5.0 * k, 5.0, 0.0]), 2.0, rng, 900)
        rock.append(patch + rng.normal(0.0, 0.03, len(patch))[:, None] * normal)
    xyz = np.vstack(joints + rock)
    on_joint = np.r_[np.ones(sum(map(len, joints)), bool), np.zeros(sum(map(len, rock)), bool)]
    grid, feats = analyse_geometry(xyz, ExtractParams())
    joint_voxel = np.zeros(len(grid.centres), bool)
    joint_voxel[grid.inverse[on_joint]] = True
    assert (~joint_voxel).mean() > 0.55

    truth = np.median(feats.rms_small[joint_voxel])
    assert 0.8 * truth < surface_noise(feats.rms_small) < 1.5 * truth  # the rock's is 20 x


def test_a_bush_on_a_joint_stays_vegetation_branches_included():
    """A bush growing out of a joint face: none of it becomes the joint's (the plane
    through it would take a slab of leaves), and its branches and dry leaves, too pale for
    the colour rule alone, are vegetation because the leaves around them are green."""
    from aras.io import PointCloud
    from aras.labelling import GeometricLabeller
    from aras.pipeline import extract_joints
    from aras.synthetic.slope import VEGETATION

    rng = np.random.default_rng(3)
    normal = normal_from_dip(60.0, 135.0)
    face = _patch(normal, np.zeros(3), 4.0, rng)
    bush_centre, radius = 0.3 * normal, 0.6
    face = face[np.linalg.norm(face - bush_centre, axis=1) > radius]  # hidden behind leaves
    d = rng.normal(size=(12000, 3))
    bush = bush_centre + d / np.linalg.norm(d, axis=1, keepdims=True) * (
        radius * rng.random(12000) ** 0.3)[:, None]
    branches = bush_centre + rng.uniform(-0.35, 0.35, (8, 3))  # pale clumps, 15 cm across
    pale = cKDTree(branches).query(bush)[0] < 0.15  # excess green 0.11: under green's 0.15
    rgb = np.vstack([np.tile([125, 118, 110], (len(face), 1)),
                     np.where(pale[:, None], [95, 100, 75], [60, 110, 45])])
    xyz = np.vstack([face, bush]) + [500000.0, 4000000.0, 800.0]
    cloud = PointCloud(xyz, rgb=(rgb * 257).astype(np.uint16))
    result = extract_joints(cloud, labeller=GeometricLabeller())

    in_bush = np.arange(len(xyz)) >= len(face)
    assert (result.point_class[in_bush] == JOINT).mean() < 0.005
    assert (result.point_class[in_bush][pale] == VEGETATION).mean() > 0.9
    assert (result.point_class[~in_bush] == JOINT).mean() > 0.9  # the face is still a joint


def _dense_plane(sigma, rng, n=40_000):
    """A flat joint of 2 x 2 m, many points per 8 cm voxel, its points within +-15 mm of the
    plane its members (what the RANSAC band keeps), the rest left over."""
    from aras.tiling import voxel_downsample

    xyz = np.c_[rng.uniform(0, 2, (n, 2)), rng.normal(0, sigma, n)]
    grid = voxel_downsample(xyz, 0.08)
    planes = pd.DataFrame({"normal": [np.array([0.0, 0.0, 1.0])], "d": [0.0]})
    member = np.where(np.abs(xyz[:, 2]) < 0.015, 0, -1).astype(np.int32)
    flat = np.tile([0.0, 0.0, 1.0], (len(grid.centres), 1))
    return xyz, grid, planes, member, flat


def test_a_noisy_joints_tails_the_band_cut_off_are_the_joints():
    """A band of 3 x the noise of voxel centres (smoother than the points: 25 per voxel) cut
    the tails of dissertation_c's joints off, 1.3 % of its points left as rock inside them."""
    rng = np.random.default_rng(5)
    xyz, grid, planes, member, flat = _dense_plane(0.0075, rng)
    assert (member >= 0).mean() < 0.955  # 2 sigma: the band alone loses 4.6 %
    out = claim_noise_tails(xyz, grid, flat, member, planes, 0.015)
    assert (out == 0).mean() > 0.995
    tilted = np.tile(normal_from_dip(20.0, 90.0), (len(grid.centres), 1))
    assert (claim_noise_tails(xyz, grid, tilted, member, planes, 0.015) == member).all()


def test_a_band_of_three_sigmas_is_left_as_it_is():
    rng = np.random.default_rng(6)
    xyz, grid, planes, member, flat = _dense_plane(0.005, rng)
    assert (claim_noise_tails(xyz, grid, flat, member, planes, 0.015) == member).all()


def test_rock_coloured_voxels_the_labeller_called_vegetation_are_claimed_green_ones_not():
    """dissertation_c: 10,497 joint points, rock-coloured and on their joint's plane, were left
    as vegetation because the labeller called their voxels so; a green leaf on the plane
    stays vegetation."""
    from aras.synthetic.slope import VEGETATION

    rng = np.random.default_rng(2)
    normal = normal_from_dip(60.0, 135.0)
    u, _ = plane_basis(normal)
    parts = [_patch(normal, np.zeros(3), 1.2, rng), _patch(normal, 2.0 * u, 0.8, rng),
             _patch(normal, -2.0 * u, 0.8, rng)]
    colours = [(30000, 29000, 27000), (30000, 29000, 27000), (12000, 40000, 9000)]  # rock, leaf
    xyz = np.vstack(parts)
    part = np.repeat(np.arange(3), [len(p) for p in parts])
    rgb = np.vstack([np.tile(np.array(c, np.uint16), (len(p), 1))
                     for c, p in zip(colours, parts, strict=True)])
    grid, feats = analyse_geometry(xyz, ExtractParams(), rgb=rgb)
    vox_part = np.zeros(len(grid.centres), dtype=int)
    vox_part[grid.inverse] = part
    labels = LabelResult(np.where(vox_part == 0, JOINT, VEGETATION).astype(np.int32), "test")
    planes = pd.DataFrame({"normal": [normal], "d": [0.0]})
    out = claim_facets(xyz, grid, feats, claimable_voxels(labels, feats, ExtractParams()),
                       np.where(part == 0, 0, -1).astype(np.int32), planes, threshold=0.015)
    assert (out[part == 1] == 0).mean() > 0.9
    assert (out[part == 2] == -1).all()


def test_a_sparse_exposure_far_along_the_plane_is_claimed_and_crossings_are_not():
    """A persistent joint seen edge-on elsewhere on the face: 60 points per m^2, labelled
    rock, 6 m from the fitted exposure. A surface crossing the plane, broken rock whose mean
    surface is the plane (4 cm relief), and a parallel joint 0.2 m off it stay unclaimed."""
    rng = np.random.default_rng(3)
    normal = normal_from_dip(60.0, 135.0)
    u, v = plane_basis(normal)
    first = _patch(normal, np.zeros(3), 1.5, rng)
    sparse = _patch(normal, 6.0 * u, 1.2, rng, density=60)
    crossing = _patch(normal_from_dip(25.0, 300.0), -3.0 * u, 1.5, rng, density=300,
                      roughness=0.04)
    parallel = _patch(normal, 3.0 * v + 0.2 * normal, 1.2, rng, density=40)
    rough = _patch(normal, -3.0 * v, 1.5, rng, density=300, roughness=0.04)
    out, part = _claim_one_plane([first, sparse, crossing, parallel, rough], normal)

    assert (out[part == 1] == 0).mean() > 0.8
    assert (out[part == 2] == 0).mean() < 0.01
    assert (out[part == 3] == 0).sum() == 0
    assert (out[part == 4] == 0).mean() < 0.01


def test_points_of_a_rough_plane_are_free_before_any_plane_grows():
    """A plane of broken rock gives its points back at once, so that a joint's exposure
    among them can still be claimed; the other planes keep theirs, renumbered."""
    planes = pd.DataFrame({"normal": [normal_from_dip(60.0, 90.0)] * 3, "d": [0.0, -1.0, -2.0],
                           "rmse_m": [0.005, 0.012, 0.005], "n_points": [4000, 300, 2000]})
    point_joint = np.array([0, 0, 1, 1, 2, -1], dtype=np.int32)
    kept, out = drop_rough(planes, point_joint, ExtractParams(),
                           rough_limit(0.005, ExtractParams()))
    assert kept["d"].tolist() == [0.0, -2.0]
    assert out.tolist() == [0, 0, -1, -1, 1, -1]


def test_broken_rock_facing_the_plane_is_not_claimed_as_an_exposure():
    """Rough rock whose mean surface is the joint's plane faces its way voxel by voxel, but
    scatters about its own plane far more than a joint: no exposure of it."""
    rng = np.random.default_rng(4)
    normal = normal_from_dip(60.0, 135.0)
    u, _ = plane_basis(normal)
    first = _patch(normal, np.zeros(3), 1.2, rng)
    second = _patch(normal, 2.0 * u, 0.8, rng)
    rough = _patch(normal, -2.0 * u, 1.0, rng, roughness=0.012)
    xyz, part, grid, feats, claimable, point_joint = _scene([first, second, rough])
    planes = pd.DataFrame({"normal": [normal], "d": [0.0]})
    loose = claim_facets(xyz, grid, feats, claimable, point_joint, planes, threshold=0.015)
    out = claim_facets(xyz, grid, feats, claimable, point_joint, planes, threshold=0.015,
                       max_rmse=1.15 * 0.002)

    assert (loose[part == 2] == 0).mean() > 0.3  # the voxel rules alone take it
    assert (out[part == 1] == 0).mean() > 0.9
    assert (out[part == 2] == 0).mean() < 0.05


def _claim_one_plane(parts, normal, **rules):
    """The sparse-exposure claim on the plane `normal . p = 0`: the first part labelled
    joint and fitted (rmse 2 mm), the others rock; joint id per point and part."""
    xyz, part, grid, _, claimable, point_joint = _scene(parts)
    planes = pd.DataFrame({"normal": [normal], "d": [0.0], "rmse_m": [0.002],
                           "n_points": [len(parts[0])]})
    rules = {"max_rmse": 1.15 * 0.002, **rules}
    out = claim_coplanar_exposures(xyz, grid, claimable, point_joint, planes, threshold=0.008,
                                   min_points=30, **rules)
    return out, part


def test_a_small_facet_inside_the_band_but_tilted_is_not_an_exposure():
    """10 x 10 cm tilted 8 deg stays within the 8 mm band; its own plane tells it apart."""
    rng = np.random.default_rng(8)
    normal = normal_from_dip(60.0, 135.0)
    u, _ = plane_basis(normal)
    tilted = normal_from_dip(68.0, 135.0)
    parts = [_patch(normal, np.zeros(3), 1.5, rng),
             _patch(tilted, 5.0 * u, 0.1, rng, density=6000)]
    out, part = _claim_one_plane(parts, normal)
    loose, _ = _claim_one_plane(parts, normal, max_angle_deg=90.0)
    assert (loose[part == 1] == 0).mean() > 0.75  # nothing else tells it apart
    assert (out[part == 1] == 0).sum() == 0


def test_a_spot_on_the_plane_amid_rock_off_it_is_not_an_exposure():
    """A smooth 20 x 20 cm spot on the plane in a surface 4 cm in front of it: the surface
    around it leaves the plane."""
    rng = np.random.default_rng(9)
    normal = normal_from_dip(60.0, 135.0)
    u, v = plane_basis(normal)
    spot = _patch(normal, 5.0 * u, 0.2, rng)
    around = _patch(normal, 5.0 * u + 0.04 * normal, 1.2, rng)
    a, b = (around - 5.0 * u) @ u, (around - 5.0 * u) @ v
    parts = [_patch(normal, np.zeros(3), 1.5, rng), spot,
             around[(np.abs(a) > 0.12) | (np.abs(b) > 0.12)]]
    out, part = _claim_one_plane(parts, normal, max_rmse=np.inf)
    loose, _ = _claim_one_plane(parts, normal, max_rmse=np.inf, min_on_plane=0.0)
    assert (loose[part == 1] == 0).mean() > 0.7  # nothing else tells it apart
    assert (out[part == 1] == 0).sum() == 0


def test_a_noise_free_exposure_is_claimed_against_a_round_off_residual():
    """Planes fitted to noise-free points have a residual of round-off; the reference stays
    above it, so an exposure exactly on the plane is still one."""
    rng = np.random.default_rng(5)
    normal = normal_from_dip(60.0, 135.0)
    u, _ = plane_basis(normal)
    first = _patch(normal, np.zeros(3), 1.5, rng)
    second = _patch(normal, 5.0 * u, 0.6, rng, density=300)
    for part_points in (first, second):  # no noise at all
        part_points -= np.outer(part_points @ normal, normal)
    planes = pd.DataFrame({"normal": [normal], "d": [0.0], "rmse_m": [0.0], "n_points": [len(first)]})
    reference = joint_residual(planes, ExtractParams())
    out, part = _claim_one_plane([first, second], normal,
                                 max_rmse=rough_limit(reference, ExtractParams()))
    assert (out[part == 1] == 0).mean() > 0.9
