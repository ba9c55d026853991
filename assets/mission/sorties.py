"""Stage 4: battery-sized sorties with take-off, return-to-home and the reserve."""

# no `from __future__ import annotations`: Dagster reads the config and resource types at
# definition time.

import dagster as dg

from assets.mission.common import GROUP, png_md, site_partitions
from assets.mission.tour import mission_tour
from assets.survey.common import user_errors
from resources.mission import MissionStore


class SortieConfig(dg.Config):
    reserve: float = 0.2
    agl_floor: float | None = None


@dg.asset(partitions_def=site_partitions, group_name=GROUP, code_version="1", deps=[mission_tour])
def mission_sorties(context: dg.AssetExecutionContext, config: SortieConfig,
                    mission_store: MissionStore) -> dg.MaterializeResult:
    from aras.missions.stages import stage_sorties  # the planner: imported in the step, not at load

    site = context.partition_key
    with user_errors():  # the library's one-line message, not a traceback
        s = stage_sorties(mission_store.dem(site), mission_store.area(site),
                          mission_store.work(site), mission_store.power_log(site),
                          **config.model_dump())
    return dg.MaterializeResult(metadata={
        "batteries": len(s["sorties"]),
        "energy_kj": [round(x["energy_j"] / 1000, 1) for x in s["sorties"]],
        "map": png_md(s["map_png"], "map"), "altitude_profile": png_md(s["profile_png"],
                                                                       "profile")})
