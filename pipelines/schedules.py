"""The nightly re-processing schedule: only surveys whose inputs, code or model changed.

For each registered survey that is still in the survey root and ready (see `pipelines.sensors`),
a run of `survey_job` is requested when any of these holds, read from Dagster's own records:
- `not processed`: an asset of the job has no materialisation for the partition;
- `code`: an asset's `code_version` differs from the `dagster/code_version` its latest
  materialisation recorded (bump `code_version=` on an asset to re-process every survey);
- `incomplete`: an asset is older than an asset upstream of it (`pipelines.jobs.UPSTREAM`): a
  run that died after the cloud, or `joint_sets` materialised alone from the UI, whose
  warehouse tables stayed those of the joints before;
- `inputs`: the inputs' fingerprint differs from the `aras/inputs` tag of the run that last
  materialised `survey_cloud`; runs launched without the tag (from the UI) fall back to
  "an input file is newer than that materialisation";
- `model`: the labeller that would run now with the `extraction` resource's `labeller` and
  `model` (its name carries the model version, e.g. `pointnet-slim-v2`) differs from the
  `labeller` recorded on the latest `point_labels`, or has the same name and other weights
  (a short sha256 of the weights' file, which the labelling run records in its tags
  `aras/labeller` and `aras/labeller_sha256`): pointing `model` at newly published weights
  (`latest`, or a version's name), or shipping new default weights, re-labels every survey
  once. A fresh model store names its first model `pointnet-slim-v1` too, the shipped model's
  name; its weights tell the two apart. A survey labelled before the hash was recorded is
  compared by name only, so an upgrade re-labels nothing by itself.

`nightly_recharacterise` (04:00 UTC) does the same for `characterisation_job` (persistence,
roughness, blocks, report, exports) on the surveys whose joint sets are in the warehouse:
`not processed`, `code` (a characterisation asset's version bumped) or `upstream` (the joint
sets are newer than the characterisation: a re-processed survey whose follow-up run failed).
A survey that `survey_job` re-processed is characterised by `characterisation_sensor` straight
after. Neither schedule requests a survey whose `survey_job` run, or a run from the asset
graph making its joint graph (the UI's Materialize), is queued or running.
A survey root that is missing, or holds none of the registered surveys (a disk not mounted),
is the tick's skip reason, and registered surveys without a folder are named in it.
"""


from collections.abc import Callable
from datetime import UTC, datetime

from dagster import (
    AssetKey,
    AssetRecordsFilter,
    DagsterInstance,
    DagsterRunStatus,
    DefaultScheduleStatus,
    EventLogRecord,
    RunRequest,
    RunsFilter,
    ScheduleEvaluationContext,
    SkipReason,
    schedule,
)

from aras.characterise import TABLES as CHARACTERISATION_TABLES
from aras.outputs import TABLES as EXTRACTION_TABLES
from assets.survey.common import survey_partitions
from pipelines.jobs import (
    CODE_TAG,
    INPUTS_TAG,
    UPSTREAM,
    characterisation_job,
    code_key,
    code_versions_of,
    run_tags,
    survey_job,
    survey_job_settings,
)
from pipelines.sensors import (
    PARTITION_TAG,
    absent_note,
    inputs_changed,
    missing_root,
    none_in_root,
    survey_state,
    surveys_in_flight,
)
from resources.model import LabellerIdentity, ModelStore, labeller_identity
from resources.settings import CharacterisationSettings, ExtractionSettings
from resources.survey import SurveyRoot, Warehouse

CODE_VERSION_TAG = "dagster/code_version"


def current_labeller(choice: str = "auto", model_store: ModelStore | None = None,
                     model: str = "") -> LabellerIdentity:
    """The identity (name and weights' hash) of the labeller a run would use now."""
    return labeller_identity(ExtractionSettings(labeller=choice, model=model),
                             model_store or ModelStore())


def _identity(labeller: str | LabellerIdentity | None) -> LabellerIdentity | None:
    return LabellerIdentity(labeller) if isinstance(labeller, str) else labeller


