"""Which weights labelled a survey, read back from its tables: a model's name alone does not
say it (a fresh model store's first model is `pointnet-slim-v1`, as the shipped one is)."""

from __future__ import annotations

import pyarrow.parquet as pq

from aras.cli import main
from aras.fingerprint import weights_sha256
from aras.pointnet.labeller import SHIPPED_WEIGHTS


def test_every_table_records_the_weights_that_labelled_it(tmp_path, small_scene_dir, capsys):
    out = tmp_path / "out"
    assert main(["extract", str(small_scene_dir / "cloud.laz"), "--out", str(out), "--quiet",
                 "--no-labelled-cloud"]) == 0
    sha = weights_sha256(SHIPPED_WEIGHTS)
    assert f"weights sha256 {sha}" in capsys.readouterr().out
    for table in ("sets", "joints", "spacing"):
        meta = pq.read_schema(out / f"{table}.parquet").metadata
        assert meta[b"aras.labeller"] == b"pointnet-slim-v1"
        assert meta[b"aras.labeller_sha256"] == sha.encode()


def test_the_geometric_labeller_records_no_weights(tmp_path, small_scene_dir):
    out = tmp_path / "out"
    assert main(["extract", str(small_scene_dir / "cloud.laz"), "--out", str(out), "--quiet",
                 "--no-labelled-cloud", "--labeller", "geometric"]) == 0
    meta = pq.read_schema(out / "sets.parquet").metadata
    assert meta[b"aras.labeller"].startswith(b"geometric")
    assert b"aras.labeller_sha256" not in meta


def test_aras_characterise_records_the_labeller_in_every_table(tmp_path, small_scene_dir):
    out = tmp_path / "char"
    assert main(["characterise", str(small_scene_dir / "cloud.laz"), "--out", str(out),
                 "--quiet", "--no-report"]) == 0
    sha = weights_sha256(SHIPPED_WEIGHTS).encode()
    tables = sorted(out.glob("*.parquet"))
    assert len(tables) >= 8
    for path in tables:
        meta = pq.read_schema(path).metadata
        assert meta[b"aras.labeller"] == b"pointnet-slim-v1" and meta[b"aras.labeller_sha256"] == sha
