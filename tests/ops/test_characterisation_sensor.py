"""A processed survey is characterised without anyone launching it: the sensor's request,
run, fills the survey's persistence, roughness, block and ISRM partitions; the nightly
schedule then leaves it alone until a characterisation asset's code version changes."""

from __future__ import annotations

from datetime import UTC, datetime

import pandas as pd
from dagster import (
    AssetKey,
    AssetMaterialization,
    DagsterEventType,
    DagsterRunStatus,
    RunsFilter,
    SkipReason,
    build_run_status_sensor_context,
    build_schedule_context,
)
from ops_support import BAD, A, B

from pipelines.schedules import job_code_versions, nightly_recharacterise, plan_reprocessing
from pipelines.sensors import characterisation_sensor
from resources.survey import SurveyRoot


def _schedule_context(processed):
    return build_schedule_context(
        instance=processed.instance, scheduled_execution_time=datetime(2026, 12, 13, 4, tzinfo=UTC),
        resources={name: processed.defs.resources[name]
                   for name in ("survey_root", "characterisation", "warehouse")},
        repository_def=processed.defs.get_repository_def())


def _planned(processed, code) -> dict[str, str]:
    reqs = plan_reprocessing(processed.instance, SurveyRoot(root=str(processed.root)), code,
                             None, "2026-12-13", requires=AssetKey("joint_sets"))
    return {r.partition_key: r.tags["aras/reasons"] for r in reqs}


def test_a_processed_survey_is_characterised_then_left_alone(processed):
    with _schedule_context(processed) as context:  # closed: it may hold an instance open
        code = job_code_versions(context, "characterisation_job")
    assert AssetKey("joint_persistence") in code
    assert _planned(processed, code) == {s: "not processed" for s in (A, B, BAD)}

    run = processed.instance.get_runs(filters=RunsFilter(
        tags={"dagster/partition": B}, statuses=[DagsterRunStatus.SUCCESS]), limit=1)[0]
    assert run.job_name == "survey_job"
    event = processed.instance.all_logs(run.run_id, of_type=DagsterEventType.RUN_SUCCESS)[0]
    with build_run_status_sensor_context(
            sensor_name="characterisation_sensor", dagster_event=event.dagster_event,
            dagster_instance=processed.instance, dagster_run=run) as context:
        request = characterisation_sensor(context)
    assert request.partition_key == B

    job = processed.defs.resolve_job_def("characterisation_job")
    assert job.execute_in_process(partition_key=request.partition_key,
                                  instance=processed.instance).success
    part = f"survey={B}"
    sets = pd.read_parquet(processed.warehouse / "sets" / part)
    summary = pd.read_parquet(processed.warehouse / "isrm_survey" / part)
    assert int(summary["n_sets"].iloc[0]) == len(sets) >= 2
    persistence = pd.read_parquet(processed.warehouse / "persistence" / part)
    assert len(persistence) > 0 and (persistence["area_m2"] > 0).all()
    import pyarrow.parquet as pq  # the settings and the source, as `aras characterise` writes

    meta = pq.read_schema(next((processed.warehouse / "persistence" / part).glob("*.parquet"))
                          ).metadata
    assert b"coplanar_gap_m" in meta[b"aras.characterise"] and meta[b"aras.source"].endswith(b".laz")
    assert (processed.warehouse / "files" / part / "report.html").exists()

    assert _planned(processed, code) == {A: "not processed", BAD: "not processed"}
    bumped = {**code, AssetKey("joint_persistence"): "99"}
    assert _planned(processed, bumped)[B] == "code: joint_persistence"
    with _schedule_context(processed) as context:
        requests = nightly_recharacterise(context)
    assert not isinstance(requests, SkipReason)
    assert sorted(r.partition_key for r in requests) == sorted([A, BAD])

    # an input materialised again after B's characterisation (whose follow-up run then
    # failed): the characterisation is stale, and the plan says so. A runless report (as the
    # UI's "Report materialization" makes; it has no tags) stands in for the re-run, on an
    # asset of its own so the shared instance's joint graph stays as the other tests expect
    processed.instance.report_runless_asset_event(
        AssetMaterialization(asset_key="stale_probe", partition=B))
    reqs = plan_reprocessing(processed.instance, SurveyRoot(root=str(processed.root)), code,
                             None, "2026-12-14", requires=AssetKey("stale_probe"))
    assert [r.partition_key for r in reqs] == [B]
    assert reqs[0].tags["aras/reasons"].startswith("upstream: ")
    assert "joint_persistence" in reqs[0].tags["aras/reasons"]


def test_a_run_without_a_survey_partition_requests_nothing(processed):
    run = processed.instance.get_runs(filters=RunsFilter(
        tags={"dagster/partition": A}, statuses=[DagsterRunStatus.SUCCESS]), limit=1)[0]
    event = processed.instance.all_logs(run.run_id, of_type=DagsterEventType.RUN_SUCCESS)[0]
    unpartitioned = run.with_tags({k: v for k, v in run.tags.items() if k != "dagster/partition"})
    with build_run_status_sensor_context(
            sensor_name="characterisation_sensor", dagster_event=event.dagster_event,
            dagster_instance=processed.instance, dagster_run=unpartitioned) as context:
        assert isinstance(characterisation_sensor(context), SkipReason)


def test_new_joints_take_the_old_characterisation_with_them(processed):
    """A re-processed survey whose characterisation then failed kept the persistence,
    roughness and report of its old joints beside the new joints table, under joint ids that
    no longer name the same planes."""
    part = f"survey={B}"
    job = processed.defs.resolve_job_def("characterisation_job")
    assert job.execute_in_process(partition_key=B, instance=processed.instance).success
    assert (processed.warehouse / "persistence" / part).is_dir()
    assert (processed.warehouse / "files" / part / "report.html").exists()

    survey_job = processed.defs.resolve_job_def("survey_job")
    assert survey_job.execute_in_process(partition_key=B, instance=processed.instance,
                                         asset_selection=[AssetKey("joint_sets"),
                                                          AssetKey("joints")]).success
    assert (processed.warehouse / "joints" / part).is_dir()
    for table in ("persistence", "persistence_sets", "roughness", "blocks", "isrm_survey"):
        assert not (processed.warehouse / table / part).exists(), table
    files = processed.warehouse / "files" / part
    assert not (files / "report.html").exists() and not (files / "dips_planes.csv").exists()
    assert (files / "labelled.laz").exists()  # the extraction's own files stay
    assert job.execute_in_process(partition_key=B, instance=processed.instance).success
    assert (processed.warehouse / "persistence" / part).is_dir()  # made again for these joints


def test_one_run_of_the_tables_and_the_characterisation_keeps_both(processed):
    """The UI's "Materialize all" ran `joints` after `joint_persistence` in one run, and the
    joints' clean-up removed the persistence and roughness that run had just written."""
    from dagster import materialize

    from pipelines.definitions import characterisation_assets, survey_assets

    result = materialize([*survey_assets, *characterisation_assets], partition_key=B,
                         instance=processed.instance,
                         resources=dict(processed.defs.resources))
    assert result.success
    part = f"survey={B}"
    for table in ("joints", "sets", "persistence", "roughness", "blocks", "isrm_survey"):
        assert (processed.warehouse / table / part).is_dir(), table
    assert (processed.warehouse / "files" / part / "report.html").exists()
