"""The same cloud stored in another point order (re-exported, strips merged) gives the same
joints: RANSAC sampled each segment's points by their place in the file, and a shuffled copy
of one scene came out with 31 joints against 32 and 1,790 points on other joints."""

from __future__ import annotations

import numpy as np

from aras.io import PointCloud
from aras.labelling import GeometricLabeller
from aras.pipeline import extract_joints


def test_a_shuffled_cloud_gives_the_same_joints_point_for_point(small_scene):
    perm = np.random.default_rng(1).permutation(len(small_scene.xyz))
    labeller = GeometricLabeller()
    a = extract_joints(PointCloud(small_scene.xyz, rgb=small_scene.rgb), labeller=labeller)
    b = extract_joints(PointCloud(small_scene.xyz[perm], rgb=small_scene.rgb[perm]),
                       labeller=labeller)
    back = np.empty_like(perm)
    back[perm] = np.arange(len(perm))
    assert len(a.joints) == len(b.joints) and len(a.sets) == len(b.sets)
    assert np.array_equal(a.point_joint_id, b.point_joint_id[back])
    assert np.array_equal(a.point_class, b.point_class[back])
    cols = ["dip_deg", "dip_direction_deg"]
    assert np.allclose(a.sets[cols].to_numpy(), b.sets[cols].to_numpy(), atol=1e-9)
