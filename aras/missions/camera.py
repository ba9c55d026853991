"""Camera geometry of the dissertation (ch. 3): GSD, height, footprint, spacing and speed.

GSD = Lx / Ix = 2 h tan(alpha/2) / Ix, footprint Ly = Lx / rho (rho = Ix / Iy); across-track
spacing a = Lx (1 - q), along-track b = Ly (1 - p). The image's long side lies across track.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from aras.errors import ArasError


class PlanningError(ArasError):
    """The asked-for mission cannot be flown (GSD out of reach, height cap, ...)."""

LEAST_FLOOR_M = 5.0  # the default floor's lower bound (imaging_plan, plan.floor_for, near_photo_floor)


@dataclass(frozen=True)
class Camera:
    """A camera: sensor width and focal length give the horizontal angle of view."""

    name: str
    sensor_width_mm: float
    sensor_height_mm: float
    focal_mm: float
    image_width_px: int
    image_height_px: int
    min_trigger_interval_s: float
    exposure_s: float = 1 / 1000  # a bright-day shutter for mapping

    @property
    def hfov_deg(self) -> float:
        """Horizontal angle of view alpha (across the image's long side)."""
        return math.degrees(2 * math.atan(self.sensor_width_mm / (2 * self.focal_mm)))

    @property
    def aspect(self) -> float:
        return self.image_width_px / self.image_height_px


@dataclass(frozen=True)
class ImagingPlan:
    """What a target GSD and overlaps imply for one camera."""

    gsd_m: float
    height_m: float  # above ground (or range to a face for face passes)
    footprint_across_m: float  # Lx
    footprint_along_m: float  # Ly
    spacing_across_m: float  # a, between flight lines
    spacing_along_m: float  # b, between photos
    speed_mps: float  # fastest speed that keeps trigger interval and motion blur
    forward_overlap: float
    side_overlap: float
    min_trigger_interval_s: float = 0.0  # the camera's: photos closer than b need less speed

    def speed_for(self, photos_xy: NDArray) -> float:
        """Horizontal speed along one line of photos (N x 2, in flight order): the plan's, or
        slower where photos closer together than b would come faster than the camera's
        trigger interval allows."""
        steps = np.linalg.norm(np.diff(np.asarray(photos_xy, float), axis=0), axis=1)
        if self.min_trigger_interval_s <= 0 or not len(steps):
            return self.speed_mps
        return float(min(self.speed_mps, steps.min() / self.min_trigger_interval_s))


def height_for_gsd(camera: Camera, gsd_m: float) -> float:
    """h = GSD Ix / (2 tan(alpha/2))."""
    return gsd_m * camera.image_width_px / (2 * math.tan(math.radians(camera.hfov_deg) / 2))


def gsd_at(camera: Camera, height_m: float) -> float:
    """GSD = 2 h tan(alpha/2) / Ix."""
    return 2 * height_m * math.tan(math.radians(camera.hfov_deg) / 2) / camera.image_width_px


def imaging_plan(camera: Camera, gsd_m: float, forward_overlap: float = 0.8,
                 side_overlap: float = 0.8, *, height_cap_m: float = 120.0,
                 agl_floor_m: float = LEAST_FLOOR_M, max_speed_mps: float = 15.0,
                 max_blur_px: float = 0.5) -> ImagingPlan:
    """Height, footprint, spacing and speed for a target GSD, or a PlanningError saying why not.

    Overlaps are fractions (0.8 = 80 %). Speed is limited by the trigger interval (one photo per
    b metres) and by motion blur (max_blur_px pixels during one exposure).
    """
    if not 0 < gsd_m < 1:
        raise PlanningError(f"GSD must be in metres per pixel, between 0 and 1 (got {gsd_m})")
    for name, v in (("forward overlap", forward_overlap), ("side overlap", side_overlap)):
        if not 0 <= v < 1:
            raise PlanningError(f"{name} must be a fraction in [0, 1) (got {v})")
    h = height_for_gsd(camera, gsd_m)
    if h > height_cap_m:
        best = gsd_at(camera, height_cap_m)
        raise PlanningError(
            f"GSD {gsd_m * 100:.2f} cm/px needs {h:.1f} m above ground with the {camera.name}, "
            f"over the {height_cap_m:.0f} m cap; the coarsest reachable is {best * 100:.2f} cm/px")
    if h < agl_floor_m:
        raise PlanningError(
            f"GSD {gsd_m * 100:.2f} cm/px needs {h:.1f} m above ground, under the "
            f"{agl_floor_m:.1f} m floor; ask for a coarser GSD")
    lx = 2 * h * math.tan(math.radians(camera.hfov_deg) / 2)
    ly = lx / camera.aspect
    a = lx * (1 - side_overlap)
    b = ly * (1 - forward_overlap)
    v = min(max_speed_mps, b / camera.min_trigger_interval_s,
            max_blur_px * gsd_m / camera.exposure_s)
    return ImagingPlan(gsd_m=gsd_m, height_m=h, footprint_across_m=lx, footprint_along_m=ly,
                       spacing_across_m=a, spacing_along_m=b, speed_mps=v,
                       forward_overlap=forward_overlap, side_overlap=side_overlap,
                       min_trigger_interval_s=camera.min_trigger_interval_s)
