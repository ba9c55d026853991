"""The whole joint chain with several PointNet models at once (class probabilities summed).

    .venv/bin/python bench/bench_ensemble.py --out DIR WEIGHTS.pt [WEIGHTS.pt ...]
        [--scenes small_a ...] [--generated DIR]

Model-to-model spread between training runs is as large as any change measured to the network
(BENCHMARKS.md section 4, fifth session); summing the members' probabilities is the standard
way to shrink it. Scores each scene with ../shared/eval/score.py and prints a markdown row per
scene (bench_eval.py's table; wall time is the extraction in this process, no peak memory).
`--generated` takes a folder of scenes written by bench_eval.py (its `scenes/`).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_eval import EVAL, score_result, table  # noqa: E402

from aras.features import Features  # noqa: E402
from aras.io import read_cloud  # noqa: E402
from aras.labelling import LabelResult  # noqa: E402
from aras.outputs import write_extraction  # noqa: E402
from aras.pipeline import ExtractParams, extract_joints  # noqa: E402
from aras.pointnet.labeller import PointNetLabeller  # noqa: E402


class EnsembleLabeller:
    """Labels with the summed class probabilities of several PointNet models."""

    def __init__(self, weights: list[Path]):
        self.members = [PointNetLabeller.from_file(w) for w in weights]
        self.name = "ensemble(" + ",".join(m.name for m in self.members) + ")"

    def __call__(self, xyz: np.ndarray, features: Features) -> LabelResult:
        prob = sum(m.probabilities(xyz, features) for m in self.members)
        return LabelResult(prob.argmax(axis=1).astype(np.int32), self.name)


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
    print(labeller.name, flush=True)
    rows = []
    for name, folder in todo:
        cloud = read_cloud(folder / "cloud.laz")
        out = args.out / name
        t0 = time.perf_counter()
        write_extraction(extract_joints(cloud, ExtractParams(), labeller), cloud, out / "result")
        rows.append({"scene": name, "wall_s": time.perf_counter() - t0,
                     **score_result(folder / "truth.json", out / "result", out / "score.json")})
    print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
