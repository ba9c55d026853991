"""Every export read back as its ground station or autopilot applies it, against the plan's
own waypoints (routes.json) and the exact surface of the pit: where each photo looks, from
which height, at which position."""

from __future__ import annotations

import csv
import json
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pyproj
import pytest
from pyproj import Transformer

from aras.missions.dem import Geodesy, read_dem
from aras.missions.exports import georeference, write_qgc_plan
from aras.missions.model import Route
from aras.missions.profiles import get_drone
from tests.missions.mission_support import (
    GIMBAL_PITCHYAW,
    IMAGE_START_CAPTURE,
    NAV_COMMANDS,
    camera_at_captures,
    plan_items,
    wpl_items,
)

WPML = "{http://www.dji.com/wpmz/1.0.2}"
KML = "{http://www.opengis.net/kml/2.2}"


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


def test_every_photo_waypoint_carries_the_plans_heading_and_pitch(mission):
    """The .plan and .waypoints of a benches + faces mission, read back: each photo's
    NAV_WAYPOINT yaw is the plan's heading, and the gimbal the autopilot has settled at each
    capture holds the plan's pitch (nadir on the benches, the face's on the passes)."""
    out, _ = mission
    kinds = set()
    for sortie in sorted({p["sortie"] for p in _photos(out)}):
        plan = [p for p in _photos(out) if p["sortie"] == sortie]
        oblique = np.array([p["pitch"] > -89.9 for p in plan])
        kinds |= set(oblique.tolist())
        for firmware, items in _mavlink_files(out, sortie):
            shots = np.array(camera_at_captures(items, firmware))
            assert shots[:, 3] == pytest.approx([p["pitch"] for p in plan], abs=0.2)
            # the yaw each photo's waypoint states (what a ground station shows)
            yaw = [p[3] for (c, p), nxt in zip(items, items[1:] + [(0, [])], strict=True)
                   if c == 16 and nxt[0] == IMAGE_START_CAPTURE]
            assert _angle(yaw, [p["heading"] for p in plan]).max() < 0.01, firmware
            heading = np.array([p["heading"] for p in plan])
            assert _angle(shots[oblique, 2], heading[oblique]).max() < 1.5, firmware
    assert kinds == {True, False}  # nadir and face photos were both checked


def _kmz(out: Path, sortie: int = 1) -> tuple[ET.Element, ET.Element]:
    with zipfile.ZipFile(out / f"sortie_{sortie:02d}.kmz") as z:
        return ET.fromstring(z.read("wpmz/template.kml")), ET.fromstring(
            z.read("wpmz/waylines.wpml"))


def _geoid_to_ellipsoid() -> Transformer:
    """EGM96 -> WGS84 ellipsoidal heights through the geoid grid (no ballpark: heights left
    unchanged would pass for a datum)."""
    if Path("/usr/share/proj").is_dir():
        pyproj.datadir.append_data_dir("/usr/share/proj")
    t = Transformer.from_crs("EPSG:4326+5773", "EPSG:4979", always_xy=True,
                             allow_ballpark=False, only_best=True)
    assert "vgridshift" in t.definition or "geoidgrids" in t.definition
    return t


def _airborne(route: dict) -> list[int]:
    return [i for i, role in enumerate(route["role"]) if role not in ("takeoff", "land")]


