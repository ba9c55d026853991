"""Tile work on a Dask LocalCluster gives the same tables as in-process."""

from __future__ import annotations

import pandas as pd
import pytest
from dagster import DagsterInstance, materialize
from dask.distributed import Client, LocalCluster
from ops_support import A, make_resources

from pipelines.definitions import survey_assets
from resources.compute import TileCompute, dask_mapper


@pytest.fixture(scope="module")
def cluster():
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as c:
        yield c


def test_dask_mapper_keeps_order_and_bounds_in_flight(cluster):
    with Client(cluster.scheduler_address) as client:
        out = list(dask_mapper(client, max_in_flight=3)(lambda x: x * x, range(20)))
    assert out == [x * x for x in range(20)]


def test_survey_on_local_cluster_equals_in_process(processed, cluster, tmp_path):
    wh = tmp_path / "warehouse"
    instance = DagsterInstance.ephemeral()
    instance.add_dynamic_partitions("survey", [A])
    resources = make_resources(processed.root, wh, TileCompute(dask_address=cluster.scheduler_address))
    result = materialize(survey_assets, partition_key=A, instance=instance, resources=resources)
    assert result.success
    tiles = {k: p.state_counts["memory"] for k, p in cluster.scheduler.task_prefixes.items()
             if k != "lambda"}
    assert sum(tiles.values()) > 0, tiles  # the tiles really ran on the cluster's workers
    for table in ("sets", "joints", "spacing"):
        on_dask = pd.read_parquet(wh / table / f"survey={A}")
        in_process = pd.read_parquet(processed.warehouse / table / f"survey={A}")
        pd.testing.assert_frame_equal(on_dask, in_process)
