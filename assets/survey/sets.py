"""Joint sets: orientation, Fisher statistics and spacing per set."""


import time

from dagster import AssetExecutionContext, MetadataValue, asset

from aras.io import PointCloud
from aras.outputs import format_set_table
from aras.pipeline import JointPlanes, JointSets, group_sets
from assets.survey.common import survey_partitions, user_errors
from resources.settings import ExtractionSettings
from resources.survey import Warehouse


@asset(partitions_def=survey_partitions, group_name="survey", code_version="6")
@user_errors()
def joint_sets(context: AssetExecutionContext, survey_cloud: PointCloud, joint_planes: JointPlanes,
               extraction: ExtractionSettings, warehouse: Warehouse) -> JointSets:
    """The survey's joint sets. Its characterisation in the warehouse, of the joints these
    replace, goes (`Warehouse.forget_characterisation`), here upstream of the tables and of
    every characterisation asset, so a run that makes both never removes its own:
    `characterisation_job` makes it again for these joints."""
    started = time.perf_counter()
    js = group_sets(joint_planes, survey_cloud.origin, extraction.params(),
                    survey_cloud.georeferenced)
    gone = warehouse.forget_characterisation(context.partition_key, context.log.warning)
    if gone:
        context.log.info(f"removed the characterisation of the joints replaced: {', '.join(gone)}")
    if not survey_cloud.georeferenced:
        context.log.warning("cloud not georeferenced: dip directions are left blank")
    context.add_output_metadata({
        "duration_s": round(time.perf_counter() - started, 3),
        "n_sets": len(js.sets), "n_joints": len(js.joints),
        "unassigned_joints": int((js.joints["set_id"] < 0).sum()),
        "set_table": MetadataValue.md(format_set_table(js.sets, js.spacing)),
    })
    return js
