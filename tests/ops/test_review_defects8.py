"""Survey ids the warehouse's readers or Dagster cannot take, DuckDB views after a survey's
characterisation is removed, and what retire leaves in Dagster's own storage."""

from __future__ import annotations

import shutil
from pathlib import Path

import duckdb
import pandas as pd
import pytest
from dagster import DagsterInstance

from aras.cli import main


@pytest.mark.parametrize("survey, said", [("Pit 3 (retake?)__2026-10-01", "cannot hold '?'"),
                                          ("Wall...retake__2026-06-01", "cannot hold '...'")])
def test_ids_duckdb_or_dagster_cannot_take_are_refused(tmp_path, monkeypatch, capsys, survey,
                                                       said):
    """'?' made every DuckDB read of the warehouse fail ("Hive partition mismatch"); '...' is
    Dagster's partition range separator."""
    (tmp_path / "home").mkdir()
    root = tmp_path / "surveys"
    (root / survey).mkdir(parents=True)
    monkeypatch.setenv("DAGSTER_HOME", str(tmp_path / "home"))
    monkeypatch.setenv("ARAS_SURVEY_ROOT", str(root))
    assert main(["survey", "register", str(root / survey)]) == 2
    assert said in capsys.readouterr().err


def test_views_still_answer_after_a_characterisation_is_removed(tmp_path):
    """Re-processing a survey removes its characterisation; the views over those tables then
    failed every query ("No files found") until the next characterisation."""
    from aras.exports import duckdb_views
    from resources.survey import Warehouse

    wh = Warehouse(root=str(tmp_path / "wh"))
    wh.write("sets", "a", pd.DataFrame({"set_id": [0], "dip_deg": [60.0]}))
    wh.write("persistence", "a", pd.DataFrame({"joint_id": [0], "set_id": [0],
                                               "area_m2": [2.5]}))
    duckdb_views(tmp_path / "wh" / "aras.duckdb", wh.root)
    assert "persistence" in wh.forget_characterisation("a", pytest.fail)  # no lock: no warning
    with duckdb.connect(str(tmp_path / "wh" / "aras.duckdb"), read_only=True) as con:
        assert con.execute("select count(*) from persistence").fetchone() == (0,)
        assert con.execute("select count(*) from sets").fetchone() == (1,)


def test_retire_removes_the_surveys_stored_step_outputs(tmp_path, monkeypatch, small_scene_dir,
                                                        capsys):
    """The filesystem IO manager's copies of every step's output (about 11 MB a survey) were
    left in Dagster's storage after retire."""
    home, root = tmp_path / "home", tmp_path / "surveys"
    home.mkdir()
    for survey in ("pit__2026-01-01", "pit__2026-02-01"):
        (root / survey).mkdir(parents=True)
        shutil.copy(small_scene_dir / "cloud.laz", root / survey / "cloud.laz")
    monkeypatch.setenv("DAGSTER_HOME", str(home))
    monkeypatch.setenv("ARAS_SURVEY_ROOT", str(root))
    monkeypatch.setenv("ARAS_WAREHOUSE", str(tmp_path / "wh"))
    for survey in ("pit__2026-01-01", "pit__2026-02-01"):
        assert main(["survey", "register", str(root / survey)]) == 0
    with DagsterInstance.from_config(str(home)) as instance:
        storage = Path(instance.storage_directory())  # the default IO manager's folder
    for survey in ("pit__2026-01-01", "pit__2026-02-01"):
        for asset in ("survey_cloud", "point_labels"):
            (storage / asset).mkdir(parents=True, exist_ok=True)
            (storage / asset / survey).write_bytes(b"pickled step output")
    shutil.rmtree(root / "pit__2026-01-01")
    assert main(["survey", "retire", "pit__2026-01-01"]) == 0
    assert "2 stored step outputs" in capsys.readouterr().out
    assert sorted(p.name for p in storage.glob("*/*")) == ["pit__2026-02-01"] * 2
