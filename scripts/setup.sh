#!/usr/bin/env bash
# Create (or bring up to date) the project's environment in .venv. Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! ldconfig -p 2>/dev/null | grep -q libusb-1.0.so.0; then  # open3d needs it to import
  if command -v apt-get >/dev/null; then
    (apt-get install -y -qq libusb-1.0-0 proj-data >/dev/null 2>&1) || \
      (apt-get update -qq && apt-get install -y -qq libusb-1.0-0 proj-data >/dev/null)
  else
    echo "setup: install libusb-1.0 (open3d needs it)" >&2
  fi
fi
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null || PY=python3
[ -x .venv/bin/python ] || "$PY" -m venv .venv
stamp=.venv/.aras-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  .venv/bin/pip install -q --disable-pip-version-check -e ".[dev]"
  touch "$stamp"
fi