def reprocess_reasons(instance: DagsterInstance, survey: str, fingerprint: str,
                      code_versions: dict[AssetKey, str | None],
                      labeller: str | LabellerIdentity | None,
                      input_mtime: float, upstream_time: float | None = None) -> list[str]:
    """Why `survey` should be re-processed (empty: it is up to date). With `upstream_time`
    (when the job's input was last materialised), also `upstream`: an asset older than it.
    `labeller`: the one a run would use now, by name, or by name and weights' hash."""
    reasons: list[str] = []
    latest = {}
    for key in code_versions:
        recs = instance.fetch_materializations(
            AssetRecordsFilter(asset_key=key, asset_partitions=[survey]), limit=1).records
        if not recs:
            return ["not processed"]
        latest[key] = recs[0]
    changed = sorted(k.to_user_string() for k, v in code_versions.items()
                     if v is not None
                     and (latest[k].asset_materialization.tags or {}).get(CODE_VERSION_TAG) != v)
    if changed:
        reasons.append("code: " + ", ".join(changed))
    behind = incomplete(latest)
    if behind:
        reasons.append("incomplete: " + ", ".join(behind))
    if upstream_time is not None:
        older = sorted(k.to_user_string() for k, rec in latest.items() if rec.timestamp < upstream_time)
        if older:
            reasons.append("upstream: " + ", ".join(older))
    cloud = latest.get(AssetKey("survey_cloud"))
    if cloud is not None and inputs_changed(instance, cloud, fingerprint, input_mtime):
        reasons.append("inputs")
    labels = latest.get(AssetKey("point_labels"))
    now = _identity(labeller)
    if labels is not None and now is not None:
        meta = labels.asset_materialization.metadata.get("labeller")
        if meta is not None:
            run = instance.get_run_by_id(labels.run_id) if labels.run_id else None
            was = LabellerIdentity.recorded(str(meta.value), run.tags if run else None)
            if now.differs_from(was):
                reasons.append(f"model: {was} -> {now}" if was.name == now.name
                               else f"model: {was.name} -> {now.name}")
    return reasons


def incomplete(latest: dict[AssetKey, EventLogRecord]) -> list[str]:
    """The assets older than an asset upstream of them (`UPSTREAM`), of `latest` (each
    asset's latest materialisation): a run that made the cloud and died before the tables
    (killed, out of memory), or joint_sets materialised alone, which left the warehouse's
    sets, joints and spacing of the joints before, and was never noticed."""
    return sorted(k.to_user_string() for k, rec in latest.items()
                  if any(u in latest and latest[u].timestamp > rec.timestamp
                         for u in UPSTREAM.get(k, ())))


RETRIES = 3  # runs in a row that failed with nothing changed, after which ticks stop asking


def failed_as_is(instance: DagsterInstance, job_name: str, survey: str, code: str,
                 fingerprint: str | None, upstream_time: float | None) -> bool:
    """Running the job for the survey again would fail again: its latest run failed under the
    same code, model and settings, on the same inputs (and after the latest upstream
    materialisation), and either every failed step raised the one-line `Failure` of
    `assets.survey.common.user_errors` (a bad cloud, no planes), or the last `RETRIES` runs
    all failed so. A failure of another kind (out of memory, a killed worker) may not happen
    twice, so it is retried, up to `RETRIES` runs in a row (a survey too large for its
    worker's memory had been retried every night, for good). A fixed input, new code, a new
    model or new settings lets it run."""
    from dagster import DagsterEventType

    records = instance.get_run_records(RunsFilter(job_name=job_name, tags={PARTITION_TAG: survey}),
                                       limit=RETRIES)
    unchanged = 0
    for record in records:
        run = record.dagster_run
        if (run.status != DagsterRunStatus.FAILURE or run.tags.get(CODE_TAG) != code
                or (fingerprint is not None and run.tags.get(INPUTS_TAG) != fingerprint)
                or (upstream_time is not None
                    and record.create_timestamp.timestamp() <= upstream_time)):
            break
        unchanged += 1
    if unchanged == 0:
        return False
    if unchanged >= RETRIES:
        return True
    failures = [e.dagster_event.step_failure_data for e in instance.all_logs(
        records[0].dagster_run.run_id, of_type=DagsterEventType.STEP_FAILURE)]
    return bool(failures) and all(f.error is not None and f.error.cls_name == "Failure"
                                  for f in failures)


def plan_reprocessing(instance: DagsterInstance, survey_root: SurveyRoot,
                      code_versions: dict[AssetKey, str | None],
                      labeller: str | LabellerIdentity | None,
                      tick: str, requires: AssetKey | None = None,
                      job_name: str = survey_job.name,
                      settings: dict | None = None,
                      missing: Callable[[str], list[str]] | None = None,
                      in_flight: set[str] | None = None) -> list[RunRequest]:
    """The run requests of one nightly tick, one per survey that needs re-processing. A
    survey a run is making (`surveys_in_flight`) is left to it. With `requires`, only
    surveys for which that asset has been materialised, and also those whose assets are older
    than its latest materialisation (a re-processed survey whose follow-up run failed). A
    survey whose last run failed on its data, or whose last `RETRIES` runs failed, with
    nothing changed since (`failed_as_is`) is not retried every night. With `missing` (the
    job's warehouse tables that hold no partition for a survey), also `missing`: a survey
    retired and put back as it was, whose runs Dagster still records. `in_flight`: the
    surveys a run is making, where the caller asked already (`surveys_in_flight`)."""
    requests = []
    in_flight = surveys_in_flight(instance) if in_flight is None else in_flight
    code = code_key(code_versions, labeller, settings)
    for survey in sorted(instance.get_dynamic_partitions(survey_partitions.name)):
        if survey in in_flight or not survey_root.has_folder(survey):
            continue
        upstream_time = None
        if requires is not None:
            recs = instance.fetch_materializations(
                AssetRecordsFilter(asset_key=requires, asset_partitions=[survey]), limit=1).records
            if not recs:
                continue
            upstream_time = recs[0].timestamp
        state = survey_state(survey_root, survey)
        if not state.ready:
            continue
        reasons = reprocess_reasons(instance, survey, state.fingerprint, code_versions, labeller,
                                    state.newest_input_change, upstream_time)
        gone = missing(survey) if missing is not None and "not processed" not in reasons else []
        if gone:
            reasons.append("missing: " + ", ".join(gone))
        if reasons and not failed_as_is(instance, job_name, survey, code,
                                        state.fingerprint if requires is None else None,
                                        upstream_time):  # run records only for candidates
            # a survey_job run: the inputs it was asked for
            tags = run_tags("nightly", code, state.fingerprint if requires is None else None,
                            "; ".join(reasons))
            requests.append(RunRequest(run_key=f"nightly:{tick}:{survey}", partition_key=survey,
                                       tags=tags))
    return requests


