"""The files pilots load, checked as their ground stations read them, and the CLI's errors."""

from __future__ import annotations

import csv
import json
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from aras.cli import main
from aras.missions.dem import Geodesy, read_dem
from aras.missions.exports import LITCHI_COLUMNS, LITCHI_MAX_WAYPOINTS
from aras.missions.synthetic_dem import write_pit

WPML = "{http://www.dji.com/wpmz/1.0.2}"
KML = "{http://www.opengis.net/kml/2.2}"


def test_mission_meets_height_clearance_and_battery(mission, pit):
    out, rep = mission
    routes = json.loads((out / "routes.json").read_text())
    h = rep["imaging"]["height_m"]
    floor = rep["checks"]["agl_floor_m"]
    assert sum(x == "photo" and pitch < -89.9 for r in routes
               for x, pitch in zip(r["role"], r["pitch"], strict=True)) > 100  # nadir photos
    for r in routes:
        xyz = np.asarray(r["xyz"])
        photo = np.array([x == "photo" for x in r["role"]]) & (np.asarray(r["pitch"]) < -89.9)
        true_agl = xyz[photo, 2] - pit.height(xyz[photo, 0], xyz[photo, 1])
        assert not photo.any() or np.abs(true_agl - h).max() < 1.0  # a sortie of face passes
        # every segment, sampled every 25 cm against the true surface, incl. take-off / RTH legs
        for p0, p1 in zip(xyz[:-1], xyz[1:], strict=True):
            if np.hypot(*(p1[:2] - p0[:2])) < 1e-6:
                continue
            t = np.linspace(0, 1, int(np.hypot(*(p1[:2] - p0[:2])) / 0.25) + 2)[:, None]
            s = p0 + (p1 - p0) * t
            agl = s[:, 2] - pit.height(s[:, 0], s[:, 1])
            assert agl.min() > floor - 0.5
            assert agl.max() <= 120
        assert r["stats"]["energy_j"] <= 0.8 * 43.662 * 3600
    assert rep["batteries_needed"] == len(routes)


def test_qgc_plan_has_the_structure_qgc_writes(mission):
    out, rep = mission
    plan = json.loads((out / "sortie_01.plan").read_text())
    assert plan["fileType"] == "Plan" and plan["version"] == 1
    assert plan["groundStation"] == "QGroundControl"
    assert set(plan) >= {"geoFence", "rallyPoints", "mission"}
    m = plan["mission"]
    assert m["version"] == 2 and m["firmwareType"] == 12 and m["vehicleType"] == 2
    assert len(m["plannedHomePosition"]) == 3
    items = m["items"]
    assert [i["doJumpId"] for i in items] == list(range(1, len(items) + 1))
    assert items[0]["command"] == 22 and items[-1]["command"] == 21
    for it in items:
        assert it["type"] == "SimpleItem" and len(it["params"]) == 7
        if it["command"] in (16, 21, 22):
            assert it["frame"] == 3 and it["AltitudeMode"] == 1
            assert it["Altitude"] == pytest.approx(it["params"][6])
        else:
            assert it["frame"] == 2 and "Altitude" not in it
    n_photos = sum(1 for it in items if it["command"] == 2000)
    assert n_photos == rep["sorties"][0]["photos"]


def test_each_leg_is_flown_at_its_own_speed(mission):
    """A speed change runs when the ground station reaches it; placed before a waypoint it
    set the leg into that waypoint to the next leg's speed (the last photo of each line at
    transit speed, the transit at photo speed)."""
    out, _ = mission
    route = json.loads((out / "routes.json").read_text())[0]
    items = json.loads((out / "sortie_01.plan").read_text())["mission"]["items"]
    air = [i for i, role in enumerate(route["role"]) if role not in ("takeoff", "land")]
    speed, flown = None, []
    for it in items:
        if it["command"] == 178:  # MAV_CMD_DO_CHANGE_SPEED
            speed = it["params"][1]
        elif it["command"] == 16:  # MAV_CMD_NAV_WAYPOINT: flown at the speed in force
            flown.append(speed)
    assert len(set(route["speed"])) > 1  # photo lines and transits: a real test of order
    assert flown == pytest.approx([route["speed"][i - 1] for i in air[1:]], abs=0.006)


