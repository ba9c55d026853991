"""An interrupted two-survey backfill, continued: every partition complete, nothing run twice."""

from __future__ import annotations

import pandas as pd
from dagster import DagsterRunStatus, RunsFilter
from ops_support import BAD, A, B

from aras.commands.survey import BACKFILL_TAG, PARTITION_TAG

TABLES = ("sets", "joints", "spacing")


def _runs(processed, survey: str) -> list:
    return processed.instance.get_runs(filters=RunsFilter(
        tags={BACKFILL_TAG: "historic", PARTITION_TAG: survey}))


def test_interrupted_backfill_continues_where_it_stopped(processed):
    assert processed.first_pass == {A: "ok", BAD: "ok", B: "failed"}
    assert processed.second_pass == {A: "done", BAD: "done", B: "ok"}
    # not re-run by the second pass (the third, after A's cloud was uploaded again, runs it)
    assert _runs(processed, A)[-1].status == DagsterRunStatus.SUCCESS
    assert sorted(r.status.value for r in _runs(processed, B)) == ["FAILURE", "SUCCESS"]


def test_a_survey_whose_inputs_changed_runs_again_in_the_same_backfill(processed):
    """"Done" went by survey id alone: a re-uploaded cloud was "already done" and the
    warehouse kept the old cloud's tables."""
    assert processed.third_pass == {A: "ok", BAD: "done", B: "done"}
    # put back as it was: the inputs of A's first run, but not of its latest
    assert processed.fourth_pass == {A: "ok", BAD: "done", B: "done"}
    assert [r.status for r in _runs(processed, A)] == [DagsterRunStatus.SUCCESS] * 3


def test_a_failed_survey_says_why_in_one_line(processed):
    """The backfill printed "failed" and nothing else; the cause was in the run's log."""
    failed = next(i for i, line in enumerate(processed.first_log) if f"{B}: failed" in line)
    cause = processed.first_log[failed + 1]
    assert cause.startswith("    cause: survey_cloud: ") and "cloud.laz" in cause, cause


def test_every_partition_complete_once(processed):
    for table in TABLES:
        folder = processed.warehouse / table
        parts = sorted(p.name for p in folder.iterdir())
        assert parts == sorted(f"survey={s}" for s in (A, B, BAD)), parts  # no staging leftovers
        for p in folder.iterdir():
            assert [f.name for f in p.iterdir()] == ["part-0.parquet"]
    for survey in (A, B):
        assert (processed.warehouse / "files" / f"survey={survey}" / "labelled.laz").exists()


def test_backfilled_partitions_of_one_cloud_are_identical(processed):
    """A and B hold the same cloud and were processed in separate runs of the backfill:
    identical tables (no state leaks from one partition's run into another's)."""
    for table in TABLES:
        a = pd.read_parquet(processed.warehouse / table / f"survey={A}")
        b = pd.read_parquet(processed.warehouse / table / f"survey={B}")
        assert len(a) > 0
        pd.testing.assert_frame_equal(a, b)


def test_command_line_runs_show_progress_not_every_step_event(capfd):
    """The demo printed 171 DEBUG lines (one per Dagster step event) around 4 progress lines."""
    from dagster import job, op

    from pipelines.definitions import QUIET_CONSOLE

    @op
    def stage(context):
        context.log.debug("step internals")
        context.log.info("features: 10 / 10")

    @job
    def tiny():
        stage()

    assert tiny.execute_in_process(run_config=QUIET_CONSOLE).success
    err = capfd.readouterr().err
    assert "features: 10 / 10" in err and "DEBUG" not in err, err