def root_skip(instance: DagsterInstance, survey_root: SurveyRoot) -> SkipReason | None:
    """The tick's skip reason where the survey root is missing, or holds none of the
    registered surveys' folders (a disk not mounted): nothing is planned then, and the tick
    says so rather than "up to date"."""
    registered = instance.get_dynamic_partitions(survey_partitions.name)
    gone = missing_root(survey_root, len(registered))
    if gone is None and registered and not any(survey_root.has_folder(s)
                                               for s in registered):
        gone = none_in_root(survey_root, len(registered))
    return SkipReason(gone) if gone is not None else None


def _absent(context: ScheduleEvaluationContext, survey_root: SurveyRoot) -> str:
    """The registered surveys without a folder, for the tick's skip reason (`absent_note`)."""
    return absent_note(survey_root, context.instance.get_dynamic_partitions(survey_partitions.name))


def in_flight_note(in_flight: set[str], shown: int = 5) -> str:
    """"; not looked at, a run of it under way: a, b" (or ""): a survey held by a run is not
    up to date, and a run that never ends holds it until `stale_run_s` has passed."""
    busy = sorted(in_flight)
    if not busy:
        return ""
    more = f" and {len(busy) - shown} more" if len(busy) > shown else ""
    return f"; not looked at, a run of it under way: {', '.join(busy[:shown])}{more}"


def job_code_versions(context: ScheduleEvaluationContext,
                      job_name: str = survey_job.name) -> dict[AssetKey, str | None]:
    """The current code version of every asset the job materialises."""
    return code_versions_of(context.repository_def, job_name)


@schedule(job=survey_job, cron_schedule="0 2 * * *", execution_timezone="UTC",
          default_status=DefaultScheduleStatus.RUNNING,
          description="02:00 UTC: re-process surveys whose inputs, code version or model changed.")
def nightly_reprocess(context: ScheduleEvaluationContext, survey_root: SurveyRoot,
                      extraction: ExtractionSettings, model_store: ModelStore,
                      warehouse: Warehouse):
    tick = (context.scheduled_execution_time or datetime.now(UTC)).strftime("%Y-%m-%d")
    skip = root_skip(context.instance, survey_root)
    if skip is not None:
        return skip
    labeller = labeller_identity(extraction, model_store)
    busy = surveys_in_flight(context.instance)  # one query, for the plan and the skip reason
    requests = plan_reprocessing(context.instance, survey_root, job_code_versions(context),
                                 labeller, tick,  # a fixed setting lets it run
                                 settings=survey_job_settings(extraction, survey_root),
                                 missing=lambda s: warehouse.missing(s, EXTRACTION_TABLES),
                                 in_flight=busy)
    return requests or SkipReason("every survey is up to date"
                                  + _absent(context, survey_root)
                                  + in_flight_note(busy))


@schedule(job=characterisation_job, cron_schedule="0 4 * * *", execution_timezone="UTC",
          default_status=DefaultScheduleStatus.RUNNING,
          description="04:00 UTC: characterise processed surveys not yet characterised with "
                      "the current code.")
def nightly_recharacterise(context: ScheduleEvaluationContext, survey_root: SurveyRoot,
                           characterisation: CharacterisationSettings, warehouse: Warehouse):
    tick = (context.scheduled_execution_time or datetime.now(UTC)).strftime("%Y-%m-%d")
    skip = root_skip(context.instance, survey_root)
    if skip is not None:
        return skip
    busy = surveys_in_flight(context.instance)
    requests = plan_reprocessing(context.instance, survey_root,
                                 job_code_versions(context, characterisation_job.name), None, tick,
                                 requires=AssetKey("joint_sets"),
                                 job_name=characterisation_job.name,
                                 settings=characterisation.model_dump(),  # a fix lets it run
                                 missing=lambda s: warehouse.missing(s, CHARACTERISATION_TABLES),
                                 in_flight=busy)
    return requests or SkipReason("every processed survey is characterised"
                                  + _absent(context, survey_root)
                                  + in_flight_note(busy))


survey_schedules = [nightly_reprocess, nightly_recharacterise]
