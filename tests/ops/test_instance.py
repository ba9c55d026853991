"""The instance the README's commands and `dagster dev` run on."""

from __future__ import annotations

from pathlib import Path

import yaml
from dagster import DagsterInstance

REPO = Path(__file__).resolve().parents[2]


def test_the_run_queue_holds_one_run_per_survey_at_a_time(tmp_path):
    """A re-upload while its survey's run was under way queued a second run beside it: both
    wrote the survey's stored step outputs and warehouse partition, and the tables mixed.
    The instance the repository's dagster.yaml makes limits runs per partition to one; the
    waiting itself is Dagster's queued run coordinator's (the daemon), not exercised here."""
    config = yaml.safe_load((REPO / "dagster.yaml").read_text())
    config["storage"] = {"sqlite": {"base_dir": str(tmp_path / "storage")}}
    config["local_artifact_storage"]["config"]["base_dir"] = str(tmp_path)
    config["compute_logs"]["config"]["base_dir"] = str(tmp_path / "logs")
    (tmp_path / "dagster.yaml").write_text(yaml.safe_dump(config))
    with DagsterInstance.from_config(str(tmp_path)) as instance:
        limits = instance.run_coordinator.get_run_queue_config().tag_concurrency_limits
    assert {"key": "dagster/partition", "value": {"applyLimitPerUniqueValue": True},
            "limit": 1} in limits