def test_wpl_and_plan_agree(mission):
    out, _ = mission
    lines = (out / "sortie_01.waypoints").read_text().splitlines()
    assert lines[0] == "QGC WPL 110"
    rows = [ln.split("\t") for ln in lines[1:]]
    assert all(len(r) == 12 for r in rows)
    assert rows[0][2] == "0"  # home, absolute (AMSL)
    plan = json.loads((out / "sortie_01.plan").read_text())["mission"]
    # the .waypoints (ArduPilot) also turns the nose to each face photo's heading, which the
    # PX4 .plan cannot hold (PX4 refuses MAV_CMD_CONDITION_YAW in a mission)
    nose = [r for r in rows[1:] if r[3] == "115"]
    assert nose and all(r[7] == "0.000000" for r in nose)  # param4 0: an absolute heading
    rows = [rows[0]] + [r for r in rows[1:] if r[3] != "115"]
    assert len(rows) - 1 == len(plan["items"])
    nav = [r for r in rows[1:] if r[3] == "16"]
    assert all(r[2] == "3" for r in nav)
    # the same items, numbers included: command, frame, position and altitude
    home = [float(v) for v in rows[0][8:11]]
    assert home == pytest.approx(plan["plannedHomePosition"], abs=1e-6)
    for row, it in zip(rows[1:], plan["items"], strict=True):
        assert (int(row[3]), int(row[2])) == (it["command"], it["frame"])
        if it["command"] in (16, 21, 22):
            lat, lon, alt = (float(v) for v in row[8:11])
            assert (lat, lon) == pytest.approx(it["params"][4:6], abs=1e-8)  # about 1 mm
            assert alt == pytest.approx(it["params"][6], abs=1e-3)  # the WPL's 3 decimals


def test_kmz_holds_wellformed_kml_and_wpml_with_matching_counts(wpml_mission):
    out, _ = wpml_mission
    with zipfile.ZipFile(out / "sortie_01.kmz") as z:
        assert set(z.namelist()) == {"wpmz/template.kml", "wpmz/waylines.wpml"}
        tpl = ET.fromstring(z.read("wpmz/template.kml"))
        exe = ET.fromstring(z.read("wpmz/waylines.wpml"))
    tp = tpl.findall(f".//{KML}Placemark")
    ep = exe.findall(f".//{KML}Placemark")
    assert len(tp) == len(ep) > 10
    assert [p.findtext(f"{WPML}index") for p in tp] == [str(i) for i in range(len(tp))]
    assert tpl.find(f".//{WPML}heightMode").text == "EGM96"
    assert exe.find(f".//{WPML}executeHeightMode").text == "WGS84"
    routes = json.loads((out / "routes.json").read_text())
    airborne = sum(1 for r in routes[0]["role"] if r not in ("takeoff", "land"))
    assert len(ep) == airborne
    photos = sum(1 for p in ep if p.find(f".//{WPML}actionActuatorFunc[.='takePhoto']")
                 is not None)
    assert photos == sum(1 for r in routes[0]["role"] if r == "photo")


def test_litchi_csv_has_litchi_columns(mission):
    out, _ = mission
    files = sorted(out.glob("sortie_01_litchi*.csv"))
    assert files
    total = 0
    for f in files:
        with f.open() as fh:
            rows = list(csv.reader(fh))
        assert rows[0] == LITCHI_COLUMNS
        assert rows[0][:4] == ["latitude", "longitude", "altitude(m)", "heading(deg)"]
        assert rows[0][-2:] == ["photo_timeinterval", "photo_distinterval"]
        assert 0 < len(rows) - 1 <= LITCHI_MAX_WAYPOINTS
        assert all(len(r) == len(LITCHI_COLUMNS) for r in rows)
        total += len(rows) - 1
    routes = json.loads((out / "routes.json").read_text())
    air = sum(1 for r in routes[0]["role"] if r not in ("takeoff", "land"))
    # one file holds the sortie's points; parts add each its flight from home and back
    assert total == air if len(files) == 1 else total > air


def test_geojson_and_kml_round_trip_to_the_dem_crs(mission, pit_tif):
    out, _ = mission
    dem = read_dem(pit_tif)
    geo = Geodesy(dem.crs, dem.vertical_datum)
    doc = json.loads((out / "mission.geojson").read_text())
    pts = [f for f in doc["features"] if f["geometry"]["type"] == "Point"]
    lon, lat, h = np.array([f["geometry"]["coordinates"] for f in pts]).T
    x, y = geo.from_lonlat(lon, lat)
    xe = np.array([f["properties"]["x"] for f in pts])
    ye = np.array([f["properties"]["y"] for f in pts])
    ze = np.array([f["properties"]["z"] for f in pts])
    assert np.abs(x - xe).max() < 0.1 and np.abs(y - ye).max() < 0.1
    egm96 = np.array([f["properties"]["h_egm96"] for f in pts])
    assert np.abs(egm96 - ze).max() < 0.01  # DEM heights are EGM96
    # RFC 7946: the third coordinate is the height above the WGS84 ellipsoid
    ellipsoid = np.array([f["properties"]["h_ellipsoid"] for f in pts])
    assert np.abs(h - ellipsoid).max() < 0.001 and np.abs(h - egm96).min() > 1.0
    kml = ET.parse(out / "mission.kml").getroot()
    coords = kml.find(f".//{KML}LineString/{KML}coordinates").text.split()
    first = np.array(coords[0].split(","), float)
    x0, y0 = geo.from_lonlat(first[:1], first[1:2])
    r0 = json.loads((out / "routes.json").read_text())[0]["xyz"][0]
    assert abs(x0[0] - r0[0]) < 0.1 and abs(y0[0] - r0[1]) < 0.1


