"""Defects a review of the mission planner reproduced (twentieth session): each test fails on
the code before."""

from __future__ import annotations

import pytest

from aras.cli import main
from aras.missions.camera import PlanningError
from aras.missions.plan import MissionSettings


@pytest.mark.parametrize("cap", ["nan", "inf", "0", "-5", "121"])
def test_a_height_cap_that_is_not_a_height_is_refused_in_one_line(cap, pit_tif, tmp_path,
                                                                  capsys):
    """--height-cap nan switched the 120 m cap off (every comparison with NaN is False):
    segments reached 165.8 m above ground and report.json held NaN; 0 or -5 gave "the
    coarsest reachable is -0.16 cm/px"."""
    out = tmp_path / "out"
    rc = main(["mission", str(pit_tif), "--height-cap", cap, "--out", str(out),
               "--no-compare"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert "--height-cap" in err and "cm/px" not in err, err
    assert not out.exists()
    with pytest.raises(PlanningError, match="height cap"):  # the Dagster stages' settings
        MissionSettings(height_cap=float(cap)).validate()
