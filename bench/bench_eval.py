"""Score `aras extract` on the evaluation scenes and on the project's own generated scenes.

    .venv/bin/python bench/bench_eval.py [--scenes small_a medium_a ...] [--generated 4]
        [--hard 0] [--skip GEN HARD] [--labeller geometric|pointnet] [--out data/runs/bench_eval]

Runs the CLI as a user would (one process per scene, wall time and peak memory from
/usr/bin/time), scores each result with ../shared/eval/score.py, and prints a markdown table
for BENCHMARKS.md. Generated scenes use seeds 1000.. (never used in tests or training);
`--hard` adds noisy, scattered ones (seeds 3000..: 3 sets of Fisher K 15 to 25 with
exponential-like spacing, 15 mm noise, 35 % broken rock), the project's own stand-in for
the hardest kind of evaluation scene, to choose between methods on without looking at the
evaluation scenes. `--scenes --generated 10 --hard 12 --skip 4 6` runs only the held-out
gen_1004..1009 and hard_3006..3011, which no change is chosen on.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from aras.synthetic.slope import SlopeSpec

REPO = Path(__file__).resolve().parents[1]
EVAL = REPO.parent / "shared" / "eval"
PY = sys.executable


def run_scene(name: str, cloud: Path, truth: Path, out: Path, labeller: str,
              extra: list[str]) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    cmd = ["/usr/bin/time", "-f", "%e %M", PY, "-m", "aras.cli", "extract", str(cloud), "--out",
           str(out / "result"), "--quiet", "--labeller", labeller, *extra]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
    if proc.returncode != 0:
        return {"scene": name, "error": proc.stderr.strip().splitlines()[-2:]}
    wall, peak_kb = proc.stderr.strip().splitlines()[-1].split()
    stages = next((json.loads(ln.split(": ", 1)[1]) for ln in proc.stdout.splitlines()
                   if ln.startswith("stage times")), {})
    return {"scene": name, "wall_s": float(wall), "peak_mb": int(peak_kb) / 1024,
            "stages": stages, **score_result(truth, out / "result", out / "score.json")}


def score_result(truth: Path, res: Path, score_json: Path) -> dict:
    """The scorer's figures for one `aras extract` output folder (its JSON kept beside)."""
    score = subprocess.run([PY, str(EVAL / "score.py"), "--truth", str(truth), "--sets",
                            str(res / "sets.parquet"), "--joints", str(res / "joints.parquet"),
                            "--spacing", str(res / "spacing.parquet"), "--labels",
                            str(res / "labelled.laz")], capture_output=True, text=True)
    s = json.loads(score.stdout)
    score_json.write_text(json.dumps(s, indent=1))
    sets, sp, lab = s["sets"], s.get("spacing", {}), s.get("labels", {})
    fp = sp.get("FP", {})
    return {
        "true": sets["n_true_sets"], "found": sets["n_found_matched"],
        "spurious": sets["n_spurious_sets"], "mean_err": sets["mean_ang_err"],
        "max_err": sets["max_ang_err"],
        "fp_err": fp.get("mean_abs_rel_err"), "fp_err_exposed": fp.get("mean_abs_rel_err_vs_exposed"),
        "np_err_exposed": sp.get("NP", {}).get("mean_abs_rel_err_vs_exposed"),
        "accuracy": lab.get("accuracy"), "joint_iou": lab.get("joint_class", {}).get("iou"),
        "binary_accuracy": binary_accuracy(lab.get("confusion_true_rows_pred_cols")),
        "joint_recall": s.get("joints", {}).get("recall"),
    }


def binary_accuracy(confusion: list[list[int]] | None, joint: int = 1) -> float | None:
    """Joint / non-joint point accuracy from the scorer's 5-class confusion matrix: the
    dissertation's measure (its 77 % validation, 69.6 % test)."""
    if not confusion:
        return None
    import numpy as np

    c = np.asarray(confusion, dtype=float)
    wrong = c[joint].sum() - c[joint, joint] + c[:, joint].sum() - c[joint, joint]
    return float(1.0 - wrong / c.sum())


