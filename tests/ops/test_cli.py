"""`aras survey register`: the partition lands in the instance of $DAGSTER_HOME."""

from __future__ import annotations

import shutil

from dagster import DagsterInstance

from aras.cli import main


def test_register_adds_survey_and_site_partitions(tmp_path, monkeypatch, small_scene_dir, capsys):
    home, root = tmp_path / "home", tmp_path / "surveys"
    home.mkdir()
    (root / "pit__2026-04-01").mkdir(parents=True)
    shutil.copy(small_scene_dir / "cloud.laz", root / "pit__2026-04-01" / "cloud.laz")
    monkeypatch.setenv("DAGSTER_HOME", str(home))
    monkeypatch.setenv("ARAS_SURVEY_ROOT", str(root))
    assert main(["survey", "register", str(root / "pit__2026-04-01")]) == 0
    assert main(["survey", "register", str(root / "pit__2026-04-01")]) == 0
    out = capsys.readouterr().out
    assert "registered (site pit)" in out and "already registered" in out
    with DagsterInstance.from_config(str(home)) as instance:
        assert instance.get_dynamic_partitions("survey") == ["pit__2026-04-01"]
        assert instance.get_dynamic_partitions("survey_site") == ["pit"]


def test_register_refuses_a_folder_outside_the_survey_root(tmp_path, monkeypatch, capsys):
    (tmp_path / "home").mkdir()
    (tmp_path / "elsewhere" / "s1").mkdir(parents=True)
    monkeypatch.setenv("DAGSTER_HOME", str(tmp_path / "home"))
    monkeypatch.setenv("ARAS_SURVEY_ROOT", str(tmp_path / "surveys"))
    assert main(["survey", "register", str(tmp_path / "elsewhere" / "s1")]) == 2
    assert "is not in the survey root" in capsys.readouterr().err


def test_survey_ids_that_are_not_one_folder_are_refused(tmp_path, monkeypatch, capsys):
    """`aras survey backfill ..` ran survey_job on the folder above the root, and a 250-byte
    name failed only at the warehouse write, after the whole run."""
    (tmp_path / "home").mkdir()
    root = tmp_path / "surveys"
    (root / ("L" * 250)).mkdir(parents=True)
    monkeypatch.setenv("DAGSTER_HOME", str(tmp_path / "home"))
    monkeypatch.setenv("ARAS_SURVEY_ROOT", str(root))
    assert main(["survey", "backfill", ".."]) == 2
    assert "'..' is not a survey id" in capsys.readouterr().err
    assert main(["survey", "register", str(root / ("L" * 250))]) == 2
    assert "at most 200" in capsys.readouterr().err
    with DagsterInstance.from_config(str(tmp_path / "home")) as instance:
        assert instance.get_dynamic_partitions("survey") == []


def test_a_folder_whose_name_is_no_survey_id_is_reported_not_a_failed_tick(tmp_path):
    """The sensor lists every folder of the root; one it cannot take is a reason, not a crash."""
    from pipelines.sensors import survey_state
    from resources.survey import SurveyRoot

    (tmp_path / ("L" * 250)).mkdir()
    state = survey_state(SurveyRoot(root=str(tmp_path)), "L" * 250)
    assert not state.ready and "at most 200" in state.reason


def test_a_survey_command_error_is_one_line(tmp_path):
    """Dagster's preview warning for partitioned asset checks came first, on two lines."""
    import os
    import subprocess
    import sys

    (tmp_path / "home").mkdir()
    (tmp_path / "home" / "dagster.yaml").write_text("telemetry:\n  enabled: false\n")
    env = {**os.environ, "DAGSTER_HOME": str(tmp_path / "home"),
           "ARAS_SURVEY_ROOT": str(tmp_path / "surveys")}
    proc = subprocess.run([sys.executable, "-m", "aras.cli", "survey", "register",
                           str(tmp_path / "surveys" / "nope")], capture_output=True, text=True,
                          env=env)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"aras survey: error: {tmp_path / 'surveys' / 'nope'}: survey folder not found"]


def test_an_id_with_an_equals_sign_is_refused(tmp_path, monkeypatch, capsys):
    """survey=a=b made DuckDB refuse the whole warehouse (every survey's characterisation
    failed at its views)."""
    (tmp_path / "home").mkdir()
    root = tmp_path / "surveys"
    (root / "a=b").mkdir(parents=True)
    monkeypatch.setenv("DAGSTER_HOME", str(tmp_path / "home"))
    monkeypatch.setenv("ARAS_SURVEY_ROOT", str(root))
    assert main(["survey", "register", str(root / "a=b")]) == 2
    assert "cannot hold '='" in capsys.readouterr().err


