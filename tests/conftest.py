"""Shared fixtures: small generated scenes, made once per session."""

from __future__ import annotations

import pytest

from aras.synthetic.slope import JointSetSpec, SlopeSpec, generate_slope

# Three sets that a face dipping 75/160 shows well: one steep each side, one gentle.
SMALL_SETS = [JointSetSpec(65, 215, 150, 1.2), JointSetSpec(80, 105, 150, 1.2),
              JointSetSpec(12, 190, 150, 0.9)]


def small_spec(seed: int = 3, **kw) -> SlopeSpec:
    base = dict(sets=SMALL_SETS, face_dip=75, face_dip_direction=160, width_m=14,
                bench_height_m=6, density_pts_m2=400, seed=seed, n_bushes=2)
    base.update(kw)
    return SlopeSpec(**base)


@pytest.fixture(scope="session")
def small_scene():
    return generate_slope(small_spec())


@pytest.fixture(scope="session")
def small_scene_dir(tmp_path_factory, small_scene):
    from aras.synthetic.io import write_scene

    out = tmp_path_factory.mktemp("scene")
    write_scene(small_scene, out)
    return out
