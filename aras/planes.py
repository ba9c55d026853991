"""Plane fitting per joint surface: RANSAC for the inliers, least squares for the plane."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from aras.orientation import axial_angle_deg, upward


@dataclass
class PlaneFit:
    normal: NDArray[np.float64]  # upward unit normal
    d: float  # n . p + d = 0 in the coordinates of the points given
    rmse: float
    inlier_fraction: float
    n_inliers: int
    centroid: NDArray[np.float64]
    inliers: NDArray[np.bool_]


def least_squares_plane(points: NDArray[np.float64]) -> tuple[NDArray, float, NDArray]:
    """Total least squares: the plane through the centroid normal to the least spread."""
    centroid = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centroid, full_matrices=False)
    normal = upward(vt[-1])
    return normal, float(-normal @ centroid), centroid


def fit_plane(
    points: NDArray[np.float64],
    threshold: float,
    *,
    iterations: int = 300,
    seed: int = 0,
    max_sample: int = 20000,
) -> PlaneFit:
    """RANSAC (open3d) on at most `max_sample` points, then least squares on all inliers."""
    import open3d as o3d

    if len(points) < 3:
        raise ValueError("a plane needs at least 3 points")
    rng = np.random.default_rng(seed)
    sample = points if len(points) <= max_sample else points[
        rng.choice(len(points), max_sample, replace=False)]
    centre = sample.mean(axis=0)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(sample - centre))
    o3d.utility.random.seed(seed)
    model, _ = pcd.segment_plane(threshold, 3, iterations)
    n0 = np.asarray(model[:3], dtype=np.float64)
    d0 = float(model[3]) - n0 @ centre
    inliers = np.abs(points @ n0 + d0) < threshold
    if inliers.sum() < 3:
        inliers[:] = True
    normal, d, centroid = least_squares_plane(points[inliers])
    # one more pass with the refined plane picks up inliers RANSAC's coarse plane missed
    inliers = np.abs(points @ normal + d) < threshold
    if inliers.sum() >= 3:
        normal, d, centroid = least_squares_plane(points[inliers])
    residual = points[inliers] @ normal + d
    return PlaneFit(normal, d, float(np.sqrt(np.mean(residual**2))),
                    float(inliers.mean()), int(inliers.sum()), centroid, inliers)


def coplanar_groups(normals: NDArray, d: NDArray, centroids: NDArray, *, max_gap_m: float = 0.1,
                    max_angle_deg: float = 5.0) -> NDArray[np.int64]:
    """Group exposures of one plane: normals within an angle, each centroid on the other plane.

    A plane exposed in several places is one discontinuity: one vote in set clustering and
    one plane in spacing, not a spacing of zero.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(normals)
    angle = axial_angle_deg(normals[:, None, :], normals[None, :, :])
    gap = np.abs(centroids @ normals.T + d[None, :])  # gap[i, j]: centroid i to plane j
    same = (angle < max_angle_deg) & (gap < max_gap_m) & (gap.T < max_gap_m)
    i, j = np.nonzero(np.triu(same, 1))
    _, groups = connected_components(coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)),
                                     directed=False)
    return groups.astype(np.int64)
