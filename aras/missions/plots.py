"""Review figures: a map (hillshade, path, sorties) and an altitude profile along the flight.

Each function draws on an axis it is given (so callers can compose figures) and a `*_png`
wrapper renders it to PNG bytes for files and for Dagster metadata.
"""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402

from aras.missions.dem import Dem  # noqa: E402
from aras.missions.model import Route  # noqa: E402


def hillshade(z: np.ndarray, pixel: float, azimuth: float = 315.0, altitude: float = 45.0
              ) -> np.ndarray:
    """Standard hillshade in [0, 1] (light from the north-west)."""
    gy, gx = np.gradient(np.nan_to_num(z, nan=float(np.nanmean(z))), pixel)
    slope = np.arctan(np.hypot(gx, gy))
    aspect = np.arctan2(-gx, gy)
    az, alt = np.radians(azimuth), np.radians(altitude)
    shade = np.sin(alt) * np.cos(slope) + np.cos(alt) * np.sin(slope) * np.cos(az - aspect)
    return np.clip(shade, 0, 1)


def draw_map(ax: Axes, dem: Dem, routes: list[Route], area=None) -> None:
    """Hillshade with height tint, each sortie's path in its own colour, photos as dots."""
    x0, y0, x1, y1 = dem.bounds
    ax.imshow(hillshade(dem.z, dem.pixel), cmap="gray", extent=(x0, x1, y0, y1),
              origin="upper")
    ax.imshow(dem.z, cmap="terrain", alpha=0.35, extent=(x0, x1, y0, y1), origin="upper")
    if area is not None:
        ax.plot(*np.asarray(area.exterior.coords)[:, :2].T, "k--", lw=0.8, label="area")
    colours = plt.get_cmap("tab10")
    for r in routes:
        c = colours((r.sortie - 1) % 10)
        ax.plot(r.xyz[:, 0], r.xyz[:, 1], "-", color=c, lw=1.0, label=f"sortie {r.sortie}")
        ph = r.photo
        ax.plot(r.xyz[ph, 0], r.xyz[ph, 1], ".", color=c, ms=2)
    if routes:
        ax.plot(*routes[0].xyz[0, :2], "r^", ms=9, label="home")
    ax.set_aspect("equal")
    ax.set_xlabel("Easting (m)")
    ax.set_ylabel("Northing (m)")
    ax.ticklabel_format(useOffset=False, style="plain")
    ax.legend(loc="upper right", fontsize=7)


def draw_profile(ax: Axes, dem: Dem, routes: list[Route], floor: float, cap: float) -> None:
    """Flight height and ground beneath against distance flown, floor and cap shaded."""
    offset = 0.0
    for r in routes:
        seg = np.linalg.norm(np.diff(r.xyz[:, :2], axis=0), axis=1)
        s = offset + np.concatenate([[0], np.cumsum(seg)])
        n = max(int((s[-1] - s[0]) / (dem.pixel / 2)), 2)
        t = np.linspace(s[0], s[-1], n)
        x = np.interp(t, s, r.xyz[:, 0])
        y = np.interp(t, s, r.xyz[:, 1])
        z = np.interp(t, s, r.xyz[:, 2])
        g = dem.sample(x, y)
        ax.fill_between(t, g, g.min() - 5, color="0.75", lw=0)
        ax.fill_between(t, g + floor, g, color="tab:red", alpha=0.15, lw=0)
        ax.plot(t, g + cap, color="tab:red", lw=0.6, ls=":")
        ax.plot(t, z, lw=1.0, label=f"sortie {r.sortie}")
        offset = s[-1]
    ax.set_xlabel("distance flown (m)")
    ax.set_ylabel("height (m, DEM datum)")
    ax.legend(loc="best", fontsize=7)


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def map_png(dem: Dem, routes: list[Route], area=None) -> bytes:
    fig, ax = plt.subplots(figsize=(7, 6))
    draw_map(ax, dem, routes, area)
    return _png(fig)


def profile_png(dem: Dem, routes: list[Route], floor: float, cap: float) -> bytes:
    fig, ax = plt.subplots(figsize=(9, 3.5))
    draw_profile(ax, dem, routes, floor, cap)
    return _png(fig)
