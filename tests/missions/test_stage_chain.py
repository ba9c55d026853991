"""A review's stage-chain defects: a mission stage re-run alone (mission_waypoints with another
GSD, then only mission_exports or mission_sorties) wrote a report of the new lines over flight
files of the old ones, or failed with a bare IndexError; and the mission store had no
environment variable. Each failed on the code before."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import dagster as dg
import pytest

from aras.errors import InputError
from aras.missions.camera import PlanningError
from aras.missions.exports import MAV_CMD_IMAGE_START_CAPTURE
from aras.missions.plan import MissionSettings
from aras.missions.stages import (
    stage_dem,
    stage_exports,
    stage_sorties,
    stage_tour,
    stage_waypoints,
)
from resources.mission import DEFAULT_ROOT, MissionStore

REFUSED_TOUR = ("tour.json: the waypoints (mission_waypoints) stage was run again since the "
                "tour (mission_tour) stage; re-run mission_tour and the stages after it")


def _graph_site(pit_tif: Path, tmp_path: Path):
    """A site with the whole mission graph run on it (gsd 0.01, benches), as the reviewer."""
    from pipelines.mission import mission_assets

    root = tmp_path / "missions"
    (root / "pit").mkdir(parents=True)
    shutil.copy(pit_tif, root / "pit" / "dem.tif")
    instance = dg.DagsterInstance.ephemeral()
    instance.add_dynamic_partitions("site", ["pit"])
    store = {"mission_store": MissionStore(root=str(root))}

    def run(assets: list, config: dict | None = None):
        return dg.materialize(assets, partition_key="pit", instance=instance, resources=store,
                              run_config={"ops": config or {}}, raise_on_error=False)

    assert run(mission_assets, {"mission_tour": {"config": {"compare": False}}}).success
    return root / "pit" / "work", run


def _failure(result) -> str:
    assert not result.success
    failure = next(e for e in result.all_events if e.is_step_failure).step_failure_data
    assert failure.user_failure_data is not None, failure.error  # a Failure, not a traceback
    return failure.user_failure_data.description


def _flown(work: Path) -> tuple[dict, int, int]:
    """The report, its photo waypoints and the photos the sortie .plan files take."""
    out = work / "mission"
    report = json.loads((out / "report.json").read_text())
    photos = sum(item["command"] == MAV_CMD_IMAGE_START_CAPTURE
                 for plan in sorted(out.glob("sortie_*.plan"))
                 for item in json.loads(plan.read_text())["mission"]["items"])
    return report, report["lines"]["waypoints"], photos


def _rerun_in_order(run, work: Path, gsd: float, mode: str) -> None:
    from assets.mission.exports import mission_exports
    from assets.mission.sorties import mission_sorties
    from assets.mission.tour import mission_tour

    assert run([mission_tour], {"mission_tour": {"config": {"compare": False}}}).success
    assert run([mission_sorties]).success
    assert run([mission_exports]).success
    report, waypoints, photos = _flown(work)
    lines = json.loads((work / "lines.json").read_text())["lines"]
    assert waypoints == photos == sum(len(ln["xyz"]) for ln in lines)
    assert sum(s["photos"] for s in report["sorties"]) == waypoints
    assert (report["settings"]["gsd"], report["settings"]["mode"]) == (gsd, mode)
    assert report["imaging"]["gsd_m"] == pytest.approx(gsd)
    assert f"GSD {gsd * 100:.2f} cm/px" in (work / "mission" / "report.md").read_text()


def test_exports_after_the_waypoints_alone_are_refused_then_agree_run_in_order(pit_tif,
                                                                               tmp_path):
    """mission_waypoints at 2 cm (area), then only mission_exports: the run succeeded with a
    report of 20 grid lines at 2 cm over sortie files and settings of the old 1 cm benches."""
    from assets.mission.exports import mission_exports
    from assets.mission.waypoints import mission_waypoints

    work, run = _graph_site(pit_tif, tmp_path)
    before = {p.name: p.read_bytes() for p in (work / "mission").iterdir()}
    _, waypoints, photos = _flown(work)
    assert waypoints == photos
    assert run([mission_waypoints],
               {"mission_waypoints": {"config": {"gsd": 0.02, "mode": "area"}}}).success
    assert REFUSED_TOUR in _failure(run([mission_exports]))
    # the old mission is left as it was: its report and its flight files still agree
    assert {p.name: p.read_bytes() for p in (work / "mission").iterdir()} == before
    _rerun_in_order(run, work, 0.02, "area")


def test_sorties_after_the_waypoints_alone_are_refused_then_agree_run_in_order(pit_tif,
                                                                               tmp_path):
    """mission_waypoints at 3 cm, then only mission_sorties: `IndexError: index 165 is out of
    bounds for axis 0 with size 165` (the old tour's order over the new, fewer waypoints)."""
    from assets.mission.sorties import mission_sorties
    from assets.mission.waypoints import mission_waypoints

    work, run = _graph_site(pit_tif, tmp_path)
    assert run([mission_waypoints],
               {"mission_waypoints": {"config": {"gsd": 0.03, "mode": "benches"}}}).success
    routes = (work / "routes.json").read_bytes()
    assert REFUSED_TOUR in _failure(run([mission_sorties]))
    assert (work / "routes.json").read_bytes() == routes
    _rerun_in_order(run, work, 0.03, "benches")


@pytest.fixture()
def staged(pit_tif, tmp_path) -> tuple[Path, Path]:
    """Every stage run once, in order, on the library's stage functions."""
    work = tmp_path / "work"
    stage_dem(pit_tif, None, None, work)
    stage_waypoints(pit_tif, None, work, MissionSettings(gsd=0.02, mode="benches",
                                                         compare=False))
    stage_tour(pit_tif, None, work)
    stage_sorties(pit_tif, None, work)
    stage_exports(pit_tif, None, work)
    return pit_tif, work


def test_a_tour_re_run_alone_stops_the_exports_naming_the_sorties(staged):
    dem, work = staged
    stage_tour(dem, None, work, seed=3, solver="ga", ga_iterations=50)  # another tour
    with pytest.raises(InputError, match=r"routes\.json: the tour \(mission_tour\) stage was "
                                         r"run again since the sorties \(mission_sorties\) "
                                         "stage; re-run mission_sorties and "):
        stage_exports(dem, None, work)
    stage_sorties(dem, None, work)
    report = stage_exports(dem, None, work)["report"]
    assert report["solver"] == "ga" and set(report["tours"]) == {"ga"}


def test_a_stage_re_run_with_the_same_inputs_leaves_the_later_ones_valid(staged):
    """The record is of the file's content: the same lines again are the same lines."""
    dem, work = staged
    lines = (work / "lines.json").read_bytes()
    stage_waypoints(dem, None, work, MissionSettings(gsd=0.02, mode="benches", compare=False))
    assert (work / "lines.json").read_bytes() == lines
    stage_exports(dem, None, work)


def test_a_dem_stage_re_run_with_another_datum_stops_the_later_stages(pit, tmp_path):
    """The waypoints take the DEM stage's datum: lines of the old datum are stale after it."""
    import rasterio

    from aras.missions.synthetic_dem import write_pit

    dem = write_pit(pit, tmp_path / "dem.tif", vertical="ellipsoid")
    with rasterio.open(dem, "r+") as dst:  # a DEM that does not say its datum
        dst.update_tags(ARAS_VERTICAL_DATUM="")
    work = tmp_path / "work"
    stage_dem(dem, None, "ellipsoid", work)
    stage_waypoints(dem, None, work, MissionSettings(gsd=0.02, compare=False))
    stage_dem(dem, None, "egm96", work)
    with pytest.raises(InputError, match=r"lines\.json: the DEM \(mission_dem\) stage was run "
                                         r"again since the waypoints \(mission_waypoints\) stage; "
                                         "re-run mission_waypoints"):
        stage_tour(dem, None, work)
    stage_waypoints(dem, None, work, MissionSettings(gsd=0.02, compare=False))
    stage_tour(dem, None, work)
    assert json.loads((work / "tour.json").read_text())["settings"]["vertical_datum"] == "egm96"


def test_a_stage_file_that_does_not_say_what_it_was_made_from_is_refused(staged):
    dem, work = staged
    doc = json.loads((work / "tour.json").read_text())
    del doc["made_from"]  # as an ARAS before the record wrote it
    (work / "tour.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match=r"tour\.json: it does not say which earlier stages "
                                         r"it was made from .*re-run mission_tour"):
        stage_sorties(dem, None, work)


@pytest.mark.parametrize(("stage", "override", "owner"), [
    (stage_tour, {"gsd": 0.05}, "waypoints"),
    (stage_sorties, {"mode": "area"}, "waypoints"),
    (stage_sorties, {"wind_e": 3.0}, "tour"),
    (stage_exports, {"reserve": 0.3}, "sorties")])
def test_an_earlier_stages_setting_given_to_a_later_one_is_refused(staged, stage, override,
                                                                   owner):
    """A GSD given to the tour alone planned tours of 2 cm lines under a report of 5 cm; a
    wind given to the sorties costed a tour optimised for another."""
    dem, work = staged
    name = next(iter(override))
    with pytest.raises(PlanningError, match=f"{name} is a setting of the {owner} "
                                            f"\\(mission_{owner}\\) stage"):
        stage(dem, None, work, **override)


def test_the_report_takes_each_setting_from_the_stage_that_planned_with_it(staged):
    dem, work = staged
    stage_tour(dem, None, work, wind_e=2.0)
    stage_sorties(dem, None, work, reserve=0.3)
    report = stage_exports(dem, None, work, firmware="ardupilot")["report"]
    settings = report["settings"]
    lines = json.loads((work / "lines.json").read_text())["settings"]
    assert {k: settings[k] for k in ("gsd", "mode", "drone")} == \
        {k: lines[k] for k in ("gsd", "mode", "drone")}
    assert (settings["wind_e"], settings["reserve"], settings["firmware"]) == \
        (2.0, 0.3, "ardupilot")


def test_every_setting_belongs_to_one_stage():
    from dataclasses import fields

    from aras.missions.stages import _OWNER

    owned = [name for names in _OWNER.values() for name in names]
    assert sorted(owned) == sorted(f.name for f in fields(MissionSettings))


def test_the_mission_store_takes_its_root_from_the_environment(pit_tif, tmp_path,
                                                               monkeypatch):
    """Every other store has a variable (ARAS_SURVEY_ROOT, ARAS_WAREHOUSE, ARAS_MODEL_STORE);
    the mission store always took data/missions/ unless its config was edited."""
    from assets.mission.dem import mission_dem
    from pipelines.definitions import build_definitions
    from pipelines.mission import mission_resources

    monkeypatch.delenv("ARAS_MISSION_STORE", raising=False)
    assert MissionStore().site_dir("pit") == DEFAULT_ROOT / "pit"
    root = tmp_path / "env-missions"
    monkeypatch.setenv("ARAS_MISSION_STORE", str(root))
    assert MissionStore().dem("pit") == root / "pit" / "dem.tif"
    assert MissionStore(root=str(tmp_path / "set")).site_dir("a") == tmp_path / "set" / "a"
    # the code location's store, made when pipelines.mission was imported, reads it too
    defs = build_definitions()
    assert defs.resources["mission_store"].work("pit") == root / "pit" / "work"
    (root / "pit").mkdir(parents=True)
    shutil.copy(pit_tif, root / "pit" / "dem.tif")
    instance = dg.DagsterInstance.ephemeral()
    instance.add_dynamic_partitions("site", ["pit"])
    assert dg.materialize([mission_dem], partition_key="pit", instance=instance,
                          resources=mission_resources).success
    assert (root / "pit" / "work" / "dem.json").exists()
