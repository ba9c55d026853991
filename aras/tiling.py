"""Voxel grids: the analysis grid that bounds the work, and tiles that bound memory.

Per-point work runs tile by tile over the tile's core plus a halo at least as wide as the
largest neighbourhood, and keeps results only for the core: every point is computed once with
its full neighbourhood, so the merged result has no seams.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Mapper = Callable[[Callable, Iterable], Iterator]


@dataclass
class VoxelGrid:
    """Points averaged per voxel; `inverse[i]` is the voxel of input point i."""

    centres: NDArray[np.float64]
    inverse: NDArray[np.int64]
    counts: NDArray[np.int64]
    size: float


def voxel_downsample(xyz: NDArray[np.float64], size: float,
                     origin: NDArray[np.float64] | None = None) -> VoxelGrid:
    """Voxels of `size` from `origin` (at most the points' minimum; default that minimum).
    The joint chain's figures depend on where the voxel boundaries fall (BENCHMARKS.md
    section 1, sixteenth session; `bench/bench_grid_phase.py` shifts them)."""
    if size <= 0:
        raise ValueError("voxel size must be positive")
    lo = xyz.min(axis=0) if origin is None else np.asarray(origin, dtype=np.float64)
    keys = np.floor((xyz - lo) / size).astype(np.int64)
    dims = keys.max(axis=0) + 1
    flat = (keys[:, 0] * dims[1] + keys[:, 1]) * dims[2] + keys[:, 2]
    _, inverse, counts = np.unique(flat, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    centres = np.zeros((len(counts), 3))
    np.add.at(centres, inverse, xyz)
    centres /= counts[:, None]
    return VoxelGrid(centres, inverse, counts, size)


@dataclass
class Tile:
    key: tuple[int, int, int]
    core: NDArray[np.int64]  # indices of the points this tile answers for
    support: NDArray[np.int64]  # core plus halo: the points its neighbourhoods may use


def check_tile_geometry(tile_size: float, halo: float) -> None:
    """A ValueError unless a tile is more than twice its halo: the halo reaches only the 26
    neighbouring tiles (`make_tiles`), so a wider one would miss support points."""
    if tile_size <= 2 * halo:
        raise ValueError(f"tile size {tile_size} m must exceed twice the halo {halo} m")


def make_tiles(xyz: NDArray[np.float64], tile_size: float, halo: float,
               origin: NDArray[np.float64] | None = None) -> list[Tile]:
    """Cut points into cubic tiles of `tile_size` metres with a `halo` of neighbours; the grid
    starts at `origin` (at most the points' minimum; default that minimum)."""
    check_tile_geometry(tile_size, halo)
    lo = xyz.min(axis=0) if origin is None else np.asarray(origin, dtype=np.float64)
    keys = np.floor((xyz - lo) / tile_size).astype(np.int64)
    order = np.lexsort(keys.T[::-1])
    sorted_keys = keys[order]
    boundaries = np.flatnonzero(np.any(np.diff(sorted_keys, axis=0) != 0, axis=1)) + 1
    chunks = np.split(order, boundaries)
    by_key = {tuple(int(v) for v in keys[c[0]]): c for c in chunks}
    # a halo under half a tile reaches only the 26 neighbouring tiles: each tile's support is
    # looked for among their points, not the whole cloud's (every tile scanning every point
    # took 6.6 s of 7.9 s labelling a 200 m face, and grew with the square of the cloud)
    steps = [np.array(d) for d in np.ndindex(3, 3, 3)]
    tiles = []
    for chunk in chunks:
        k = tuple(int(v) for v in keys[chunk[0]])
        near = [by_key[n] for d in steps if (n := tuple(int(v) for v in np.array(k) + d - 1))
                in by_key]
        candidates = np.concatenate(near)
        box_lo = lo + np.array(k) * tile_size - halo
        box_hi = box_lo + tile_size + 2 * halo
        pts = xyz[candidates]
        inside = np.all((pts >= box_lo) & (pts < box_hi), axis=1)
        tiles.append(Tile(k, chunk, np.sort(candidates[inside])))
    return tiles


def serial_map(fn: Callable, items: Iterable) -> Iterator:
    return map(fn, items)
