"""Local geometry per point at two scales: normals, curvature, planarity, normal agreement.

Neighbourhoods are fixed-radius (capped in count), so a tile whose halo is as wide as the
largest radius gives exactly the result of the whole cloud.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from aras.orientation import upward
from aras.tiling import Mapper, make_tiles, serial_map

if TYPE_CHECKING:  # scipy is imported where a tree is built, not with the module
    from scipy.spatial import cKDTree


@dataclass
class Features:
    normals: NDArray[np.float64]  # (N, 3) upward, from the small scale
    curv_small: NDArray[np.float64]  # lambda3 / sum(lambda)
    curv_large: NDArray[np.float64]
    planarity_small: NDArray[np.float64]  # (lambda2 - lambda3) / lambda1
    planarity_large: NDArray[np.float64]
    normal_agreement: NDArray[np.float64]  # |n_small . n_large|
    rms_small: NDArray[np.float64]  # sqrt(lambda3): out-of-plane scatter, metres
    rgb: NDArray[np.float64] | None = None  # mean colour per voxel in [0, 1], when the cloud has it

    @property
    def excess_green(self) -> NDArray[np.float64] | None:
        """2g - r - b on chromatic coordinates: the standard vegetation index for RGB clouds."""
        if self.rgb is None:
            return None
        chroma = self.rgb / np.maximum(self.rgb.sum(axis=1, keepdims=True), 1e-9)
        return 2 * chroma[:, 1] - chroma[:, 0] - chroma[:, 2]

    def matrix(self) -> NDArray[np.float32]:
        n = self.normals
        return np.column_stack([
            n, self.curv_small, self.curv_large, self.planarity_small, self.planarity_large,
            self.normal_agreement, 1.0 - np.abs(n[:, 2]),
        ]).astype(np.float32)


EIGEN_CHUNK = 20_000  # query points per pass: (chunk, k, 3) float64 arrays, ~30 MB each at k 64


def _eigen(xyz: NDArray, tree: cKDTree, query: NDArray, radius: float, k: int):
    """Normal, curvature, planarity and out-of-plane rms of each query's neighbourhood, in
    passes of EIGEN_CHUNK queries: all at once took about 6 KB a voxel, 2.5 GB for one tile of
    400,000 voxels (a bush in a lidar cloud, a fine voxel)."""
    parts = [_eigen_chunk(xyz, tree, query[i:i + EIGEN_CHUNK], radius, k)
             for i in range(0, len(query), EIGEN_CHUNK)] or [_eigen_chunk(xyz, tree, query, radius, k)]
    return tuple(np.concatenate(p) for p in zip(*parts, strict=True))


def _eigen_chunk(xyz: NDArray, tree: cKDTree, query: NDArray, radius: float, k: int):
    dist, idx = tree.query(query, k=k, distance_upper_bound=radius, workers=-1)
    valid = np.isfinite(dist)
    idx = np.where(valid, idx, 0)
    nb = xyz[idx]  # (M, k, 3)
    w = valid[..., None].astype(np.float64)
    count = np.maximum(w.sum(axis=1), 1.0)
    mean = (nb * w).sum(axis=1) / count
    centred = (nb - mean[:, None, :]) * w
    cov = np.einsum("mki,mkj->mij", centred, centred) / count[:, None]
    vals, vecs = np.linalg.eigh(cov)
    vals = np.clip(vals, 0.0, None)  # ascending: l3, l2, l1
    total = np.maximum(vals.sum(axis=1), 1e-18)
    curv = vals[:, 0] / total
    planarity = (vals[:, 1] - vals[:, 0]) / np.maximum(vals[:, 2], 1e-18)
    few = valid.sum(axis=1) < 5
    curv[few], planarity[few] = 1.0 / 3.0, 0.0
    return vecs[:, :, 0], curv, planarity, np.sqrt(vals[:, 0])


def _tile_features(args) -> tuple[NDArray, NDArray]:
    from scipy.spatial import cKDTree

    pts, position, core, r_small, r_large, k_small, k_large = args
    tree = cKDTree(pts)
    query = pts[position]
    n_s, c_s, p_s, rms = _eigen(pts, tree, query, r_small, k_small)
    n_l, c_l, p_l, _ = _eigen(pts, tree, query, r_large, k_large)
    agree = np.abs(np.sum(n_s * n_l, axis=1))
    return core, np.column_stack([upward(n_s), c_s, c_l, p_s, p_l, agree, rms])


def compute_features(
    xyz: NDArray[np.float64],
    r_small: float,
    r_large: float,
    *,
    k_small: int = 24,
    k_large: int = 64,
    tile_size: float = 8.0,
    mapper: Mapper = serial_map,
    progress=None,
) -> Features:
    tiles = make_tiles(xyz, tile_size, halo=r_large)
    out = np.zeros((len(xyz), 9))
    jobs = ((xyz[t.support], np.searchsorted(t.support, t.core), t.core, r_small, r_large,
             k_small, k_large) for t in tiles)
    for core, values in mapper(_tile_features, jobs):
        out[core] = values
        if progress is not None:
            progress(len(core))
    return Features(out[:, :3], out[:, 3], out[:, 4], out[:, 5], out[:, 6], out[:, 7], out[:, 8])


def knn_planes(xyz: NDArray[np.float64], k: int, max_radius: float,
               tree: cKDTree | None = None
               ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Normal, curvature and out-of-plane scatter (m) of each point from its `k` nearest
    (within `max_radius`): a neighbourhood that widens where the points are sparse, unlike
    the fixed radii above. `tree`: a k-d tree of `xyz` the caller already has."""
    from scipy.spatial import cKDTree

    tree = cKDTree(xyz) if tree is None else tree
    normals, curvature, _, scatter = _eigen(xyz, tree, xyz, max_radius, k)
    return upward(normals), curvature, scatter
