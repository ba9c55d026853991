"""A processed survey root shared by the ops tests: three surveys backfilled in-process.

`siteX__2026-01-05` and `siteX__2026-02-09` are the small generated slope; `bad` is a single
smooth wall of 4,000 points, which the pipeline processes but which fails its checks. The
backfill is interrupted once (the second survey's cloud is truncated on the first pass) and
continued, as an operator would after fixing an upload; then the first survey's cloud is
uploaded again and the same backfill run once more, then put back as it was and run again.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import pytest
from dagster import DagsterInstance, Definitions
from ops_support import BAD, A, B, make_defs, make_resources, write_wall

from aras.commands.survey import register_survey, run_backfill
from pipelines.sensors import INPUTS_TAG, MARKER, survey_state


@dataclass
class Processed:
    root: Path
    warehouse: Path
    instance: DagsterInstance
    defs: Definitions
    first_pass: dict[str, str]
    second_pass: dict[str, str]
    first_log: list[str]
    third_pass: dict[str, str]
    fourth_pass: dict[str, str]


@pytest.fixture(scope="session")
def processed(tmp_path_factory, small_scene_dir) -> Processed:
    base = tmp_path_factory.mktemp("ops")
    root, wh = base / "surveys", base / "warehouse"
    for survey in (A, B):
        (root / survey).mkdir(parents=True)
    shutil.copy(small_scene_dir / "cloud.laz", root / A / "cloud.laz")
    good = (small_scene_dir / "cloud.laz").read_bytes()
    (root / B / "cloud.laz").write_bytes(good[: len(good) // 3])  # a cut-off upload
    write_wall(root / BAD)
    resources = make_resources(root, wh)
    defs = make_defs(resources)
    (base / "dagster_home").mkdir()
    instance = DagsterInstance.local_temp(str(base / "dagster_home"))  # SQLite, as deployed
    survey_root = resources["survey_root"]
    for survey in (A, BAD, B):
        register_survey(instance, survey_root, survey)
    job = defs.resolve_job_def("survey_job")

    def tags(survey: str) -> dict[str, str]:
        return {INPUTS_TAG: survey_state(survey_root, survey, quiet_s=0).fingerprint}

    first_log: list[str] = []
    first = run_backfill(instance, job, [A, BAD, B], "historic", tags, echo=first_log.append)
    (root / B / "cloud.laz").write_bytes(good)  # the upload fixed
    second = run_backfill(instance, job, [A, BAD, B], "historic", tags, echo=lambda _: None)
    first_upload = (root / A / "cloud.laz").stat()
    again = first_upload.st_mtime - 60  # A's cloud uploaded again: same bytes, another mtime
    os.utime(root / A / "cloud.laz", (again, again))  # (not in the future)
    third = run_backfill(instance, job, [A, BAD, B], "historic", tags, echo=lambda _: None)
    os.utime(root / A / "cloud.laz", ns=(first_upload.st_atime_ns, first_upload.st_mtime_ns))
    fourth = run_backfill(instance, job, [A, BAD, B], "historic", tags, echo=lambda _: None)
    for survey in (A, B, BAD):  # uploads complete: the nightly schedule may look at them
        (root / survey / MARKER).touch()
    return Processed(root, wh, instance, defs, first, second, first_log, third, fourth)
