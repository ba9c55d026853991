"""The one Dagster code location: both asset graphs, jobs, schedules, sensors, resources.

Resources are chosen per deployment by environment variables (ARAS_SURVEY_ROOT,
ARAS_WAREHOUSE, ARAS_DASK_ADDRESS, ARAS_MODEL_STORE, ARAS_MISSION_STORE, ARAS_DEVICE), so the
same definitions serve a laptop and a cluster.
"""

from __future__ import annotations

import os
from pathlib import Path

from dagster import Definitions

from assets.survey.checks import survey_checks
from assets.survey.compare import comparison_job, survey_comparison
from assets.survey.training import pointnet_finetuned, pointnet_model, training_set
from pipelines.jobs import characterisation_assets, characterisation_job, survey_assets, survey_job
from pipelines.mission import mission_assets, mission_jobs, mission_resources
from pipelines.schedules import survey_schedules
from pipelines.sensors import survey_sensors
from resources.compute import TileCompute
from resources.model import ComputeDevice, ModelStore
from resources.settings import CharacterisationSettings, ExtractionSettings
from resources.survey import SurveyRoot, Warehouse

REPO = Path(__file__).resolve().parents[1]


# Run config for runs started from the command line (demo, backfill): the console shows the
# assets' progress lines and warnings, not Dagster's DEBUG line per step event (the UI and
# the instance's event log keep every event either way).
QUIET_CONSOLE = {"loggers": {"console": {"config": {"log_level": "INFO"}}}}


def build_resources() -> dict:
    survey_root = SurveyRoot(root=os.environ["ARAS_SURVEY_ROOT"]) if os.environ.get(
        "ARAS_SURVEY_ROOT") else SurveyRoot()
    warehouse = Warehouse(root=os.environ["ARAS_WAREHOUSE"]) if os.environ.get(
        "ARAS_WAREHOUSE") else Warehouse()
    return {
        "survey_root": survey_root,
        "warehouse": warehouse,
        "extraction": ExtractionSettings(),
        "characterisation": CharacterisationSettings(),
        "tile_compute": TileCompute(dask_address=os.environ.get("ARAS_DASK_ADDRESS", "")),
        "model_store": ModelStore(root=os.environ.get("ARAS_MODEL_STORE", str(REPO / "data" / "models"))),
        "compute_device": ComputeDevice(device=os.environ.get("ARAS_DEVICE", "cpu")),
        **mission_resources,
    }


def build_definitions() -> Definitions:
    """The code location, its resources read from the environment now (a command run in a
    process that imported this module earlier, a test, takes the environment it runs in)."""
    return Definitions(
        assets=[*survey_assets, *characterisation_assets, survey_comparison, *mission_assets,
                training_set, pointnet_model, pointnet_finetuned],
        asset_checks=survey_checks,
        jobs=[survey_job, characterisation_job, comparison_job, *mission_jobs],
        schedules=survey_schedules,
        sensors=survey_sensors,
        resources=build_resources(),
    )


defs = build_definitions()
