"""Joint sets: orientation, Fisher statistics and spacing per set."""


import time

from dagster import AssetExecutionContext, MetadataValue, asset

from aras.io import PointCloud
from aras.outputs import format_set_table
from aras.pipeline import JointPlanes, JointSets, group_sets
from assets.survey.common import survey_partitions, user_errors
from resources.settings import ExtractionSettings


@asset(partitions_def=survey_partitions, group_name="survey", code_version="4")
@user_errors()
def joint_sets(context: AssetExecutionContext, survey_cloud: PointCloud, joint_planes: JointPlanes,
               extraction: ExtractionSettings) -> JointSets:
    started = time.perf_counter()
    js = group_sets(joint_planes, survey_cloud.origin, extraction.params(),
                    survey_cloud.georeferenced)
    if not survey_cloud.georeferenced:
        context.log.warning("cloud not georeferenced: dip directions are left blank")
    context.add_output_metadata({
        "duration_s": round(time.perf_counter() - started, 3),
        "n_sets": len(js.sets), "n_joints": len(js.joints),
        "unassigned_joints": int((js.joints["set_id"] < 0).sum()),
        "set_table": MetadataValue.md(format_set_table(js.sets, js.spacing)),
    })
    return js
