"""How `aras extract`'s wall time and peak memory grow with the cloud: a face made K times
longer by laying K copies of one scene side by side (K x its points, K x its area).

    .venv/bin/python bench/bench_scale.py [--cloud PATH] [--copies 1 4 10] [--labeller pointnet]

Each size is one fresh process, as a user runs it (reading the LAZ, every stage, writing all
outputs, labelled.laz included), timed by /usr/bin/time. The copies lie along x with a 2 m
gap, so every copy's joints and sets are the first's; the set table should not change.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import laspy
import numpy as np

REPO = Path(__file__).resolve().parents[1]
DEFAULT = REPO.parent / "shared" / "eval" / "scenes" / "dissertation_c" / "cloud.laz"


def long_face(src: Path, copies: int, dest: Path) -> int:
    """`copies` of the cloud side by side along x, written to `dest`; returns the points."""
    las = laspy.read(src)
    step = float(las.x.max() - las.x.min()) + 2.0
    out = laspy.LasData(laspy.LasHeader(point_format=las.header.point_format,
                                        version=las.header.version))
    out.header.scales, out.header.offsets = las.header.scales, las.header.offsets
    n = len(las.points)
    out.points = laspy.ScaleAwarePointRecord.zeros(n * copies, header=out.header)
    for name in las.point_format.dimension_names:
        column = np.asarray(las[name])
        out[name] = np.concatenate([column] * copies)
    out.x = np.concatenate([np.asarray(las.x) + k * step for k in range(copies)])
    out.write(dest)
    return n * copies


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cloud", type=Path, default=DEFAULT)
    ap.add_argument("--copies", type=int, nargs="+", default=[1, 4, 10])
    ap.add_argument("--labeller", default="pointnet")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in args.copies:
            cloud = Path(tmp) / f"face_x{k}.laz"
            n = long_face(args.cloud, k, cloud)
            out = Path(tmp) / f"out_x{k}"
            proc = subprocess.run(
                ["/usr/bin/time", "-f", "%e %M", sys.executable, "-m", "aras.cli", "extract",
                 str(cloud), "--out", str(out), "--quiet", "--labeller", args.labeller],
                capture_output=True, text=True, cwd=REPO)
            if proc.returncode != 0:
                print(proc.stderr, file=sys.stderr)
                return 1
            wall, peak = proc.stderr.strip().splitlines()[-1].split()
            stages = next(json.loads(ln.split(": ", 1)[1]) for ln in proc.stdout.splitlines()
                          if ln.startswith("stage times"))
            summary = next(ln for ln in proc.stdout.splitlines() if " joints, " in ln)
            rows.append((k, n, float(wall), int(peak) / 1024, stages, summary))
            cloud.unlink()
            print(f"x{k}: {n:,} points, wall {float(wall):.1f} s, peak {int(peak) / 1024:.0f} MB, "
                  f"stages {json.dumps(stages)}; {summary.split(': ', 1)[1]}", flush=True)
    base = rows[0]
    for k, n, wall, peak, _, _ in rows[1:]:
        print(f"x{k} against x{base[0]}: {n / base[1]:.1f} x the points, {wall / base[2]:.2f} x "
              f"the wall time, {peak / base[3]:.2f} x the peak memory")
    print(f"load average at end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
