"""Stage 3: the energy-optimised tour (default solver), with the GA and parallel order."""

# no `from __future__ import annotations`: Dagster reads the config and resource types at
# definition time.

import dagster as dg

from assets.mission.common import GROUP, site_partitions
from assets.mission.waypoints import mission_waypoints
from assets.survey.common import user_errors
from resources.mission import MissionStore


class TourConfig(dg.Config):
    solver: str = "fast-tsp"  # fast-tsp | ga | parallel
    compare: bool = True
    ga_iterations: int = 10_000
    seed: int = 0
    wind_e: float = 0.0  # m/s towards East
    wind_n: float = 0.0
    transit_speed: float | None = None


@dg.asset(partitions_def=site_partitions, group_name=GROUP, code_version="3", deps=[mission_waypoints])
def mission_tour(context: dg.AssetExecutionContext, config: TourConfig,
                 mission_store: MissionStore) -> dg.MaterializeResult:
    from aras.missions.stages import stage_tour  # the planner: imported in the step, not at load

    site = context.partition_key
    with user_errors():  # the library's one-line message, not a traceback
        s = stage_tour(mission_store.dem(site), mission_store.area(site), mission_store.work(site),
                       mission_store.power_log(site), **config.model_dump())
    table = "| solver | energy (kJ) | time (min) | solve (s) |\n|---|---|---|---|\n" + "\n".join(
        f"| {k} | {v['energy_kj']:.1f} | {v['time_min']:.1f} | {v['solve_s']:.2f} |"
        for k, v in s["tours"].items())
    return dg.MaterializeResult(metadata={"tours": dg.MetadataValue.md(table),
                                          "parallel_grid": str(s["baseline"])})
