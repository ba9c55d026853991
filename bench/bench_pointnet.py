"""PointNet labeller against the geometric one: labels, sets, spacing, and speed.

    .venv/bin/python bench/bench_pointnet.py [--weights data/models/pointnet-slim-v1.pt]
        [--eval-dir ../shared/eval/scenes] [--generated 4] [--out bench/pointnet_results.json]

Each scene runs the whole `aras extract` chain once per labeller and is scored with the
evaluation's own score.py (labels at every input point, set orientation, spacing). Held-out
generated scenes use seeds the training never uses (950001...). Throughput is input points per
second of features plus labelling on 2 torch threads.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aras.io import read_cloud  # noqa: E402
from aras.labelling import GeometricLabeller  # noqa: E402
from aras.outputs import write_extraction  # noqa: E402
from aras.pipeline import ExtractParams, analyse_geometry, extract_joints  # noqa: E402
from aras.pointnet.dataset import training_spec  # noqa: E402
from aras.pointnet.labeller import SHIPPED_WEIGHTS, PointNetLabeller  # noqa: E402
from aras.synthetic.io import write_scene  # noqa: E402
from aras.synthetic.slope import generate_slope  # noqa: E402

HELD_OUT_SEED = 950_000


def score(score_py: Path, truth: Path, out: Path) -> dict:
    cmd = [sys.executable, str(score_py), "--truth", str(truth), "--sets", str(out / "sets.parquet"),
           "--labels", str(out / "labelled.laz"), "--spacing", str(out / "spacing.parquet")]
    d = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    conf = np.array(d["labels"]["confusion_true_rows_pred_cols"], dtype=float)
    rate = lambda k: float(conf[k, 1] / conf[k].sum()) if conf[k].sum() else float("nan")  # noqa: E731
    spacing = d.get("spacing", {})
    return {"accuracy": d["labels"]["accuracy"], "joint_iou": d["labels"]["joint_class"]["iou"],
            "floor_as_joint": rate(4), "vegetation_as_joint": rate(2),
            "sets_matched": f"{d['sets']['n_found_matched']}/{d['sets']['n_true_sets']}",
            "spurious_sets": d["sets"]["n_spurious_sets"], "set_err_deg": d["sets"]["mean_ang_err"],
            "fp_spacing_err": spacing.get("FP", {}).get("mean_abs_rel_err"),
            "np_spacing_err": spacing.get("NP", {}).get("mean_abs_rel_err")}


def run_scene(cloud_path: Path, truth: Path, labellers: dict, score_py: Path, tmp: Path) -> dict:
    cloud = read_cloud(cloud_path)
    rows = {}
    for name, lab in labellers.items():
        out = tmp / f"{cloud_path.parent.name}-{name}"
        t0 = time.perf_counter()
        result = extract_joints(cloud, ExtractParams(), lab)
        write_extraction(result, cloud, out)
        rows[name] = {**score(score_py, truth, out), "extract_s": round(time.perf_counter() - t0, 1),
                      "labelling_s": result.timings_s.get("labelling")}
    return {"n_points": len(cloud), **rows}


def throughput(cloud_path: Path, labeller: PointNetLabeller, repeats: int = 2) -> dict:
    """Features plus labelling, per input point (median of `repeats`)."""
    cloud = read_cloud(cloud_path)
    local = cloud.xyz - cloud.origin
    times, feat_times = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        grid, feats = analyse_geometry(local, ExtractParams())
        t1 = time.perf_counter()
        labeller(grid.centres, feats)
        times.append(time.perf_counter() - t0)
        feat_times.append(t1 - t0)
    t, tf = float(np.median(times)), float(np.median(feat_times))
    return {"cloud": cloud_path.parent.name, "n_points": len(cloud), "n_voxels": len(grid.centres),
            "features_s": round(tf, 2), "labelling_s": round(t - tf, 2), "total_s": round(t, 2),
            "points_per_s": round(len(cloud) / t),
            "voxels_per_s_network": round(len(grid.centres) / (t - tf))}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--weights", type=Path, default=SHIPPED_WEIGHTS)
    ap.add_argument("--eval-dir", type=Path, default=ROOT.parent / "shared" / "eval" / "scenes")
    ap.add_argument("--generated", type=int, default=4)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "pointnet_results.json")
    ap.add_argument("--skip-scenes", action="store_true", help="throughput only")
    args = ap.parse_args()
    torch.set_num_threads(2)
    score_py = args.eval_dir.parent / "score.py"
    pn = PointNetLabeller.from_file(args.weights)
    labellers = {"pointnet": pn, "geometric": GeometricLabeller()}
    report: dict = {"weights": str(args.weights), "model": pn.name, "torch_threads": 2,
                    "scenes": {}, "throughput": []}
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        if not args.skip_scenes:
            for scene_dir in sorted(p for p in args.eval_dir.iterdir() if (p / "cloud.laz").exists()):
                report["scenes"][f"eval/{scene_dir.name}"] = run_scene(
                    scene_dir / "cloud.laz", scene_dir / "truth.json", labellers, score_py, tmp)
                print(scene_dir.name, json.dumps(report["scenes"][f"eval/{scene_dir.name}"]), flush=True)
            for i in range(args.generated):
                seed = HELD_OUT_SEED + 1 + i
                paths = write_scene(generate_slope(training_spec(seed)), tmp / f"gen{seed}")
                key = f"generated/{seed}"
                report["scenes"][key] = run_scene(paths["cloud"], paths["truth"], labellers,
                                                  score_py, tmp)
                print(key, json.dumps(report["scenes"][key]), flush=True)
        for name in ("medium_a", "dissertation_c"):
            path = args.eval_dir / name / "cloud.laz"
            if path.exists():
                report["throughput"].append(throughput(path, pn))
                print(json.dumps(report["throughput"][-1]), flush=True)
    args.out.write_text(json.dumps(report, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
