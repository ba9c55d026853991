"""Run the main job on the embedded sample survey, in-process, and show what it found.

    python -m pipelines.demo

Copies `data/samples/demo/cloud.laz` into the survey root as survey `demo`, registers the
partition, runs `survey_job` on it and prints the set table and where the Parquet went.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "data" / "samples" / "demo" / "cloud.laz"


def main(survey: str = "demo") -> int:
    os.environ.setdefault("DAGSTER_HOME", str(REPO))
    os.chdir(REPO)
    from aras.outputs import format_set_table
    from pipelines.definitions import QUIET_CONSOLE, defs
    from pipelines.instance import local_instance
    from pipelines.partitions import survey_partitions

    resources = defs.resources
    survey_dir = Path(resources["survey_root"].root) / survey
    survey_dir.mkdir(parents=True, exist_ok=True)
    if not (survey_dir / SAMPLE.name).exists():
        shutil.copy2(SAMPLE, survey_dir / SAMPLE.name)
    instance = local_instance()
    instance.add_dynamic_partitions(survey_partitions.name, [survey])
    job = defs.resolve_job_def("survey_job")
    result = job.execute_in_process(partition_key=survey, instance=instance,
                                    run_config=QUIET_CONSOLE, raise_on_error=False)
    if not result.success:  # the failed step's own message (a file and its cause)
        causes = [_cause(e.step_failure_data) for e in result.all_events if e.is_step_failure]
        print(f"survey_job failed: {'; '.join(causes) or 'see the run log'}", file=sys.stderr)
        return 1
    warehouse = resources["warehouse"]
    sets = warehouse.read("sets", survey)
    spacing = warehouse.read("spacing", survey)
    print(f"survey '{survey}': {len(sets)} joint sets")
    print(format_set_table(sets, spacing))
    for table in ("sets", "joints", "spacing"):
        print(f"{table}: {Path(warehouse.root) / table}/survey={survey}/part-0.parquet")
    print(f"labelled cloud and stereonet: {warehouse.files_dir(survey)}")
    return 0


def _cause(failure) -> str:  # noqa: ANN001 - dagster's StepFailureData
    """A data error's one line (`assets.survey.common.user_errors`), else the error's."""
    if failure.user_failure_data is not None and failure.user_failure_data.description:
        return failure.user_failure_data.description
    return failure.error.message.strip() if failure.error is not None else "unknown"


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
