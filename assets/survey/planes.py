"""A plane per joint surface (RANSAC + least squares), floors set apart."""


import time

import numpy as np
from dagster import AssetExecutionContext, asset

from aras.io import PointCloud
from aras.labelling import LabelResult
from aras.pipeline import JointPlanes, fit_joints
from aras.synthetic.slope import FLOOR
from assets.survey.common import log_progress, survey_partitions, user_errors
from resources.settings import ExtractionSettings


@asset(partitions_def=survey_partitions, group_name="survey", code_version="11")
def joint_planes(context: AssetExecutionContext, survey_cloud: PointCloud, analysis_voxels: dict,
                 point_labels: LabelResult, joint_segments: np.ndarray,
                 extraction: ExtractionSettings) -> JointPlanes:
    started = time.perf_counter()
    with user_errors():
        jp = fit_joints(survey_cloud.local, analysis_voxels["grid"], analysis_voxels["features"],
                        point_labels, joint_segments, extraction.params(),
                        str(survey_cloud.source), log_progress(context))
    context.add_output_metadata({
        "duration_s": round(time.perf_counter() - started, 3),
        "n_joints": len(jp.planes), "joint_points": int((jp.point_joint >= 0).sum()),
        "floor_points": int((jp.point_class == FLOOR).sum()),
        "median_rmse_m": float(jp.planes["rmse_m"].median()),
    })
    return jp
