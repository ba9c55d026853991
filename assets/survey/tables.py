"""The survey's results in the warehouse: Parquet partitions and per-survey files."""


import base64
import time

import numpy as np
from dagster import AssetExecutionContext, MaterializeResult, MetadataValue, asset

from aras.io import PointCloud
from aras.labelling import LabelResult
from aras.lasout import write_las
from aras.outputs import format_set_table
from aras.pipeline import JointPlanes, JointSets
from aras.stereonet import save_stereonet
from assets.survey.common import survey_partitions
from resources.survey import Warehouse


def _write(context: AssetExecutionContext, warehouse: Warehouse, table: str, js: JointSets,
           labels: LabelResult | None = None) -> MaterializeResult:
    started = time.perf_counter()
    df = getattr(js, table)
    meta = {"aras.labeller": labels.labeller} if labels is not None else None
    path = warehouse.write(table, context.partition_key, df, meta)
    return MaterializeResult(metadata={
        "duration_s": round(time.perf_counter() - started, 3),
        "path": MetadataValue.path(str(path)), "rows": len(df),
        "preview": MetadataValue.md(df.head(20).to_markdown(index=False)),
    })


@asset(partitions_def=survey_partitions, group_name="survey", code_version="1")
def sets(context: AssetExecutionContext, joint_sets: JointSets, point_labels: LabelResult,
         warehouse: Warehouse) -> MaterializeResult:
    """`sets` table: set_id, dip_deg, dip_direction_deg, normal_*, n_joints, n_points, fisher_k,
    alpha95_deg."""
    result = _write(context, warehouse, "sets", joint_sets, point_labels)
    result.metadata["set_table"] = MetadataValue.md(
        format_set_table(joint_sets.sets, joint_sets.spacing))
    return result


@asset(partitions_def=survey_partitions, group_name="survey", code_version="1")
def joints(context: AssetExecutionContext, joint_sets: JointSets, point_labels: LabelResult,
           warehouse: Warehouse) -> MaterializeResult:
    """`joints` table: one row per joint plane, in the input's coordinates."""
    return _write(context, warehouse, "joints", joint_sets, point_labels)


@asset(partitions_def=survey_partitions, group_name="survey", code_version="1")
def spacing(context: AssetExecutionContext, joint_sets: JointSets, point_labels: LabelResult,
            warehouse: Warehouse) -> MaterializeResult:
    """`spacing` table: FP and NP spacing statistics per set."""
    return _write(context, warehouse, "spacing", joint_sets, point_labels)


@asset(partitions_def=survey_partitions, group_name="survey", code_version="1")
def survey_files(context: AssetExecutionContext, survey_cloud: PointCloud, joint_planes: JointPlanes,
                 joint_sets: JointSets, warehouse: Warehouse) -> MaterializeResult:
    """labelled.laz (class, joint_id, set_id per input point) and stereonet.png."""
    started = time.perf_counter()
    out = warehouse.files_dir(context.partition_key)
    write_las(out / "labelled.laz", survey_cloud.xyz, rgb=survey_cloud.rgb,
              classification=joint_planes.point_class,
              extra={"joint_id": joint_planes.point_joint.astype(np.int32),
                     "set_id": joint_sets.point_set}, crs_wkt=survey_cloud.crs_wkt)
    j, s = joint_sets.joints, joint_sets.sets
    png = save_stereonet(out / "stereonet.png", j[["normal_x", "normal_y", "normal_z"]].to_numpy(),
                         j["set_id"].to_numpy(), s[["normal_x", "normal_y", "normal_z"]].to_numpy(),
                         j["n_points"].to_numpy(dtype=float), f"survey {context.partition_key}")
    encoded = base64.b64encode(png.read_bytes()).decode()
    return MaterializeResult(metadata={
        "duration_s": round(time.perf_counter() - started, 3),
        "labelled_cloud": MetadataValue.path(str(out / "labelled.laz")),
        "stereonet": MetadataValue.md(f"![stereonet](data:image/png;base64,{encoded})"),
        "n_points": len(survey_cloud),
    })
