"""Defects a read-only review of the mission planner reproduced (fifteenth session): each
test fails on the code before."""

from __future__ import annotations

import json

import pytest
from shapely.geometry import Point

from aras.errors import ArasError
from aras.missions import plan as plan_module
from aras.missions.dem import read_dem
from aras.missions.energy import EnergyModel
from aras.missions.model import Route
from aras.missions.plan import MissionSettings, plan_mission
from aras.missions.profiles import get_drone
from aras.missions.sorties import route_pieces


def test_the_users_own_files_in_out_are_never_removed(pit_tif, tmp_path):
    """`sortie_*` took every file of that name: the DEM `sortie_area_dem.tif` and the pilot's
    `sortie_checklist.txt` went with an earlier mission's plans."""
    out = tmp_path / "out"
    out.mkdir()
    dem = out / "sortie_area_dem.tif"
    dem.write_bytes(pit_tif.read_bytes())
    checklist = out / "sortie_checklist.txt"
    checklist.write_text("batteries charged\n")
    earlier = out / "sortie_97.plan"  # an earlier mission's 97th sortie: stale, goes
    earlier.write_text("{}")
    plan_mission(dem, out, MissionSettings(gsd=0.02, mode="benches", compare=False))
    assert dem.exists() and checklist.read_text() == "batteries charged\n"
    assert not earlier.exists()
    assert (out / "sortie_01.plan").exists()


def test_a_take_off_point_outside_the_area_is_flown_from(pit_tif, tmp_path):
    """A home outside the area was refused, so pilots were pushed to launch in the pit."""
    dem = read_dem(pit_tif)
    area = dem.valid_area().buffer(-60)
    area_file = tmp_path / "area.geojson"
    area_file.write_text(json.dumps({"type": "Polygon", "coordinates": [
        [list(c) for c in area.exterior.coords]], "crs": {
            "type": "name", "properties": {"name": "EPSG:32611"}}}))
    x0, y0, x1, y1 = dem.valid_area().bounds
    home = (x0 + 20.0, (y0 + y1) / 2)  # on the DEM, outside the area
    assert not area.contains(Point(*home))
    rep = plan_mission(pit_tif, tmp_path / "out", MissionSettings(
        gsd=0.02, mode="benches", compare=False, home=home), area_path=area_file)
    assert rep["home"][:2] == pytest.approx(list(home), abs=1e-6)
    off = (x0 - 500.0, y0 - 500.0)
    with pytest.raises(ArasError, match="off the DEM or on its nodata"):
        plan_mission(pit_tif, tmp_path / "off", MissionSettings(
            gsd=0.02, mode="benches", compare=False, home=off))
    assert not (tmp_path / "off").exists()


def test_the_ga_comparison_is_left_out_of_a_large_mission_and_said(pit_tif, tmp_path,
                                                                   monkeypatch):
    """The comparison's GA over 5,000 area waypoints needed 9.6 GB and ran out of memory
    after all the other work, writing nothing."""
    monkeypatch.setattr(plan_module, "GA_COMPARE_MAX_WAYPOINTS", 20)
    rep = plan_mission(pit_tif, tmp_path / "out", MissionSettings(
        gsd=0.03, mode="benches", compare=True, ga_iterations=5))
    assert "ga" not in rep["tours"] and "fast-tsp" in rep["tours"]
    assert "over the 20" in rep["tours_skipped"]["ga"]
    assert "ga | not run" in (tmp_path / "out" / "report.md").read_text()
    monkeypatch.setattr(plan_module, "GA_MAX_WAYPOINTS", 20)
    with pytest.raises(ArasError, match="use --solver fast-tsp"):
        plan_mission(pit_tif, tmp_path / "ga", MissionSettings(
            gsd=0.03, mode="benches", solver="ga", compare=False, ga_iterations=5))


def test_the_litchi_flights_are_costed_as_flown(mission, pit_tif):
    """A sortie over Litchi's 99 waypoints is several flights, each from home and back, and
    the report counted one battery per sortie without their transits."""
    out, rep = mission
    lit = rep["litchi"]
    csvs = sorted(out.glob("sortie_*_litchi*.csv"))
    assert lit["flights"] == len(csvs) > len(rep["sorties"])  # this mission needs parts
    dem = read_dem(pit_tif)
    drone = get_drone(rep["settings"]["drone"])
    model = EnergyModel.for_drone(drone)
    routes = [Route.from_dict(r) for r in json.loads((out / "routes.json").read_text())]
    flown = [model.route(p.xyz, p.speed) for r in routes for p in route_pieces(r, dem, 99)]
    # routes.json holds coordinates to the millimetre: the same flights to a few joules
    assert lit["energy_j"] == pytest.approx(sum(f["energy_j"] for f in flown), rel=1e-4)
    assert lit["time_s"] == pytest.approx(sum(f["time_s"] for f in flown), rel=1e-4)
    assert lit["energy_j"] > rep["total_energy_j"]  # the parts' own transits
    budget = (1 - rep["settings"]["reserve"]) * drone.battery_j
    assert lit["batteries_needed"] * budget >= lit["energy_j"]
    assert "as Litchi CSVs" in (out / "report.md").read_text()


