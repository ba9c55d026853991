# Dagster instance for one machine. DAGSTER_HOME is the repository root (the scripts set it);
# paths are relative to it. For a shared deployment, replace `storage` with the Postgres block
# in README.md ("Deploying") and use a run launcher that fits your cluster.
telemetry:
  enabled: false

storage:
  sqlite:
    base_dir: data/dagster_home/storage

local_artifact_storage:
  module: dagster._core.storage.root
  class: LocalArtifactStorage
  config:
    base_dir: data/dagster_home

run_coordinator:
  module: dagster._core.run_coordinator
  class: QueuedRunCoordinator
  config:
    max_concurrent_runs: 2  # a 2-core machine: more runs only thrash

concurrency:
  default_op_concurrency_limit: 2

compute_logs:
  module: dagster._core.storage.local_compute_log_manager
  class: LocalComputeLogManager
  config:
    base_dir: data/dagster_home/compute_logs
