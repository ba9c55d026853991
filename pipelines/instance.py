"""The Dagster instance the command line uses: the one `dagster dev` uses from the repository.

dagster.yaml's `base_dir`s are relative, and Dagster takes them relative to the working
directory, not to DAGSTER_HOME: `aras survey register` run from another folder made an
instance of its own there, whose partitions and runs the UI never showed. Here they are
taken relative to DAGSTER_HOME (the repository root unless set), as the file says.
"""

from __future__ import annotations

import os
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
_DIR_SECTIONS = ("storage", "local_artifact_storage", "compute_logs")


def absolute_dirs(config: dict, home: Path) -> dict:
    """The sections of an instance config whose `base_dir`s are relative, made absolute
    under `home` (to pass as overrides: Dagster replaces a section whole)."""
    out = {}
    for key in _DIR_SECTIONS:
        section = config.get(key)
        if not isinstance(section, dict):
            continue
        changed = {name: _absolute(body, home) for name, body in section.items()}
        if changed != section:
            out[key] = changed
    return out


def _absolute(body: object, home: Path) -> object:
    if not isinstance(body, dict):
        return body
    body = {k: _absolute(v, home) for k, v in body.items()}
    base = body.get("base_dir")
    if isinstance(base, str) and not Path(base).is_absolute():
        body["base_dir"] = str(home / base)
    return body


def local_instance():  # noqa: ANN201 - a DagsterInstance, imported late for a fast `aras --help`
    from dagster import DagsterInstance
    from dagster._core.instance.ref import InstanceRef

    home = Path(os.environ.setdefault("DAGSTER_HOME", str(REPO))).absolute()
    path = home / "dagster.yaml"
    config = yaml.safe_load(path.read_text(encoding="utf-8")) if path.is_file() else {}
    ref = InstanceRef.from_dir(str(home), overrides=absolute_dirs(config or {}, home))
    return DagsterInstance.from_ref(ref)