def test_plan_altitudes_are_relative_to_home(mission, pit_tif):
    out, _ = mission
    dem = read_dem(pit_tif)
    plan = json.loads((out / "sortie_01.plan").read_text())["mission"]
    home_amsl = plan["plannedHomePosition"][2]
    routes = json.loads((out / "routes.json").read_text())
    assert home_amsl == pytest.approx(routes[0]["xyz"][0][2], abs=1e-3)  # EGM96 DEM
    nav = [it for it in plan["items"] if it["command"] == 16]
    geo = Geodesy(dem.crs, dem.vertical_datum)
    lat, lon, rel = np.array([it["params"][4:7] for it in nav]).T
    x, y = geo.from_lonlat(lon, lat)
    ground = dem.sample(x, y)
    assert np.all(home_amsl + rel - ground > 10)
    # each airborne waypoint's altitude is its planned height over home's, where it was planned
    xyz = np.array(routes[0]["xyz"])
    air = [i for i, role in enumerate(routes[0]["role"]) if role not in ("takeoff", "land")]
    flown = [it for it in plan["items"] if it["command"] in (16, 22)]  # takeoff, then waypoints
    lat, lon, rel = np.array([it["params"][4:7] for it in flown]).T
    assert rel == pytest.approx(xyz[air, 2] - home_amsl, abs=2e-3)
    x, y = geo.from_lonlat(lon, lat)
    assert np.hypot(x - xyz[air, 0], y - xyz[air, 1]).max() < 0.01


def _write_area(path: Path, ring: list[list[float]]) -> None:
    """A GeoJSON polygon in the pit DEM's CRS (UTM 11N)."""
    path.write_text(json.dumps({"type": "Polygon", "coordinates": [ring], "crs": {
        "type": "name", "properties": {"name": "EPSG:32611"}}}))


def test_cli_plans_a_mission(pit_tif, tmp_path, capsys):
    out = tmp_path / "cli"
    rc = main(["mission", str(pit_tif), "--gsd", "0.012", "--drone", "phantom-4-pro",
               "--mode", "benches", "--out", str(out), "--no-compare"])
    assert rc == 0
    assert (out / "report.json").exists() and (out / "map.png").exists()
    assert (out / "sortie_01.plan").exists() and list(out.glob("sortie_01_litchi*.csv"))
    assert not (out / "sortie_01.kmz").exists()  # a Phantom 4 Pro cannot fly DJI WPML
    said = capsys.readouterr().out
    # the Phantom 4 Pro flies the Litchi CSVs: their flights are the ones stated
    assert "Litchi flights on" in said and "kmz: not written: the DJI Phantom 4 Pro" in said, said


@pytest.mark.parametrize("case", ["no_crs", "hole", "outside", "gsd"])
def test_bad_input_is_a_clear_error_and_writes_nothing(case, pit, tmp_path, capsys):
    dem = tmp_path / "dem.tif"
    args = ["--gsd", "0.01"]
    if case == "no_crs":
        write_pit(pit, dem, with_crs=False)
        expect = "no CRS"
    elif case == "hole":
        write_pit(pit, dem, nodata_holes=[(450_020.0, 4_400_010.0, 4.0)])
        expect = "nodata cells inside the area"
    elif case == "outside":
        write_pit(pit, dem)
        area = tmp_path / "area.geojson"
        _write_area(area, [[450_100, 4_399_900], [450_400, 4_399_900], [450_400, 4_400_100],
                           [450_100, 4_400_100], [450_100, 4_399_900]])
        args += ["--area", str(area)]
        expect = "outside the DEM"
    else:
        write_pit(pit, dem)
        args = ["--gsd", "0.06"]
        expect = "over the 120 m cap"
    out = tmp_path / "out"
    rc = main(["mission", str(dem), "--out", str(out), "--no-compare", *args])
    assert rc == 2
    assert expect in capsys.readouterr().err
    assert not out.exists() or not any(out.iterdir())


