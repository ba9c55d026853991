"""The Parquet warehouse: one folder per table, one hive partition `survey=<id>` per survey.

A partition is replaced whole: written into a temporary folder, then swapped in by rename,
so a reader (pandas, DuckDB, Spark) sees the old partition or the new one, never half of one.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import uuid
from pathlib import Path

import pandas as pd

from aras.atomic import DIR_MODE
from aras.outputs import write_parquet

PARTITION_KEY = "survey"


def partition_dir(root: str | Path, table: str, survey: str) -> Path:
    return Path(root) / table / f"{PARTITION_KEY}={survey}"


def write_partition(root: str | Path, table: str, survey: str, df: pd.DataFrame,
                    metadata: dict[str, str] | None = None) -> Path:
    """Replace the partition of `survey` in `table` atomically; returns its folder."""
    target = partition_dir(root, table, survey)
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    os.chmod(staging, DIR_MODE)  # it becomes the partition folder
    try:
        write_parquet(df, staging / "part-0.parquet", metadata)
        if target.exists():
            old = target.with_name(f".{target.name}.old-{uuid.uuid4().hex[:8]}")
            os.replace(target, old)
            os.replace(staging, target)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(staging, target)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return target


def read_table(root: str | Path, table: str, survey: str | None = None) -> pd.DataFrame:
    """A table across surveys (with a `survey` column), or one survey's partition."""
    import pyarrow.dataset as ds

    path = Path(root) / table if survey is None else partition_dir(root, table, survey)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such table or partition in the warehouse")
    dataset = ds.dataset(path, format="parquet", partitioning="hive" if survey is None else None,
                         exclude_invalid_files=True)
    df = dataset.to_table().to_pandas()
    if survey is None and PARTITION_KEY in df.columns:
        df[PARTITION_KEY] = df[PARTITION_KEY].astype(str)
    return df