def test_litchi_files_beyond_its_altitudes_are_not_written_and_said(pit_tif, tmp_path,
                                                                   monkeypatch):
    """A deep pit flown from its rim gave Litchi rows 207.8 m under take-off, beyond the
    -200 m it takes."""
    from aras.missions import exports

    monkeypatch.setattr(exports, "LITCHI_ALTITUDE_M", (-200.0, 5.0))  # as a pit this small
    rep = plan_mission(pit_tif, tmp_path / "out", MissionSettings(
        gsd=0.02, mode="benches", compare=False))
    assert not list((tmp_path / "out").glob("*_litchi*.csv"))
    (note,) = [n for n in rep["files"]["skipped"] if n.startswith("litchi")]
    assert "beyond Litchi's -200 to 5 m" in note and "litchi" not in rep
    assert rep["files"]["plan"]  # the other formats are still written


def test_the_report_says_every_photo_is_where_it_was_planned(mission):
    """A face photo lifted 14 to 20 m with its gimbal kept missed the face, and the report's
    check looked at nadir photos only."""
    out, rep = mission
    checks = rep["checks"]
    assert checks["photos_off_plan"] == 0 and checks["photo_position_max_error_m"] < 0.01
    assert "photos off their planned position: 0" in (out / "report.md").read_text()


def test_a_photo_moved_off_its_planned_position_is_counted():
    """The check above sees only photos where they were planned; one lifted 3 m (its gimbal
    kept) must read 3 m, and the others 0."""
    from types import SimpleNamespace

    import numpy as np

    from aras.missions.clearance import photo_offsets

    planned = np.array([[0.0, 0.0, 30.0], [5.0, 0.0, 30.0], [10.0, 0.0, 31.0]])
    flown = np.vstack([[-20.0, 0.0, 40.0], planned, [30.0, 0.0, 40.0]])  # transits about them
    flown[2, 2] += 3.0
    route = SimpleNamespace(xyz=flown, photo=np.array([False, True, True, True, False]))
    moved = photo_offsets([route], [SimpleNamespace(xyz=planned)])
    assert moved == pytest.approx([0.0, 3.0, 0.0])


def test_a_take_off_point_on_an_undeclared_zero_fill_is_refused_as_such(pit, tmp_path):
    """Home may now lie outside the area, where the area's 0-fill check did not look: the plan
    then failed blaming the battery ("a single waypoint is out of one battery's reach")."""
    import numpy as np
    import rasterio

    z = pit.z.astype(np.float32).copy()
    z[:, -15:] = 0.0  # the DEM's edge filled with 0; its nodata says -9999
    dem = tmp_path / "dem.tif"
    with rasterio.open(dem, "w", driver="GTiff", width=z.shape[1], height=z.shape[0], count=1,
                       dtype="float32", nodata=-9999.0,
                       crs=rasterio.crs.CRS.from_wkt(pit.crs.to_wkt()),
                       transform=pit.transform) as out:
        out.write(z[None])
        out.update_tags(ARAS_VERTICAL_DATUM="egm96")
    t = pit.transform
    home = (t.c + (z.shape[1] - 5) * t.a, t.f + z.shape[0] / 2 * t.e)
    area = read_dem(dem).valid_area().buffer(-80.0)  # well inside, clear of the fill
    area_file = tmp_path / "area.geojson"
    area_file.write_text(json.dumps({"type": "Polygon", "coordinates": [
        [list(c) for c in area.exterior.coords]], "crs": {
            "type": "name", "properties": {"name": "EPSG:32611"}}}))
    with pytest.raises(ArasError, match="exactly 0 .*an undeclared nodata fill"):
        plan_mission(dem, tmp_path / "out", MissionSettings(
            gsd=0.02, mode="benches", compare=False, home=home), area_path=area_file)
    assert not (tmp_path / "out").exists()


def test_litchi_flights_over_a_battery_are_a_skipped_format_not_a_failed_mission(
        pit_tif, tmp_path, monkeypatch):
    """Costing the Litchi parts refused the whole mission when one part needed more than a
    battery's allowance, though the other formats fly each sortie whole."""
    from aras.missions.model import Route as RouteType

    real = plan_module.route_pieces

    def heavy(route: RouteType, dem, max_air: int) -> list[RouteType]:
        pieces = real(route, dem, max_air)
        first = pieces[0]  # its speed made slow: the same flight costs many times the energy
        slow = RouteType(first.xyz, first.role, first.heading, first.pitch, first.speed / 20,
                         first.sortie, first.stats)
        return [slow, *pieces[1:]]

    monkeypatch.setattr(plan_module, "route_pieces", heavy)
    rep = plan_mission(pit_tif, tmp_path / "out", MissionSettings(
        gsd=0.02, mode="benches", compare=False))
    (note,) = [n for n in rep["files"]["skipped"] if n.startswith("litchi")]
    assert "of a battery, over the 80% allowed" in note
    assert not list((tmp_path / "out").glob("*_litchi*.csv")) and rep["files"]["plan"]
