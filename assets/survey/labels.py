"""Joint / non-joint labels per analysis voxel (the labeller slot)."""


import time

import numpy as np
from dagster import AssetExecutionContext, asset

from aras.labelling import LabelResult, label_voxels
from aras.synthetic.slope import CLASS_NAMES
from assets.survey.common import survey_partitions, user_errors
from resources.model import ComputeDevice, ModelStore, labeller_for
from resources.settings import ExtractionSettings


@asset(partitions_def=survey_partitions, group_name="survey", code_version="2")
@user_errors()
def point_labels(context: AssetExecutionContext, analysis_voxels: dict,
                 extraction: ExtractionSettings, compute_device: ComputeDevice,
                 model_store: ModelStore) -> LabelResult:
    """The labeller's class per analysis voxel, on the `compute_device` resource's device,
    with the weights the `extraction` resource's `model` names."""
    started = time.perf_counter()
    labeller = labeller_for(extraction, model_store, str(compute_device.torch_device()))
    device = getattr(labeller, "device", None)  # the geometric labeller runs on no device
    grid = analysis_voxels["grid"]
    result = label_voxels(labeller, grid.centres, analysis_voxels["features"], grid.size)
    counts = np.bincount(result.cls, minlength=5)
    context.add_output_metadata({
        "duration_s": round(time.perf_counter() - started, 3),
        "labeller": result.labeller, "labeller_sha256": result.labeller_sha256 or "none",
        "device": str(device) if device is not None else "none",
        "joint_fraction": float(result.is_joint.mean()),
        **{f"voxels_{CLASS_NAMES[c]}": int(n) for c, n in enumerate(counts)},
    })
    return result
