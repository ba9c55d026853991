"""Stage 5: QGC .plan / .waypoints, DJI WPML .kmz, Litchi CSV, GeoJSON, KML and the report."""

# no `from __future__ import annotations`: Dagster reads the config and resource types at
# definition time.

import dagster as dg

from assets.mission.common import GROUP, png_md, site_partitions
from assets.mission.sorties import mission_sorties
from assets.survey.common import user_errors
from resources.mission import MissionStore


class ExportConfig(dg.Config):
    firmware: str = "px4"  # px4 | ardupilot (QGC .plan firmwareType)


@dg.asset(partitions_def=site_partitions, group_name=GROUP, code_version="2", deps=[mission_sorties])
def mission_exports(context: dg.AssetExecutionContext, config: ExportConfig,
                    mission_store: MissionStore) -> dg.MaterializeResult:
    from aras.missions.stages import stage_exports  # the planner: imported in the step, not at load

    site = context.partition_key
    with user_errors():  # the library's one-line message, not a traceback
        s = stage_exports(mission_store.dem(site), mission_store.area(site),
                          mission_store.work(site), mission_store.power_log(site),
                          **config.model_dump())
    return dg.MaterializeResult(metadata={
        "out_dir": dg.MetadataValue.path(s["out_dir"]),
        "files": dg.MetadataValue.json(s["files"]),
        "batteries": s["report"]["batteries_needed"],
        "map": png_md(s["map_png"], "map"),
        "altitude_profile": png_md(s["profile_png"], "profile")})
