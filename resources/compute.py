"""How tile work runs: in-process by default, on a Dask cluster when an address is set."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator

from dagster import ConfigurableResource
from pydantic import PrivateAttr

from aras.tiling import Mapper, serial_map


class TileCompute(ConfigurableResource):
    """`dask_address` empty: tiles run in this process. Set (e.g. tcp://scheduler:8786): each
    tile is a Dask task on that cluster, results gathered as they finish."""

    dask_address: str = ""
    _client: object = PrivateAttr(default=None)

    def setup_for_execution(self, context) -> None:  # noqa: ANN001 - dagster's context type
        if self.dask_address:
            from dask.distributed import Client

            self._client = Client(self.dask_address)

    def teardown_after_execution(self, context) -> None:  # noqa: ANN001
        if self._client is not None:
            self._client.close()
            self._client = None

    def mapper(self) -> Mapper:
        if self._client is None:
            return serial_map
        return dask_mapper(self._client)


def dask_mapper(client) -> Mapper:  # noqa: ANN001 - a dask.distributed.Client
    """A map over a Dask client that yields results in submission order."""

    def run(fn: Callable, items: Iterable) -> Iterator:
        futures = [client.submit(fn, item, pure=False) for item in items]
        for future in futures:
            yield future.result()

    return run
