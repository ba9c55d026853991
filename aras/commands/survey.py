"""`aras survey register|retire|views|backfill`: survey partitions, the warehouse's DuckDB
views and backfills from the command line.

They work on the Dagster instance of `$DAGSTER_HOME` (the repository root when unset, whose
`dagster.yaml` keeps SQLite under `data/`), and on the survey root and warehouse the code
location uses (`ARAS_SURVEY_ROOT`, `ARAS_WAREHOUSE`).

`aras survey backfill` runs `survey_job` (with its asset checks) in this process, one survey
partition after the other, each run tagged `aras/backfill=<name>`; then, as the code location's
sensors do after each run they see (a run of this process is not one of them), each survey's
`characterisation_job` and the comparison of each site it touched (`--survey-job-only` leaves
those out). Run the same command again to continue an interrupted backfill: partitions with a
successful run of that backfill, whose tables are still in the warehouse, are skipped, the
rest run whole. Each warehouse table partition is swapped in whole by rename, so
an interrupted partition keeps its earlier tables or gets new ones, never half a file, and the
continued run replaces them all; rows are never appended, so nothing is duplicated. A backfill
over many surveys through the run queue (two at a time, `dagster.yaml`) is the UI's
"Materialize" -> partitions -> "Launch backfill", which the daemon of `dagster dev` runs.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from collections.abc import Callable
from pathlib import Path

from aras.errors import InputError

HELP = "register survey partitions and backfill them (Dagster)"
BACKFILL_TAG = "aras/backfill"
PARTITION_TAG = "dagster/partition"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("survey", help=HELP, description=HELP + ".")
    cmds = p.add_subparsers(dest="survey_command", metavar="ACTION", required=True)
    r = cmds.add_parser("register", help="add a survey folder's partition to the Dagster instance",
                        description="Add ROOT/ID as survey partition ID (and its site's "
                                    "comparison partition). ROOT must be the configured survey root.")
    r.add_argument("folder", type=Path, help="the survey folder, ROOT/ID")
    r.set_defaults(func=run_register)
    t = cmds.add_parser("retire", help="drop a survey whose folder is gone: its partitions, "
                        "warehouse tables and stored step outputs (views and site comparison "
                        "made again)",
                        description="Remove survey ID from the Dagster instance and its tables "
                                    "and files from the warehouse, so site comparisons and "
                                    "reads across surveys no longer include it, and rebuild "
                                    "the warehouse's aras.duckdb views (where there is one): a "
                                    "table whose last survey goes stays a view of no rows with "
                                    "its documented columns. Its folder must be out of the "
                                    "survey root first (the sensor would add it again).")
    t.add_argument("ids", nargs="+", metavar="ID", help="survey ids")
    t.set_defaults(func=run_retire)
    v = cmds.add_parser("views", help="make the warehouse's aras.duckdb views again",
                        description="Make the DuckDB views of aras.duckdb at the warehouse root "
                                    "again, over every table the warehouse holds now (a run "
                                    "that found the file held open by another program left "
                                    "them as they were, and said so).")
    v.set_defaults(func=run_views)
    b = cmds.add_parser("backfill", help="run survey_job over surveys, continuing an interrupted run",
                        description="Run survey_job for each survey in turn, then each "
                                    "survey's characterisation_job and its site's comparison. "
                                    "The same command again continues: partitions already done, "
                                    "whose tables are in the warehouse, are skipped.")
    which = b.add_mutually_exclusive_group(required=True)
    which.add_argument("--all", action="store_true",
                       help="every survey folder in the survey root (registered as needed)")
    which.add_argument("ids", nargs="*", default=[], help="survey ids", metavar="ID")
    b.add_argument("--survey-job-only", action="store_true",
                   help="run survey_job only, not each survey's characterisation and its site's "
                        "comparison after it (which the sensors do for runs they see)")
    b.add_argument("--name", default="", help="backfill name (default: 'cli-all' with --all, else "
                                              "from the survey ids, so the same command continues "
                                              "the same backfill; a survey whose inputs changed "
                                              "runs again; a new name re-runs every survey)")
    b.set_defaults(func=run_backfill_command)


def _instance():  # noqa: ANN202 - a DagsterInstance, imported late to keep `aras --help` fast
    from pipelines.instance import local_instance

    return local_instance()


def _definitions():  # noqa: ANN202 - the code location's Definitions
    from pipelines.definitions import build_definitions

    return build_definitions()  # the survey root and warehouse of the environment now


def _survey_root():  # noqa: ANN202 - a SurveyRoot, as the code location builds it from the env
    from pipelines.definitions import build_resources

    return build_resources()["survey_root"]


def register_survey(instance, survey_root, survey: str) -> tuple[bool, str]:  # noqa: ANN001
    """Add the survey's partition and its site's; True when the survey was new."""
    from aras.compare import site_of
    from assets.survey.common import survey_partitions
    from assets.survey.compare import ensure_sites

    survey_root.cloud_path(survey)  # a clear error when the folder holds no cloud
    new = not instance.has_dynamic_partition(survey_partitions.name, survey)
    if new:
        instance.add_dynamic_partitions(survey_partitions.name, [survey])
    site = site_of(survey, survey_root.survey_dir(survey))
    ensure_sites(instance, [site])
    return new, site


def default_name(surveys: list[str]) -> str:
    return "cli-" + hashlib.sha256("\n".join(sorted(surveys)).encode()).hexdigest()[:10]


def run_backfill(instance, job, surveys: list[str], name: str,  # noqa: ANN001 - dagster types
                 tags_for: Callable[[str], dict[str, str]] | None = None,
                 echo: Callable[[str], None] = print,
                 run_config: dict | None = None,
                 missing: Callable[[str], list[str]] | None = None,
                 busy: Callable[[], set[str]] | None = None) -> dict[str, str]:
    """Run `job` for each survey not yet done in backfill `name`:
    {survey: done|ok|failed|busy}. A survey is done only while its tables are in the
    warehouse (`missing`, the job's tables that hold no partition for it): one retired and
    put back as it was kept its runs' records, and was skipped as done with no tables at all.
    A survey a run is making now (`busy`, by default `surveys_in_flight`: the daemon's, the
    UI's, another terminal's backfill) is skipped and said, as the sensor and the schedules
    skip it: the dagster.yaml promise of one run per partition at a time.

    A failed survey does not stop the others; Ctrl-C does (KeyboardInterrupt, after the
    interrupted run is recorded as failed). Runs of this backfill left under way by a process
    that has ended (`run_is_dead`) are marked canceled first, so the UI shows what happened;
    their partitions run again. A run alive in another process is never canceled.
    """
    from dagster import DagsterRunStatus, RunsFilter

    from pipelines.sensors import PROCESS_TAG, surveys_in_flight, this_process

    cancel_dead_runs(instance, name)
    busy = busy or (lambda: surveys_in_flight(instance))
    status: dict[str, str] = {}
    for k, survey in enumerate(surveys, 1):
        if survey in busy():  # asked again for each: the daemon may have started one since
            status[survey] = "busy"
            echo(f"[{k}/{len(surveys)}] {survey}: skipped, a run of it is under way (the "
                 "daemon's, the UI's or another backfill's); run the same command after it")
            continue
        tags = {BACKFILL_TAG: name, **(tags_for(survey) if tags_for else {})}
        # done: the survey's latest successful run is this backfill's, of these very inputs
        # (the tags carry their fingerprint): inputs changed, or put back as they were after
        # another run, run again
        latest = instance.get_runs(filters=RunsFilter(
            job_name=job.name, tags={PARTITION_TAG: survey}, statuses=[DagsterRunStatus.SUCCESS]),
            limit=1)
        if latest and all(latest[0].tags.get(k) == v for k, v in tags.items()):
            gone = missing(survey) if missing is not None else []
            if not gone:
                status[survey] = "done"
                echo(f"[{k}/{len(surveys)}] {survey}: already done in backfill {name}")
                continue
            echo(f"[{k}/{len(surveys)}] {survey}: done in backfill {name}, but its "
                 f"{', '.join(gone)} are not in the warehouse: run again")
        try:
            result = job.execute_in_process(partition_key=survey, instance=instance,
                                            tags={**tags, PROCESS_TAG: this_process()},
                                            raise_on_error=False, run_config=run_config)
        except BaseException as exc:  # Ctrl-C or SIGTERM (aras.cli.Stopped) out of the run
            if not isinstance(exc, Exception):
                exc.add_note(left_of(survey))
            raise
        if _interrupted(result):
            status[survey] = "interrupted"
            echo(f"[{k}/{len(surveys)}] {survey}: interrupted (run {result.run_id[:8]}); run the "
                 "same command to continue")
            stop = KeyboardInterrupt()
            stop.add_note(left_of(survey, result))
            raise stop
        status[survey] = "ok" if result.success else "failed"
        failed_checks = [f"{e.asset_key.to_user_string()}:{e.check_name}"
                         for e in result.get_asset_check_evaluations() if not e.passed]
        echo(f"[{k}/{len(surveys)}] {survey}: {status[survey]} (run {result.run_id[:8]})"
             + (f"; failed checks: {', '.join(failed_checks)}" if failed_checks else ""))
        if not result.success:
            echo(f"    cause: {failure_cause(result)}")
        echo("    stage times (s): " + stage_times(instance, result.run_id))
    return status


def cancel_dead_runs(instance, name: str) -> None:  # noqa: ANN001 - a DagsterInstance
    """Mark canceled the runs of backfill `name` left queued or running by a process that
    has ended (`pipelines.sensors.run_is_dead`): a killed backfill's, so the UI shows what
    happened. A second terminal's same backfill canceled the first's live runs."""
    from dagster import RunsFilter

    from pipelines.sensors import IN_FLIGHT, run_is_dead

    for record in instance.get_run_records(RunsFilter(tags={BACKFILL_TAG: name},
                                                      statuses=list(IN_FLIGHT))):
        if run_is_dead(record):
            instance.report_run_canceled(record.dagster_run,
                                         message=f"interrupted; backfill {name} continued")


def failure_cause(result) -> str:  # noqa: ANN001 - an ExecuteInProcessResult
    """The first failed step's error, one line (ARAS's errors name the file and the cause)."""
    for event in result.get_step_failure_events():
        error = event.step_failure_data.error
        while error is not None and error.cause is not None and error.cls_name in (
                "DagsterExecutionStepExecutionError", "DagsterUserCodeExecutionError"):
            error = error.cause
        if error is not None:
            line = error.message.strip().splitlines()[-1]
            head, _, rest = line.partition(": ")
            return f"{event.step_key}: {rest if head.endswith(error.cls_name) else line}"
    return "see the run in the Dagster UI"


def left_of(survey: str, result=None) -> str:  # noqa: ANN001 - an ExecuteInProcessResult
    """What an interrupted run left of the survey's warehouse partition, for the command's
    last line: each table is swapped in whole, but one after the other, so a re-run stopped
    between two left new joints beside old sets. `result`: the run, where it is known."""
    from pipelines.jobs import WAREHOUSE_WRITERS

    writers = {k.to_user_string() for k in WAREHOUSE_WRITERS}
    started = {e.step_key for e in (result.all_events if result is not None else ())
               if e.event_type_value == "STEP_START"}
    if result is not None and not started & writers:
        return f"survey {survey} stopped before its warehouse tables were touched: they are as they were"
    return (f"survey {survey}'s warehouse tables may mix this run's with those of the run before "
            "(or lack some), each being replaced whole but one after another, until the same "
            "command continues it")


def _interrupted(result) -> bool:  # noqa: ANN001 - an ExecuteInProcessResult
    """Whether Ctrl-C stopped the run: Dagster turns it into a failed step, not an exception."""
    for event in result.all_events:
        error = getattr(event.event_specific_data, "error", None)
        if error is not None and error.cls_name in ("DagsterExecutionInterruptedError",
                                                    "KeyboardInterrupt"):
            return True
    return False


def stage_times(instance, run_id: str) -> str:  # noqa: ANN001 - a DagsterInstance
    """Seconds per step of a run, from the instance's step stats (the UI's run timeline)."""
    stats = sorted((s for s in instance.get_run_step_stats(run_id) if s.start_time and s.end_time),
                   key=lambda s: s.start_time)
    return ", ".join(f"{s.step_key} {s.end_time - s.start_time:.1f}" for s in stats
                     if not s.step_key.endswith(CHECK_SUFFIXES))


CHECK_SUFFIXES = ("_points_present", "_joint_fraction_plausible", "_sets_backed_by_joints",
                  "_orientations_finite", "_schema_as_documented")


def run_register(args: argparse.Namespace) -> int:
    survey_root = _survey_root()
    folder = args.folder.absolute()  # a survey linked in from elsewhere is in the root too
    if folder.parent.resolve() != Path(survey_root.root).resolve():
        raise InputError(folder, f"is not in the survey root {survey_root.root} that the code "
                                 "location reads (set ARAS_SURVEY_ROOT)")
    new, site = register_survey(_instance(), survey_root, folder.name)
    print(f"survey {folder.name}: {'registered' if new else 'already registered'} (site {site})")
    return 0


def run_retire(args: argparse.Namespace) -> int:
    """Every survey is checked before any is removed: nothing is half retired."""
    from aras.characterise import DUCKDB_FILE
    from aras.warehouse import remove_partitions
    from assets.survey.compare import sites_comparing
    from pipelines.definitions import build_resources
    from pipelines.partitions import survey_partitions

    resources = build_resources()
    survey_root, warehouse = resources["survey_root"], resources["warehouse"]
    instance = _instance()
    known = set(instance.get_dynamic_partitions(survey_partitions.name))
    for survey in args.ids:
        # a plain join, not survey_dir: a partition registered under an id no longer accepted
        # (an over-long one) must be retirable too
        folder = Path(survey_root.root) / survey
        if folder.exists():
            raise InputError(folder, "is still in the survey root: move it out first, or the "
                                     "sensor registers the survey again")
        if survey not in known:
            raise InputError(None, f"survey {survey} is not registered in this instance")
    sites = sorted(set(sites_comparing(warehouse, args.ids)))
    for survey in args.ids:
        tables = remove_partitions(warehouse.root, survey)
        stored = drop_stored_outputs(instance, survey)
        instance.delete_dynamic_partition(survey_partitions.name, survey)
        print(f"survey {survey}: retired (partition, {len(tables)} warehouse tables: "
              f"{', '.join(tables) or 'none'}; {stored} stored step outputs)")
    views = warehouse.rebuild_views(_warn)
    if views is not None:
        print(f"{Path(warehouse.root) / DUCKDB_FILE}: {len(views)} views rebuilt")
    return 1 if compare_sites(instance, survey_root, warehouse, sites) else 0  # without it


def run_views(args: argparse.Namespace) -> int:
    """The views made again here, where a lock is the one error (`DatabaseLocked`)."""
    from aras.characterise import DUCKDB_FILE
    from aras.exports import rebuild_views
    from pipelines.definitions import build_resources

    root = build_resources()["warehouse"].root
    views = rebuild_views(root, create=True)
    print(f"{Path(root) / DUCKDB_FILE}: {len(views)} views rebuilt")
    return 0


def _warn(message: str) -> None:
    print(f"aras survey: warning: {message}", file=sys.stderr)


def drop_stored_outputs(instance, survey: str) -> int:  # noqa: ANN001 - a DagsterInstance
    """Remove the survey's asset values from Dagster's own storage (the default filesystem IO
    manager keeps each step's output under `storage/<asset>/<partition>`: about 11 MB a
    survey for a 0.55 MB LAZ, which retire had left); none where another IO manager keeps
    them. Returns how many went."""
    import shutil

    from pipelines.jobs import characterisation_assets, survey_assets

    base = Path(instance.storage_directory())
    removed = 0
    for definition in (*survey_assets, *characterisation_assets):
        for key in getattr(definition, "keys", ()):
            path = base.joinpath(*key.path, survey)
            if path.is_dir():
                shutil.rmtree(path)
            elif path.is_file():
                path.unlink()
            else:
                continue
            removed += 1
    return removed


def compare_sites(instance, survey_root, warehouse, sites: list[str],  # noqa: ANN001
                  echo: Callable[[str], None] = print) -> list[str]:
    """Each site's comparison, run here with the resources this command reads (a run of this
    process is no run of the code location, which its sensors do not see); returns the
    sites whose comparison failed, each said with its cause. Each site's partition is added
    first where it is missing (a site whose partition another instance dropped)."""
    from dagster import materialize

    from assets.survey.compare import ensure_sites, survey_comparison
    from pipelines.definitions import QUIET_CONSOLE

    ensure_sites(instance, sites)
    failed = []
    for site in sites:
        result = materialize([survey_comparison], partition_key=site, instance=instance,
                             resources={"survey_root": survey_root, "warehouse": warehouse},
                             raise_on_error=False, run_config=QUIET_CONSOLE)
        echo(f"site {site}: comparison {'refreshed' if result.success else 'failed'} "
             f"(run {result.run_id[:8]})")
        if not result.success:
            echo(f"    cause: {failure_cause(result)}")
            failed.append(site)
    return failed


def run_backfill_command(args: argparse.Namespace) -> int:
    from pipelines.jobs import characterisation_job_code, run_tags, survey_job_code
    from pipelines.sensors import survey_state

    defs = _definitions()
    survey_root, warehouse = defs.resources["survey_root"], defs.resources["warehouse"]
    instance = _instance()
    if args.all:
        surveys = ready_surveys(instance, survey_root)
    else:
        surveys = list(dict.fromkeys(args.ids))
        for survey in surveys:  # named: processed as asked, but not without a word
            state = survey_state(survey_root, survey)
            if not state.ready:
                print(f"{survey}: warning: {state.reason}; processed as asked (--all would "
                      "skip it)", file=sys.stderr)
    unusable, sites = [], {}
    for survey in surveys:  # with --all, one survey's unreadable site.txt stopped every other
        try:
            sites[survey] = register_survey(instance, survey_root, survey)[1]
        except InputError as exc:
            if not args.all:  # a survey asked for by name: the one error, before any run
                raise
            print(f"{survey}: skipped, {exc}", file=sys.stderr)
            unusable.append(survey)
    surveys = [s for s in surveys if s not in unusable]
    if not surveys:
        print("no survey to backfill", file=sys.stderr)
        return 1
    name = args.name or ("cli-all" if args.all else default_name(surveys))
    print(f"backfill {name}: {len(surveys)} surveys")

    # the schedules' tags (`run_tags`): a survey whose backfill run failed on its data is not
    # retried by the next nightly tick, as after the sensor's or the schedule's own runs
    repo = defs.get_repository_def()
    survey_code = survey_job_code(repo, survey_root, defs.resources["extraction"],
                                  defs.resources["model_store"])
    char_code = characterisation_job_code(repo, defs.resources["characterisation"])

    def tags_for(survey: str) -> dict[str, str]:
        return run_tags("backfill", survey_code, survey_state(survey_root, survey).fingerprint)

    def char_tags_for(survey: str) -> dict[str, str]:
        return run_tags("backfill", char_code, survey_state(survey_root, survey).fingerprint)

    from aras.characterise import TABLES as CHARACTERISATION_TABLES
    from aras.outputs import TABLES as EXTRACTION_TABLES
    from pipelines.definitions import QUIET_CONSOLE

    status = run_backfill(instance, defs.resolve_job_def("survey_job"), surveys, name, tags_for,
                          run_config=QUIET_CONSOLE,
                          missing=lambda s: warehouse.missing(s, EXTRACTION_TABLES))
    failed = sorted(s for s, v in status.items() if v == "failed")
    busy = [s for s in surveys if status[s] == "busy"]
    processed = [s for s in surveys if status[s] in ("ok", "done")]
    if processed and not args.survey_job_only:
        # what the code location's sensors do after each survey_job run, which they do not
        # see for a run of this process: characterise the survey, compare its site
        print(f"backfill {name}: characterisation of {len(processed)} surveys")
        char = run_backfill(instance, defs.resolve_job_def("characterisation_job"), processed,
                            name, char_tags_for, run_config=QUIET_CONSOLE,
                            missing=lambda s: warehouse.missing(s, CHARACTERISATION_TABLES),
                            busy=lambda: characterisation_in_flight(instance))
        failed += sorted(f"{s} (characterisation)" for s, v in char.items() if v == "failed")
        busy += [f"{s} (characterisation)" for s, v in char.items() if v == "busy"]
        # every site of these surveys, and any other whose comparison still holds one (a
        # survey moved to another site): a comparison that failed before runs again, where
        # only the sites of surveys run in this pass left it failed for good
        from assets.survey.compare import sites_to_compare

        touched = sorted(sites_to_compare(warehouse, {s: sites[s] for s in processed}))
        failed += [f"site {site} (comparison)" for site in
                   compare_sites(instance, survey_root, warehouse, touched)]
    failed += [f"{s} (not run)" for s in unusable]
    print(f"backfill {name}: {len(processed)} of {len(status) + len(unusable)} surveys "
          "processed" + (f"; failed: {', '.join(failed)} (run the same command to retry)"
                         if failed else "")
          + (f"; skipped, a run under way: {', '.join(busy)}" if busy else ""))
    return 1 if failed else 0


def ready_surveys(instance, survey_root) -> list[str]:  # noqa: ANN001 - Dagster, SurveyRoot
    """The survey root's surveys ready to process (`--all`), each other one said with why.
    A missing root is an InputError naming it, as the sensor names it: it read as "no
    survey to backfill", a disk not mounted taken for an empty one."""
    from pipelines.partitions import survey_partitions
    from pipelines.sensors import missing_root, none_in_root, survey_state

    registered = instance.get_dynamic_partitions(survey_partitions.name)
    gone = missing_root(survey_root, len(registered))
    if gone is not None:
        raise InputError(None, gone)
    listed = survey_root.list_surveys()
    if registered and set(registered).isdisjoint(listed):
        print(f"warning: {none_in_root(survey_root, len(registered))}", file=sys.stderr)
    ready = []
    for survey in listed:
        state = survey_state(survey_root, survey)
        if state.ready:
            ready.append(survey)
        else:
            print(f"{survey}: skipped, {state.reason}", file=sys.stderr)
    return ready


def characterisation_in_flight(instance) -> set[str]:  # noqa: ANN001 - a DagsterInstance
    """Surveys a run is processing or characterising now: neither is characterised beside it."""
    from pipelines.jobs import characterisation_job
    from pipelines.sensors import CHARACTERISATION, surveys_in_flight

    return surveys_in_flight(instance) | surveys_in_flight(
        instance, job_name=characterisation_job.name, keys=CHARACTERISATION)
