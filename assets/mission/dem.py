"""Stage 1: the site's DEM and area, validated (CRS, datum, nodata, extent)."""

# no `from __future__ import annotations`: Dagster reads the config and resource types at
# definition time.

import dagster as dg

from assets.mission.common import GROUP, png_md, site_partitions
from assets.survey.common import user_errors
from resources.mission import MissionStore


class DemConfig(dg.Config):
    vertical_datum: str | None = None  # "egm96" or "ellipsoid" when the DEM does not say


@dg.asset(partitions_def=site_partitions, group_name=GROUP, code_version="1")
def mission_dem(context: dg.AssetExecutionContext, config: DemConfig,
                mission_store: MissionStore) -> dg.MaterializeResult:
    from aras.missions.stages import stage_dem  # the planner: imported in the step, not at load

    site = context.partition_key
    with user_errors():  # the library's one-line message, not a traceback
        s = stage_dem(mission_store.dem(site), mission_store.area(site), config.vertical_datum,
                      mission_store.work(site))
    return dg.MaterializeResult(metadata={
        "crs": s["crs"], "vertical_datum": s["vertical_datum"], "pixel_m": s["pixel_m"],
        "area_m2": s["area_m2"], "height_range_m": str(s["height_range_m"]),
        "map": png_md(s["map_png"], "DEM")})