@pytest.mark.parametrize("fixture", ["wpml_mission", "faces_mission"])
def test_wpml_waypoints_sit_where_planned_at_the_heights_their_modes_declare(
        fixture, request, pit_tif):
    """template.kml and waylines.wpml read back: <coordinates> are lon,lat of the planned
    point; each height is the one its declared mode asks (executeHeightMode WGS84:
    ellipsoidal; heightMode EGM96: <wpml:height> above the geoid, <wpml:ellipsoidHeight>
    above the ellipsoid), i.e. the DEM's ground plus the height above it, through the geoid;
    heading and gimbal pitch are the plan's."""
    out, rep = request.getfixturevalue(fixture)
    route = json.loads((out / "routes.json").read_text())[0]
    air = _airborne(route)
    xyz = np.array(route["xyz"])[air]
    lon, lat = Transformer.from_crs(32611, 4326, always_xy=True).transform(xyz[:, 0],
                                                                            xyz[:, 1])
    dem = read_dem(pit_tif)
    ground = dem.sample(xyz[:, 0], xyz[:, 1])
    egm96 = ground + (xyz[:, 2] - ground)  # the DEM is EGM96 (EPSG:32611+5773)
    ellipsoid = _geoid_to_ellipsoid().transform(lon, lat, egm96)[2]
    assert np.abs(ellipsoid - egm96).min() > 5  # Nevada: the geoid is 20 m off the ellipsoid
    photo = np.array([route["role"][i] == "photo" for i in air])
    nadir = photo & (np.array(route["pitch"])[air] < -89.9)
    height = rep["imaging"]["height_m"]
    assert (not nadir.any()) or np.abs(egm96[nadir] - ground[nadir] - height).max() < 0.01
    template, waylines = _kmz(out)
    assert template.find(f".//{WPML}heightMode").text == "EGM96"
    assert waylines.find(f".//{WPML}executeHeightMode").text == "WGS84"
    for doc, fields in ((template, {"height": egm96, "ellipsoidHeight": ellipsoid}),
                        (waylines, {"executeHeight": ellipsoid})):
        marks = doc.findall(f".//{KML}Placemark")
        assert len(marks) == len(air)
        coords = np.array([m.findtext(f".//{KML}coordinates").split(",") for m in marks],
                          float)
        assert coords[:, 0] == pytest.approx(lon, abs=1e-8)  # lon first, about 1 mm
        assert coords[:, 1] == pytest.approx(lat, abs=1e-8)
        for name, want in fields.items():
            got = np.array([float(m.findtext(f"{WPML}{name}")) for m in marks])
            assert got == pytest.approx(want, abs=0.01), name
        heading = np.array([float(m.findtext(f".//{WPML}waypointHeadingAngle"))
                            for m in marks])
        assert _angle(heading, np.array(route["heading"])[air]).max() < 0.06
        pitch = [float(m.findtext(f".//{WPML}gimbalPitchRotateAngle")) for m in marks
                 if m.find(f".//{WPML}gimbalPitchRotateAngle") is not None]
        assert pitch == pytest.approx(np.array(route["pitch"])[air][photo], abs=0.06)


def _litchi_rows(out: Path, sortie: int = 1) -> list[dict]:
    rows = []
    for f in sorted(out.glob(f"sortie_{sortie:02d}_litchi*.csv")):
        with f.open() as fh:
            rows += list(csv.DictReader(fh))
    return rows


@pytest.mark.parametrize("fixture", ["mission", "faces_mission"])
def test_litchi_rows_carry_each_photos_heading_and_pitch(fixture, request):
    """Each Litchi row at a planned photo (every part of the sortie) holds the plan's heading
    and gimbal pitch there."""
    out, _ = request.getfixturevalue(fixture)
    route = json.loads((out / "routes.json").read_text())[0]
    photo = [i for i, role in enumerate(route["role"]) if role == "photo"]
    xyz = np.array(route["xyz"])[photo]
    lon, lat = Transformer.from_crs(32611, 4326, always_xy=True).transform(xyz[:, 0],
                                                                            xyz[:, 1])
    rows = _litchi_rows(out)
    at = np.array([[float(r["latitude"]), float(r["longitude"])] for r in rows])
    found = 0
    for k, i in enumerate(photo):
        match = np.flatnonzero(np.hypot(at[:, 0] - lat[k], at[:, 1] - lon[k]) < 1e-7)
        assert match.size, f"no Litchi row at photo {i}"
        for j in match:
            assert _angle(float(rows[j]["heading(deg)"]), route["heading"][i]) < 0.06
            assert float(rows[j]["gimbalpitchangle"]) == pytest.approx(route["pitch"][i],
                                                                       abs=0.06)
            found += 1
    assert found >= len(photo)


def test_an_ardupilot_plan_turns_the_nose_to_each_face_photo(faces_mission, pit_tif,
                                                             tmp_path):
    """`--firmware ardupilot`: the .plan holds what the .waypoints holds, CONDITION_YAW on the
    leg into each face photo included (a PX4 .plan holds none: PX4 refuses it)."""
    out, _ = faces_mission
    route = Route.from_dict(json.loads((out / "routes.json").read_text())[0])
    dem = read_dem(pit_tif)
    g = georeference(route, dem, Geodesy(dem.crs, dem.vertical_datum))
    path = write_qgc_plan(g, tmp_path / "ardupilot.plan", get_drone("mavic-3-enterprise"),
                          "ardupilot")
    items = plan_items(path)
    assert json.loads(path.read_text())["mission"]["firmwareType"] == 3
    assert [c for c, _ in items] == [c for c, _ in wpl_items(out / "sortie_01.waypoints")]
    nose = [k for k, (c, _) in enumerate(items) if c == 115]
    assert len(nose) == sum(1 for c, _ in items if c == IMAGE_START_CAPTURE)  # faces only
    assert all(items[k + 1][0] in NAV_COMMANDS for k in nose)  # on the leg into the photo
    assert 115 not in [c for c, _ in plan_items(out / "sortie_01.plan")]