def hard_spec(seed: int) -> SlopeSpec:
    """A medium_d-like scene from the project's generator: scattered sets, noisy, broken."""
    import numpy as np

    from aras.synthetic.slope import random_spec

    spec = random_spec(seed, n_sets=3, noise_m=0.015, rough_fraction=0.35)
    rng = np.random.default_rng(seed)
    for s in spec.sets:
        s.kappa, s.spacing_cv = float(rng.uniform(15, 25)), 1.0
    return spec


def generated(n: int, root: Path, hard: bool = False, skip: int = 0) -> list[tuple[str, Path, Path]]:
    from aras.synthetic.io import write_scene
    from aras.synthetic.slope import generate_slope, random_spec

    scenes = []
    first, kind = (3000, "hard") if hard else (1000, "gen")
    for seed in range(first + skip, first + n):
        folder = root / f"{kind}_{seed}"
        if not (folder / "cloud.laz").exists():
            write_scene(generate_slope(hard_spec(seed) if hard else random_spec(seed)), folder)
        scenes.append((f"{kind}_{seed}", folder / "cloud.laz", folder / "truth.json"))
    return scenes


def fmt(v, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def table(rows: list[dict]) -> str:
    """Markdown table of scored rows, as BENCHMARKS.md shows them."""
    lines = ["| scene | sets true/found/spurious | mean / max angle err (deg) | FP spacing err "
             "(vs all / exposed) | NP err (exposed) | label acc (5 classes / joint or not) | "
             "joint IoU | joint recall | wall s | peak MB |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['scene']} | error: {r['error']} |")
            continue
        lines.append(
            f"| {r['scene']} | {r['true']}/{r['found']}/{r['spurious']} | "
            f"{fmt(r['mean_err'], '.2f')} / {fmt(r['max_err'], '.2f')} | "
            f"{fmt(r['fp_err'], '.0%')} / {fmt(r['fp_err_exposed'], '.0%')} | "
            f"{fmt(r['np_err_exposed'], '.0%')} | {fmt(r['accuracy'], '.3f')} / "
            f"{fmt(r.get('binary_accuracy'), '.3f')} | "
            f"{fmt(r['joint_iou'], '.3f')} | {fmt(r['joint_recall'], '.2f')} | "
            f"{fmt(r.get('wall_s'), '.1f')} | {fmt(r.get('peak_mb'), '.0f')} |")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="*", default=["small_a", "medium_a", "medium_d",
                                                     "dissertation_c"])
    ap.add_argument("--generated", type=int, default=4)
    ap.add_argument("--hard", type=int, default=0, help="noisy, scattered generated scenes")
    ap.add_argument("--skip", type=int, nargs=2, default=(0, 0), metavar=("GEN", "HARD"),
                    help="leave out the first GEN generated and HARD hard scenes (--scenes "
                         "--generated 10 --hard 12 --skip 4 6: the held-out gen_1004.. and "
                         "hard_3006..)")
    ap.add_argument("--labeller", default="geometric")
    ap.add_argument("--out", type=Path, default=REPO / "data" / "runs" / "bench_eval")
    ap.add_argument("--extract-args", default="", help="extra `aras extract` flags, quoted")
    args = ap.parse_args()
    todo = [(s, EVAL / "scenes" / s / "cloud.laz", EVAL / "scenes" / s / "truth.json")
            for s in args.scenes]
    todo += generated(args.generated, args.out / "scenes", skip=args.skip[0])
    todo += generated(args.hard, args.out / "scenes", hard=True, skip=args.skip[1])
    rows = [run_scene(n, c, t, args.out / args.labeller / n, args.labeller,
                      args.extract_args.split()) for n, c, t in todo]
    print(table(rows))
    (args.out / f"summary_{args.labeller}.json").write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
