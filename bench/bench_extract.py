"""Wall time and peak memory of `aras extract` end to end on the 1.6M-point scene.

    .venv/bin/python bench/bench_extract.py [--cloud PATH] [--repeats 3] [--labeller geometric]

Each repeat is a fresh process, as a user runs it (reading the LAZ, every stage, writing all
outputs, labelled.laz included), timed by /usr/bin/time. Prints the median wall time, the
peak resident memory, each stage's share of the pipeline time, and the machine's load.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT = REPO.parent / "shared" / "eval" / "scenes" / "dissertation_c" / "cloud.laz"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cloud", type=Path, default=DEFAULT)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--labeller", default="geometric")
    args = ap.parse_args()
    walls, peaks, stages = [], [], []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as out:
            proc = subprocess.run(
                ["/usr/bin/time", "-f", "%e %M", sys.executable, "-m", "aras.cli", "extract",
                 str(args.cloud), "--out", out, "--quiet", "--labeller", args.labeller],
                capture_output=True, text=True, cwd=REPO)
        if proc.returncode != 0:
            print(proc.stderr, file=sys.stderr)
            return 1
        wall, peak = proc.stderr.strip().splitlines()[-1].split()
        walls.append(float(wall))
        peaks.append(int(peak) / 1024)
        stages.append(next(json.loads(ln.split(": ", 1)[1]) for ln in proc.stdout.splitlines()
                           if ln.startswith("stage times")))
    median = {k: statistics.median(s[k] for s in stages) for k in stages[0]}
    total = sum(median.values())
    print(f"cloud: {args.cloud} ({args.labeller} labeller), {args.repeats} runs")
    print(f"wall s: median {statistics.median(walls):.1f} (runs {', '.join(f'{w:.1f}' for w in walls)})")
    print(f"peak memory: {max(peaks):.0f} MB")
    print("pipeline stages (median s, share of pipeline time): " + ", ".join(
        f"{k} {v:.2f} ({v / total:.0%})" for k, v in median.items()))
    print(f"pipeline total {total:.1f} s; the rest of the wall time is start-up, reading and writing")
    print(f"load average at end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