def test_a_note_beside_photos_is_not_the_cloud(tmp_path):
    from resources.survey import SurveyRoot

    folder = tmp_path / "s1"
    (folder / "images").mkdir(parents=True)
    (folder / "notes.txt").write_text("flown in wind, second battery swapped\n")
    (folder / "flight_log.csv").write_text("t,lat,lon,alt\n0,38.1,-115.7,1300\n")
    assert SurveyRoot(root=str(tmp_path)).cloud_path("s1") == folder / "images"


def test_register_takes_a_survey_linked_into_the_root(tmp_path, monkeypatch, small_scene_dir,
                                                      capsys):
    """The sensor and backfill took a symlinked survey; register resolved the link and said
    it was not in the survey root."""
    home, root, elsewhere = tmp_path / "home", tmp_path / "surveys", tmp_path / "upload_7"
    home.mkdir(), root.mkdir(), elsewhere.mkdir()
    shutil.copy(small_scene_dir / "cloud.laz", elsewhere / "cloud.laz")
    (root / "pit__2026-05-01").symlink_to(elsewhere)
    monkeypatch.setenv("DAGSTER_HOME", str(home))
    monkeypatch.setenv("ARAS_SURVEY_ROOT", str(root))
    assert main(["survey", "register", str(root / "pit__2026-05-01")]) == 0
    with DagsterInstance.from_config(str(home)) as instance:
        assert instance.get_dynamic_partitions("survey") == ["pit__2026-05-01"]


def test_the_instance_is_the_same_from_any_working_folder(tmp_path, monkeypatch):
    """dagster.yaml's relative base_dirs were taken from the working folder: `aras survey
    register` run elsewhere made an instance there that `dagster dev` never showed."""
    from pathlib import Path

    from pipelines.instance import local_instance

    repo = Path(__file__).resolve().parents[2]
    home = tmp_path / "home"
    home.mkdir()
    shutil.copy(repo / "dagster.yaml", home / "dagster.yaml")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.setenv("DAGSTER_HOME", str(home))
    monkeypatch.chdir(elsewhere)
    with local_instance() as instance:
        instance.add_dynamic_partitions("survey", ["s1"])
    assert list(elsewhere.iterdir()) == []
    assert (home / "data" / "dagster_home" / "storage").is_dir()


def test_a_survey_whose_folder_is_gone_can_be_retired(tmp_path, monkeypatch, small_scene_dir,
                                                      capsys):
    """A removed survey kept its partition and warehouse tables, and stayed in its site's
    comparisons, with no way to drop it."""
    import pandas as pd

    from aras.warehouse import read_table, write_partition

    home, root, wh = tmp_path / "home", tmp_path / "surveys", tmp_path / "warehouse"
    home.mkdir()
    sets = pd.DataFrame({"set_id": [0], "dip_deg": [60.0], "dip_direction_deg": [210.0],
                         "normal_x": [-0.433], "normal_y": [-0.75], "normal_z": [0.5]})
    for survey in ("pit__2026-01-01", "pit__2026-02-01"):
        (root / survey).mkdir(parents=True)
        shutil.copy(small_scene_dir / "cloud.laz", root / survey / "cloud.laz")
        write_partition(wh, "sets", survey, sets)
        write_partition(wh, "spacing", survey, pd.DataFrame({"set_id": [0], "kind": ["FP"],
                                                             "mean_m": [1.2]}))
    monkeypatch.setenv("DAGSTER_HOME", str(home))
    monkeypatch.setenv("ARAS_SURVEY_ROOT", str(root))
    monkeypatch.setenv("ARAS_WAREHOUSE", str(wh))
    for survey in ("pit__2026-01-01", "pit__2026-02-01"):
        assert main(["survey", "register", str(root / survey)]) == 0
    from dagster import materialize

    from assets.survey.compare import survey_comparison
    from resources.survey import SurveyRoot, Warehouse

    with DagsterInstance.from_config(str(home)) as instance:  # the site compared, as the
        assert materialize([survey_comparison], partition_key="pit", instance=instance,  # sensor
                           resources={"survey_root": SurveyRoot(root=str(root)),  # does
                                      "warehouse": Warehouse(root=str(wh))}).success
    drift = wh / "set_drift" / "site=pit"
    assert set(pd.read_parquet(drift)["survey_from"]) == {"pit__2026-01-01"}
    assert main(["survey", "retire", "pit__2026-01-01"]) == 2  # its folder is still there
    assert "move it out first" in capsys.readouterr().err
    shutil.rmtree(root / "pit__2026-01-01")
    with DagsterInstance.from_config(str(home)) as instance:  # the site's partition gone too
        instance.delete_dynamic_partition("survey_site", "pit")  # (another instance, say)
    assert main(["survey", "retire", "pit__2026-01-01"]) == 0
    said = capsys.readouterr().out
    assert "retired (partition, 2 warehouse tables: sets, spacing; 0 stored step outputs)" in said
    assert "site pit: comparison refreshed" in said
    assert read_table(wh, "sets")["survey"].tolist() == ["pit__2026-02-01"]
    assert len(pd.read_parquet(drift)) == 0  # one survey left: nothing to compare it with
    with DagsterInstance.from_config(str(home)) as instance:
        assert instance.get_dynamic_partitions("survey") == ["pit__2026-02-01"]


