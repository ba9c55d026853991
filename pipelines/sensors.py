"""Sensors: the survey root watched for new and changed surveys; after each processed survey,
its characterisation and its site's comparison.

A survey folder is *ready* when it holds a cloud (or `images/`) and either
- a marker file `_SURVEY_COMPLETE` that is at least as new as every input file (the uploader
  writes it last; a later re-upload makes it stale until it is touched again), or
- no input file changed for a quiet period (`ARAS_SURVEY_QUIET_S`, default 300 s),
so a half-copied upload is not processed. Inputs are the folder's files except hidden ones
(`.aras/` derived files, `.name.tmp` partial copies) and the marker, through links to folders
(`images/` linked in from a share); their fingerprint is a hash of (path, size, mtime), cheap
enough to take every 30 s on clouds of gigabytes. A folder with no input file is not ready,
nor one holding a broken link (named: it may be an input whose share is not mounted).

The sensor's cursor maps each survey to the fingerprint it last requested a run for: a new
ready survey adds its `survey` partition (and its `survey_site` partition) and requests
`survey_job` for it; a changed fingerprint requests it again; an unchanged one requests nothing.
A registered survey whose inputs were processed already, by a run of any kind (a backfill,
the schedule, the UI's asset graph, a job run in-process), is not requested either: the rule
is the nightly schedule's (`inputs_changed`). Its requests carry the tags the schedule's runs
do (`pipelines.jobs.run_tags`), so a survey whose sensor-requested run failed on its data is
not retried every night. A survey root that is missing (a disk not mounted) is said, not
taken for an empty one, and registered surveys without a folder (renamed, archived) are
named in the skip reason.
"""


import json
import os
import socket
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from dagster import (
    AddDynamicPartitionsRequest,
    AssetKey,
    AssetRecordsFilter,
    DagsterInstance,
    DagsterRunStatus,
    DefaultSensorStatus,
    EventLogRecord,
    RunRecord,
    RunRequest,
    RunsFilter,
    RunStatusSensorContext,
    SensorEvaluationContext,
    SensorResult,
    SkipReason,
    build_resources,
    run_status_sensor,
    sensor,
)

from aras.compare import site_of
from aras.errors import ArasError, InputError
from assets.survey.common import survey_partitions
from assets.survey.compare import (
    COMPARED_TABLES,
    comparison_job,
    ensure_sites,
    site_partitions,
    sites_to_compare,
    survey_site,
)
from pipelines.jobs import (
    INPUTS_TAG,
    characterisation_assets,
    characterisation_job,
    characterisation_job_code,
    run_tags,
    survey_assets,
    survey_job,
    survey_job_code,
)
from resources.survey import (
    INPUTS_METADATA,
    MARKER,
    SurveyRoot,
    Warehouse,
    fingerprint,
    input_files,
)

DEFAULT_QUIET_S = 300.0
PARTITION_TAG = "dagster/partition"  # Dagster's own tag of a run's partition
IN_FLIGHT = (DagsterRunStatus.QUEUED, DagsterRunStatus.NOT_STARTED, DagsterRunStatus.STARTING,
             DagsterRunStatus.STARTED)  # a run requested or running, not finished
# a run started longer ago than this is taken as dead: a backfill killed (SIGKILL, the OOM
# killer, a reboot) leaves its run STARTED, and nothing else ends it under the default
# launcher; it held its survey "under way" for ever
DEFAULT_STALE_RUN_S = 12 * 3600.0
SURVEY_GRAPH = frozenset(key for a in survey_assets for key in a.keys)


# the machine and process running a run in-process (`aras survey backfill`): where that
# process has ended, its run is dead at once, not after `stale_run_s`
PROCESS_TAG = "aras/process"


def stale_run_s() -> float:
    return float(os.environ.get("ARAS_STALE_RUN_S", DEFAULT_STALE_RUN_S))


def this_process() -> str:
    """The `PROCESS_TAG` value of this process: host:pid."""
    return f"{socket.gethostname()}:{os.getpid()}"


