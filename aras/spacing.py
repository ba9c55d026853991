"""Spacing per joint set: full-persistent (FP) and non-persistent (NP), as in DOMAIN.md.

Each plane's position along the set's mean normal is where it crosses the line through a
common reference point along that normal, so planes that are not exactly parallel are still
compared at one place. Exposures of one plane (aras.planes.coplanar_groups) count once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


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
    reference: NDArray, groups: NDArray,
) -> tuple[SpacingStats, SpacingStats, NDArray]:
    """FP and NP spacing of one set, exposures of one plane (`groups`) counted once; also
    returns the plane positions."""
    t = plane_positions(normals, d, mean, reference)
    _, groups = np.unique(groups, return_inverse=True)
    n_groups = groups.max() + 1 if len(groups) else 0
    w = np.bincount(groups, weights=weights, minlength=n_groups)
    tg = np.bincount(groups, weights=weights * t, minlength=n_groups) / w
    cg = np.column_stack([np.bincount(groups, weights=weights * centroids[:, k],
                                      minlength=n_groups) / w for k in range(3)])
    return SpacingStats("FP", full_persistent(tg)), SpacingStats("NP", non_persistent(tg, cg)), tg
