"""Shared fixtures: one synthetic pit DEM and one planned mission, built once per session."""

from __future__ import annotations

from pathlib import Path

import pytest

from aras.missions.plan import MissionSettings, plan_mission
from aras.missions.synthetic_dem import PitSpec, make_pit, write_pit


@pytest.fixture(scope="session")
def pit():
    return make_pit(PitSpec())


@pytest.fixture(scope="session")
def pit_tif(pit, tmp_path_factory) -> Path:
    return write_pit(pit, tmp_path_factory.mktemp("dem") / "pit.tif")


@pytest.fixture(scope="session")
def mission(pit_tif, tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("mission") / "out"
    rep = plan_mission(pit_tif, out, MissionSettings(gsd=0.01, mode="benches+faces",
                                                     compare=False))
    return out, rep


@pytest.fixture(scope="session")
def wpml_mission(pit_tif, tmp_path_factory) -> tuple[Path, dict]:
    """A mission for a drone that flies DJI WPML (the Mavic Pro's gets no .kmz)."""
    out = tmp_path_factory.mktemp("wpml") / "out"
    rep = plan_mission(pit_tif, out, MissionSettings(gsd=0.01, mode="benches",
                                                     drone="mavic-3-enterprise", compare=False))
    return out, rep


@pytest.fixture(scope="session")
def faces_mission(pit_tif, tmp_path_factory) -> tuple[Path, dict]:
    """Face passes only, for a drone that flies every export (.plan, .waypoints, .kmz, CSV)."""
    out = tmp_path_factory.mktemp("faces") / "out"
    rep = plan_mission(pit_tif, out, MissionSettings(gsd=0.01, mode="faces",
                                                     drone="mavic-3-enterprise", compare=False))
    return out, rep
