"""A mission review's reproductions: each failed on the code before."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest
from shapely.geometry import MultiPolygon, box

from aras.cli import main
from aras.errors import InputError
from aras.missions.camera import imaging_plan
from aras.missions.dem import read_area, read_dem
from aras.missions.faces import face_lines, face_spacing
from aras.missions.grid import area_grid
from aras.missions.plan import MissionSettings
from aras.missions.profiles import DRONES
from aras.missions.stages import stage_sorties, stage_tour, stage_waypoints

MAVIC = DRONES["mavic-pro"]
CENTRE = (450_000.0, 4_400_000.0)


def _square(half: float, dx: float = 0.0) -> box:
    return box(CENTRE[0] + dx - half, CENTRE[1] - half, CENTRE[0] + dx + half, CENTRE[1] + half)


def test_photos_closer_than_b_are_flown_slowly_enough_for_the_trigger(pit_tif):
    """Speed was b / interval while photos were placed closer than b: 1.9 s apart at 3 m/s
    with the Mavic Pro's 2 s minimum."""
    dem = read_dem(pit_tif)
    plan = imaging_plan(MAVIC.camera, 0.01)
    for ln in area_grid(dem, _square(60.0), plan):
        step = np.hypot(*np.diff(ln.xyz[:, :2], axis=0).T).min()
        assert step / ln.speed >= MAVIC.camera.min_trigger_interval_s - 1e-9


def test_a_face_pass_round_a_tight_bend_keeps_its_speed(pit_tif):
    """Standing off the pit's inner faces by the range pinched the camera track at a cusp:
    two photos 8 cm apart slowed that whole face line to 0.04 m/s (3 m/s planned), an hour
    over 100 m. Photos stay close to a face pass's spacing apart all the same (the track's
    bends take some further: 1.06 of it at most here), and where a bend brings a pair to
    half the spacing the line flies at 0.3 of the planned speed (when written): at least 0.25."""
    dem = read_dem(pit_tif)
    plan = imaging_plan(MAVIC.camera, 0.01)
    faces = face_lines(dem, dem.area_mask(dem.valid_area()), plan)
    assert len(faces) >= 4
    for ln in faces:
        step = np.hypot(*np.diff(ln.xyz[:, :2], axis=0).T)
        assert ln.speed >= 0.25 * plan.speed_mps, (ln.speed, step.min())
        assert step.max() <= 1.25 * face_spacing(plan)[1]


def test_an_exact_width_gets_no_extra_line(pit_tif):
    """80 m across at 8 m line spacing is 10 gaps; ceil(80.000...1 / 8) gave an 11th."""
    dem = read_dem(pit_tif)
    plan = imaging_plan(MAVIC.camera, 0.01)
    width = 10 * plan.spacing_across_m
    area = box(CENTRE[0] - width / 2, CENTRE[1] - 50, CENTRE[0] + width / 2, CENTRE[1] + 50)
    offsets = {round(float(ln.xyz[0, 0]), 3) for ln in area_grid(dem, area, plan, angle_deg=0.0)}
    assert len(offsets) == 11


def test_an_area_of_two_pieces_gets_a_grid_over_each(pit_tif):
    dem = read_dem(pit_tif)
    plan = imaging_plan(MAVIC.camera, 0.01)
    lines = area_grid(dem, MultiPolygon([_square(25.0, -60.0), _square(25.0, 60.0)]), plan)
    xs = np.concatenate([ln.xyz[:, 0] for ln in lines]) - CENTRE[0]
    assert (xs < -30).any() and (xs > 30).any() and not ((xs > -30) & (xs < 30)).any()


def test_a_height_floor_over_the_flying_height_is_refused(pit_tif, tmp_path, capsys):
    """--agl-floor 50 at the 30.7 m that 1 cm needs lifted every photo: 1.6 cm, not 1."""
    out = tmp_path / "out"
    rc = main(["mission", str(pit_tif), "--gsd", "0.01", "--agl-floor", "50", "--out", str(out),
               "--no-compare"])
    err = capsys.readouterr().err
    assert rc == 2 and "height floor above ground (50 m) is over the 30.7 m" in err, err
    assert not out.exists()


def test_a_lines_last_photo_keeps_the_lines_heading():
    """The last photo of each grid line pointed at the next line, turning its footprint
    across the line (side overlap 80 -> 73 %)."""
    from aras.missions.energy import EnergyModel
    from aras.missions.model import FlightLine
    from aras.missions.sorties import _waypoint_headings
    from aras.missions.tour import TourProblem

    east = FlightLine(np.array([[0.0, 0, 30], [5, 0, 30], [10, 0, 30]]), "grid", 3.0)
    west = FlightLine(np.array([[10.0, 8, 30], [5, 8, 30], [0, 8, 30]]), "grid", 3.0)
    problem = TourProblem([east, west], np.zeros(3), 10.0, EnergyModel(), 10.0)
    headings = _waypoint_headings(problem, np.arange(6))
    assert np.allclose(headings, [90, 90, 90, 270, 270, 270])


def test_dji_flies_through_the_photos_as_the_battery_plan_assumes(wpml_mission):
    """Every placemark stopped the drone (toPointAndStop...), while the battery split costs
    only changes of velocity: re-costed with the stops, a sortie needed 246 kJ of 157."""
    out, _ = wpml_mission
    doc = json.loads((out / "sortie_01.plan").read_text())
    items = [i for i in doc["mission"]["items"] if i.get("command") == 16]
    assert len(items) > 10  # headings are checked in the KMZ, which carries them per point
    with zipfile.ZipFile(out / "sortie_01.kmz") as z:
        wpml = z.read("wpmz/waylines.wpml").decode()
    assert "toPointAndStop" not in wpml and "toPointAndPassWithContinuityCurvature" in wpml


@pytest.mark.parametrize(("text", "said"), [
    ("[1, 2]", "a GeoJSON object is needed, not a list"),
    (json.dumps({"type": "Polygon", "coordinates": [[[0, 0], [1, 1]]]}),
     "the area polygon cannot be built"),
    (json.dumps({"type": "Polygon", "coordinates": [[[0, 0], [1, 0], [1, 1], [0, 0]]],
                 "crs": {"type": "name", "properties": {"name": "EPSG:not-a-crs"}}}),
     "names no known CRS")])
def test_a_malformed_area_is_one_error_naming_the_file(pit_tif, tmp_path, text, said):
    area = tmp_path / "area.geojson"
    area.write_text(text)
    with pytest.raises(InputError, match=said) as err:
        read_area(area, read_dem(pit_tif))
    assert "area.geojson" in str(err.value)


def test_the_dagster_stages_refuse_what_the_cli_refuses(pit_tif, tmp_path):
    """A stage override of 25 m/s wind planned a tour and wrote a sortie for a drone rated 8."""
    from aras.missions.camera import PlanningError

    work = tmp_path / "work"
    work.mkdir()
    stage_waypoints(pit_tif, None, work, MissionSettings(gsd=0.01, compare=False))
    with pytest.raises(PlanningError, match="rated wind"):
        stage_tour(pit_tif, None, work, wind_e=25.0)
    stage_tour(pit_tif, None, work)
    with pytest.raises(PlanningError, match="rated wind"):
        stage_sorties(pit_tif, None, work, wind_e=25.0)
