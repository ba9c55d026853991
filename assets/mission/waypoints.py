"""Stage 2: photo lines (area grid, bench centrelines, face passes) at the target GSD."""

# no `from __future__ import annotations`: Dagster reads the config and resource types at
# definition time.

from typing import TYPE_CHECKING

import dagster as dg

from aras.errors import ParameterError
from assets.mission.common import GROUP, site_partitions
from assets.mission.dem import mission_dem
from assets.survey.common import user_errors
from resources.mission import MissionStore

if TYPE_CHECKING:
    from aras.missions.plan import MissionSettings


class WaypointConfig(dg.Config):
    gsd: float = 0.01
    drone: str = "mavic-pro"
    mode: str = "benches"  # area | benches | faces | benches+faces
    forward_overlap: float = 0.8
    side_overlap: float = 0.8
    height_cap: float = 120.0
    vertical_datum: str | None = None
    home: list[float] | None = None  # take-off point E, N in the DEM CRS (as --home)


def _settings(config: WaypointConfig) -> "MissionSettings":
    from aras.missions.plan import MissionSettings

    values = config.model_dump()
    if values["home"] is not None:
        if len(values["home"]) != 2:
            raise ParameterError(f"home must be two numbers, E and N, not {values['home']}")
        values["home"] = tuple(values["home"])
    return MissionSettings(**values)


@dg.asset(partitions_def=site_partitions, group_name=GROUP, code_version="2", deps=[mission_dem])
def mission_waypoints(context: dg.AssetExecutionContext, config: WaypointConfig,
                      mission_store: MissionStore) -> dg.MaterializeResult:
    from aras.missions.stages import stage_waypoints  # the planner: imported in the step, not at load

    site = context.partition_key
    with user_errors():  # the library's one-line message, not a traceback
        s = stage_waypoints(mission_store.dem(site), mission_store.area(site),
                            mission_store.work(site), _settings(config))
    return dg.MaterializeResult(metadata={k: dg.MetadataValue.float(float(v)) if
                                          isinstance(v, float) else v for k, v in s.items()})
