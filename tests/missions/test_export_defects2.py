"""A second export review's reproductions, each checked in the files a pilot loads; each
failed on the code before."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from aras.missions.dem import Geodesy, read_dem
from aras.missions.exports import LITCHI_COLUMNS, LITCHI_MAX_WAYPOINTS
from aras.missions.plan import MissionSettings, plan_mission
from aras.missions.synthetic_dem import PitSpec, make_pit, write_pit

COL = {name: i for i, name in enumerate(LITCHI_COLUMNS)}


def _litchi(path: Path) -> list[list[str]]:
    with path.open() as f:
        rows = list(csv.reader(f))
    assert rows[0] == LITCHI_COLUMNS
    return rows[1:]


def _xy(rows: list[list[str]], geo: Geodesy) -> np.ndarray:
    lat = np.array([float(r[COL["latitude"]]) for r in rows])
    lon = np.array([float(r[COL["longitude"]]) for r in rows])
    return np.column_stack(geo.from_lonlat(lon, lat))


def _shots(rows: list[list[str]], xy: np.ndarray) -> int:
    """Photos the rows ask Litchi for: a run of rows with one distance interval shoots at its
    first row and then every interval along the path, until a row without it."""
    interval = np.array([float(r[COL["photo_distinterval"]]) for r in rows])
    step = np.hypot(*np.diff(xy, axis=0).T)
    shots, i = 0, 0
    while i < len(rows):
        if interval[i] <= 0:
            i += 1
            continue
        j = i
        while j < len(rows) and interval[j] == interval[i]:
            j += 1
        if j == len(rows):  # an interval left on at the last row: nothing ends it
            raise AssertionError("a photo interval runs past the last waypoint")
        length = step[i:j].sum()
        shots += int(np.floor(length / interval[i] + 1e-9)) + 1
        i = j
    return shots


def _sortie_files(out: Path, sortie: int) -> list[Path]:
    single = out / f"sortie_{sortie:02d}_litchi.csv"
    return [single] if single.exists() else sorted(
        out.glob(f"sortie_{sortie:02d}_litchi_part*.csv"),
        key=lambda p: int(p.stem.rsplit("part", 1)[1]))


def test_litchi_flies_through_the_photo_lines_and_still_takes_every_photo(mission, pit_tif,
                                                                          tmp_path, monkeypatch):
    """Every photo waypoint had curve size 0 and a take-photo action: Litchi stopped at
    each photo while the battery plan flies through them at line speed. (Each sortie in one
    file, so its rows line up with the route's points.)"""
    import aras.missions.exports as exports
    from aras.missions.model import Route

    monkeypatch.setattr(exports, "LITCHI_MAX_WAYPOINTS", 10_000)
    out, rep = mission
    dem = read_dem(pit_tif)
    geo = Geodesy(dem.crs, dem.vertical_datum)
    im = rep["imaging"]
    # a face pass takes its photos the image's long side (1 - p) apart (faces.face_spacing)
    spacing = max(im["spacing_along_m"], im["footprint_across_m"] * (1 - im["forward_overlap"]))
    through = []
    for r in json.loads((out / "routes.json").read_text()):
        route = Route.from_dict(r)
        (path,) = exports.write_litchi(exports.georeference(route, dem, geo),
                                       tmp_path / f"s{route.sortie}.csv", dem, geo)
        rows = _litchi(path)
        air = [role for role in r["role"] if role not in ("takeoff", "land")]
        assert len(rows) == len(air)
        curve = np.array([float(row[COL["curvesize(m)"]]) for row in rows])
        photo = np.array([role == "photo" for role in air])
        through += list(curve[photo] > 0)
        assert np.all(curve[~photo] == 0)  # via and home points are flown exactly
        # DJI: the corner radii at the two ends of a leg must sum to less than the leg
        xyz = np.column_stack([_xy(rows, geo), [float(row[2]) for row in rows]])
        leg = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
        assert np.all(curve[:-1] + curve[1:] < leg + 1e-6)
        # photos by distance along the lines: as many as the plan, never further apart
        interval = np.array([float(row[COL["photo_distinterval"]]) for row in rows])
        on_line = interval[(interval > 0) & (curve > 0)]
        assert on_line.size and on_line.max() <= spacing + 1e-6
        assert _shots(rows, xyz[:, :2]) == photo.sum(), route.sortie
        assert all(row[COL[f"actiontype{k}"]] == "-1" for row in rows for k in range(1, 16))
    # flown through: all photos but the ends of each line (and photos under 0.5 m apart)
    assert np.mean(through) > 0.8


def test_each_litchi_part_is_a_flight_from_home_clear_of_the_ground(mission, pit, pit_tif):
    """Parts after the first began at a photo in mid-air and parts before the last ended
    at one: Litchi flew the first leg straight from wherever the drone was, through the pit,
    and a pilot had no safe way to fly a part on its own."""
    out, rep = mission
    dem = read_dem(pit_tif)
    geo = Geodesy(dem.crs, dem.vertical_datum)
    floor = rep["checks"]["agl_floor_m"]
    routes = json.loads((out / "routes.json").read_text())
    parted = [r for r in routes if len(_sortie_files(out, r["sortie"])) > 1]
    assert parted  # the fixture has sorties over 99 waypoints
    for r in parted:
        home = np.asarray(r["xyz"][0])
        takeoff_height = r["xyz"][1][2] - home[2]
        files = _sortie_files(out, r["sortie"])
        shots = 0
        for f in files:
            rows = _litchi(f)
            assert 2 < len(rows) <= LITCHI_MAX_WAYPOINTS
            xy = _xy(rows, geo)
            z = home[2] + np.array([float(row[2]) for row in rows])  # above take-off
            for k in (0, -1):  # starts and ends straight above home at take-off height
                assert np.hypot(*(xy[k] - home[:2])) < 0.05, f.name
                assert z[k] - home[2] == pytest.approx(takeoff_height, abs=0.01)
            for p0, p1 in zip(np.column_stack([xy, z])[:-1], np.column_stack([xy, z])[1:],
                              strict=True):
                t = np.linspace(0, 1, int(np.hypot(*(p1[:2] - p0[:2])) / 0.25) + 2)[:, None]
                s = p0 + (p1 - p0) * t
                agl = s[:, 2] - pit.height(s[:, 0], s[:, 1])
                assert agl.min() > floor - 0.5 and agl.max() <= 120, f.name
            shots += _shots(rows, xy)
        # no photo lost; a line cut between parts shoots its cut point in both
        photos = sum(role == "photo" for role in r["role"])
        assert photos <= shots <= photos + len(files) - 1


@pytest.mark.parametrize("limit", [17, 40, 63])
def test_litchi_parts_lose_no_photo_wherever_the_cut_falls(mission, pit_tif, tmp_path,
                                                           monkeypatch, limit):
    """Cuts inside a line, at a line's end and next to a photo on no line: every part a
    flight from home, every photo of the sortie asked for."""
    import aras.missions.exports as exports
    from aras.missions.model import Route

    monkeypatch.setattr(exports, "LITCHI_MAX_WAYPOINTS", limit)
    out, _ = mission
    dem = read_dem(pit_tif)
    geo = Geodesy(dem.crs, dem.vertical_datum)
    for d in json.loads((out / "routes.json").read_text()):
        route = Route.from_dict(d)
        g = exports.georeference(route, dem, geo)
        files = exports.write_litchi(g, tmp_path / f"s{route.sortie}.csv", dem, geo)
        shots = 0
        for f in files:
            rows = _litchi(f)
            assert len(rows) <= limit
            xy = _xy(rows, geo)
            assert np.hypot(*(xy[0] - route.xyz[0, :2])) < 0.05
            assert np.hypot(*(xy[-1] - route.xyz[0, :2])) < 0.05
            shots += _shots(rows, xy)
        photos = int(route.photo.sum())
        assert photos <= shots <= photos + len(files) - 1, (route.sortie, len(files))


def test_no_kmz_for_a_drone_that_cannot_fly_wpml_and_the_report_says_why(mission,
                                                                          wpml_mission):
    """A Mavic Pro mission got sortie_NN.kmz files that no app can fly on it."""
    out, rep = mission
    assert not list(out.glob("*.kmz"))
    files = json.loads((out / "report.json").read_text())["files"]
    assert "kmz" not in files and files["litchi"]
    (skipped,) = files["skipped"]
    assert skipped.startswith("kmz:") and "Mavic Pro" in skipped and "WPML" in skipped
    assert "Litchi" in skipped
    wout, wrep = wpml_mission
    assert len(list(wout.glob("sortie_*.kmz"))) == wrep["batteries_needed"]
    assert "skipped" not in json.loads((wout / "report.json").read_text())["files"]


def test_a_closed_bench_loop_photographs_each_position_once(tmp_path):
    """A bench round the whole pit (no ramp cutting it) is a closed centreline: its last
    photo was its first one again, taken twice."""
    dem = write_pit(make_pit(PitSpec(ramp_width=0.0)), tmp_path / "ringpit.tif")
    out = tmp_path / "out"
    rep = plan_mission(dem, out, MissionSettings(gsd=0.01, mode="benches", compare=False))
    doc = json.loads((out / "mission.geojson").read_text())
    photos = np.array([[f["properties"]["x"], f["properties"]["y"], f["properties"]["z"]]
                       for f in doc["features"] if f["geometry"]["type"] == "Point"
                       and f["properties"]["role"] == "photo"])
    assert len(photos) == rep["lines"]["waypoints"]
    gap = np.hypot(*(photos[:, None, :2] - photos[None, :, :2]).transpose(2, 0, 1))
    np.fill_diagonal(gap, math.inf)
    # every photo stands apart from every other, by most of a photo spacing
    assert gap.min() > 0.5 * rep["imaging"]["spacing_along_m"]
