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


@pytest.mark.parametrize("exchange", [True, False])
def test_a_failed_swap_leaves_the_old_partition_in_place(tmp_path, monkeypatch, exchange):
    """With two renames, a failure between them left no partition at all (the old one under
    a hidden name, which no reader lists)."""
    write_partition(tmp_path, "sets", "001", pd.DataFrame({"set_id": [7]}))
    if not exchange:
        monkeypatch.setattr(aras.warehouse, "_exchange", lambda a, b: False)
    real, calls = os.replace, []

    def second_rename_fails(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(aras.warehouse.os, "replace", second_rename_fails)
    if exchange:  # one atomic swap: nothing to fail between
        write_partition(tmp_path, "sets", "001", pd.DataFrame({"set_id": [8]}))
        assert read_table(tmp_path, "sets")["set_id"].tolist() == [8]
    else:
        with pytest.raises(OSError, match="No space"):
            write_partition(tmp_path, "sets", "001", pd.DataFrame({"set_id": [8]}))
        assert read_table(tmp_path, "sets")["set_id"].tolist() == [7]
    assert sorted(os.listdir(tmp_path / "sets")) == ["survey=001"]
