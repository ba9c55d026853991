"""The mission assets materialize in-process for a site partition and embed their figures."""

from __future__ import annotations

import shutil

import dagster as dg

from pipelines.mission import (
    mission_assets,
    mission_job,
    mission_jobs,
    mission_partitions,
    mission_resources,
)
from resources.mission import MissionStore


def test_mission_graph_materializes_a_site(pit_tif, tmp_path):
    root = tmp_path / "missions"
    (root / "pit").mkdir(parents=True)
    shutil.copy(pit_tif, root / "pit" / "dem.tif")
    assert mission_partitions.name == "site" and mission_job in mission_jobs
    assert set(mission_resources) == {"mission_store"}
    instance = dg.DagsterInstance.ephemeral()
    instance.add_dynamic_partitions("site", ["pit"])
    run_config = {"ops": {"mission_tour": {"config": {"compare": False}}}}
    result = dg.materialize(mission_assets, partition_key="pit", instance=instance,
                            resources={"mission_store": MissionStore(root=str(root))},
                            run_config=run_config)
    assert result.success
    mats = {e.asset_key.path[-1]: e.event_specific_data.materialization
            for e in result.get_asset_materialization_events()}
    meta = mats["mission_exports"].metadata
    assert meta["map"].value.startswith("![map](data:image/png;base64,")
    assert meta["altitude_profile"].value.startswith("![profile](data:image/png;base64,")
    assert (root / "pit" / "work" / "mission" / "sortie_01.plan").exists()
    dg.Definitions(assets=mission_assets, jobs=mission_jobs,
                   resources=mission_resources).resolve_job_def("mission_job")
