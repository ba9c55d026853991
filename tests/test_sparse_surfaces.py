"""A joint seen at a grazing angle holds a point per several voxels: it is still a joint."""

import numpy as np

from aras.io import PointCloud
from aras.labelling import LabelResult
from aras.orientation import axial_angle_deg, normal_from_dip, plane_basis
from aras.pipeline import ExtractParams, extract_joints
from aras.synthetic.slope import JOINT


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
