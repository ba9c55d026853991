"""Face passes: where a face is too steep for a nadir photo to reach the GSD, fly beside it.

A nadir photo resolves a slope of dip s at GSD / cos(s); a face needs its own pass when that
exceeds the target by more than `gsd_tolerance` (0.5 -> faces steeper than about 48 deg). The
camera then stands off the face by the same range h along the face's outward normal and looks
square onto it (gimbal pitch -(90 - s), heading towards the face).

With no roll the image's long side (Lx) then lies level along the face and its short side (Ly)
runs up it: against a nadir line (camera.py) the two sides swap roles, so passes are stacked
Ly (1 - side overlap) apart up the face and photos taken Lx (1 - forward overlap) apart along a
pass (`face_spacing`).
"""

from __future__ import annotations

from dataclasses import dataclass

import contourpy
import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from aras.missions.benches import BenchParams, _smooth, bench_levels
from aras.missions.camera import ImagingPlan
from aras.missions.dem import Dem
from aras.missions.grid import resample
from aras.missions.model import FlightLine

FloatArray = np.ndarray


@dataclass(frozen=True)
class FaceParams:
    """A face needs a pass when nadir GSD / cos(dip) > (1 + gsd_tolerance) x target."""

    gsd_tolerance: float = 0.5
    min_length_m: float = 15.0

    @property
    def min_dip_deg(self) -> float:
        return float(np.degrees(np.arccos(1.0 / (1.0 + self.gsd_tolerance))))


def face_spacing(plan: ImagingPlan) -> tuple[float, float]:
    """(between passes up the face, between photos along a pass): the short side Ly times
    (1 - side overlap), the long side Lx times (1 - forward overlap)."""
    return (plan.footprint_along_m * (1 - plan.side_overlap),
            plan.footprint_across_m * (1 - plan.forward_overlap))


def face_lines(dem: Dem, mask: np.ndarray, plan: ImagingPlan, params: FaceParams = FaceParams(),
               bench_params: BenchParams | None = None) -> list[FlightLine]:
    """One or more passes along each steep face between two consecutive flat levels."""
    bench_params = bench_params or BenchParams()
    levels = bench_levels(dem, mask, bench_params)
    slope = dem.slope_deg()
    steep = mask & (slope > params.min_dip_deg)
    xs, ys = dem.cell_centres()
    gx, gy = dem.gradient()
    lines: list[FlightLine] = []
    for lo, hi in zip(levels[:-1], levels[1:], strict=True):
        band = steep & (dem.z > lo + 0.5) & (dem.z < hi - 0.5)
        labels, n = ndimage.label(band, structure=np.ones((3, 3)))
        for lab in range(1, n + 1):
            face = labels == lab
            region = ndimage.binary_dilation(face, iterations=2) & mask
            zm = np.ma.masked_array(dem.z, mask=~region)
            mid = (lo + hi) / 2
            for xy in contourpy.contour_generator(xs, ys, zm, line_type="Separate").lines(mid):
                xy = np.asarray(xy)
                if len(xy) < 2 or np.hypot(*np.diff(xy, axis=0).T).sum() < params.min_length_m:
                    continue
                xy = _smooth(xy, bench_params.smooth_m, dem.pixel / 2)
                # the face's dip: a high percentile of cell slopes, since cells at crest and
                # toe straddle the break and read flatter than the face itself
                dip = float(np.radians(np.percentile(slope[face], 90)))
                lines.extend(_passes(dem, xy, mid, hi - lo, dip, gx, gy, plan))
    return lines


def _passes(dem: Dem, xy: FloatArray, mid_z: float, rise: float, dip: float, gx: FloatArray,
            gy: FloatArray, plan: ImagingPlan) -> list[FlightLine]:
    """Camera positions standing off the face midline by the GSD range, square to the face:
    enough passes that their images, Ly tall on the face, cover its whole slant."""
    up_step, along_step = face_spacing(plan)
    pts = resample(xy, along_step)
    row, col = dem.rowcol(pts[:, 0], pts[:, 1])
    r = np.clip(np.rint(row).astype(int), 0, dem.z.shape[0] - 1)
    c = np.clip(np.rint(col).astype(int), 0, dem.z.shape[1] - 1)
    sg = ndimage.gaussian_filter
    down = -np.stack([sg(np.nan_to_num(gx), 2)[r, c], sg(np.nan_to_num(gy), 2)[r, c]], axis=1)
    down = ndimage.uniform_filter1d(down, size=min(5, len(down)), axis=0, mode="nearest")
    down /= np.maximum(np.linalg.norm(down, axis=1, keepdims=True), 1e-9)
    # normal to the face, outward and upward: (sin s * down, cos s)
    normal = np.column_stack([np.sin(dip) * down, np.full(len(pts), np.cos(dip))])
    updip = np.column_stack([-np.cos(dip) * down, np.full(len(pts), np.sin(dip))])
    slant = rise / np.sin(dip)
    n_pass = max(int(np.ceil((slant - plan.footprint_along_m) / up_step - 1e-9)) + 1, 1)
    offsets = (np.arange(n_pass) - (n_pass - 1) / 2) * min(up_step, slant / n_pass)
    heading = np.degrees(np.arctan2(-down[:, 0], -down[:, 1])) % 360
    pitch = np.full(len(pts), -(90.0 - np.degrees(dip)))
    base = np.column_stack([pts, np.full(len(pts), mid_z)])
    out = []
    toe = mid_z - rise / 2
    for i, off in enumerate(offsets):
        cam = base + updip * off + normal * plan.height_m
        keep = _over_open_ground(dem, cam, toe)
        keep = keep[_spread(cam[keep, :2])]
        if not len(keep):
            continue
        order = slice(None) if i % 2 == 0 else slice(None, None, -1)
        cam, head, tilt = cam[keep][order], heading[keep][order], pitch[keep][order]
        out.append(FlightLine(cam, "face", plan.speed_for(cam[:, :2]), head.copy(), tilt.copy(),
                              target_agl=plan.height_m))
    return out


