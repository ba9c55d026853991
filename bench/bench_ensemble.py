"""The whole joint chain with several PointNet models at once (class probabilities summed).

    .venv/bin/python bench/bench_ensemble.py --out DIR WEIGHTS.pt [WEIGHTS.pt ...]
        [--scenes small_a ...] [--generated DIR]

Model-to-model spread between training runs is as large as any change measured to the network
(BENCHMARKS.md section 4, fifth session); summing the members' probabilities is the standard
way to shrink it. Scores each scene with ../shared/eval/score.py and prints a markdown row per
scene. `--generated` takes a folder of scenes written by bench_eval.py (its `scenes/`).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aras.features import Features  # noqa: E402
from aras.io import read_cloud  # noqa: E402
from aras.labelling import LabelResult  # noqa: E402
from aras.outputs import write_extraction  # noqa: E402
from aras.pipeline import ExtractParams, extract_joints  # noqa: E402
from aras.pointnet.labeller import PointNetLabeller  # noqa: E402

EVAL = ROOT.parent / "shared" / "eval"


class EnsembleLabeller:
    """Labels with the summed class probabilities of several PointNet models."""

    def __init__(self, weights: list[Path]):
        self.members = [PointNetLabeller.from_file(w) for w in weights]
        self.name = "ensemble(" + ",".join(m.name for m in self.members) + ")"

    def __call__(self, xyz: np.ndarray, features: Features) -> LabelResult:
        prob = sum(m.probabilities(xyz, features) for m in self.members)
        return LabelResult(prob.argmax(axis=1).astype(np.int32), self.name)


def score_row(name: str, truth: Path, out: Path) -> str:
    proc = subprocess.run([sys.executable, str(EVAL / "score.py"), "--truth", str(truth),
                           "--sets", str(out / "sets.parquet"), "--spacing",
                           str(out / "spacing.parquet"), "--labels", str(out / "labelled.laz")],
                          capture_output=True, text=True, check=True)
    s = json.loads(proc.stdout)
    sets, fp, lab = s["sets"], s["spacing"].get("FP", {}), s["labels"]
    return (f"| {name} | {sets['n_true_sets']}/{sets['n_found_matched']}/{sets['n_spurious_sets']} "
            f"| {sets['mean_ang_err']:.2f} / {sets['max_ang_err']:.2f} "
            f"| {fp.get('mean_abs_rel_err', float('nan')):.0%} / "
            f"{fp.get('mean_abs_rel_err_vs_exposed', float('nan')):.0%} "
            f"| {lab['accuracy']:.3f} | {lab['joint_class']['iou']:.3f} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("weights", type=Path, nargs="+")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--scenes", nargs="*", default=["small_a", "medium_a", "medium_d",
                                                     "dissertation_c"])
    ap.add_argument("--generated", type=Path, default=None,
                    help="a folder of generated scenes (cloud.laz, labels.npz, truth.json each)")
    args = ap.parse_args()
    labeller = EnsembleLabeller(args.weights)
    todo = [(s, EVAL / "scenes" / s) for s in args.scenes]
    if args.generated is not None:
        todo += [(p.name, p) for p in sorted(args.generated.iterdir()) if (p / "cloud.laz").exists()]
    print(f"{labeller.name}\n| scene | sets true/found/spurious | mean / max angle err (deg) "
          "| FP spacing err (vs all / exposed) | label acc | joint IoU |\n|---|---|---|---|---|---|")
    for name, folder in todo:
        cloud = read_cloud(folder / "cloud.laz")
        out = args.out / name
        write_extraction(extract_joints(cloud, ExtractParams(), labeller), cloud, out)
        print(score_row(name, folder / "truth.json", out), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
