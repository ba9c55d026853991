"""Backfill of generated surveys from the command line, interrupted and continued.

    .venv/bin/python bench/bench_backfill.py [--surveys 10] [--interrupt-after 4] [--out DIR]

1. Generates N slopes (`random_spec(seed)`, 14 m wide, 400 pts/m^2 so one survey takes seconds)
   as surveys `bench__2026-01-DD` in a fresh survey root, each with its completeness marker.
2. Runs `aras survey backfill --all --name bench --survey-job-only` in a subprocess with its own DAGSTER_HOME
   (SQLite, as `dagster.yaml`), sends it SIGINT once `--interrupt-after` partitions are done,
   then runs the same command again to continue. Wall times of both passes are measured.
3. Runs every survey once more on its own (`materialize`, fresh instance and warehouse) and
   checks that each backfilled partition of sets / joints / spacing is present, single-file,
   and equal to its single run; and that the instance holds exactly one successful run per
   survey in the backfill.
Prints a JSON summary (also written to OUT/summary.json).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

TABLES = ("sets", "joints", "spacing")


def generate(root: Path, n: int) -> list[str]:
    from aras.synthetic.io import write_scene
    from aras.synthetic.slope import generate_slope, random_spec

    surveys = []
    for k in range(1, n + 1):
        survey = f"bench__2026-01-{k:02d}"
        folder = root / survey
        write_scene(generate_slope(random_spec(k, width_m=14, density_pts_m2=400)), folder)
        (folder / "truth.json").unlink(missing_ok=True)  # inputs are the cloud only
        (folder / "_SURVEY_COMPLETE").touch()
        surveys.append(survey)
    return surveys


def backfill(env: dict, interrupt_after: int | None) -> tuple[float, int, list[str]]:
    """One `aras survey backfill` pass; SIGINT after that many partitions finished."""
    cmd = [str(REPO / ".venv" / "bin" / "aras"), "survey", "backfill", "--all", "--name", "bench",
           "--survey-job-only"]  # survey_job alone, as measured before its follow-ups existed
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    lines, finished = [], 0
    for line in proc.stdout:
        lines.append(line.rstrip())
        if line.startswith("[") and (": ok " in line or ": failed " in line):
            finished += 1
            if interrupt_after is not None and finished == interrupt_after:
                time.sleep(3.0)  # into the next partition's run, then interrupt it
                proc.send_signal(signal.SIGINT)
    rc = proc.wait()
    return time.perf_counter() - t0, rc, lines


def single_runs(root: Path, surveys: list[str], wh: Path) -> float:
    from dagster import DagsterInstance, materialize

    from pipelines.definitions import survey_assets
    from resources.compute import TileCompute
    from resources.model import ComputeDevice, ModelStore
    from resources.settings import ExtractionSettings
    from resources.survey import SurveyRoot, Warehouse

    resources = {"survey_root": SurveyRoot(root=str(root)), "warehouse": Warehouse(root=str(wh)),
                 "extraction": ExtractionSettings(), "tile_compute": TileCompute(),
                 "compute_device": ComputeDevice(), "model_store": ModelStore()}
    t0 = time.perf_counter()
    for survey in surveys:
        instance = DagsterInstance.ephemeral()
        instance.add_dynamic_partitions("survey", [survey])
        assert materialize(survey_assets, partition_key=survey, instance=instance,
                           resources=resources).success, survey
    return time.perf_counter() - t0


def verify(surveys: list[str], wh: Path, single_wh: Path, home: Path) -> dict:
    import pandas as pd
    from dagster import DagsterInstance, DagsterRunStatus, RunsFilter

    problems, rows = [], {t: 0 for t in TABLES}
    for table in TABLES:
        names = sorted(p.name for p in (wh / table).iterdir())
        if names != sorted(f"survey={s}" for s in surveys):
            problems.append(f"{table}: partitions {names}")
        for survey in surveys:
            part = wh / table / f"survey={survey}"
            if [f.name for f in part.iterdir()] != ["part-0.parquet"]:
                problems.append(f"{table}/{survey}: files {[f.name for f in part.iterdir()]}")
            a, b = pd.read_parquet(part), pd.read_parquet(single_wh / table / f"survey={survey}")
            rows[table] += len(a)
            try:
                pd.testing.assert_frame_equal(a, b)
            except AssertionError as exc:
                problems.append(f"{table}/{survey}: differs from its single run: {exc}")
    with DagsterInstance.from_config(str(home)) as instance:
        statuses = {}
        for survey in surveys:
            runs = instance.get_runs(filters=RunsFilter(
                tags={"aras/backfill": "bench", "dagster/partition": survey}))
            statuses[survey] = sorted(r.status.value for r in runs)
            n_ok = sum(r.status == DagsterRunStatus.SUCCESS for r in runs)
            if n_ok != 1:
                problems.append(f"{survey}: {n_ok} successful runs")
    return {"problems": problems, "rows": rows, "runs_per_survey": statuses}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--surveys", type=int, default=10)
    ap.add_argument("--interrupt-after", type=int, default=4)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="aras-bench-backfill-"))
    shutil.rmtree(out, ignore_errors=True)
    root, wh, home, single_wh = out / "surveys", out / "warehouse", out / "home", out / "single"
    home.mkdir(parents=True)
    (home / "dagster.yaml").write_text(
        f"telemetry:\n  enabled: false\nstorage:\n  sqlite:\n    base_dir: {home / 'storage'}\n")
    t0 = time.perf_counter()
    surveys = generate(root, args.surveys)
    gen_s = time.perf_counter() - t0
    env = {**os.environ, "DAGSTER_HOME": str(home), "ARAS_SURVEY_ROOT": str(root),
           "ARAS_WAREHOUSE": str(wh)}
    first_s, first_rc, first_lines = backfill(env, args.interrupt_after)
    second_s, second_rc, second_lines = backfill(env, None)
    single_s = single_runs(root, surveys, single_wh)
    checks = verify(surveys, wh, single_wh, home)
    summary = {
        "surveys": len(surveys), "generate_s": round(gen_s, 1),
        "first_pass_s": round(first_s, 1), "first_pass_rc": first_rc,
        "second_pass_s": round(second_s, 1), "second_pass_rc": second_rc,
        "backfill_total_s": round(first_s + second_s, 1),
        "single_runs_total_s": round(single_s, 1),
        "first_pass_log": first_lines, "second_pass_log": second_lines, **checks,
        "identical_to_single_runs": not checks["problems"],
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))
    return 0 if not checks["problems"] else 1


if __name__ == "__main__":
    sys.exit(main())
