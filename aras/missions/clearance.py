"""Terrain clearance along every segment, not only at waypoints.

Autopilots fly straight lines between waypoints with linearly changing altitude; over a bench
crest that line can sag below a safe height even when both ends are fine, and over the pit it
can rise above the 120 m cap. Each segment is sampled at half a DEM cell; where it breaks the
floor or the cap, a via point at the target height is inserted at the worst sample, until none
does. Vertical take-off and landing segments (no horizontal motion) are exempt from the floor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aras.missions.camera import PlanningError
from aras.missions.dem import Dem

FloatArray = np.ndarray


@dataclass(frozen=True)
class Clearance:
    """Per segment: lowest and highest height above the ground beneath, and where."""

    min_agl: FloatArray
    max_agl: FloatArray
    argmin_xyz: FloatArray
    argmax_xyz: FloatArray


def segment_clearance(dem: Dem, xyz: FloatArray, step: float | None = None) -> Clearance:
    """Sample every segment densely (half a cell) and report its clearance extremes."""
    xyz = np.asarray(xyz, float)
    step = step or dem.pixel / 2
    p0, p1 = xyz[:-1], xyz[1:]
    length = np.hypot(p1[:, 0] - p0[:, 0], p1[:, 1] - p0[:, 1])
    n = np.maximum(np.ceil(length / step).astype(int), 1) + 1
    seg = np.repeat(np.arange(len(p0)), n)
    start = np.concatenate([[0], np.cumsum(n)[:-1]])
    t = (np.arange(n.sum()) - np.repeat(start, n)) / np.repeat(n - 1, n)
    pts = p0[seg] + (p1 - p0)[seg] * t[:, None]
    ground = dem.sample(pts[:, 0], pts[:, 1])
    if np.isnan(ground).any():
        i = int(np.flatnonzero(np.isnan(ground))[0])
        raise PlanningError(f"segment {seg[i]} leaves the DEM or crosses nodata near "
                            f"E {pts[i, 0]:.1f}, N {pts[i, 1]:.1f}")
    agl = pts[:, 2] - ground
    order = np.lexsort((agl, seg))
    first = start  # after sorting by (seg, agl) the first of each run is the minimum
    imin = order[first]
    imax = order[start + n - 1]
    return Clearance(agl[imin], agl[imax], pts[imin], pts[imax])


def enforce_clearance(dem: Dem, xyz: FloatArray, role: list[str], *, target_agl: float,
                      floor_agl: float, cap_agl: float, max_rounds: int = 40
                      ) -> tuple[FloatArray, list[str], np.ndarray]:
    """Insert via points until every horizontal segment stays within [floor, cap] AGL.

    Returns the new points, their roles, and for each the index of the input point it is
    (-1 for an inserted via point).
    """
    xyz = np.asarray(xyz, float).copy()
    role = list(role)
    src = np.arange(len(xyz))
    target = float(np.clip(target_agl, floor_agl, cap_agl))
    for _ in range(max_rounds):
        c = segment_clearance(dem, xyz)
        horizontal = np.hypot(*(xyz[1:, :2] - xyz[:-1, :2]).T) > 1e-6
        low = horizontal & (c.min_agl < floor_agl - 1e-6)
        high = c.max_agl > cap_agl + 1e-6
        bad = np.flatnonzero(low | high)
        if bad.size == 0:
            return xyz, role, src
        new = np.where(low[bad, None], c.argmin_xyz[bad], c.argmax_xyz[bad])
        new[:, 2] = dem.sample(new[:, 0], new[:, 1]) + target
        # a sample at a segment end cannot be split further: lift or lower that end instead
        d0 = np.linalg.norm(new[:, :2] - xyz[bad, :2], axis=1)
        d1 = np.linalg.norm(new[:, :2] - xyz[bad + 1, :2], axis=1)
        split = (d0 > 1e-3) & (d1 > 1e-3)
        for i in bad[~split]:
            for j in (i, i + 1):
                if role[j] in ("takeoff", "land"):
                    continue
                g = dem.sample(xyz[j:j + 1, 0], xyz[j:j + 1, 1])[0]
                xyz[j, 2] = g + target
        xyz = np.insert(xyz, bad[split] + 1, new[split], axis=0)
        src = np.insert(src, bad[split] + 1, -1)
        for k, i in enumerate(bad[split]):
            role.insert(int(i) + 1 + k, "via")
    c = segment_clearance(dem, xyz)
    worst = int(np.argmin(c.min_agl))
    raise PlanningError(f"could not keep {floor_agl:.1f} to {cap_agl:.1f} m above ground near "
                        f"E {c.argmin_xyz[worst, 0]:.1f}, N {c.argmin_xyz[worst, 1]:.1f}")
