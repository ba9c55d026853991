"""Spacing per joint set: full-persistent (FP) and non-persistent (NP), as in DOMAIN.md.

Each plane's position along the set's mean normal is where it crosses the line through a
common reference point along that normal, so planes that are not exactly parallel are still
compared at one place. Exposures of one plane (coplanar joints) are merged first: two facets
of the same plane are not a spacing of zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from aras.orientation import axial_angle_deg


@dataclass
class SpacingStats:
    kind: str
    values: NDArray[np.float64]

    def summary(self) -> dict:
        v = self.values
        if len(v) == 0:
            return {"kind": self.kind, "mean_m": np.nan, "std_m": np.nan, "min_m": np.nan,
                    "max_m": np.nan, "mode_m": np.nan, "n": 0}
        return {"kind": self.kind, "mean_m": float(v.mean()), "std_m": float(v.std(ddof=0)),
                "min_m": float(v.min()), "max_m": float(v.max()), "mode_m": kde_mode(v),
                "n": int(len(v))}


def kde_curve(values: NDArray, n: int = 200) -> tuple[NDArray, NDArray]:
    """A Gaussian kernel density of spacings (Scott's bandwidth), on a grid from 0."""
    from scipy.stats import gaussian_kde

    grid = np.linspace(0, max(values.max() * 1.3, 1e-3), n)
    if len(values) < 2 or np.ptp(values) == 0:
        dens = np.exp(-0.5 * ((grid - values.mean()) / max(values.mean() * 0.1, 1e-3)) ** 2)
        return grid, dens / np.trapezoid(dens, grid)
    return grid, gaussian_kde(values)(grid)


def kde_mode(values: NDArray) -> float:
    grid, dens = kde_curve(values)
    return float(grid[np.argmax(dens)])


def plane_positions(normals: NDArray, d: NDArray, mean: NDArray, reference: NDArray) -> NDArray:
    """Signed position along `mean` where each plane crosses the line reference + t * mean."""
    denom = normals @ mean
    denom = np.where(np.abs(denom) < 1e-6, 1e-6, denom)
    return -(normals @ reference + d) / denom


def merge_coplanar(
    t: NDArray, normals: NDArray, centroids: NDArray, d: NDArray,
    *, max_gap_m: float = 0.1, max_angle_deg: float = 5.0,
) -> NDArray[np.int64]:
    """Group planes of one set that are one plane: close in position, normal and offset."""
    order = np.argsort(t)
    group = np.empty(len(t), dtype=np.int64)
    current = -1
    last = None
    for idx in order:
        if last is not None:
            same = (abs(t[idx] - t[last]) < max_gap_m
                    and axial_angle_deg(normals[idx], normals[last]) < max_angle_deg
                    and abs(centroids[idx] @ normals[last] + d[last]) < max_gap_m)
            if not same:
                current += 1
        else:
            current = 0
        group[idx] = current
        last = idx
    return group


def full_persistent(t: NDArray) -> NDArray:
    return np.diff(np.sort(t))


def non_persistent(t: NDArray, centroids: NDArray) -> NDArray:
    """For each plane, the next plane along the normal whose centroid is nearest."""
    order = np.argsort(t)
    ts, cs = t[order], centroids[order]
    out = []
    for i in range(len(ts) - 1):
        rest = np.arange(i + 1, len(ts))
        nearest = rest[np.argmin(np.linalg.norm(cs[rest] - cs[i], axis=1))]
        out.append(ts[nearest] - ts[i])
    return np.asarray(out, dtype=np.float64)


def set_spacing(
    normals: NDArray, d: NDArray, centroids: NDArray, weights: NDArray, mean: NDArray,
    reference: NDArray, *, merge_gap_m: float = 0.1,
) -> tuple[SpacingStats, SpacingStats, NDArray]:
    """FP and NP spacing of one set; also returns the merged plane positions."""
    t = plane_positions(normals, d, mean, reference)
    groups = merge_coplanar(t, normals, centroids, d, max_gap_m=merge_gap_m)
    n_groups = groups.max() + 1 if len(groups) else 0
    w = np.bincount(groups, weights=weights, minlength=n_groups)
    tg = np.bincount(groups, weights=weights * t, minlength=n_groups) / w
    cg = np.column_stack([np.bincount(groups, weights=weights * centroids[:, k],
                                      minlength=n_groups) / w for k in range(3)])
    return SpacingStats("FP", full_persistent(tg)), SpacingStats("NP", non_persistent(tg, cg)), tg
