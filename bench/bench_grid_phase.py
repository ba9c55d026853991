"""The joint chain's spread over where the analysis voxel grid falls.

    .venv/bin/python bench/bench_grid_phase.py [--scenes small_a ...] [--generated DIR]
        [--shifts 0.31,0.62,0.17 0.77,0.23,0.55 0.5,0.9,0.8] [--labeller pointnet]
        [--out data/runs/bench_grid_phase]

`aras extract` starts its voxels at the cloud's minimum, so one stray point, or a crop, moves
every voxel boundary. Each run here starts the grid the given fraction of a voxel (x, y, z)
below the minimum instead, everything else as `aras extract`, in this process, and scores
the sets and spacing with ../shared/eval/score.py (no labels: faster). Prints a markdown
row per scene and shift; `--generated` takes a folder of scenes written by bench_eval.py
(its `scenes/`). BENCHMARKS.md section 1, sixteenth session.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_eval import EVAL, PY  # noqa: E402

import aras.pipeline as pipeline  # noqa: E402
from aras.cli import main as aras_main  # noqa: E402
from aras.tiling import voxel_downsample  # noqa: E402


def shifted_grid(fraction: np.ndarray):  # noqa: ANN201 - voxel_downsample's signature
    def downsample(xyz, size):  # noqa: ANN001, ANN202
        return voxel_downsample(xyz, size, origin=xyz.min(axis=0) - fraction * size)
    return downsample


def run(cloud: Path, truth: Path, out: Path, fraction: np.ndarray, labeller: str) -> dict:
    pipeline.voxel_downsample = shifted_grid(fraction)
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # the command's own set table
            rc = aras_main(["extract", str(cloud), "--out", str(out), "--quiet", "--labeller",
                            labeller, "--no-labelled-cloud"])
    finally:
        pipeline.voxel_downsample = voxel_downsample
    if rc != 0:
        return {"error": rc}
    score = subprocess.run([PY, str(EVAL / "score.py"), "--truth", str(truth), "--sets",
                            str(out / "sets.parquet"), "--spacing", str(out / "spacing.parquet")],
                           capture_output=True, text=True, check=True)
    s = json.loads(score.stdout)
    sets, fp = s["sets"], s.get("spacing", {}).get("FP", {})
    return {"true": sets["n_true_sets"], "found": sets["n_found_matched"],
            "spurious": sets["n_spurious_sets"], "mean_err": sets["mean_ang_err"],
            "fp_err": fp.get("mean_abs_rel_err")}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="*", default=["small_a", "medium_a", "medium_d",
                                                     "dissertation_c"])
    ap.add_argument("--generated", type=Path, help="bench_eval.py's scenes/ folder")
    ap.add_argument("--shifts", nargs="+", default=["0,0,0", "0.31,0.62,0.17",
                                                     "0.77,0.23,0.55", "0.5,0.9,0.8"])
    ap.add_argument("--labeller", default="pointnet")
    ap.add_argument("--out", type=Path, default=ROOT / "data" / "runs" / "bench_grid_phase")
    args = ap.parse_args()
    todo = [(s, EVAL / "scenes" / s) for s in args.scenes]
    if args.generated is not None:
        todo += [(d.name, d) for d in sorted(args.generated.iterdir()) if d.is_dir()]
    print("| scene | shift (voxels) | sets found / true / spurious | mean err (deg) | FP spacing err |")
    print("|---|---|---|---|---|")
    for name, folder in todo:
        for shift in args.shifts:
            fraction = np.array([float(v) for v in shift.split(",")])
            r = run(folder / "cloud.laz", folder / "truth.json", args.out / name / shift,
                    fraction, args.labeller)
            if "error" in r:
                print(f"| {name} | {shift} | failed ({r['error']}) | | |", flush=True)
                continue
            fp = "-" if r["fp_err"] is None else f"{100 * r['fp_err']:.0f}%"
            err = "-" if r["mean_err"] is None else f"{r['mean_err']:.2f}"
            print(f"| {name} | {shift} | {r['found']} / {r['true']} / {r['spurious']} | {err} | "
                  f"{fp} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
