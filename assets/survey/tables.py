"""The survey's results in the warehouse: Parquet partitions and per-survey files."""


import base64
import time

from dagster import AssetExecutionContext, MaterializeResult, MetadataValue, asset

from aras.compare import site_of
from aras.errors import InputError
from aras.io import PointCloud
from aras.labelling import LabelResult
from aras.outputs import (
    LABELLED_CLOUD,
    format_set_table,
    labeller_metadata,
    stereonet_for,
    write_labelled_cloud,
)
from aras.pipeline import JointPlanes, JointSets
from assets.survey.common import survey_partitions, user_errors
from resources.survey import SurveyRoot, Warehouse

RUN_KEY = "aras.joint_sets_run"  # the run whose joint sets a survey's tables were written from
SITE_KEY = "aras.site"  # the site the survey was processed under (`aras.compare.site_of`)


def _joint_sets_run(context: AssetExecutionContext) -> str:
    """The run of the latest `joint_sets` materialisation of this survey (this run's, in a
    survey_job run; an earlier one when only a table is materialised again)."""
    from dagster import AssetKey, AssetRecordsFilter

    records = context.instance.fetch_materializations(AssetRecordsFilter(
        asset_key=AssetKey("joint_sets"), asset_partitions=[context.partition_key]), limit=1).records
    return records[0].run_id if records else context.run_id


def _site(context: AssetExecutionContext, survey_root: SurveyRoot) -> dict[str, str]:
    """The survey's site, kept with its tables (`SITE_KEY`): once its folder is gone
    (renamed, archived) its site.txt is too, and its site told from its id alone moved it to
    another site's comparison. None recorded, and said, where site.txt cannot be read."""
    survey = context.partition_key
    try:
        return {SITE_KEY: site_of(survey, survey_root.survey_dir(survey))}
    except InputError as exc:
        context.log.warning(f"survey {survey}: its site is not recorded with its tables: {exc}")
        return {}


def _write(context: AssetExecutionContext, warehouse: Warehouse, table: str, js: JointSets,
           labels: LabelResult, survey_root: SurveyRoot) -> MaterializeResult:
    started = time.perf_counter()
    df = getattr(js, table)
    # the Parquet key-value metadata `aras extract` writes too: labeller and source; and the
    # run that made the joint sets these rows come from, so that a reader tells tables of one
    # extraction from a mix a failed re-run left
    meta = {**labeller_metadata(labels.labeller, labels.labeller_sha256),
            "aras.source": str(survey_root.cloud_path(context.partition_key)),
            RUN_KEY: _joint_sets_run(context), **_site(context, survey_root)}
    path = warehouse.write(table, context.partition_key, df, meta)
    return MaterializeResult(metadata={
        "duration_s": round(time.perf_counter() - started, 3),
        "path": MetadataValue.path(str(path)), "rows": len(df),
        "preview": MetadataValue.md(df.head(20).to_markdown(index=False)),
    })


@asset(partitions_def=survey_partitions, group_name="survey", code_version="2")
@user_errors()
def sets(context: AssetExecutionContext, joint_sets: JointSets, point_labels: LabelResult,
         warehouse: Warehouse, survey_root: SurveyRoot) -> MaterializeResult:
    """`sets` table: set_id, dip_deg, dip_direction_deg, normal_*, n_joints, n_points, fisher_k,
    alpha95_deg."""
    result = _write(context, warehouse, "sets", joint_sets, point_labels, survey_root)
    result.metadata["set_table"] = MetadataValue.md(
        format_set_table(joint_sets.sets, joint_sets.spacing))
    return result


@asset(partitions_def=survey_partitions, group_name="survey", code_version="2")
@user_errors()
def joints(context: AssetExecutionContext, joint_sets: JointSets, point_labels: LabelResult,
           warehouse: Warehouse, survey_root: SurveyRoot) -> MaterializeResult:
    """`joints` table: one row per joint plane, in the input's coordinates."""
    return _write(context, warehouse, "joints", joint_sets, point_labels, survey_root)


@asset(partitions_def=survey_partitions, group_name="survey", code_version="2")
@user_errors()
def spacing(context: AssetExecutionContext, joint_sets: JointSets, point_labels: LabelResult,
            warehouse: Warehouse, survey_root: SurveyRoot) -> MaterializeResult:
    """`spacing` table: FP and NP spacing statistics per set."""
    return _write(context, warehouse, "spacing", joint_sets, point_labels, survey_root)


@asset(partitions_def=survey_partitions, group_name="survey", code_version="4")
@user_errors()
def survey_files(context: AssetExecutionContext, survey_cloud: PointCloud, joint_planes: JointPlanes,
                 joint_sets: JointSets, warehouse: Warehouse) -> MaterializeResult:
    """labelled.laz (class, joint_id, set_id per input point) and stereonet.png."""
    started = time.perf_counter()
    out = warehouse.files_dir(context.partition_key)
    write_labelled_cloud(out / LABELLED_CLOUD, survey_cloud, joint_planes.point_class,
                         joint_planes.point_joint, joint_sets.point_set)
    png = stereonet_for(joint_sets.joints, joint_sets.sets, out / "stereonet.png",
                        f"survey {context.partition_key}")
    encoded = base64.b64encode(png.read_bytes()).decode()
    return MaterializeResult(metadata={
        "duration_s": round(time.perf_counter() - started, 3),
        "labelled_cloud": MetadataValue.path(str(out / LABELLED_CLOUD)),
        "stereonet": MetadataValue.md(f"![stereonet](data:image/png;base64,{encoded})"),
        "n_points": len(survey_cloud),
    })
