"""Joint points into individual joint surfaces.

`region_growing` (the default) links neighbouring joint points only when their normals agree
and each lies on the other's tangent plane, so touching joints of different sets stay apart.
`dbscan_xyz` is the dissertation's method (DBSCAN on xyz alone), kept as the reference.
Both return a segment id per point, -1 for points in no segment.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from aras.grouping import pair_components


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