def process_ended(tag: str | None) -> bool:
    """Whether the process a `PROCESS_TAG` value names has ended. Only a process of this
    machine can be told ended; another machine's, or a run without the tag (the daemon's),
    never is. A tag naming this very process is an ended one's whose pid came back: a
    backfill runs one survey at a time, so it cannot be running one while it asks."""
    host, _, pid = (tag or "").rpartition(":")
    if host != socket.gethostname() or not pid.isdigit():
        return False
    if tag == this_process():  # this process is only starting: the pid is an ended one's,
        return True  # reused (a container's entrypoint is pid 1 again after a restart)
    try:
        os.kill(int(pid), 0)  # signal 0: asks only whether the process is there
    except ProcessLookupError:
        return True
    except PermissionError:  # there, another user's
        pass
    return False


def run_is_dead(record: RunRecord, now: float | None = None) -> bool:
    """A run recorded as queued or running that is not: the process running it ended
    (`PROCESS_TAG`), or it started more than `stale_run_s` ago (`DEFAULT_STALE_RUN_S`). A
    run that never started counts from its creation: one left NOT_STARTED by a backfill
    killed at its start had no start time and held its survey for ever. A QUEUED run waits
    in the daemon's queue, however long a backfill through it takes: never dead."""
    now = time.time() if now is None else now
    run = record.dagster_run
    if process_ended(run.tags.get(PROCESS_TAG)):
        return True
    if run.status == DagsterRunStatus.QUEUED:
        return False
    began = record.start_time if record.start_time is not None \
        else record.create_timestamp.timestamp()
    return began < now - stale_run_s()


def surveys_in_flight(instance: DagsterInstance, now: float | None = None,
                      job_name: str = survey_job.name,
                      keys: frozenset[AssetKey] = SURVEY_GRAPH) -> set[str]:
    """Surveys with a run queued or running that makes their joint graph (or `keys`): a
    `survey_job` run (or `job_name`'s), or one from the asset graph (the UI's Materialize);
    one query per tick. A survey materialised from the UI was requested again while its run
    was under way, and processed twice: the runs of one partition wait for each other, so
    the second ran after it. A dead run (`run_is_dead`) is not under way."""
    busy = set()
    for record in instance.get_run_records(RunsFilter(statuses=list(IN_FLIGHT))):
        run = record.dagster_run
        survey = run.tags.get(PARTITION_TAG)
        if survey is None or run_is_dead(record, now):
            continue
        if run.job_name == job_name or keys & set(run.asset_selection or ()):
            busy.add(survey)
    return busy


@dataclass(frozen=True)
class SurveyState:
    """What the sensor sees of one survey folder."""

    survey: str
    ready: bool
    fingerprint: str
    reason: str
    newest_input_change: float = 0.0  # the latest mtime or ctime of its inputs


def quiet_period_s() -> float:
    return float(os.environ.get("ARAS_SURVEY_QUIET_S", DEFAULT_QUIET_S))


def survey_state(survey_root: SurveyRoot, survey: str, now: float | None = None,
                 quiet_s: float | None = None) -> SurveyState:
    """Whether a survey is ready to process, its inputs' fingerprint, and why."""
    now = time.time() if now is None else now
    quiet_s = quiet_period_s() if quiet_s is None else quiet_s
    try:  # a folder whose name is no survey id is reported, never a failed tick
        folder = survey_root.survey_dir(survey)
    except InputError as exc:
        return SurveyState(survey, False, "", f"not a survey yet: {exc}")
    try:  # first: a broken images/ link is named as such, not as "no images/ folder"
        files = input_files(folder)
    except InputError as exc:
        return SurveyState(survey, False, "", str(exc))
    try:
        survey_root.cloud_path(survey)
    except InputError as exc:
        return SurveyState(survey, False, "", f"not a survey yet: {exc}")
    try:
        stats = [(p, p.stat()) for p in files]  # one stat per file per tick
    except FileNotFoundError as exc:  # an uploader renamed its temporary file meanwhile
        return SurveyState(survey, False, "", f"being written ({Path(exc.filename).name} went "
                                              "while it was read)")
    if not stats:  # the newest of no change is 0: "quiet for 1798141293 s"
        return SurveyState(survey, False, "", f"{folder}: holds no input file to process")
    fp = fingerprint(folder, stats)
    # ctime as well: a copy that keeps modification times (cp -p, rsync -a, unzip) gave a
    # half-copied upload files days old, and it was processed as quiet
    newest = max((max(st.st_mtime, st.st_ctime) for _, st in stats), default=0.0)
    marker = folder / MARKER
    if marker.is_file() and marker.stat().st_mtime >= newest:
        return SurveyState(survey, True, fp, "marker", newest)
    if now - newest >= quiet_s:
        return SurveyState(survey, True, fp, f"quiet for {now - newest:.0f} s", newest)
    return SurveyState(survey, False, fp, f"changed {now - newest:.0f} s ago (quiet period "
                                          f"{quiet_s:.0f} s, no fresh {MARKER})", newest)


