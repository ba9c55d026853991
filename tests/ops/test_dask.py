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


class _RecordingClient:
    """A client that runs each task at once and records how many were submitted and not yet
    taken (what the scheduler would hold), and what was cancelled."""

    def __init__(self):
        self.ahead, self.most_ahead, self.cancelled = 0, 0, []

    def submit(self, fn, item, pure=False):
        client, value = self, fn(item)
        self.ahead += 1
        self.most_ahead = max(self.most_ahead, self.ahead)

        class Future:
            def result(self):
                client.ahead -= 1
                return value
        return Future()

    def cancel(self, futures):
        self.cancelled += futures


def test_dask_mapper_holds_at_most_max_in_flight_and_cancels_the_rest_on_stop():
    client = _RecordingClient()
    out = list(dask_mapper(client, max_in_flight=3)(lambda x: x, range(20)))
    assert out == list(range(20)) and client.most_ahead == 3
    client = _RecordingClient()
    results = dask_mapper(client, max_in_flight=4)(lambda x: x, range(20))
    assert [next(results), next(results)] == [0, 1]
    results.close()  # the consumer stops early (a failed tile, say)
    assert len(client.cancelled) == 3  # the tiles submitted ahead, and no more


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
