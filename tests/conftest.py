"""Shared fixtures: small generated scenes, made once per session."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from aras.synthetic.presets import well_exposed_spec
from aras.synthetic.slope import SlopeSpec, generate_slope


def small_spec(seed: int = 3, **kw) -> SlopeSpec:
    """The well-exposed preset with a closely spaced gentle set, so a small face shows it."""
    return well_exposed_spec(seed, gentle_spacing_m=0.9, **kw)


@pytest.fixture(scope="session")
def small_scene():
    return generate_slope(small_spec())


@pytest.fixture(scope="session")
def small_scene_dir(tmp_path_factory, small_scene):
    from aras.synthetic.io import write_scene

    out = tmp_path_factory.mktemp("scene")
    write_scene(small_scene, out)
    return out


@pytest.fixture
def refuses_to_overwrite():
    """Run `aras COMMAND CLOUD --out CLOUD's folder` and check it is refused before any work:
    exit 2 with the reason, the input byte for byte as it was, nothing else written."""
    def check(command: str, cloud: Path) -> None:
        before = cloud.read_bytes()
        proc = subprocess.run([sys.executable, "-m", "aras.cli", command, str(cloud), "--out",
                               str(cloud.parent), "--quiet"], capture_output=True, text=True)
        assert proc.returncode == 2 and "would overwrite this input" in proc.stderr, proc.stderr
        assert cloud.read_bytes() == before
        assert sorted(p.name for p in cloud.parent.iterdir()) == [cloud.name]

    return check
