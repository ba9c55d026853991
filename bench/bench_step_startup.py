"""What each step of a run launched from the UI, a sensor or a schedule costs to start.

    .venv/bin/python bench/bench_step_startup.py [--out DIR] [--start-methods forkserver spawn]

A run the daemon or the UI launches executes each step in a process of its own (the code
location's multiprocess executor). This runs `survey_job` on one small generated survey (the
tests' `small_spec`) that way, once per start method, each in a fresh DAGSTER_HOME, survey root
and warehouse under OUT, all in this one command so that the ratio holds on a loaded machine.
`spawn` is Dagster's default and the code location's, a fresh interpreter per step;
`forkserver` forks each step from a server that has imported the code location once
(measured, not the default: BENCHMARKS.md section 8 says why). Per run it prints the wall time,
the summed worker start-up (STEP_WORKER_STARTING to STEP_START: the process and its import of
the code location) and the summed compute (STEP_START to STEP_SUCCESS), and writes them to
OUT/summary.json.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SURVEY = "bench__2026-01-05"


def survey_job():  # noqa: ANN201 - what each step process reconstructs
    from dagster import multiprocess_executor

    from pipelines.definitions import defs

    method = os.environ["ARAS_BENCH_START_METHOD"]
    config = {"preload_modules": ["pipelines.definitions"]} if method == "forkserver" else {}
    return defs.resolve_job_def("survey_job").with_executor_def(multiprocess_executor.configured(
        {"start_method": {method: config}}, name=f"multiprocess_{method}"))


def run_one() -> dict:
    """One run in this process's DAGSTER_HOME (set by `main`); its figures."""
    from dagster import DagsterEventType, DagsterInstance, execute_job, reconstructable

    from aras.commands.survey import register_survey
    from pipelines.definitions import QUIET_CONSOLE, defs

    instance = DagsterInstance.get()
    register_survey(instance, defs.resources["survey_root"], SURVEY)
    started = time.perf_counter()
    with execute_job(reconstructable(survey_job), instance, run_config=QUIET_CONSOLE,
                     tags={"dagster/partition": SURVEY}) as result:
        wall = time.perf_counter() - started
        events, ok = instance.all_logs(result.run_id), result.success
    times: dict[str, dict[str, float]] = {}
    for e in events:
        if e.is_dagster_event and e.step_key:
            times.setdefault(e.step_key, {})[e.dagster_event.event_type_value] = e.timestamp
    begin, start, end = (DagsterEventType.STEP_WORKER_STARTING.value,
                         DagsterEventType.STEP_START.value, DagsterEventType.STEP_SUCCESS.value)
    return {"success": ok, "steps": len(times), "run_wall_s": round(wall, 1),
            "worker_startup_s": round(sum(t[start] - t[begin] for t in times.values()), 1),
            "compute_s": round(sum(t[end] - t[start] for t in times.values()), 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--start-methods", nargs="+", default=["forkserver", "spawn"],
                        choices=["forkserver", "spawn"])
    args = parser.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="aras-steps-"))
    scene = out / "scene"
    if not (scene / "cloud.laz").exists():
        sys.path.insert(0, str(REPO / "tests"))
        from conftest import small_spec

        from aras.synthetic.io import write_scene
        from aras.synthetic.slope import generate_slope

        write_scene(generate_slope(small_spec()), scene)
    summary = {"load_average_start": os.getloadavg()}
    for method in args.start_methods:
        home = out / method
        shutil.rmtree(home, ignore_errors=True)
        (home / "dagster_home").mkdir(parents=True)
        (home / "dagster_home" / "dagster.yaml").write_text("telemetry:\n  enabled: false\n")
        (home / "surveys" / SURVEY).mkdir(parents=True)
        shutil.copy(scene / "cloud.laz", home / "surveys" / SURVEY / "cloud.laz")
        env = {k: v for k, v in os.environ.items() if not k.startswith(("ARAS_", "DAGSTER_"))}
        env.update(PYTHONPATH=str(REPO), DAGSTER_HOME=str(home / "dagster_home"),
                   ARAS_SURVEY_ROOT=str(home / "surveys"), ARAS_WAREHOUSE=str(home / "warehouse"),
                   ARAS_BENCH_START_METHOD=method)
        proc = subprocess.run([sys.executable, __file__, "--run-one"], cwd=REPO, env=env,
                              capture_output=True, text=True)
        if proc.returncode:
            raise SystemExit(f"{method}: the run failed:\n{proc.stderr[-3000:]}")
        summary[method] = json.loads(proc.stdout.strip().splitlines()[-1])
        print(f"{method:10s} {summary[method]}", flush=True)
    summary["load_average_end"] = os.getloadavg()
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(f"summary: {out / 'summary.json'}")


if __name__ == "__main__":
    if sys.argv[1:] == ["--run-one"]:
        sys.path.insert(0, str(REPO))
        figures = run_one()
        print(json.dumps(figures))
        sys.exit(0 if figures["success"] else 1)
    main()
