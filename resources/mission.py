"""Where each site's DEM, area and planning work live (one folder per site partition)."""

from __future__ import annotations

from pathlib import Path

import dagster as dg


class MissionStore(dg.ConfigurableResource):
    """Site folders under `root`: <site>/dem.tif, optional <site>/area.geojson and
    <site>/power_log.csv (telemetry to fit the drone's power model, as `aras mission
    --power-log`), work files."""

    root: str = str(Path(__file__).resolve().parents[1] / "data" / "missions")  # as the others

    def site_dir(self, site: str) -> Path:
        return Path(self.root) / site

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