def test_a_rerun_leaves_no_sortie_of_the_earlier_mission(pit_tif, tmp_path):
    """A one-sortie plan into the folder of a two-sortie plan kept sortie_02.* beside it: a
    pilot could fly another site's plan."""
    out = tmp_path / "m"
    out.mkdir()
    for name in ("sortie_02.plan", "sortie_02.kmz", "sortie_01_litchi_part9.csv"):
        (out / name).write_text("an earlier mission")
    (out / "notes.txt").write_text("mine")
    assert main(["mission", str(pit_tif), "--gsd", "0.012", "--drone", "phantom-4-pro",
                 "--mode", "benches", "--out", str(out), "--no-compare"]) == 0
    written = json.loads((out / "report.json").read_text())
    sorties = {p.name for p in out.glob("sortie_*")}
    assert "sortie_02.plan" not in sorties and "sortie_01_litchi_part9.csv" not in sorties
    assert "sortie_01.plan" in sorties and (out / "notes.txt").read_text() == "mine"
    assert written["batteries_needed"] == len(list(out.glob("sortie_*.plan")))


def test_a_self_intersecting_area_is_refused_not_halved(pit, tmp_path, capsys):
    """Repairing a bow-tie (buffer(0)) kept one lobe and planned half the area, silently."""
    dem = tmp_path / "dem.tif"
    write_pit(pit, dem)
    area = tmp_path / "bowtie.geojson"
    _write_area(area, [[450_000, 4_399_980], [450_040, 4_400_020], [450_040, 4_399_980],
                       [450_000, 4_400_020], [450_000, 4_399_980]])
    out = tmp_path / "out"
    rc = main(["mission", str(dem), "--area", str(area), "--mode", "area", "--out", str(out),
               "--no-compare"])
    err = capsys.readouterr().err
    assert rc == 2 and "bowtie.geojson" in err and "not valid" in err, err
    assert not out.exists() or not any(out.iterdir())


def test_a_failed_demo_leaves_nothing_and_a_bad_out_is_one_line(tmp_path, capsys):
    assert main(["mission", "--demo", "--no-compare", "--gsd", "0", "--out",
                 str(tmp_path / "g0")]) == 2
    assert not (tmp_path / "g0").exists()  # the demo DEM went with the failed run
    (tmp_path / "afile").write_text("x")
    assert main(["mission", "--demo", "--no-compare", "--out", str(tmp_path / "afile")]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


def test_no_lines_found_names_the_dem(pit_tif, tmp_path, capsys):
    """An area on the pit floor holds no bench: the error said so without naming any file."""
    area = tmp_path / "floor.geojson"
    _write_area(area, [[449_990, 4_399_990], [450_010, 4_399_990], [450_010, 4_400_010],
                       [449_990, 4_400_010], [449_990, 4_399_990]])
    rc = main(["mission", str(pit_tif), "--area", str(area), "--mode", "benches", "--out",
               str(tmp_path / "out"), "--no-compare"])
    err = capsys.readouterr().err
    assert rc == 2 and f"{pit_tif}: no benches lines found" in err, err


def test_wind_over_the_drones_rating_is_refused(pit_tif, tmp_path, capsys):
    """40 m/s was planned as a flight costing about 1 % more energy."""
    out = tmp_path / "out"
    rc = main(["mission", str(pit_tif), "--drone", "mavic-3-enterprise", "--wind", "40,0",
               "--out", str(out), "--no-compare"])
    err = capsys.readouterr().err
    assert rc == 2 and "wind 40.0 m/s is over the DJI Mavic 3 Enterprise's rated wind" in err, err
    assert not out.exists()


@pytest.mark.parametrize(("flags", "said"), [
    (["--agl-floor", "-10"], "height floor above ground must be over 0 m"),
    (["--solver", "ga", "--ga-iterations", "-5"], "at least 1 iteration")])
def test_settings_no_flight_can_have_are_refused(pit_tif, tmp_path, capsys, flags, said):
    """A floor of -10 m above ground was planned; -5 GA iterations gave 10 sorties for 1."""
    out = tmp_path / "out"
    rc = main(["mission", str(pit_tif), *flags, "--out", str(out), "--no-compare"])
    err = capsys.readouterr().err
    assert rc == 2 and said in err, err
    assert not out.exists()


def test_a_home_off_the_dem_is_refused_with_exit_2(pit_tif, tmp_path, capsys):
    """A take-off point with no ground height is the user's input, said in one line."""
    out = tmp_path / "out"
    rc = main(["mission", str(pit_tif), "--gsd", "0.012", "--mode", "benches", "--out", str(out),
               "--no-compare", "--home", "100,100"])
    err = capsys.readouterr().err
    assert rc == 2 and "home E 100.0, N 100.0 has no ground height" in err
    assert "Traceback" not in err and (not out.exists() or not any(out.iterdir()))
