"""Joint points (and what the labeller called road, apart) into individual planar surfaces."""


import time

import numpy as np
from dagster import AssetExecutionContext, asset

from aras.labelling import LabelResult
from aras.pipeline import segment
from assets.survey.common import survey_partitions, user_errors
from resources.settings import ExtractionSettings


@asset(partitions_def=survey_partitions, group_name="survey", code_version="3")
@user_errors()
def joint_segments(context: AssetExecutionContext, analysis_voxels: dict, point_labels: LabelResult,
                   extraction: ExtractionSettings) -> np.ndarray:
    """Segment id per analysis voxel (-1 for none)."""
    started = time.perf_counter()
    params = extraction.params()
    seg = segment(analysis_voxels["grid"], analysis_voxels["features"], point_labels, params)
    context.add_output_metadata({
        "duration_s": round(time.perf_counter() - started, 3), "n_segments": int(seg.max() + 1),
        "method": params.segmentation})
    return seg
