"""Joint points into individual joint surfaces.

`region_growing` (the default) links neighbouring joint points only when their normals agree
and each lies on the other's tangent plane, so touching joints of different sets stay apart.
`plane_growing` grows surfaces by distance to their own fitted plane, for sparse surfaces
whose normals are too noisy to link (aras.pipeline.add_sparse_surfaces).
`dbscan_xyz` is the dissertation's method (DBSCAN on xyz alone), kept as the reference.
Each returns a segment id per point, -1 for points in no segment.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from aras.grouping import pair_components
from aras.planes import least_squares_plane

if TYPE_CHECKING:  # scipy is imported where a tree is built, not with the module
    from scipy.spatial import cKDTree


def _relabel(labels: NDArray[np.int64], min_points: int) -> NDArray[np.int64]:
    """Drop segments smaller than `min_points`; number the rest 0.. by decreasing size."""
    out = np.full(len(labels), -1, dtype=np.int64)
    valid = labels >= 0
    if not valid.any():
        return out
    ids, inverse, counts = np.unique(labels[valid], return_inverse=True, return_counts=True)
    rank = np.empty(len(ids), dtype=np.int64)
    big = counts >= min_points
    order = np.argsort(-counts, kind="stable")
    order = order[big[order]]
    rank[:] = -1
    rank[order] = np.arange(len(order))
    out[valid] = rank[inverse.ravel()]
    return out


def region_growing(
    xyz: NDArray[np.float64],
    normals: NDArray[np.float64],
    radius: float,
    *,
    max_angle_deg: float = 10.0,
    max_offset_m: float = 0.03,
    min_points: int = 30,
) -> NDArray[np.int64]:
    from scipy.spatial import cKDTree

    if len(xyz) == 0:
        return np.zeros(0, dtype=np.int64)
    pairs = cKDTree(xyz).query_pairs(radius, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    cos = np.abs(np.sum(normals[i] * normals[j], axis=1))
    delta = xyz[j] - xyz[i]
    off_i = np.abs(np.sum(delta * normals[i], axis=1))
    off_j = np.abs(np.sum(delta * normals[j], axis=1))
    keep = (cos > np.cos(np.radians(max_angle_deg))) & (np.maximum(off_i, off_j) < max_offset_m)
    return _relabel(pair_components(pairs[keep], len(xyz)), min_points)


def dbscan_xyz(
    xyz: NDArray[np.float64], eps: float = 0.5, min_points: int = 100
) -> NDArray[np.int64]:
    """The dissertation's segmentation (eps 0.5 m, min 100 points on dataset C)."""
    from sklearn.cluster import DBSCAN

    if len(xyz) == 0:
        return np.zeros(0, dtype=np.int64)
    labels = DBSCAN(eps=eps, min_samples=min(min_points, len(xyz))).fit_predict(xyz)
    return _relabel(labels.astype(np.int64), 1)


def plane_growing(
    xyz: NDArray[np.float64],
    normals: NDArray[np.float64],
    seed_order: NDArray[np.int64],
    radius: NDArray[np.float64],
    band_m: float,
    *,
    max_angle_deg: float = 30.0,
    min_points: int = 30,
    min_seed_points: int = 10,
    tree: cKDTree | None = None,
) -> NDArray[np.int64]:
    """Surfaces grown from seeds by distance to their own fitted plane (`tree`: a k-d tree
    of `xyz` the caller already has).

    Region growing links neighbours whose normals agree, and a sparse exposure (a joint seen
    at a grazing angle, a point per voxel) has normals too noisy to link; a plane fitted to
    the region so far is not. Each seed (in `seed_order`, flattest first) fits a plane to its
    neighbours within 1.5 x its `radius`, then takes every point within its own `radius` of
    the region that lies within `band_m` of the plane and faces within `max_angle_deg` of it
    (so growth stops at an edge with another joint), refitting as the region grows by 30 %.
    """
    from scipy.spatial import cKDTree

    n = len(xyz)
    out = np.full(n, -1, dtype=np.int64)
    if n == 0:
        return out
    tree = cKDTree(xyz) if tree is None else tree
    tried = np.zeros(n, dtype=bool)
    member = np.zeros(n, dtype=bool)
    cos_max = np.cos(np.radians(max_angle_deg))
    radius = np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,))

    def fits(idx: NDArray[np.int64], normal: NDArray, d: float) -> NDArray[np.int64]:
        return idx[(np.abs(xyz[idx] @ normal + d) < band_m)
                   & (np.abs(normals[idx] @ normal) > cos_max)]

    next_id = 0
    for seed in seed_order:
        if tried[seed]:
            continue
        tried[seed] = True
        region = np.asarray(tree.query_ball_point(xyz[seed], 1.5 * radius[seed]), dtype=np.int64)
        region = region[out[region] < 0]
        if len(region) < min_seed_points:
            continue
        normal, d, _ = least_squares_plane(xyz[region])
        region = fits(region, normal, d)
        member[region] = True
        grown, size, fitted = [region], len(region), len(region)
        frontier = region
        while len(frontier):
            near = tree.query_ball_point(xyz[frontier], radius[frontier])
            cand = np.unique(np.concatenate([np.asarray(c, dtype=np.int64) for c in near]))
            frontier = fits(cand[~member[cand] & (out[cand] < 0)], normal, d)
            member[frontier] = True
            grown.append(frontier)
            size += len(frontier)
            if size > 1.3 * fitted:
                normal, d, _ = least_squares_plane(xyz[np.concatenate(grown)])
                fitted = size
        region = np.concatenate(grown)
        member[region] = False
        tried[region] = True
        if len(region) >= min_points:
            out[region] = next_id
            next_id += 1
    return _relabel(out, min_points)
