"""The one Dagster code location: both asset graphs, jobs, schedules, sensors, resources.

Resources are chosen per deployment by environment variables (ARAS_SURVEY_ROOT,
ARAS_WAREHOUSE, ARAS_DASK_ADDRESS), so the same definitions serve a laptop and a cluster.
"""

from __future__ import annotations

import os

from dagster import Definitions, load_assets_from_modules

from assets.survey import ingest, labels, planes, segments, sets, tables, tiling
from pipelines.jobs import survey_job
from pipelines.mission import mission_assets, mission_jobs, mission_resources
from resources.compute import TileCompute
from resources.settings import ExtractionSettings
from resources.survey import SurveyRoot, Warehouse

survey_assets = load_assets_from_modules([ingest, tiling, labels, segments, planes, sets, tables])


def build_resources() -> dict:
    survey_root = SurveyRoot(root=os.environ["ARAS_SURVEY_ROOT"]) if os.environ.get(
        "ARAS_SURVEY_ROOT") else SurveyRoot()
    warehouse = Warehouse(root=os.environ["ARAS_WAREHOUSE"]) if os.environ.get(
        "ARAS_WAREHOUSE") else Warehouse()
    return {
        "survey_root": survey_root,
        "warehouse": warehouse,
        "extraction": ExtractionSettings(),
        "tile_compute": TileCompute(dask_address=os.environ.get("ARAS_DASK_ADDRESS", "")),
        **mission_resources,
    }


defs = Definitions(
    assets=[*survey_assets, *mission_assets],
    jobs=[survey_job, *mission_jobs],
    resources=build_resources(),
)
