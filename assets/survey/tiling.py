"""Voxel tiling and local geometry (normals, curvature) of the survey's cloud."""


import time

import numpy as np
from dagster import AssetExecutionContext, asset

from aras.io import PointCloud
from aras.pipeline import analyse_geometry, feature_tile_m
from assets.survey.common import log_progress, survey_partitions, user_errors
from resources.compute import TileCompute
from resources.settings import ExtractionSettings


@asset(partitions_def=survey_partitions, group_name="survey", code_version="1")
@user_errors()
def analysis_voxels(context: AssetExecutionContext, survey_cloud: PointCloud,
                    extraction: ExtractionSettings, tile_compute: TileCompute) -> dict:
    """Analysis voxels with features, computed tile by tile (in-process or on Dask)."""
    started = time.perf_counter()
    params = extraction.params()
    grid, feats = analyse_geometry(survey_cloud.local, params, tile_compute.mapper(),
                                   log_progress(context), survey_cloud.rgb)
    context.add_output_metadata({
        "duration_s": round(time.perf_counter() - started, 3),
        "n_voxels": len(grid.centres), "voxel_m": grid.size,  # as used: see analysis_voxel_size
        "tile_m": feature_tile_m(params, grid.size),
        "median_curvature": float(np.median(feats.curv_small)),
    })
    return {"grid": grid, "features": feats}