def latest_cloud(instance: DagsterInstance, survey: str) -> EventLogRecord | None:
    """The survey's latest `survey_cloud` materialisation (from any job), or None."""
    records = instance.fetch_materializations(AssetRecordsFilter(
        asset_key=AssetKey("survey_cloud"), asset_partitions=[survey]), limit=1).records
    return records[0] if records else None


def inputs_changed(instance: DagsterInstance, cloud: EventLogRecord, fingerprint: str,
                   newest_input_change: float) -> bool:
    """Whether a survey's inputs changed since its latest `survey_cloud` materialisation
    `cloud`: the one rule of the sensor and the nightly schedule. The inputs' fingerprint
    differs from the `aras/inputs` tag of the run that made it, or from the fingerprint the
    materialisation itself recorded (`inputs_fingerprint`: a run launched without the tag,
    from the UI's asset graph or in-process); a materialisation with neither (reported by
    hand, or by an older ARAS) falls back to "an input file changed after it". The time alone
    missed a cloud replaced by one copied with its old modification time."""
    run = instance.get_run_by_id(cloud.run_id) if cloud.run_id else None
    recorded = run.tags.get(INPUTS_TAG) if run is not None else None
    if recorded is None:
        meta = cloud.asset_materialization.metadata.get(INPUTS_METADATA) \
            if cloud.asset_materialization is not None else None
        recorded = None if meta is None else str(meta.value)
    if recorded is not None:
        return recorded != fingerprint
    return newest_input_change > cloud.timestamp


_UNMOUNTED = "a disk not mounted, or ARAS_SURVEY_ROOT naming the wrong folder?"


def missing_root(survey_root: SurveyRoot, registered: int) -> str | None:
    """What to say where the survey root itself is missing (or no folder); None where it is
    there. `SurveyRoot.list_surveys` lists no survey in a missing root, and a disk not
    mounted read as "nothing new" and "every survey up to date"."""
    root = Path(survey_root.root)
    if root.is_dir():
        return None
    return (f"the survey root {root} is missing or not a folder ({_UNMOUNTED})"
            + (f": none of the {registered} registered surveys was looked at" if registered
               else ""))


def none_in_root(survey_root: SurveyRoot, registered: int) -> str:
    """What to say where the root is there but holds no registered survey's folder."""
    return (f"none of the {registered} registered surveys has a folder in the survey root "
            f"{survey_root.root} ({_UNMOUNTED})")


def absent_note(survey_root: SurveyRoot, registered: Iterable[str], shown: int = 5) -> str:
    """"; N registered surveys without a folder in the survey root ...: a, b" (or ""): each
    named, a folder renamed or archived being no survey "up to date"."""
    absent = sorted(s for s in registered if not survey_root.has_folder(s))
    if not absent:
        return ""
    more = f" and {len(absent) - shown} more" if len(absent) > shown else ""
    return (f"; {len(absent)} registered survey{'s' if len(absent) > 1 else ''} without a "
            f"folder in the survey root {survey_root.root} (not looked at): "
            f"{', '.join(absent[:shown])}{more}")


