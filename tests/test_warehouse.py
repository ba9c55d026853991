"""The warehouse's partitions: replaced whole, never missing, ids read back as written."""

import os

import pandas as pd
import pytest

import aras.warehouse
from aras.warehouse import read_table, write_partition


def test_survey_ids_read_back_as_written(tmp_path):
    """pyarrow's hive inference turned ids 001 and 002 into the integers 1 and 2."""
    for survey in ("001", "002"):
        write_partition(tmp_path, "sets", survey, pd.DataFrame({"set_id": [0, 1]}))
    assert sorted(read_table(tmp_path, "sets")["survey"].unique()) == ["001", "002"]


def test_every_surveys_columns_read_back_across_surveys(tmp_path):
    """A survey without north carries `georeferenced`; read across surveys, the column of the
    first survey's file was all there was, and it was gone."""
    write_partition(tmp_path, "sets", "a", pd.DataFrame({"set_id": [0], "dip_deg": [60.0]}))
    write_partition(tmp_path, "sets", "b", pd.DataFrame({"set_id": [0], "dip_deg": [61.0],
                                                         "georeferenced": [False]}))
    both = read_table(tmp_path, "sets").set_index("survey")
    assert both.loc["b", "georeferenced"] == False  # noqa: E712 - a nullable column
    assert pd.isna(both.loc["a", "georeferenced"])


def test_a_failed_swap_leaves_the_old_partition_in_place(tmp_path, monkeypatch):
    """Where the folders cannot be exchanged in one step, two renames: a failure between them
    left no partition at all (the old one under a hidden name, which no reader lists)."""
    from aras.warehouse import partition_dir

    write_partition(tmp_path, "sets", "001", pd.DataFrame({"set_id": [7]}))
    target = partition_dir(tmp_path, "sets", "001")
    monkeypatch.setattr(aras.warehouse, "_exchange", lambda a, b: False)
    real = os.replace

    def staging_rename_fails(src, dst):
        if os.fspath(dst) == os.fspath(target) and ".old-" not in os.fspath(src):
            raise OSError(28, "No space left on device")  # the new partition, not moved in
        return real(src, dst)

    monkeypatch.setattr(aras.warehouse.os, "replace", staging_rename_fails)
    with pytest.raises(OSError, match="No space"):
        write_partition(tmp_path, "sets", "001", pd.DataFrame({"set_id": [8]}))
    monkeypatch.setattr(aras.warehouse.os, "replace", real)
    assert read_table(tmp_path, "sets")["set_id"].tolist() == [7]
    assert sorted(os.listdir(tmp_path / "sets")) == ["survey=001"]


def test_a_partition_is_swapped_in_whole(tmp_path):
    write_partition(tmp_path, "sets", "001", pd.DataFrame({"set_id": [7]}))
    write_partition(tmp_path, "sets", "001", pd.DataFrame({"set_id": [8, 9]}))
    assert read_table(tmp_path, "sets")["set_id"].tolist() == [8, 9]
    assert sorted(os.listdir(tmp_path / "sets")) == ["survey=001"]


def test_what_a_killed_extract_left_beside_its_output_is_removed_by_the_next_write(tmp_path):
    """`aras extract` killed (SIGKILL) while moving its files in left its hidden temporary
    folder beside `--out`, and every later run left it there; a file's too."""
    import os
    import time

    from aras.atomic import atomic_dir, atomic_path

    out = tmp_path / "out"
    stale_dir, fresh_dir = tmp_path / ".out.k1ll3d.tmp", tmp_path / ".out.n0w.tmp"
    stale_file = tmp_path / ".sets.parquet.k1ll3d.tmp"
    for left in (stale_dir, fresh_dir):
        left.mkdir()
        (left / "joints.parquet").write_bytes(b"x" * 1000)
    stale_file.write_bytes(b"x")
    old = time.time() - 2 * 3600
    for left in (stale_dir, stale_file):
        os.utime(left, (old, old))
    with atomic_dir(out) as tmp:
        (tmp / "a.txt").write_text("a")
    with atomic_path(tmp_path / "sets.parquet") as tmp:
        tmp.write_text("b")
    assert not stale_dir.exists() and not stale_file.exists()
    assert fresh_dir.exists()  # another run's, under way, is left alone
    assert (out / "a.txt").read_text() == "a"


def test_what_a_killed_writer_left_is_removed_by_the_next_write(tmp_path):
    """A hidden staging folder of a writer killed mid-write stayed for good."""
    import os
    import time

    from aras.warehouse import partition_dir, write_partition

    df = pd.DataFrame({"set_id": [0, 1]})
    target = partition_dir(tmp_path, "sets", "s1")
    stale, fresh = target.parent / f".{target.name}.k1ll3d", target.parent / f".{target.name}.n0w"
    for left in (stale, fresh):
        left.mkdir(parents=True)
        df.to_parquet(left / "part-0.parquet")
    old = time.time() - 2 * 3600
    os.utime(stale, (old, old))
    write_partition(tmp_path, "sets", "s1", df)
    assert not stale.exists() and fresh.exists()  # another writer's, under way, is left alone
    assert pd.read_parquet(target)["set_id"].tolist() == [0, 1]
