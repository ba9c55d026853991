"""The analysis voxel follows the cloud's point spacing where the cloud is sparser than the
requested voxel, for large clouds (sampled blocks) as for small ones (every point)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from aras.pipeline import analysis_voxel_size


@pytest.mark.parametrize("density", [750.0, 30.0, 0.5])
def test_voxel_is_one_and_a_half_spacings_of_a_sparse_cloud(density):
    rng = np.random.default_rng(3)
    n = 300_000  # large enough for the sampled-block estimate
    xy = rng.uniform(0, np.sqrt(n / density), (n, 2))
    xyz = np.c_[xy, 0.3 * xy[:, 1] + rng.normal(0, 0.003, n)]
    spacing = np.median(cKDTree(xyz).query(xyz[::15], k=2)[0][:, 1])
    assert analysis_voxel_size(xyz, 0.0) == pytest.approx(1.5 * spacing, rel=0.05)
    assert analysis_voxel_size(xyz, 0.08) == pytest.approx(max(0.08, 1.5 * spacing), rel=0.05)


@pytest.mark.parametrize("n", [20_000, 300_000])  # every point, and sampled blocks
def test_points_written_twice_do_not_shrink_the_voxel(n):
    """Duplicates (overlapping flight strips, merged tiles) sit at distance 0: a sparse cloud
    with every point written twice got the requested voxel instead of its own, coarser one."""
    rng = np.random.default_rng(5)
    xy = rng.uniform(0, np.sqrt(n / 30.0), (n, 2))  # 30 points per m^2
    xyz = np.c_[xy, 0.3 * xy[:, 1] + rng.normal(0, 0.003, n)]
    once = analysis_voxel_size(xyz, 0.08)
    assert once > 0.1  # sparse: the voxel follows the spacing
    twice = np.concatenate([xyz, xyz[: n // 2], xyz])
    assert analysis_voxel_size(twice, 0.08) == pytest.approx(once, rel=0.05)
