"""An operations review's defects (issue 6): a DuckDB session holding the warehouse's
aras.duckdb, symlinked and broken inputs, backfills beside the daemon's runs, a run left
NOT_STARTED, surveys whose folder went, a joint_sets-only run, Ctrl-C in a backfill, a
missing survey root. Each test failed on the code before."""

from __future__ import annotations

import contextlib
import logging
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from dagster import DagsterInstance
from ops_support import make_defs, make_resources, write_wall

from aras.cli import main
from aras.exports import duckdb_views
from pipelines.definitions import QUIET_CONSOLE
from pipelines.jobs import run_tags, survey_job_code
from pipelines.schedules import failed_as_is
from pipelines.sensors import survey_state
from resources.survey import SurveyRoot, input_files

WALL = "wall"  # one smooth wall of 4,000 points: survey_job runs it in seconds


def _instance(tmp_path: Path) -> DagsterInstance:
    (tmp_path / "home").mkdir()
    return DagsterInstance.local_temp(str(tmp_path / "home"))  # SQLite, as deployed


@contextlib.contextmanager
def _held_open(db: Path):
    """A DuckDB session in another process holding `db` open (read-write), as a user's."""
    code = ("import duckdb, sys; c = duckdb.connect(sys.argv[1]); print('open', flush=True); "
            "sys.stdin.read()")
    proc = subprocess.Popen([sys.executable, "-c", code, str(db)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "open"
        yield proc
    finally:
        proc.kill()
        proc.wait()


def _warnings(instance: DagsterInstance, run_id: str) -> list[str]:
    return [e.user_message for e in instance.all_logs(run_id)
            if e.level == logging.WARNING and e.user_message]


# 1. a DuckDB session holding aras.duckdb


def test_a_duckdb_session_on_the_warehouse_fails_no_run(tmp_path, monkeypatch, capsys):
    """The views' rebuild in joint_sets raised on the lock after the survey's characterisation
    had been removed: the run failed with a `Failure`, which the nightly never retries, and
    the survey had neither its new tables nor its old characterisation. The lock now is a
    warning naming the file; the tables are written; the views are made later."""
    root, wh = tmp_path / "surveys", tmp_path / "wh"
    write_wall(root / WALL)
    resources = make_resources(root, wh)
    defs = make_defs(resources)
    instance = _instance(tmp_path)
    instance.add_dynamic_partitions("survey", [WALL])
    warehouse = resources["warehouse"]
    warehouse.write("persistence", WALL, pd.DataFrame({"joint_id": [0], "area_m2": [2.5]}))
    db = wh / "aras.duckdb"
    duckdb_views(db, wh)  # a characterised survey, its views made
    code = survey_job_code(defs.get_repository_def(), resources["survey_root"],
                           resources["extraction"], resources["model_store"])
    fp = survey_state(resources["survey_root"], WALL, quiet_s=0).fingerprint
    with _held_open(db):
        run = defs.resolve_job_def("survey_job").execute_in_process(
            partition_key=WALL, instance=instance, raise_on_error=False,
            tags=run_tags("nightly", code, fp), run_config=QUIET_CONSOLE)
        assert run.success
        assert warehouse.missing(WALL, ("sets", "joints", "spacing")) == []
        assert warehouse.missing(WALL, ("persistence",)) == ["persistence"]  # of the old joints
        said = [w for w in _warnings(instance, run.run_id) if str(db) in w]
        assert said and "held open by another program" in said[0] and "aras survey views" in said[0]
        assert not failed_as_is(instance, "survey_job", WALL, code, fp, None)

        char = defs.resolve_job_def("characterisation_job").execute_in_process(
            partition_key=WALL, instance=instance, raise_on_error=False,
            run_config=QUIET_CONSOLE)
        assert char.success  # survey_exports: the views are not its tables
        assert warehouse.missing(WALL, ("persistence", "blocks", "isrm_survey")) == []
        assert any(str(db) in w for w in _warnings(instance, char.run_id))

        monkeypatch.setenv("ARAS_WAREHOUSE", str(wh))
        assert main(["survey", "views"]) == 2  # still held: said, with the cause
        assert "held open by another program" in capsys.readouterr().err
    assert main(["survey", "views"]) == 0
    assert "views rebuilt" in capsys.readouterr().out
    import duckdb

    with duckdb.connect(str(db), read_only=True) as con:
        assert con.execute("select count(*) from sets").fetchone()[0] == len(
            warehouse.read("sets", WALL))
        assert con.execute("select count(*) from persistence").fetchone()[0] > 0


def test_forgetting_a_characterisation_under_a_lock_warns_and_removes_it(tmp_path):
    """The same at the warehouse: nothing raised, the tables gone, one warning naming the file."""
    from resources.survey import Warehouse

    wh = Warehouse(root=str(tmp_path / "wh"))
    wh.write("persistence", "a", pd.DataFrame({"joint_id": [0], "area_m2": [2.5]}))
    duckdb_views(tmp_path / "wh" / "aras.duckdb", wh.root)
    said: list[str] = []
    with _held_open(tmp_path / "wh" / "aras.duckdb"):
        assert wh.forget_characterisation("a", said.append) == ["persistence"]
    assert len(said) == 1 and str(tmp_path / "wh" / "aras.duckdb") in said[0]
    assert wh.missing("a", ("persistence",)) == ["persistence"]


def test_a_file_that_is_no_database_is_still_refused(tmp_path):
    """Only a lock passes as a warning: a file that is not DuckDB's is named, as before."""
    from aras.errors import InputError
    from aras.exports import DatabaseLocked
    from resources.survey import Warehouse

    wh = Warehouse(root=str(tmp_path / "wh"))
    wh.write("sets", "a", pd.DataFrame({"set_id": [0]}))
    (tmp_path / "wh" / "aras.duckdb").write_bytes(b"not a database" * 100)
    with pytest.raises(InputError, match="cannot be opened") as caught:
        wh.rebuild_views(pytest.fail)
    assert not isinstance(caught.value, DatabaseLocked)


# 2. links in a survey folder


def _photo_survey(root: Path, share: Path) -> SurveyRoot:
    """A photo survey whose images/ is a link to a folder on a share."""
    share.mkdir(parents=True)
    (share / "IMG_0001.JPG").write_bytes(b"\xff\xd8 a photo")
    (root / "p1").mkdir(parents=True)
    (root / "p1" / "images").symlink_to(share, target_is_directory=True)
    return SurveyRoot(root=str(root))


def test_a_linked_images_folder_is_read_through_the_link(tmp_path):
    """os.walk without followlinks saw no file behind the link: a fingerprint of nothing,
    "quiet for 1798141293 s", and a new photo on the share never triggered a run."""
    survey_root = _photo_survey(tmp_path / "surveys", tmp_path / "share")
    (tmp_path / "share" / "loop").symlink_to(tmp_path / "share", target_is_directory=True)
    before = survey_state(survey_root, "p1", quiet_s=0)
    assert before.ready and before.newest_input_change > 0
    assert [p.name for p in input_files(survey_root.survey_dir("p1"))] == ["IMG_0001.JPG"]
    (tmp_path / "share" / "IMG_0002.JPG").write_bytes(b"\xff\xd8 another")
    after = survey_state(survey_root, "p1", quiet_s=300)
    assert after.fingerprint != before.fingerprint and not after.ready  # being copied now


def test_a_survey_with_no_input_file_is_never_quiet(tmp_path):
    (tmp_path / "s" / "p1" / "images").mkdir(parents=True)
    state = survey_state(SurveyRoot(root=str(tmp_path / "s")), "p1", quiet_s=0)
    assert not state.ready and "holds no input file" in state.reason


def test_a_broken_link_is_named_and_the_survey_waits(tmp_path, small_scene_dir):
    """A link to a share not mounted read "being written (notes.txt went while it was read)"
    on every tick, and the run's fingerprint failed with a traceback."""
    import shutil

    from aras.errors import InputError
    from resources.survey import survey_fingerprint

    (tmp_path / "s" / "s1").mkdir(parents=True)
    shutil.copy(small_scene_dir / "cloud.laz", tmp_path / "s" / "s1" / "cloud.laz")
    (tmp_path / "s" / "s1" / "notes.txt").symlink_to("/mnt/nas-not-mounted/notes.txt")
    survey_root = SurveyRoot(root=str(tmp_path / "s"))
    state = survey_state(survey_root, "s1", quiet_s=0)
    assert not state.ready
    assert "notes.txt: is a broken link (to /mnt/nas-not-mounted/notes.txt" in state.reason
    with pytest.raises(InputError, match="broken link"):
        survey_fingerprint(survey_root, "s1")
    images = _photo_survey(tmp_path / "p", tmp_path / "share")
    shutil.rmtree(tmp_path / "share")  # the share's folder gone: images/ itself is broken
    assert "images: is a broken link" in survey_state(images, "p1", quiet_s=0).reason


# 3. a backfill beside the daemon's runs and another terminal's


def _run_under_way(instance: DagsterInstance, survey: str, job_name: str = "survey_job",
                   **tags: str) -> str:
    """A run recorded as started, as the daemon's or another process's is while it runs."""
    from dagster import DagsterRun, DagsterRunStatus
    from dagster._core.events import DagsterEvent, DagsterEventType

    run = instance.add_run(DagsterRun(job_name=job_name, status=DagsterRunStatus.NOT_STARTED,
                                      tags={"dagster/partition": survey, **tags}))
    instance.report_dagster_event(DagsterEvent(
        event_type_value=DagsterEventType.RUN_START.value, job_name=job_name), run.run_id)
    return run.run_id


def _ended_process() -> str:
    """The PROCESS_TAG of a process of this machine that has ended."""
    import socket

    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return f"{socket.gethostname()}:{proc.pid}"


@contextlib.contextmanager
def _live_process():
    """The PROCESS_TAG of a live process of this machine: another terminal's backfill."""
    import socket

    proc = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"],
                            stdin=subprocess.PIPE)
    try:
        yield f"{socket.gethostname()}:{proc.pid}"
    finally:
        proc.kill()
        proc.wait()


def test_a_backfill_skips_a_survey_the_daemon_is_running(tmp_path, monkeypatch, capsys):
    """`aras survey backfill s1` ran s1 while the daemon's run of it was under way, against
    dagster.yaml's one run per partition; the sensor and the schedules wait for it."""
    from dagster import RunsFilter

    root = tmp_path / "surveys"
    write_wall(root / "s1")
    (tmp_path / "home").mkdir()
    monkeypatch.setenv("DAGSTER_HOME", str(tmp_path / "home"))
    monkeypatch.setenv("ARAS_SURVEY_ROOT", str(root))
    monkeypatch.setenv("ARAS_WAREHOUSE", str(tmp_path / "wh"))
    with DagsterInstance.get() as instance:
        instance.add_dynamic_partitions("survey", ["s1"])
        _run_under_way(instance, "s1")  # the daemon's: no backfill's tags
    assert main(["survey", "backfill", "s1"]) == 0
    out = capsys.readouterr().out
    assert "s1: skipped, a run of it is under way" in out
    assert "0 of 1 surveys processed; skipped, a run under way: s1" in out
    with DagsterInstance.get() as instance:
        assert len(instance.get_runs(RunsFilter(tags={"dagster/partition": "s1"}))) == 1
    assert not (tmp_path / "wh" / "sets").exists()


def test_a_backfill_cancels_only_the_runs_of_a_process_that_ended(tmp_path):
    """The continued backfill canceled every live run of its name: a second terminal's same
    command canceled the first's. Only a run whose process has ended is canceled now, and
    the survey of a live one is skipped."""
    from dagster import DagsterRunStatus

    from aras.commands.survey import BACKFILL_TAG, run_backfill
    from pipelines.sensors import PROCESS_TAG

    instance = _instance(tmp_path)
    job = make_defs(make_resources(tmp_path / "s", tmp_path / "wh")).resolve_job_def("survey_job")
    said: list[str] = []
    with _live_process() as alive:
        live = _run_under_way(instance, "s1", **{BACKFILL_TAG: "h", PROCESS_TAG: alive})
        dead = _run_under_way(instance, "s2", **{BACKFILL_TAG: "h", PROCESS_TAG: _ended_process()})
        assert run_backfill(instance, job, ["s1"], "h", echo=said.append) == {"s1": "busy"}
        assert instance.get_run_by_id(live).status == DagsterRunStatus.STARTED
    assert instance.get_run_by_id(dead).status == DagsterRunStatus.CANCELED
    assert said == ["[1/1] s1: skipped, a run of it is under way (the daemon's, the UI's or "
                    "another backfill's); run the same command after it"]


def test_a_run_tagged_with_this_very_process_is_an_ended_ones(tmp_path):
    """A run whose tag names this process's host and pid is an ended process's whose pid came
    back (a container's entrypoint is pid 1 again after a restart): it was taken as alive, and
    held its survey for ARAS_STALE_RUN_S."""
    from dagster import DagsterRunStatus

    from aras.commands.survey import BACKFILL_TAG, cancel_dead_runs
    from pipelines.sensors import PROCESS_TAG, surveys_in_flight, this_process

    instance = _instance(tmp_path)
    run = _run_under_way(instance, "s1", **{BACKFILL_TAG: "h", PROCESS_TAG: this_process()})
    assert surveys_in_flight(instance) == set()
    cancel_dead_runs(instance, "h")
    assert instance.get_run_by_id(run).status == DagsterRunStatus.CANCELED


# 4. a run that never started


def test_a_run_left_not_started_holds_its_survey_only_for_a_while(tmp_path):
    """A run left NOT_STARTED (a backfill killed at its start) has no start time, and the
    12 h rule never let its survey go; it counts from its creation now. A run waiting in
    the daemon's queue is no dead run, however long the queue."""
    import time
    from datetime import UTC, datetime, timedelta
    from types import SimpleNamespace

    from dagster import DagsterRun, DagsterRunStatus

    from pipelines.sensors import run_is_dead, surveys_in_flight

    instance = _instance(tmp_path)
    instance.add_run(DagsterRun(job_name="survey_job", status=DagsterRunStatus.NOT_STARTED,
                                tags={"dagster/partition": "s1"}))
    assert surveys_in_flight(instance) == {"s1"}
    assert surveys_in_flight(instance, now=time.time() + 13 * 3600) == set()
    queued = SimpleNamespace(  # a RunRecord as far as it is read (a real QUEUED run needs
        # a code location's origin)
        dagster_run=SimpleNamespace(status=DagsterRunStatus.QUEUED, tags={}), start_time=None,
        create_timestamp=datetime.now(UTC) - timedelta(days=2))
    assert not run_is_dead(queued)


# 5. surveys whose folder is gone


def _processed_tables(warehouse, survey: str, site: str, dip: float) -> None:
    """A survey's sets and spacing as its run writes them, with the site it was processed
    under (`SITE_KEY`)."""
    from aras.orientation import normal_from_dip
    from assets.survey.tables import RUN_KEY, SITE_KEY

    n = normal_from_dip([dip], [210.0])
    sets = pd.DataFrame({"set_id": [0], "dip_deg": [dip], "dip_direction_deg": [210.0],
                         "normal_x": n[:, 0], "normal_y": n[:, 1], "normal_z": n[:, 2]})
    spacing = pd.DataFrame({"set_id": [0], "kind": ["FP"], "mean_m": [1.2]})
    meta = {RUN_KEY: f"run-{survey}", SITE_KEY: site}
    warehouse.write("sets", survey, sets, meta)
    warehouse.write("spacing", survey, spacing, meta)


def test_a_survey_whose_folder_went_keeps_its_site_and_is_named(tmp_path):
    """Archived out of the survey root, a survey of site.txt 'north' was compared under
    'default' (its site told again from a folder that is gone); renamed, the old id stayed in
    its site's comparison without a word."""
    import shutil

    from dagster import materialize

    from assets.survey.compare import survey_comparison

    root = tmp_path / "surveys"
    resources = make_resources(root, tmp_path / "wh")
    for survey, dip in (("f-2026-01-05", 60.0), ("f-2026-02-09", 62.0)):
        write_wall(root / survey)
        (root / survey / "site.txt").write_text("north\n")
        _processed_tables(resources["warehouse"], survey, "north", dip)
    instance = _instance(tmp_path)
    instance.add_dynamic_partitions("survey", ["f-2026-01-05", "f-2026-02-09"])
    instance.add_dynamic_partitions("survey_site", ["north", "default"])
    shutil.move(root / "f-2026-01-05", tmp_path / "archive")

    def compare(site: str):
        result = materialize([survey_comparison], partition_key=site, instance=instance,
                             resources={k: resources[k] for k in ("survey_root", "warehouse")})
        meta = result.get_asset_materialization_events()[0].materialization.metadata
        return meta["surveys"].value, _warnings(instance, result.run_id)

    surveys, warned = compare("north")
    assert surveys == ["f-2026-01-05", "f-2026-02-09"]
    assert any("survey f-2026-01-05 has no folder in the survey root" in w
               and "aras survey retire f-2026-01-05" in w for w in warned), warned
    assert compare("default")[0] == []


def test_the_sensor_names_registered_surveys_whose_folder_went(tmp_path):
    from dagster import SkipReason

    from pipelines.sensors import scan

    root = tmp_path / "surveys"
    (root / "kept").mkdir(parents=True)
    result = scan(SurveyRoot(root=str(root)), {}, {"kept", "pit__2026-01-05"}, set())
    assert isinstance(result, SkipReason)
    assert ("1 registered survey without a folder in the survey root "
            f"{root} (not looked at): pit__2026-01-05") in result.skip_message


def test_a_survey_s_tables_record_the_site_it_was_processed_under(processed):
    from ops_support import A

    from aras.warehouse import partition_metadata
    from assets.survey.tables import SITE_KEY

    for table in ("sets", "joints", "spacing"):
        assert partition_metadata(processed.warehouse, table, A)[SITE_KEY] == "siteX"


# 6. joint_sets materialised alone


def test_joint_sets_made_alone_leaves_the_survey_incomplete_for_the_nightly():
    """A UI run of joint_sets alone made new sets while the warehouse's sets, joints and
    spacing stayed those of the joints before, and the nightly compared every asset with
    survey_cloud only: up to date, for good."""
    import time

    from dagster import AssetKey, AssetMaterialization

    from pipelines.schedules import reprocess_reasons

    order = ["survey_cloud", "joint_planes", "joint_sets", "sets", "joints", "spacing"]
    code = {AssetKey(k): None for k in order}
    with DagsterInstance.ephemeral() as instance:
        for key in [*order, "joint_sets"]:  # a complete run, then joint_sets alone
            instance.report_runless_asset_event(AssetMaterialization(asset_key=key, partition="s1"))
            time.sleep(0.01)
        assert reprocess_reasons(instance, "s1", "fp", code, None, 0.0) == [
            "incomplete: joints, sets, spacing"]  # not its upstream, which it is newer than
        for key in ("sets", "joints", "spacing"):  # the tables made again: complete
            instance.report_runless_asset_event(AssetMaterialization(asset_key=key, partition="s1"))
        assert reprocess_reasons(instance, "s1", "fp", code, None, 0.0) == []


@pytest.mark.parametrize("made, characterised, compared", [
    ({"joints"}, False, False), ({"joint_sets"}, True, False), ({"sets"}, False, True),
    ({"joint_sets", "joints", "sets", "spacing"}, True, True)])
def test_which_asset_graph_runs_the_sensors_follow(made, characterised, compared):
    """The README said a run that materialised `joints` triggers both sensors: it triggers
    neither; the characterisation follows `joint_sets`, the comparison `sets` or `spacing`."""
    from types import SimpleNamespace

    from dagster import AssetKey, DagsterRun

    from pipelines.sensors import CHARACTERISATION, CHARACTERISED_FROM, COMPARED, survey_of_run

    run = DagsterRun(job_name="__ASSET_JOB", tags={"dagster/partition": "s1"},
                     asset_selection=frozenset(AssetKey(k) for k in made))
    context = SimpleNamespace(dagster_run=run)
    assert (survey_of_run(context, CHARACTERISED_FROM, CHARACTERISATION) == "s1") is characterised
    assert (survey_of_run(context, COMPARED) == "s1") is compared


# 7, 8. Ctrl-C in a backfill


def _backfill_env(tmp_path: Path, monkeypatch) -> None:
    write_wall(tmp_path / "surveys" / "s1")
    (tmp_path / "home").mkdir()
    monkeypatch.setenv("DAGSTER_HOME", str(tmp_path / "home"))
    monkeypatch.setenv("ARAS_SURVEY_ROOT", str(tmp_path / "surveys"))
    monkeypatch.setenv("ARAS_WAREHOUSE", str(tmp_path / "wh"))


@pytest.mark.parametrize("stop_in, said", [
    ("sets", "survey s1's warehouse tables may mix this run's with those of the run before"),
    ("survey_cloud", "survey s1 stopped before its warehouse tables were touched")])
def test_ctrl_c_in_a_backfill_says_what_it_left(tmp_path, monkeypatch, capsys, stop_in, said):
    """Ctrl-C while a survey's tables were swapped in, one after another, left joints of
    this run beside sets of the run before, and the last line said "no partial output was
    kept". Ctrl-C inside a step is caught by the backfill (Dagster makes it a failed step):
    it stops, exit 130, and says which survey's tables are mixed until it is continued."""
    import assets.survey.ingest
    from resources.survey import Warehouse

    _backfill_env(tmp_path, monkeypatch)
    write = Warehouse.write

    def ctrl_c_at_sets(self, table, survey, df, metadata=None):  # noqa: ANN001
        if table == "sets":
            raise KeyboardInterrupt
        return write(self, table, survey, df, metadata)

    def ctrl_c(*_args):  # noqa: ANN002
        raise KeyboardInterrupt

    if stop_in == "sets":
        monkeypatch.setattr(Warehouse, "write", ctrl_c_at_sets)
    else:
        monkeypatch.setattr(assets.survey.ingest, "survey_fingerprint", ctrl_c)
    assert main(["survey", "backfill", "s1"]) == 130
    captured = capsys.readouterr()
    assert "[1/1] s1: interrupted (run " in captured.out
    last = captured.err.strip().splitlines()[-1]
    assert last.startswith(f"aras: interrupted; {said}") and "no partial output" not in last
    assert (tmp_path / "wh" / "joints").is_dir() is (stop_in == "sets")


# 9. backfill --all with the survey root missing


def test_backfill_all_names_a_missing_survey_root(tmp_path, monkeypatch, capsys):
    """It said only "no survey to backfill": a disk not mounted taken for an empty root."""
    (tmp_path / "home").mkdir()
    monkeypatch.setenv("DAGSTER_HOME", str(tmp_path / "home"))
    monkeypatch.setenv("ARAS_SURVEY_ROOT", str(tmp_path / "not-mounted"))
    assert main(["survey", "backfill", "--all"]) == 2
    assert capsys.readouterr().err.strip() == (
        f"aras survey: error: the survey root {tmp_path / 'not-mounted'} is missing or not a "
        "folder (a disk not mounted, or ARAS_SURVEY_ROOT naming the wrong folder?)")
