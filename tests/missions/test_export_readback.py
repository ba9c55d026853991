"""Every export read back as its ground station or autopilot applies it, against the plan's
own waypoints (routes.json) and the exact surface of the pit: where each photo looks, from
which height, at which position."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.missions.mission_support import (
    GIMBAL_PITCHYAW,
    IMAGE_START_CAPTURE,
    NAV_COMMANDS,
    camera_at_captures,
    plan_items,
    wpl_items,
)


def _photos(out: Path) -> list[dict]:
    """The plan's photos, sortie by sortie: position, heading and gimbal pitch."""
    shots = []
    for r in json.loads((out / "routes.json").read_text()):
        for i, role in enumerate(r["role"]):
            if role == "photo":
                shots.append({"sortie": r["sortie"], "xyz": np.array(r["xyz"][i]),
                              "heading": r["heading"][i], "pitch": r["pitch"][i]})
    return shots


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs((np.asarray(a) - np.asarray(b) + 180) % 360 - 180)


def _ground_range(pit, xyz: np.ndarray, heading: np.ndarray, pitch: np.ndarray,
                  reach: float) -> np.ndarray:
    """How far each camera's optical axis runs before it meets the pit's exact surface (inf
    where it does not within `reach`)."""
    h, p = np.radians(heading), np.radians(pitch)
    axis = np.column_stack([np.sin(h) * np.cos(p), np.cos(h) * np.cos(p), np.sin(p)])
    t = np.linspace(0.2, reach, 2000)
    pts = xyz[:, None, :] + t[None, :, None] * axis[:, None, :]
    under = pts[..., 2] < pit.height(pts[..., 0], pts[..., 1])
    return np.where(under.any(axis=1), t[np.argmax(under, axis=1)], np.inf)


def _mavlink_files(out: Path, sortie: int) -> list[tuple[str, list]]:
    """The sortie's mission as PX4 loads the .plan and ArduPilot the .waypoints."""
    return [("px4", plan_items(out / f"sortie_{sortie:02d}.plan")),
            ("ardupilot", wpl_items(out / f"sortie_{sortie:02d}.waypoints"))]


def test_face_photos_look_at_the_face_as_px4_and_ardupilot_fly_the_missions(faces_mission,
                                                                            pit):
    """Face headings went into NAV_WAYPOINT param4 only, which ArduPilot drops and PX4's yaw
    mode overrides, and the gimbal's yaw was 0 from the nose: every face photo looked along
    the pass, not at the face."""
    out, rep = faces_mission
    photos = _photos(out)
    rng = rep["imaging"]["height_m"]
    for sortie in sorted({p["sortie"] for p in photos}):
        plan = [p for p in photos if p["sortie"] == sortie]
        for firmware, items in _mavlink_files(out, sortie):
            shots = np.array(camera_at_captures(items, firmware))
            assert len(shots) == len(plan)
            heading, pitch = shots[:, 2], shots[:, 3]
            assert _angle(heading, [p["heading"] for p in plan]).max() < 1.5, firmware
            assert pitch == pytest.approx([p["pitch"] for p in plan], abs=0.2), firmware
            # the optical axis, as flown, meets the face at the imaging range
            xyz = np.array([p["xyz"] for p in plan])
            hit = _ground_range(pit, xyz, heading, pitch, 2 * rng)
            assert np.abs(hit / rng - 1).max() < 0.05, firmware


def _up_slope(pit, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Up-slope azimuth and slope (deg) of the exact surface at each point."""
    e = 0.25
    gx = (pit.height(xy[:, 0] + e, xy[:, 1]) - pit.height(xy[:, 0] - e, xy[:, 1])) / (2 * e)
    gy = (pit.height(xy[:, 0], xy[:, 1] + e) - pit.height(xy[:, 0], xy[:, 1] - e)) / (2 * e)
    return np.degrees(np.arctan2(gx, gy)) % 360, np.degrees(np.arctan(np.hypot(gx, gy)))


def test_face_photos_face_the_face_within_a_few_degrees(faces_mission, pit):
    """Where a face photo's axis meets a face (not the haul ramp beside it), the heading the
    autopilot applies is the face's up-slope azimuth there within a few degrees."""
    out, rep = faces_mission
    photos = _photos(out)
    rng = rep["imaging"]["height_m"]
    for firmware, items in _mavlink_files(out, 1):
        shots = np.array(camera_at_captures(items, firmware))
        plan = [p for p in photos if p["sortie"] == 1]
        xyz = np.array([p["xyz"] for p in plan])
        h, p = np.radians(shots[:, 2]), np.radians(shots[:, 3])
        aim = xyz + rng * np.column_stack([np.sin(h) * np.cos(p), np.cos(h) * np.cos(p),
                                           np.sin(p)])
        up, slope = _up_slope(pit, aim[:, :2])
        face = slope > 50
        assert face.mean() > 0.9
        off = _angle(shots[face, 2], up[face])
        assert np.median(off) < 2 and np.percentile(off, 90) < 5, firmware


def test_the_gimbal_is_set_before_each_pass_reaches_its_first_photo(faces_mission):
    """The pitch change came after the pass's first waypoint, just before its capture: the
    first photo of every pass was shot with the gimbal still moving (or nadir)."""
    out, _ = faces_mission
    for _, items in _mavlink_files(out, 1):
        commands = [c for c, _ in items]
        captures = [k for k, c in enumerate(commands) if c == IMAGE_START_CAPTURE]
        for k in captures:
            nav = max(j for j in range(k) if commands[j] in NAV_COMMANDS)
            given = [j for j in range(k) if commands[j] == GIMBAL_PITCHYAW]
            assert given and given[-1] < nav  # given on the leg in, settled on arrival
