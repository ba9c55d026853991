"""Helpers the mission tests share (not fixtures)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from aras.missions.energy import MAVIC_PRO_COEF, PowerModel


def write_power_log(path: Path, factor: float = 1.7) -> Path:
    """Ten minutes of telemetry (CSV, as `aras mission --power-log` reads it) of a drone that
    draws `factor` times a Mavic Pro's power, flying a wandering path up and down."""
    t = np.arange(0, 600, 0.5)
    vx, vy, vz = 6 * np.sin(t / 23), 4 * np.cos(t / 31), 2.5 * np.sin(t / 11)
    vxy = np.hypot(vx, vy)
    power = PowerModel(tuple(MAVIC_PRO_COEF * factor)).power(
        vxy, np.gradient(vxy, t), vz, np.gradient(vz, t), np.zeros_like(t))
    pd.DataFrame({"time_s": t, "vx_mps": vx, "vy_mps": vy, "vz_mps": vz,
                  "power_w": power}).to_csv(path, index=False)
    return path


# MAVLink mission commands the exports write (common.xml numbers)
NAV_COMMANDS = (16, 21, 22)  # NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF
CONDITION_YAW, GIMBAL_PITCHYAW, IMAGE_START_CAPTURE = 115, 1000, 2000
YAW_LOCK = 16  # GIMBAL_MANAGER_FLAGS_YAW_LOCK: the gimbal's yaw is a heading from North


def plan_items(path: Path) -> list[tuple[int, list[float]]]:
    """(command, params 1-7) of a QGC .plan's items, null as NaN."""
    items = json.loads(path.read_text())["mission"]["items"]
    return [(it["command"], [np.nan if v is None else float(v) for v in it["params"]])
            for it in items]


def wpl_items(path: Path) -> list[tuple[int, list[float]]]:
    """(command, params 1-7) of a QGC WPL 110 file's items, the home line left out."""
    rows = [ln.split("\t") for ln in path.read_text().splitlines()[2:]]
    return [(int(r[3]), [float(v) for v in r[4:11]]) for r in rows]


def _bearing(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Azimuth (deg from North) from lat/lon a to b, a few hundred metres apart."""
    de = (b[1] - a[1]) * math.cos(math.radians(a[0]))
    return math.degrees(math.atan2(de, b[0] - a[0])) % 360


def camera_at_captures(items: list[tuple[int, list[float]]], firmware: str
                       ) -> list[tuple[float, float, float, float]]:
    """(lat, lon, heading, gimbal pitch) of the camera at each IMAGE_START_CAPTURE, as the
    autopilot applies the items with its default parameters: a capture runs on reaching the
    waypoint before it; the nose points along the leg flown into a waypoint (PX4 MIS_YAWMODE
    1, ArduPilot WP_YAW_BEHAVIOR 2), NAV_WAYPOINT's yaw (param4) is not flown (ArduPilot
    drops it, PX4's yaw mode overrides it), an absolute CONDITION_YAW on the leg holds the
    nose until the next waypoint starts (ArduPilot only: PX4 refuses a mission holding it);
    a gimbal command given on the leg into a waypoint has settled on reaching it (one given
    after it has not, for the capture there), its yaw from North with YAW_LOCK, else from the
    nose."""
    here, nose, yaw_on_leg = None, 0.0, None
    given, settled = None, None
    shots = []
    for command, p in items:
        if command in NAV_COMMANDS:
            there = (p[4], p[5])
            nose = yaw_on_leg if yaw_on_leg is not None else (
                _bearing(here, there) if here is not None and there != here else nose)
            here, yaw_on_leg, settled = there, None, given
        elif command == CONDITION_YAW:
            assert firmware == "ardupilot", "PX4 refuses a mission with MAV_CMD_CONDITION_YAW"
            assert p[3] == 0, "CONDITION_YAW relative to the nose, not a heading"
            yaw_on_leg = p[0]
        elif command == GIMBAL_PITCHYAW:
            given = (p[0], p[1], int(p[4]))
        elif command == IMAGE_START_CAPTURE:
            pitch, yaw, flags = settled if settled is not None else (np.nan, np.nan, 0)
            heading = yaw if flags & YAW_LOCK else nose + yaw
            shots.append((here[0], here[1], heading % 360, pitch))
    return shots