def _over_open_ground(dem: Dem, cam: FloatArray, toe: float) -> np.ndarray:
    """Camera positions whose height above the ground is at least half their height above the
    face's toe. Where the face ends at the haul ramp, standing off carries a pass's end over the
    ramp, which rises towards (or above: 2 m under ground on 80 deg faces at 0.4 cm) the camera;
    that photo cannot be flown where planned and its face end is in its neighbour's image. Low
    over the bench floor itself (the lowest pass of a steep face) is kept: the sorties then
    accept or refuse that height (clearance.py)."""
    over = cam[:, 2] - toe
    ground = dem.sample(cam[:, 0], cam[:, 1])
    return np.flatnonzero(~(cam[:, 2] - ground < over / 2))


def _spread(cam_xy: FloatArray, share: float = 0.5) -> FloatArray:
    """Camera positions each at least `share` of the line's median step from the last one
    kept. Standing off a face bend tighter than the range pinches the camera track at a cusp,
    cameras bunched within centimetres there: the line's speed, set by its closest photos and
    the trigger interval, fell to a few cm/s for the whole line. Elsewhere the track only
    tightens on a bend, which the face's overlap needs, and every position is kept."""
    steps = np.linalg.norm(np.diff(cam_xy, axis=0), axis=1)
    if not len(steps):
        return np.arange(len(cam_xy))
    least = share * float(np.median(steps))
    keep = [0]
    for k in range(1, len(cam_xy)):
        if np.linalg.norm(cam_xy[k] - cam_xy[keep[-1]]) >= least:
            keep.append(k)
    return np.asarray(keep)


def face_forward_overlap(lines: list[FlightLine], plan: ImagingPlan) -> float | None:
    """The least forward overlap between consecutive face photos, on the face: where each
    photo's optical axis meets it (at the range the line was planned for), against the long
    side Lx that a pass runs along (`face_spacing`). On a bend tighter than the range the
    cameras standing off it bunch and are thinned (`_spread`), and over the haul ramp they
    are left out (`_over_open_ground`), so the spots they aimed at go unshot; the report
    says how far the overlap fell there. None without face passes."""
    least = None
    for line in lines:
        if line.kind != "face" or len(line) < 2:
            continue
        h, p = np.radians(line.headings()), np.radians(line.pitch)
        axis = np.column_stack([np.sin(h) * np.cos(p), np.cos(h) * np.cos(p), np.sin(p)])
        aim = line.xyz + line.target_agl * axis
        step = float(np.linalg.norm(np.diff(aim, axis=0), axis=1).max())
        overlap = 1.0 - step / plan.footprint_across_m
        least = overlap if least is None else min(least, overlap)
    return least


SEEN_RANGE_FACTOR = 2.0  # a face cell counts as photographed within this many imaging ranges


def _camera_axes(heading: FloatArray, pitch: FloatArray) -> tuple[FloatArray, ...]:
    """Forward, right (the image's long side, level) and up axes of cameras with no roll."""
    h, p = np.radians(heading), np.radians(pitch)
    fwd = np.column_stack([np.sin(h) * np.cos(p), np.cos(h) * np.cos(p), np.sin(p)])
    right = np.column_stack([np.cos(h), -np.sin(h), np.zeros_like(h)])
    return fwd, right, np.cross(right, fwd)


def face_coverage(dem: Dem, mask: np.ndarray, photos: FloatArray, heading: FloatArray,
                  pitch: FloatArray, plan: ImagingPlan,
                  params: FaceParams = FaceParams()) -> float | None:
    """Share of the face cells (steeper than a nadir photo resolves at the GSD,
    `FaceParams.min_dip_deg`) inside some photo's view within SEEN_RANGE_FACTOR imaging
    ranges (a pinhole camera, occlusion not modelled). Bench photos alone can miss the
    faces entirely (a 40 m bench pit at 0.5 cm: none), which the report now says. None
    where the area holds no face."""
    face = mask & (dem.slope_deg() > params.min_dip_deg)
    if not face.any() or not len(photos):
        return None if not face.any() else 0.0
    xs, ys = dem.cell_centres()
    rows, cols = np.nonzero(face)
    cells = np.column_stack([xs[cols], ys[rows], dem.z[rows, cols]])
    reach = SEEN_RANGE_FACTOR * plan.height_m
    tan_x = plan.footprint_across_m / (2 * plan.height_m)
    tan_y = plan.footprint_along_m / (2 * plan.height_m)
    fwd, right, up = _camera_axes(np.asarray(heading, float), np.asarray(pitch, float))
    seen = np.zeros(len(cells), bool)
    for k, near in enumerate(cKDTree(cells).query_ball_point(photos, reach)):
        d = cells[near] - photos[k]
        depth = d @ fwd[k]
        inside = (depth > 0) & (np.abs(d @ right[k]) <= depth * tan_x) \
            & (np.abs(d @ up[k]) <= depth * tan_y)
        seen[np.asarray(near, int)[inside]] = True
    return float(seen.mean())
