#!/usr/bin/env bash
# Set up, then run the main job (survey_job) in-process on the embedded sample survey.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export DAGSTER_HOME="$PWD"
exec .venv/bin/python -m pipelines.demo "$@"
