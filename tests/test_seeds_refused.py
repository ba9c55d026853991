"""A negative seed is refused before any work, naming the flag, with exit 2: numpy's
generators refused it deep in the run, as a traceback with exit 1."""

from __future__ import annotations

import pytest

from aras.cli import main


def test_extract_refuses_a_negative_seed_before_reading_the_cloud(tmp_path, capsys):
    assert main(["extract", str(tmp_path / "none.laz"), "--out", str(tmp_path / "o"),
                 "--seed", "-1"]) == 2
    assert "--seed must be in [0, 4294967295], not -1" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_synth_refuses_a_negative_seed(tmp_path, capsys):
    assert main(["synth", "--out", str(tmp_path / "s"), "--seed", "-1"]) == 2
    assert "seed must be 0 or more" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


def test_a_missions_negative_seed_is_refused_with_its_settings():
    from aras.missions.plan import MissionSettings, PlanningError

    with pytest.raises(PlanningError, match="seed must be 0 or more, not -1"):
        MissionSettings(seed=-1).validate()
