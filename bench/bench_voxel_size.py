"""The analysis voxel's spacing estimate: sampled blocks (`aras.pipeline.analysis_voxel_size`)
against a k-d tree of the whole cloud, in one process on the same clouds.

    .venv/bin/python bench/bench_voxel_size.py [CLOUD ...]   (default: the evaluation scenes)

Prints, per cloud: points, the median nearest-neighbour spacing and the time of each method,
and the ratio of the times. The analysis voxel is max(0.08 m, 1.5 x spacing). Then the same
on flat synthetic clouds of 300,000 points from 750 down to 0.5 points per m^2, where a
neighbour lies beyond the sampled cubes' faces.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aras.io import read_cloud  # noqa: E402
from aras.pipeline import analysis_voxel_size  # noqa: E402

EVAL = Path(__file__).resolve().parents[2] / "shared" / "eval"


def whole_tree_spacing(local: np.ndarray, sample: int = 20000) -> float:
    """The estimate before the change: sampled points against a tree of every point."""
    rng = np.random.default_rng(0)
    pick = local if len(local) <= sample else local[rng.choice(len(local), sample, replace=False)]
    dist, _ = cKDTree(local).query(pick, k=2, workers=-1)
    return float(np.median(dist[:, 1]))


def row(name: str, local: np.ndarray) -> str:
    t = time.perf_counter()
    v_old = whole_tree_spacing(local)
    t_old = time.perf_counter() - t
    t = time.perf_counter()
    v_new = analysis_voxel_size(local, 0.0) / 1.5  # voxel 0: the spacing term alone
    t_new = time.perf_counter() - t
    return (f"| {name} | {len(local):,} | {v_old:.4f} | {t_old:.2f} | {v_new:.4f} | "
            f"{t_new:.2f} | {t_new / t_old:.2f} |")


def main() -> int:
    clouds = [Path(p) for p in sys.argv[1:]] or sorted((EVAL / "scenes").glob("*/cloud.laz"))
    print("| cloud | points | spacing m, whole tree | s | spacing m, blocks | s | time ratio |")
    print("|---|---|---|---|---|---|---|")
    for path in clouds:
        cloud = read_cloud(path)
        print(row(f"{path.parent.name}/{path.name}", cloud.xyz - cloud.origin))
    rng = np.random.default_rng(1)
    for density in (750.0, 83.0, 30.0, 2.0, 0.5):
        n = 300_000
        xy = rng.uniform(0, np.sqrt(n / density), (n, 2))
        xyz = np.c_[xy, 0.2 * xy[:, 0] + rng.normal(0, 0.005, n)]
        print(row(f"flat, {density:g} pts/m^2", xyz))
    return 0


if __name__ == "__main__":
    sys.exit(main())
