"""Bench centrelines from a DEM: flat bench floors between steep faces, flown along their middle.

Bench levels are the peaks of the height histogram of flat cells (a ramp's cells spread over
many heights, so ramps do not merge benches). Each level seeds a bench floor that is followed
along its grade (a plane refitted to the flat cells near it, `floor_plane`), so a bench that
dips a few % along its length is flown whole. On each bench floor the centreline is the zero
contour of (distance to the face above - distance to the face below), i.e. the line midway
between toe and crest, which stays mid-bench around curves and ramps.
"""

from __future__ import annotations

from dataclasses import dataclass

import contourpy
import numpy as np
from scipy import ndimage, signal

from aras.missions.camera import ImagingPlan
from aras.missions.dem import Dem
from aras.missions.grid import resample
from aras.missions.model import FlightLine

FloatArray = np.ndarray


@dataclass(frozen=True)
class BenchParams:
    """Thresholds: floors flatter than flat_max_deg; benches at least min_bench_height apart."""

    flat_max_deg: float = 20.0
    min_bench_height: float = 4.0
    level_tolerance: float = 1.5
    min_area_m2: float = 150.0
    min_length_m: float = 15.0
    smooth_m: float = 3.0
    max_grade: float = 0.06  # a bench floor may dip this much (a haul-road-like bench)
    grade_rounds: int = 4  # refits of a bench's floor plane (`floor_plane`)


def bench_levels(dem: Dem, mask: np.ndarray, params: BenchParams = BenchParams()) -> FloatArray:
    """Elevations of the flat levels (pit floor, benches, rim) inside the mask, lowest first."""
    flat = mask & (dem.slope_deg() < params.flat_max_deg)
    z = dem.z[flat]
    if z.size == 0:
        return np.empty(0)
    bin_m = 0.25
    edges = np.arange(z.min() - 1, z.max() + 1 + bin_m, bin_m)
    hist, _ = np.histogram(z, edges)
    hist = ndimage.gaussian_filter1d(hist.astype(float), 1.0)
    min_cells = params.min_area_m2 / dem.pixel**2
    peaks, _ = signal.find_peaks(hist, distance=max(int(params.min_bench_height / bin_m), 1),
                                 height=min_cells * bin_m / (2 * params.level_tolerance))
    centres = (edges[:-1] + edges[1:]) / 2
    levels = []
    for p in peaks:
        near = np.abs(z - centres[p]) < params.level_tolerance
        if near.sum() >= min_cells:
            levels.append(float(np.median(z[near])))
    return np.array(sorted(levels))


def _smooth(xy: FloatArray, window_m: float, step_m: float) -> FloatArray:
    """Moving average along a polyline (ends pinned) to remove pixel staircase."""
    if len(xy) < 3:
        return xy
    fine = resample(xy, step_m)
    k = max(int(round(window_m / step_m)) | 1, 1)
    if len(fine) <= k:
        return fine
    pad = k // 2
    padded = np.pad(fine, ((pad, pad), (0, 0)), mode="edge")
    kernel = np.ones(k) / k
    out = np.stack([np.convolve(padded[:, i], kernel, mode="valid") for i in range(2)], axis=1)
    out[0], out[-1] = fine[0], fine[-1]
    return out


def floor_plane(xy: tuple[FloatArray, FloatArray], z: FloatArray, flat: np.ndarray,
                level: float, params: BenchParams = BenchParams()) -> FloatArray:
    """The height of one bench's floor at every cell: a plane, refitted to the flat cells
    within the level tolerance of it, starting level at `level`. A floor that dips along the
    bench (a grade of 1 % across a 420 m pit) leaves a level's tolerance: those parts were
    dropped, 16 % of the bench floor unflown at 1 %, 26 % at 2 %. The dip is held to
    `max_grade`, so a haul ramp running off the bench does not tilt the plane up it."""
    gx, gy = xy
    plane = np.full(z.shape, float(level))
    for _ in range(params.grade_rounds):
        near = flat & (np.abs(z - plane) < params.level_tolerance)
        if near.sum() < 3:
            break
        x, y, h = gx[near], gy[near], z[near]
        x0, y0 = float(x.mean()), float(y.mean())
        a = np.column_stack([np.ones_like(x), x - x0, y - y0])
        c, de, dn = np.linalg.lstsq(a, h, rcond=None)[0]
        grade = float(np.hypot(de, dn))
        if grade > params.max_grade:
            de, dn = de * params.max_grade / grade, dn * params.max_grade / grade
            c = float(np.mean(h - de * (x - x0) - dn * (y - y0)))
        plane = c + de * (gx - x0) + dn * (gy - y0)
    return plane


