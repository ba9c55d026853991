"""A synthetic open-pit DEM (benches, faces, a haul ramp, noise) with its exact surface.

Tests need ground truth: the generator returns the raster *and* the analytic height function it
was sampled from, so "height above ground" can be checked against the real surface rather than
against the same raster the planner interpolated.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rasterio
from pyproj import CRS
from rasterio.transform import Affine

from aras.atomic import atomic_path

FloatArray = np.ndarray


@dataclass(frozen=True)
class PitSpec:
    """Shape of the pit; defaults give a small pit of six 10 m benches (about 330 m across)."""

    centre_e: float = 450_000.0  # UTM 11N (Nevada)
    centre_n: float = 4_400_000.0
    rim_elevation: float = 1500.0  # metres above the geoid (EGM96)
    floor_radius: float = 35.0
    bench_height: float = 10.0
    bench_width: float = 14.0
    face_angle_deg: float = 70.0
    n_benches: int = 6
    ellipticity: float = 1.25  # semi-axis ratio East / North
    ramp_azimuth_deg: float = 90.0  # ramp runs outwards towards this azimuth
    ramp_width: float = 12.0
    noise_m: float = 0.15
    pixel: float = 1.0
    margin: float = 25.0
    seed: int = 0
    epsg: int = 32611


@dataclass(frozen=True)
class SyntheticPit:
    """The sampled raster, its georeference and the exact surface z(x, y)."""

    z: FloatArray  # (rows, cols), row 0 is North
    transform: Affine
    crs: CRS
    spec: PitSpec
    height: Callable[[FloatArray, FloatArray], FloatArray]

    @property
    def bench_levels(self) -> FloatArray:
        """Elevations of the bench floors, pit floor first."""
        s = self.spec
        return s.rim_elevation - s.bench_height * np.arange(s.n_benches, 0, -1)


def _profile(rho: FloatArray, spec: PitSpec) -> FloatArray:
    """Stepped radial profile: flat floor, then face / bench pairs up to the rim."""
    run = spec.bench_height / np.tan(np.radians(spec.face_angle_deg))
    period = run + spec.bench_width
    depth = spec.bench_height * spec.n_benches
    t = np.clip(rho - spec.floor_radius, 0.0, None)
    k = np.floor(t / period)
    frac = t - k * period
    rise = np.clip(frac / run, 0.0, 1.0) * spec.bench_height
    z = spec.rim_elevation - depth + k * spec.bench_height + rise
    return np.minimum(z, spec.rim_elevation)


def make_pit(spec: PitSpec | None = None) -> SyntheticPit:
    """Build the pit: the surface is analytic, so any point can be checked exactly."""
    spec = spec or PitSpec()
    rng = np.random.default_rng(spec.seed)
    n_waves = 12
    freq = rng.uniform(0.02, 0.12, size=(n_waves, 2)) * rng.choice([-1, 1], size=(n_waves, 2))
    phase = rng.uniform(0, 2 * np.pi, size=n_waves)
    amp = spec.noise_m / np.sqrt(n_waves / 2)
    run = spec.bench_height / np.tan(np.radians(spec.face_angle_deg))
    rim_rho = spec.floor_radius + spec.n_benches * (run + spec.bench_width) - spec.bench_width
    depth = spec.bench_height * spec.n_benches
    az = np.radians(spec.ramp_azimuth_deg)
    ramp_dir = np.array([np.sin(az), np.cos(az)])

    def height(x: FloatArray, y: FloatArray) -> FloatArray:
        dx = np.asarray(x, dtype=float) - spec.centre_e
        dy = np.asarray(y, dtype=float) - spec.centre_n
        rho = np.hypot(dx / spec.ellipticity, dy)
        z = _profile(rho, spec)
        # haul ramp: a straight inclined road from the floor edge to the rim
        along = dx * ramp_dir[0] + dy * ramp_dir[1]
        across = -dx * ramp_dir[1] + dy * ramp_dir[0]
        a0 = spec.floor_radius * spec.ellipticity ** abs(ramp_dir[0])
        a1 = rim_rho * spec.ellipticity ** abs(ramp_dir[0])
        ramp_z = spec.rim_elevation - depth + depth * np.clip((along - a0) / (a1 - a0), 0, 1)
        on_ramp = (np.abs(across) < spec.ramp_width / 2) & (along > a0) & (along < a1)
        z = np.where(on_ramp, ramp_z, z)
        waves = np.sin(dx[..., None] * freq[:, 0] * 2 * np.pi / 10
                       + dy[..., None] * freq[:, 1] * 2 * np.pi / 10 + phase)
        return z + amp * waves.sum(axis=-1)

    half_e = rim_rho * spec.ellipticity + spec.margin
    half_n = rim_rho + spec.margin
    cols = int(np.ceil(2 * half_e / spec.pixel))
    rows = int(np.ceil(2 * half_n / spec.pixel))
    west = spec.centre_e - cols * spec.pixel / 2
    north = spec.centre_n + rows * spec.pixel / 2
    transform = Affine(spec.pixel, 0.0, west, 0.0, -spec.pixel, north)
    xc = west + (np.arange(cols) + 0.5) * spec.pixel
    yc = north - (np.arange(rows) + 0.5) * spec.pixel
    xx, yy = np.meshgrid(xc, yc)
    z = height(xx, yy)
    return SyntheticPit(z=z, transform=transform, crs=CRS.from_epsg(spec.epsg), spec=spec,
                        height=height)


def write_pit(pit: SyntheticPit, path: str | Path, *, vertical: str = "egm96",
              nodata_holes: list[tuple[float, float, float]] | None = None,
              with_crs: bool = True) -> Path:
    """Write the pit as a float32 GeoTIFF, with a compound CRS that states the vertical datum.

    `nodata_holes` (x, y, radius) punches nodata discs, and `with_crs=False` drops the CRS: both
    exist so tests can feed the planner the bad inputs a user might.
    """
    z = pit.z.astype(np.float32).copy()
    nodata = -9999.0
    if nodata_holes:
        rows, cols = z.shape
        xs = pit.transform.c + (np.arange(cols) + 0.5) * pit.transform.a
        ys = pit.transform.f + (np.arange(rows) + 0.5) * pit.transform.e
        xx, yy = np.meshgrid(xs, ys)
        for hx, hy, r in nodata_holes:
            z[np.hypot(xx - hx, yy - hy) < r] = nodata
    crs = None
    if with_crs:
        crs = pit.crs
        if vertical == "egm96":
            crs = CRS.from_user_input(f"EPSG:{pit.spec.epsg}+5773")
        elif vertical != "ellipsoid":
            raise ValueError(f"vertical must be 'egm96' or 'ellipsoid', not {vertical!r}")
    path = Path(path)
    with atomic_path(path) as tmp:
        with rasterio.open(tmp, "w", driver="GTiff", width=z.shape[1], height=z.shape[0],
                           count=1, dtype="float32", nodata=nodata,
                           crs=None if crs is None else rasterio.crs.CRS.from_wkt(crs.to_wkt()),
                           transform=pit.transform) as dst:
            dst.write(z[None])
            dst.update_tags(ARAS_VERTICAL_DATUM=vertical)
    return path
