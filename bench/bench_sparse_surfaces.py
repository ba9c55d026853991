"""Time the sparse-surface step (`aras.pipeline.add_sparse_surfaces`) on what it must find and
on what it must reject fast, with its two speed rules and without them, in one process.

    .venv/bin/python bench/bench_sparse_surfaces.py [--voxels 200000]

Inputs, all handed to the step as joint voxels region growing left (8 cm voxels):
- `sparse planes`: 100 planes, a point every 0.2 m (2.5 voxels): what it is for;
- `rough rock`: a dense wavy surface with 0.1 m noise, what a labeller may call joint on
  broken rock; nothing there is sparse, so nothing may be kept;
- `bumpy rock`: the same with 0.02 m noise.
"Without" switches off the seed rule (`SEED_MAX_SCATTER`) and the packing rule
(`DENSE_GAP_VOXELS`); the sparse-only rule that decides what is kept stays on in both.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import aras.pipeline as pipeline  # noqa: E402
from aras.tiling import VoxelGrid, voxel_downsample  # noqa: E402

VOXEL = 0.08


def rough(n: int, noise: float, rng: np.random.Generator) -> np.ndarray:
    side = np.sqrt(n) * VOXEL
    xy = rng.uniform(0, side, (2 * n, 2))
    z = 0.15 * np.sin(3 * xy[:, 0]) * np.cos(2.5 * xy[:, 1]) + rng.normal(0, noise, len(xy))
    return voxel_downsample(np.column_stack([xy, z]), VOXEL).centres[:n]


def sparse_planes(n: int, rng: np.random.Generator, per: int = 2000) -> np.ndarray:
    parts = []
    for i in range(n // per):
        normal = rng.normal(size=3)
        normal /= np.linalg.norm(normal)
        u = np.cross(normal, [0.0, 0.0, 1.0])
        u /= np.linalg.norm(u)
        v = np.cross(normal, u)
        ab = rng.uniform(0, np.sqrt(per) * 0.2, (per, 2))
        parts.append([12.0 * i, 0, 0] + ab[:, :1] * u + ab[:, 1:] * v
                     + rng.normal(0, 0.004, (per, 1)) * normal)
    return np.vstack(parts)


def run(centres: np.ndarray) -> tuple[float, int, float]:
    n = len(centres)
    grid = VoxelGrid(centres, np.arange(n), np.ones(n, dtype=np.int64), VOXEL)
    start = time.perf_counter()
    out = pipeline.add_sparse_surfaces(grid, np.full(n, -1, dtype=np.int64), np.arange(n), 0.03,
                                       pipeline.ExtractParams())
    return time.perf_counter() - start, int(out.max()) + 1, float((out >= 0).mean())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--voxels", type=int, default=200_000)
    args = ap.parse_args()
    rng = np.random.default_rng(1)
    cases = {"sparse planes": sparse_planes(args.voxels, rng),
             "rough rock": rough(args.voxels, 0.1, rng), "bumpy rock": rough(args.voxels, 0.02, rng)}
    rules = (pipeline.SEED_MAX_SCATTER, pipeline.DENSE_GAP_VOXELS)
    print("| input | voxels | rules | seconds | surfaces kept | voxels assigned |")
    print("|---|---|---|---|---|---|")
    for name, centres in cases.items():
        for label, (scatter, gap) in (("with", rules), ("without", (np.inf, 0.0))):
            pipeline.SEED_MAX_SCATTER, pipeline.DENSE_GAP_VOXELS = scatter, gap
            seconds, kept, share = run(centres)
            print(f"| {name} | {len(centres):,} | {label} | {seconds:.1f} | {kept} | {share:.1%} |")
    pipeline.SEED_MAX_SCATTER, pipeline.DENSE_GAP_VOXELS = rules
    return 0


if __name__ == "__main__":
    sys.exit(main())
