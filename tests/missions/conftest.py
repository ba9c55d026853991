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


def _planned(pit_tif: Path, tmp_path_factory, name: str, **settings) -> tuple[Path, dict]:  # noqa: ANN001
    """A mission planned over the session's pit into a folder of its own: (out, report)."""
    out = tmp_path_factory.mktemp(name) / "out"
    return out, plan_mission(pit_tif, out, MissionSettings(gsd=0.01, compare=False, **settings))


@pytest.fixture(scope="session")
def mission(pit_tif, tmp_path_factory) -> tuple[Path, dict]:
    return _planned(pit_tif, tmp_path_factory, "mission", mode="benches+faces")


@pytest.fixture(scope="session")
def wpml_mission(pit_tif, tmp_path_factory) -> tuple[Path, dict]:
    """A mission for a drone that flies DJI WPML (the Mavic Pro's gets no .kmz)."""
    return _planned(pit_tif, tmp_path_factory, "wpml", mode="benches",
                    drone="mavic-3-enterprise")


@pytest.fixture(scope="session")
def faces_mission(pit_tif, tmp_path_factory) -> tuple[Path, dict]:
    """Face passes only, for a drone that flies every export (.plan, .waypoints, .kmz, CSV)."""
    return _planned(pit_tif, tmp_path_factory, "faces", mode="faces", drone="mavic-3-enterprise")
