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
# Debian's chromium and chromedriver for the browser test of the Dagster UI (tests/browser/).
if ! command -v chromium >/dev/null || ! command -v chromedriver >/dev/null; then
  if command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
    (DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver >/dev/null 2>&1) || \
      (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium \
        chromium-driver >/dev/null) || \
      echo "setup: could not install chromium; the browser test will be skipped" >&2
  else
    echo "setup: install Debian's chromium and chromium-driver for the browser test" >&2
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
