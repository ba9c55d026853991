"""Where each site's DEM, area and planning work live (one folder per site partition)."""

from __future__ import annotations

import os
from pathlib import Path

import dagster as dg

DEFAULT_ROOT = Path(__file__).resolve().parents[1] / "data" / "missions"


class MissionStore(dg.ConfigurableResource):
    """Site folders under `root`: <site>/dem.tif, optional <site>/area.geojson and
    <site>/power_log.csv (telemetry to fit the drone's power model, as `aras mission
    --power-log`), work files.

    Its root is the one configured, else `$ARAS_MISSION_STORE`, else `data/missions/`, as
    the other stores take `ARAS_SURVEY_ROOT`, `ARAS_WAREHOUSE` and `ARAS_MODEL_STORE`. The
    variable is read when the store is used: the code location's `mission_resources` are
    built when `pipelines.mission` is first imported, and a command or test that sets it
    later (then calls `build_definitions`) must still find its sites there.
    """

    root: str = ""  # "": $ARAS_MISSION_STORE, else data/missions/ in the repository

    def root_dir(self) -> Path:
        return Path(self.root or os.environ.get("ARAS_MISSION_STORE") or DEFAULT_ROOT)

    def site_dir(self, site: str) -> Path:
        return self.root_dir() / site

    def dem(self, site: str) -> Path:
        return self.site_dir(site) / "dem.tif"

    def area(self, site: str) -> Path | None:
        p = self.site_dir(site) / "area.geojson"
        return p if p.exists() else None

    def power_log(self, site: str) -> Path | None:
        p = self.site_dir(site) / "power_log.csv"
        return p if p.exists() else None

    def work(self, site: str) -> Path:
        """The site's work folder; the stages make it when they first write there, so a
        site whose DEM is refused leaves none behind."""
        return self.site_dir(site) / "work"