def scan(survey_root: SurveyRoot, cursor: dict[str, str], known: set[str], known_sites: set[str],
         now: float | None = None, quiet_s: float | None = None,
         latest_run: Callable[[str], tuple[str, str] | None] | None = None,
         processed: Callable[[str, SurveyState], bool] | None = None,
         code: Callable[[], str | None] | None = None,
         busy: Callable[[], set[str]] | None = None,
         ) -> SensorResult | SkipReason:
    """One sensor tick over the survey root, as a pure function of the folder and the cursor.
    `latest_run(survey)`: the run id and inputs fingerprint of the survey's latest run that
    succeeded or is under way (a backfill, the schedule, this sensor), or None. Where it ran
    these inputs the cursor learns it and nothing is requested; otherwise the run key names
    that run too, since the daemon skips a run key it has seen (inputs put back as they were
    would never run again). `processed(survey, state)`: its inputs were processed already,
    by a run of any kind, tagged or not (`inputs_changed`): the cursor learns it too.
    `code()`: the `code_key` a request runs under (its `aras/code` tag), None where unknown.
    `busy()`: the surveys a run is making now (`surveys_in_flight`), asked once a survey
    would be requested: they wait for it, and the tick after it ends finds their inputs
    processed or not."""
    gone = missing_root(survey_root, len(known))
    if gone is not None:
        return SkipReason(gone)
    requests, new_surveys, new_sites, seen = [], [], [], dict(cursor)
    waiting = []
    listed = survey_root.list_surveys()
    run_code: list[str | None] = []  # worked out once, for the first request
    in_flight: list[set[str]] = []  # likewise: one query a tick, none where nothing is new

    def tags(trigger: str, fp: str) -> dict[str, str]:
        if not run_code:
            run_code.append(code() if code is not None else None)
        return run_tags(trigger, run_code[0], fp, "not processed" if trigger == "new"
                        else "inputs")

    for survey in listed:
        state = survey_state(survey_root, survey, now, quiet_s)
        if not state.ready:
            waiting.append(f"{survey} ({state.reason})")
            continue
        # a survey with no partition (new, or retired and put back as it was) is added and
        # run whatever the cursor or an earlier run of its partition say
        registered = survey in known
        if registered and cursor.get(survey) == state.fingerprint:
            continue
        latest = latest_run(survey) if latest_run is not None else None
        if registered and ((latest is not None and latest[1] == state.fingerprint)
                           or (processed is not None and processed(survey, state))):
            seen[survey] = state.fingerprint
            continue
        if registered and busy is not None and not in_flight:
            in_flight.append(busy())
        if registered and busy is not None and survey in in_flight[0]:
            waiting.append(f"{survey} (a run of it is under way)")
            continue
        try:
            site = site_of(survey, survey_root.survey_dir(survey))
        except InputError as exc:  # its site.txt: this survey waits, the others run
            waiting.append(f"{survey} ({exc})")
            continue
        if survey not in known:
            new_surveys.append(survey)
        if site not in known_sites and site not in new_sites:
            new_sites.append(site)
        seen[survey] = state.fingerprint
        requests.append(RunRequest(
            run_key=f"{survey}:{state.fingerprint}"
            + ("" if latest is None else f":after-{latest[0][:12]}"), partition_key=survey,
            tags=tags("changed" if registered and survey in cursor else "new",
                      state.fingerprint)))
    if not requests:
        skip = "no new or changed ready survey" + (f"; waiting: {', '.join(waiting)}"
                                                   if waiting else "")
        if known and known.isdisjoint(listed):
            skip = f"{none_in_root(survey_root, len(known))}; {skip}"
        else:
            skip += absent_note(survey_root, known - set(listed))
        if seen == cursor:
            return SkipReason(skip)
        return SensorResult(skip_reason=skip, cursor=json.dumps(seen, sort_keys=True))
    dyn = []
    if new_surveys:
        dyn.append(AddDynamicPartitionsRequest(survey_partitions.name, new_surveys))
    if new_sites:
        dyn.append(AddDynamicPartitionsRequest(site_partitions.name, new_sites))
    return SensorResult(run_requests=requests, dynamic_partitions_requests=dyn,
                        cursor=json.dumps(seen, sort_keys=True))


@sensor(job=survey_job, minimum_interval_seconds=30, default_status=DefaultSensorStatus.RUNNING,
        description="New or changed, completely uploaded survey folders -> survey_job runs.")
