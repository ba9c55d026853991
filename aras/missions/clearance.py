"""Terrain clearance along every segment, not only at waypoints.

Autopilots fly straight lines between waypoints with linearly changing altitude; over a bench
crest that line can sag below a safe height even when both ends are fine, and over the pit it
can rise above the 120 m cap. Each segment is sampled at half a DEM cell; where it breaks the
floor or the cap, a via point at the target height is inserted at the worst sample, until none
does. Vertical take-off and landing segments (no horizontal motion) are exempt from the floor.

Photo waypoints are never moved: a photo taken from elsewhere than planned, with the gimbal
pitch planned for its place, misses what it was for. Only face photos can sit under the floor
(the floor is meant for nadir flight): they stand off a steep face by the imaging range, low over
the bench in front of it. Within one imaging range of such a photo the flight keeps the least
floor (`near_photo_floor`) instead; a photo under that, or over the cap, is refused.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from aras.errors import InputError
from aras.missions.camera import LEAST_FLOOR_M, PlanningError
from aras.missions.dem import Dem
from aras.missions.model import FlightLine, Route

FloatArray = np.ndarray


@dataclass(frozen=True)
class Clearance:
    """Per segment: lowest and highest height above the ground beneath, and where."""

    min_agl: FloatArray
    max_agl: FloatArray
    argmin_xyz: FloatArray
    argmax_xyz: FloatArray


@dataclass(frozen=True)
class _Samples:
    """Points every `step` along every segment: segment index, position, height above ground."""

    seg: np.ndarray
    pts: FloatArray
    agl: FloatArray
    start: np.ndarray  # first sample of each segment
    count: np.ndarray  # samples of each segment


def leg_name(role: list[str], seg: int) -> str:
    """Which leg of a flight segment `seg` is, as a pilot names it (roles of its points)."""
    if "photo" not in role:
        return "a transit"
    if "photo" not in role[:seg + 1]:
        return "the take-off transit (home to the first photo)"
    if "photo" not in role[seg + 1:]:
        return "the return to home (last photo to home)"
    if role[seg] == role[seg + 1] == "photo":
        return "the leg between two photos"
    return "a transit between photo lines"


def _sample(dem: Dem, xyz: FloatArray, step: float | None = None,
            role: list[str] | None = None) -> _Samples:
    """Samples every `step` along each segment; a segment over nodata or off the DEM is
    refused, naming the DEM and the leg (`role`: the points' roles, where known)."""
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
        leg = leg_name(role, int(seg[i])) if role is not None else f"segment {seg[i]}"
        home_leg = leg.startswith(("the take-off", "the return"))
        advice = " or take off elsewhere (--home, home)" if home_leg else ""
        raise InputError(dem.path, f"{leg} leaves the DEM or crosses nodata near "
                                   f"E {pts[i, 0]:.1f}, N {pts[i, 1]:.1f}: fill the DEM "
                                   f"there{advice}")
    return _Samples(seg, pts, pts[:, 2] - ground, start, n)


def _extremes(s: _Samples, key: FloatArray) -> tuple[np.ndarray, np.ndarray]:
    """Per segment, the sample with the least and with the greatest key."""
    order = np.lexsort((key, s.seg))  # by segment, then key: each run's first is its least
    return order[s.start], order[s.start + s.count - 1]


def segment_clearance(dem: Dem, xyz: FloatArray, step: float | None = None) -> Clearance:
    """Sample every segment densely (half a cell) and report its clearance extremes."""
    s = _sample(dem, xyz, step)
    imin, imax = _extremes(s, s.agl)
    return Clearance(s.agl[imin], s.agl[imax], s.pts[imin], s.pts[imax])


def near_photo_floor(floor_agl: float) -> float:
    """The floor near a photo that sits under the floor, and the least height of that photo."""
    return min(floor_agl, LEAST_FLOOR_M)


def _point_floors(dem: Dem, xyz: FloatArray, role: list[str], floor_agl: float,
                  cap_agl: float) -> FloatArray:
    """Floor each point asks of the flight near it: the floor, or for a photo under it the
    near-photo floor. A photo under that or over the cap is refused: it cannot be flown where
    planned, and it is not moved."""
    agl = xyz[:, 2] - dem.sample(xyz[:, 0], xyz[:, 1])
    photo = np.array([r == "photo" for r in role], bool)
    least = near_photo_floor(floor_agl)
    for k in np.flatnonzero(photo & ((agl < least - 1e-6) | (agl > cap_agl + 1e-6))):
        where = f"the photo at E {xyz[k, 0]:.1f}, N {xyz[k, 1]:.1f}"
        if agl[k] > cap_agl:
            raise PlanningError(f"{where} is {agl[k]:.1f} m above ground, over the "
                                f"{cap_agl:.0f} m cap; it cannot be flown where it is planned")
        raise PlanningError(
            f"{where} is {agl[k]:.1f} m above ground, under the {least:.1f} m no photo goes "
            "below (a face pass, low over the ground in front of a steep face); ask for a "
            "coarser GSD (a longer range from the face), or a lower height floor if that "
            "height is safe there")
    return np.where(photo & (agl < floor_agl), least, floor_agl)


def enforce_clearance(dem: Dem, xyz: FloatArray, role: list[str], *, target_agl: float,
                      floor_agl: float, cap_agl: float, max_rounds: int = 40
                      ) -> tuple[FloatArray, list[str], np.ndarray]:
    """Insert via points until every horizontal segment stays within [floor, cap] AGL, the
    floor lowered to the near-photo floor within the target range of a photo under the floor.
    Photo waypoints stay where they are (see the module docstring).

    Returns the new points, their roles, and for each the index of the input point it is
    (-1 for an inserted via point).
    """
    xyz = np.asarray(xyz, float).copy()
    role = list(role)
    src = np.arange(len(xyz))
    target = float(np.clip(target_agl, floor_agl, cap_agl))
    own = _point_floors(dem, xyz, role, floor_agl, cap_agl)
    for _ in range(max_rounds):
        s = _sample(dem, xyz, role=role)
        # the floor at each sample: lowered within the target range of a low photo end
        near0 = np.hypot(*(s.pts[:, :2] - xyz[s.seg, :2]).T) <= target
        near1 = np.hypot(*(s.pts[:, :2] - xyz[s.seg + 1, :2]).T) <= target
        floor_at = np.minimum(np.where(near0, own[s.seg], floor_agl),
                              np.where(near1, own[s.seg + 1], floor_agl))
        imin, _ = _extremes(s, s.agl - floor_at)
        _, imax = _extremes(s, s.agl)
        horizontal = np.hypot(*(xyz[1:, :2] - xyz[:-1, :2]).T) > 1e-6
        low = horizontal & (s.agl[imin] < floor_at[imin] - 1e-6)
        high = s.agl[imax] > cap_agl + 1e-6
        bad = np.flatnonzero(low | high)
        if bad.size == 0:
            return xyz, role, src
        new = np.where(low[bad, None], s.pts[imin[bad]], s.pts[imax[bad]])
        new[:, 2] = dem.sample(new[:, 0], new[:, 1]) + target
        # a sample at a segment end cannot be split further: lift or lower that end instead;
        # a photo's is never the worst (its own height was checked above), and were it, the
        # photo is refused, not moved
        d0 = np.linalg.norm(new[:, :2] - xyz[bad, :2], axis=1)
        d1 = np.linalg.norm(new[:, :2] - xyz[bad + 1, :2], axis=1)
        split = (d0 > 1e-3) & (d1 > 1e-3)
        for i, j in zip(bad[~split], np.where(d0 <= 1e-3, bad, bad + 1)[~split], strict=True):
            if role[j] == "photo":
                raise PlanningError(f"segment {i} cannot be kept {floor_agl:.1f} to "
                                    f"{cap_agl:.1f} m above ground without moving the photo "
                                    f"at E {xyz[j, 0]:.1f}, N {xyz[j, 1]:.1f}")
            if role[j] not in ("takeoff", "land"):
                xyz[j, 2] = dem.sample(xyz[j:j + 1, 0], xyz[j:j + 1, 1])[0] + target
        at = bad[split] + 1
        xyz = np.insert(xyz, at, new[split], axis=0)
        src = np.insert(src, at, -1)
        own = np.insert(own, at, floor_agl)
        for k, i in enumerate(bad[split]):
            role.insert(int(i) + 1 + k, "via")
    c = segment_clearance(dem, xyz)
    worst = int(np.argmin(c.min_agl))
    raise PlanningError(f"could not keep {floor_agl:.1f} to {cap_agl:.1f} m above ground near "
                        f"E {c.argmin_xyz[worst, 0]:.1f}, N {c.argmin_xyz[worst, 1]:.1f}")


def photo_offsets(routes: list[Route], lines: list[FlightLine]) -> FloatArray:
    """For each photo the routes take, its distance (m) to the nearest planned camera position
    of the lines: 0 where every photo is taken where planned, as clearance keeps them. A photo
    moved by d reads at most d (less only if moved towards another planned photo)."""
    planned = np.concatenate([ln.xyz for ln in lines])
    flown = np.concatenate([r.xyz[r.photo] for r in routes]) if routes else np.zeros((0, 3))
    if not len(flown):
        return np.zeros(0)
    return cKDTree(planned).query(flown)[0]
