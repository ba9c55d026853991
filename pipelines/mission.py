"""Mission planning graph: DEM -> waypoints -> tour -> sorties -> exports, per site."""

from __future__ import annotations

import dagster as dg

from assets.mission.common import site_partitions
from assets.mission.dem import mission_dem
from assets.mission.exports import mission_exports
from assets.mission.sorties import mission_sorties
from assets.mission.tour import mission_tour
from assets.mission.waypoints import mission_waypoints
from resources.mission import MissionStore

mission_assets = [mission_dem, mission_waypoints, mission_tour, mission_sorties, mission_exports]
mission_partitions = site_partitions
mission_job = dg.define_asset_job("mission_job", selection=dg.AssetSelection.assets(
    *mission_assets), partitions_def=site_partitions)
mission_jobs = [mission_job]
mission_resources = {"mission_store": MissionStore()}