def test_a_partition_under_an_id_no_longer_accepted_can_be_retired(tmp_path, monkeypatch,
                                                                    capsys):
    """A partition registered before ids were limited (an over-long one) could not be
    retired: the check that its folder is gone refused the id itself."""
    home, root = tmp_path / "home", tmp_path / "surveys"
    home.mkdir()
    root.mkdir()
    monkeypatch.setenv("DAGSTER_HOME", str(home))
    monkeypatch.setenv("ARAS_SURVEY_ROOT", str(root))
    monkeypatch.setenv("ARAS_WAREHOUSE", str(tmp_path / "warehouse"))
    long_id = "pit__" + "x" * 240
    with DagsterInstance.from_config(str(home)) as instance:
        instance.add_dynamic_partitions("survey", [long_id])
    assert main(["survey", "retire", long_id]) == 0, capsys.readouterr().err
    with DagsterInstance.from_config(str(home)) as instance:
        assert instance.get_dynamic_partitions("survey") == []


def test_a_cli_backfill_characterises_compares_and_brings_back_a_restored_survey(
        tmp_path, monkeypatch, small_scene_dir, capsys):
    """Three defects of `aras survey backfill`: its runs were no runs the sensors see, so no
    survey was characterised nor its site compared; a survey retired and put back as it was
    was skipped as "already done", with no tables; one survey's unreadable site.txt stopped
    every other."""
    import pandas as pd

    from aras.warehouse import partition_dir

    home, root, wh = tmp_path / "home", tmp_path / "surveys", tmp_path / "warehouse"
    home.mkdir()
    first, second, odd = "pit__2026-01-01", "pit__2026-02-01", "odd__2026-01-01"
    for survey in (first, second, odd):
        (root / survey).mkdir(parents=True)
        shutil.copy(small_scene_dir / "cloud.laz", root / survey / "cloud.laz")
    (root / odd / "site.txt").write_bytes("Été".encode("cp1252"))
    for survey in (first, second, odd):
        (root / survey / "_SURVEY_COMPLETE").touch()  # uploads complete
    for name, value in (("DAGSTER_HOME", home), ("ARAS_SURVEY_ROOT", root),
                        ("ARAS_WAREHOUSE", wh)):
        monkeypatch.setenv(name, str(value))

    assert main(["survey", "backfill", "--all"]) == 1  # the odd one could not run
    out, err = capsys.readouterr()
    assert f"{odd}: skipped" in err and "is not UTF-8" in err
    for survey in (first, second):
        for table in ("sets", "persistence", "blocks", "isrm_survey"):
            assert partition_dir(wh, table, survey).is_dir(), (survey, table)
    assert "site pit: comparison refreshed" in out
    drift = pd.read_parquet(wh / "set_drift" / "site=pit")
    assert set(drift["survey_from"]) == {first} and set(drift["survey_to"]) == {second}

    shutil.rmtree(root / odd)
    aside = tmp_path / "aside"
    shutil.move(root / second, aside)
    assert main(["survey", "retire", second]) == 0
    shutil.move(aside, root / second)  # put back as it was
    assert main(["survey", "backfill", "--all"]) == 0
    out, _ = capsys.readouterr()
    assert f"{first}: already done" in out and "are not in the warehouse: run again" in out
    for table in ("sets", "joints", "spacing", "persistence"):
        assert partition_dir(wh, table, second).is_dir(), table
    assert set(pd.read_parquet(wh / "set_drift" / "site=pit")["survey_to"]) == {second}
    (root / second / "site.txt").write_text("other\n")  # moved to another site
    (root / second / "_SURVEY_COMPLETE").touch()
    assert main(["survey", "backfill", "--all"]) == 0
    out, _ = capsys.readouterr()
    assert "site other: comparison refreshed" in out and "site pit: comparison refreshed" in out
    drift = pd.read_parquet(wh / "set_drift" / "site=pit")
    assert second not in set(drift["survey_from"]) | set(drift["survey_to"])
