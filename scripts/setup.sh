#!/usr/bin/env bash
# Create (or bring up to date) the project's environment in .venv. Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
# Debian's libusb-1.0-0 (open3d needs it to import) and proj-data (the EGM96 geoid grid that
# missions convert heights with), each installed where it is missing
debs=()
ldconfig -p 2>/dev/null | grep -q libusb-1.0.so.0 || debs+=(libusb-1.0-0)
[ -f /usr/share/proj/egm96_15.gtx ] || debs+=(proj-data)
if [ ${#debs[@]} -gt 0 ]; then
  if command -v apt-get >/dev/null; then
    (apt-get install -y -qq "${debs[@]}" >/dev/null 2>&1) || \
      (apt-get update -qq && apt-get install -y -qq "${debs[@]}" >/dev/null)
  else
    echo "setup: install ${debs[*]} (open3d needs libusb-1.0; missions need proj-data's geoid)" >&2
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
