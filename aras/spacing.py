"""Spacing per joint set: full-persistent (FP) and non-persistent (NP), as in DOMAIN.md.

FP takes each plane's position along the set's mean normal where it crosses the line through
a reference point along that normal, so planes that are not exactly parallel are compared at
one place, as full persistence assumes (and as the evaluation truth measures it). The point
is the set's own centre (its planes' point-weighted centroid): one point for every set put
a set exposed 150 m from the others' centre at 3.9 m where it is 1.0 m apart, planes a
degree off the mean having moved by metres on the way. NP compares each plane with its
nearest neighbour, so it takes their positions where they are, DOMAIN.md's
d = -(a, b, c) . centroid: extended to a reference metres away, a
plane a few degrees off the mean moved by metres (NP error against the exposed truth, 14
scenes: 59 % -> 40 %, BENCHMARKS.md section 1). Exposures of one plane
(aras.planes.coplanar_groups) count once.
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
    """A Gaussian kernel density of spacings (Scott's bandwidth), on a grid from 0. Values
    that (nearly) coincide get a bandwidth of a tenth of their mean: Scott's, far under the
    grid's step, gave a density of zero everywhere (and a mode of 0)."""
    from scipy.stats import gaussian_kde

    grid = np.linspace(0, max(values.max() * 1.3, 1e-3), n)
    if _too_narrow(values, grid[1] - grid[0]):
        dens = np.exp(-0.5 * ((grid - values.mean()) / max(values.mean() * 0.1, 1e-3)) ** 2)
        return grid, dens / np.trapezoid(dens, grid)
    return grid, gaussian_kde(values)(grid)


def _too_narrow(values: NDArray, step: float) -> bool:
    """Fewer than two values, or Scott's bandwidth (std x n^-1/5) under the grid's step."""
    return len(values) < 2 or float(np.std(values)) * len(values) ** -0.2 < step


def kde_mode(values: NDArray) -> float:
    """The density's peak, refined between the grid's neighbours of the coarse peak (the grid
    spans up to the largest value, so one long gap made its step coarser than the spacings);
    the mean where the values (nearly) coincide."""
    from scipy.stats import gaussian_kde

    grid, dens = kde_curve(values)
    if _too_narrow(values, grid[1] - grid[0]):
        return float(np.mean(values))
    k = int(np.argmax(dens))
    fine = np.linspace(grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)], 201)
    return float(fine[np.argmax(gaussian_kde(values)(fine))])


def plane_positions(normals: NDArray, d: NDArray, mean: NDArray, reference: NDArray) -> NDArray:
    """Signed position along `mean` where each plane crosses the line reference + t * mean."""
    denom = normals @ mean
    denom = np.where(np.abs(denom) < 1e-6, 1e-6, denom)
    return -(normals @ reference + d) / denom


def full_persistent(t: NDArray) -> NDArray:
    return np.diff(np.sort(t))


def non_persistent(d: NDArray, centroids: NDArray) -> NDArray:
    """DOMAIN.md's rule: planes sorted by their offset d; for each, among the planes of
    larger d, the one whose centroid is nearest. (The search once ran towards smaller d,
    the other way along the normal, which gives other pairs.)"""
    order = np.argsort(d)
    ts, cs = d[order], centroids[order]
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
    return (SpacingStats("FP", full_persistent(tg)),
            SpacingStats("NP", non_persistent(-(cg @ mean), cg)), tg)  # d of the mean normal
