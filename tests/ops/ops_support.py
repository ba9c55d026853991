"""Names and builders the ops tests share (conftest holds the session fixture)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from dagster import Definitions

from aras.lasout import write_las
from assets.survey.checks import survey_checks
from assets.survey.compare import comparison_job, survey_comparison
from pipelines.definitions import characterisation_assets, survey_assets
from pipelines.jobs import characterisation_job, survey_job
from pipelines.schedules import nightly_recharacterise, nightly_reprocess
from pipelines.sensors import survey_sensors
from resources.compute import TileCompute
from resources.model import ComputeDevice, ModelStore
from resources.settings import CharacterisationSettings, ExtractionSettings
from resources.survey import SurveyRoot, Warehouse

A, B, BAD = "siteX__2026-01-05", "siteX__2026-02-09", "bad"


def write_wall(folder: Path, n: int = 4000) -> Path:
    """One smooth planar wall: points, but no joint sets."""
    rng = np.random.default_rng(0)
    u, v = rng.uniform(0, 8, n), rng.uniform(0, 6, n)
    xyz = np.c_[u, 0.3 * v, v] + rng.normal(0, 0.003, (n, 3)) + [500000.0, 4000000.0, 300.0]
    folder.mkdir(parents=True, exist_ok=True)
    return write_las(folder / "cloud.laz", xyz)


def make_resources(root: Path, wh: Path, tile_compute: TileCompute | None = None) -> dict:
    return {"survey_root": SurveyRoot(root=str(root)), "warehouse": Warehouse(root=str(wh)),
            "extraction": ExtractionSettings(labeller="geometric"),
            "characterisation": CharacterisationSettings(),
            "tile_compute": tile_compute or TileCompute(), "compute_device": ComputeDevice(),
            "model_store": ModelStore()}


def make_defs(resources: dict) -> Definitions:
    return Definitions(assets=[*survey_assets, *characterisation_assets, survey_comparison],
                       asset_checks=survey_checks,
                       jobs=[survey_job, characterisation_job, comparison_job],
                       schedules=[nightly_reprocess, nightly_recharacterise],
                       sensors=survey_sensors, resources=resources)
