# Dagster instance for one machine. DAGSTER_HOME is the repository root (the scripts set it);
# paths are relative to it: `aras survey` takes them so wherever it runs
# (pipelines/instance.py), while Dagster itself takes them from the working directory, so run
# `dagster dev` from the repository root. Everything stays under data/ (gitignored).
#
# Shared deployment (several users, or runs on a cluster):
# - storage: replace the `storage` block with Postgres (pip install dagster-postgres==<the
#   dagster version>); SQLite reports "database is locked" under parallel writers:
#     storage:
#       postgres:
#         postgres_url: {env: DAGSTER_PG_URL}
# - runs: pick a run launcher for the cluster instead of the default (a subprocess per run):
#     run_launcher:                       # dagster-k8s: one pod per run
#       module: dagster_k8s
#       class: K8sRunLauncher
#       config: {service_account_name: dagster, job_namespace: aras, instance_config_map: dagster-instance}
#   or dagster-celery's CeleryK8sRunLauncher with `celery_k8s_job_executor` set as the
#   executor of the Definitions (one Celery task per step). Tile work inside a step scales
#   out on Dask (ARAS_DASK_ADDRESS, resources/compute.py), not on a scheduler of ours.
# - the run queue below stays: raise max_concurrent_runs to what the cluster holds.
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

# Runs from the UI, sensors, the nightly schedule and UI backfills wait in this queue; the
# daemon (`dagster dev` starts it) dequeues them.
run_coordinator:
  module: dagster._core.run_coordinator
  class: QueuedRunCoordinator
  config:
    max_concurrent_runs: 2  # a 2-core machine: more runs only thrash
    # one run at a time per partition: two runs of one survey (a re-upload while its run is
    # under way, the characterisation sensor beside a second survey run) share its stored
    # step outputs and warehouse partition, and their tables would mix
    tag_concurrency_limits:
      - key: dagster/partition
        value: {applyLimitPerUniqueValue: true}
        limit: 1

concurrency:
  default_op_concurrency_limit: 2

compute_logs:
  module: dagster._core.storage.local_compute_log_manager
  class: LocalComputeLogManager
  config:
    base_dir: data/dagster_home/compute_logs
