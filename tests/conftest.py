"""Shared fixtures: small generated scenes, made once per session."""

from __future__ import annotations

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