def survey_folder_sensor(context: SensorEvaluationContext, survey_root: SurveyRoot):
    cursor = json.loads(context.cursor) if context.cursor else {}
    known = set(context.instance.get_dynamic_partitions(survey_partitions.name))
    sites = set(context.instance.get_dynamic_partitions(site_partitions.name))

    def latest_run(survey: str) -> tuple[str, str] | None:
        """The survey's latest run done or under way, and its inputs: an older run of the same
        inputs is not enough, or a cloud put back as it was would never run again."""
        records = context.instance.get_run_records(RunsFilter(
            job_name=survey_job.name, tags={PARTITION_TAG: survey},
            statuses=[DagsterRunStatus.SUCCESS, *IN_FLIGHT]), limit=1)
        if not records:
            return None
        run = records[0].dagster_run
        return run.run_id, run.tags.get(INPUTS_TAG, "")

    def processed(survey: str, state: SurveyState) -> bool:
        cloud = latest_cloud(context.instance, survey)
        return cloud is not None and not inputs_changed(
            context.instance, cloud, state.fingerprint, state.newest_input_change)

    def code() -> str | None:
        repo = context.repository_def
        if repo is None:  # evaluated without its definitions (a test): the code is unknown
            return None
        try:
            with build_resources({k: repo.get_top_level_resources()[k]
                                  for k in ("extraction", "model_store")}) as res:
                return survey_job_code(repo, survey_root, res.extraction, res.model_store)
        except (ArasError, KeyError) as exc:  # weights the run will refuse too: said there
            context.log.warning(f"the code key of the requested runs is unknown: {exc}")
            return None

    return scan(survey_root, cursor, known, sites, latest_run=latest_run, processed=processed,
                code=code, busy=lambda: surveys_in_flight(context.instance))


COMPARED = frozenset(AssetKey(t) for t in COMPARED_TABLES)  # what a site's comparison reads
# what makes a survey's characterisation go (`joint_sets`, see assets/survey/sets.py), and the
# characterisation's own assets
CHARACTERISED_FROM = frozenset({AssetKey("joint_sets")})
CHARACTERISATION = frozenset(key for a in characterisation_assets for key in a.keys)


def survey_of_run(context: RunStatusSensorContext, made: frozenset[AssetKey],
                  unless: frozenset[AssetKey] = frozenset()) -> str | None:
    """The survey of a finished `survey_job` run, or of a run from the UI's asset graph
    (`__ASSET_JOB`) that materialised any of `made` and none of `unless`; None for any other
    run. The sensors below watch every job of the code location: watching `survey_job` only,
    they missed every survey materialised from the asset graph."""
    run = context.dagster_run
    selected = frozenset(run.asset_selection or ())
    if run.job_name != survey_job.name and (not made & selected or unless & selected):
        return None
    return run.tags.get(PARTITION_TAG)


@run_status_sensor(run_status=DagsterRunStatus.SUCCESS,
                   request_job=comparison_job, default_status=DefaultSensorStatus.RUNNING,
                   description="After a survey is processed, refresh its site's comparison.")
def site_comparison_sensor(context: RunStatusSensorContext, survey_root: SurveyRoot,
                           warehouse: Warehouse):
    survey = survey_of_run(context, COMPARED)
    if not survey:
        return SkipReason("the run wrote no survey's sets or spacing")
    try:
        site = survey_site(survey, survey_root, warehouse)
    except InputError as exc:
        return SkipReason(str(exc))
    sites = sites_to_compare(warehouse, {survey: site})
    ensure_sites(context.instance, sites)
    return [RunRequest(run_key=f"{context.dagster_run.run_id}:{s}", partition_key=s)
            for s in sites]


@run_status_sensor(run_status=DagsterRunStatus.SUCCESS,
                   request_job=characterisation_job, default_status=DefaultSensorStatus.RUNNING,
                   description="After a survey is processed, characterise it: persistence, "
                               "roughness, blocks, the ISRM report and the exports.")
def characterisation_sensor(context: RunStatusSensorContext):
    survey = survey_of_run(context, CHARACTERISED_FROM, unless=CHARACTERISATION)
    if not survey:
        return SkipReason("the run made no survey's joint sets, or characterised it too")
    repo = context.repository_def
    code = None
    if repo is not None and "characterisation" in repo.get_top_level_resources():
        with build_resources({"characterisation":
                              repo.get_top_level_resources()["characterisation"]}) as res:
            code = characterisation_job_code(repo, res.characterisation)
    return RunRequest(run_key=f"{context.dagster_run.run_id}:characterisation",
                      partition_key=survey,
                      tags=run_tags("survey processed", code,
                                    reasons=f"upstream: joint_sets (run "
                                            f"{context.dagster_run.run_id[:8]})"))


survey_sensors = [survey_folder_sensor, site_comparison_sensor, characterisation_sensor]
