"""How tile work runs: in-process by default, on a Dask cluster when an address is set.

Production: point `ARAS_DASK_ADDRESS` at a dask.distributed scheduler (dask-kubernetes,
dask-jobqueue, or `dask scheduler` / `dask worker` by hand); Dagster's own run launcher and
executor (K8sRunLauncher / celery_k8s, see dagster.yaml) scale runs, Dask scales tiles.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Iterator

from dagster import ConfigurableResource
from pydantic import PrivateAttr

from aras.errors import ArasError
from aras.tiling import Mapper, serial_map


class TileCompute(ConfigurableResource):
    """`dask_address` empty: tiles run in this process. Set (e.g. tcp://scheduler:8786): each
    tile is a Dask task on that cluster, results taken in tile order."""

    dask_address: str = ""
    connect_timeout_s: float = 30.0
    in_flight_per_thread: int = 4  # tiles queued per worker thread: memory stays bounded
    _client: object = PrivateAttr(default=None)

    def setup_for_execution(self, context) -> None:  # noqa: ANN001 - dagster's context type
        if self.dask_address:
            from dask.distributed import Client

            try:
                self._client = Client(self.dask_address, timeout=self.connect_timeout_s)
            except (OSError, TimeoutError) as exc:
                raise ArasError(f"cannot reach the Dask scheduler at {self.dask_address} "
                                f"(ARAS_DASK_ADDRESS): {exc}") from exc

    def teardown_after_execution(self, context) -> None:  # noqa: ANN001
        if self._client is not None:
            self._client.close()
            self._client = None

    def mapper(self) -> Mapper:
        if self._client is None:
            return serial_map
        threads = sum(self._client.nthreads().values()) or 1
        return dask_mapper(self._client, max_in_flight=threads * self.in_flight_per_thread)


def dask_mapper(client, max_in_flight: int | None = None) -> Mapper:  # noqa: ANN001 - a Client
    """A map over a Dask client that yields results in submission order.

    At most `max_in_flight` tiles are submitted ahead of the one being taken (None: all), so
    a survey of thousands of tiles does not sit in the scheduler's memory at once; when the
    consumer stops early or a tile fails, the tiles still queued are cancelled.
    """

    def run(fn: Callable, items: Iterable) -> Iterator:
        pending: deque = deque()
        source = iter(items)
        try:
            for item in source:
                pending.append(client.submit(fn, item, pure=False))
                if max_in_flight is not None and len(pending) >= max_in_flight:
                    yield pending.popleft().result()
            while pending:
                yield pending.popleft().result()
        finally:
            if pending:
                client.cancel(list(pending))

    return run