def bench_centrelines(dem: Dem, mask: np.ndarray, params: BenchParams = BenchParams(),
                      ) -> list[FloatArray]:
    """Centreline polylines (x, y) of every bench with a face above and a face below it, each
    bench's floor followed along its grade (`floor_plane`)."""
    levels = bench_levels(dem, mask, params)
    flat = mask & (dem.slope_deg() < params.flat_max_deg)
    xs, ys = dem.cell_centres()
    grid = np.meshgrid(xs, ys)
    z = np.where(dem.valid, dem.z, np.nan)
    out: list[FloatArray] = []
    for lev in levels:
        floor = floor_plane(grid, z, flat, lev, params)
        bench = flat & (np.abs(z - floor) < params.level_tolerance)
        above = mask & (z > floor + params.level_tolerance + 1.0)
        below = mask & (z < floor - params.level_tolerance - 1.0)
        if not above.any() or not below.any():
            continue  # pit floor or the top surface: not a bench between faces
        # the height spread of a dipping bench can raise two histogram levels: the floor
        # taken is left out of the later levels' fits, so it is not flown twice
        flat = flat & ~bench
        labels, n = ndimage.label(bench, structure=np.ones((3, 3)))
        if n == 0:
            continue
        sizes = ndimage.sum(bench, labels, index=np.arange(1, n + 1)) * dem.pixel**2
        d_above = ndimage.distance_transform_edt(~above) * dem.pixel
        d_below = ndimage.distance_transform_edt(~below) * dem.pixel
        f = d_above - d_below
        for lab in np.flatnonzero(sizes >= params.min_area_m2) + 1:
            region = ndimage.binary_dilation(labels == lab, iterations=1) & bench
            fm = np.ma.masked_array(f, mask=~region)
            gen = contourpy.contour_generator(xs, ys, fm, line_type="Separate")
            for line in gen.lines(0.0):
                line = np.asarray(line)
                if len(line) < 2:
                    continue
                length = np.hypot(*np.diff(line, axis=0).T).sum()
                if length < params.min_length_m:
                    continue
                out.append(_smooth(line, params.smooth_m, dem.pixel / 2))
    return out


def photo_positions(xy: FloatArray, spacing: float) -> FloatArray:
    """Photo positions along a centreline, evenly at most `spacing` apart. A bench that runs
    round the whole pit is a closed loop whose last point is its first: that point is taken
    once (the loop's closing leg is then one spacing long like the others)."""
    pts = resample(xy, spacing)
    if len(pts) > 2 and np.hypot(*(pts[-1] - pts[0])) < 1e-3:
        pts = pts[:-1]
    return pts


def bench_lines(dem: Dem, mask: np.ndarray, plan: ImagingPlan,
                params: BenchParams = BenchParams()) -> list[FlightLine]:
    """Flight lines along bench centrelines, photos at most b apart, h above the DEM."""
    lines = []
    for xy in bench_centrelines(dem, mask, params):
        pts = photo_positions(xy, plan.spacing_along_m)
        z = dem.sample(pts[:, 0], pts[:, 1]) + plan.height_m
        lines.append(FlightLine(np.column_stack([pts, z]), "bench", plan.speed_for(pts),
                                target_agl=plan.height_m))
    return lines
