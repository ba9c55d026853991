"""The Parquet warehouse: one folder per table, one hive partition `survey=<id>` per survey.

A partition is replaced whole: written into a temporary folder, then swapped in by rename,
so a reader (pandas, DuckDB, Spark) sees the old partition or the new one, never half of one.
"""

from __future__ import annotations

import glob
import os
import shutil
import tempfile
import uuid
from collections.abc import Iterable
from pathlib import Path

import pandas as pd

from aras.atomic import DIR_MODE, remove_stale
from aras.outputs import write_parquet

PARTITION_KEY = "survey"


def partition_dir(root: str | Path, table: str, survey: str) -> Path:
    return Path(root) / table / f"{PARTITION_KEY}={survey}"


def write_partition(root: str | Path, table: str, survey: str, df: pd.DataFrame,
                    metadata: dict[str, str] | None = None) -> Path:
    """Replace the partition of `survey` in `table` atomically; returns its folder."""
    target = partition_dir(root, table, survey)
    target.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_staging(target)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    os.chmod(staging, DIR_MODE)  # it becomes the partition folder
    try:
        write_parquet(df, staging / "part-0.parquet", metadata)
        if not target.exists():
            os.replace(staging, target)
        elif not _exchange(staging, target):  # staging now holds the old partition
            old = target.with_name(f".{target.name}.old-{uuid.uuid4().hex[:8]}")
            os.replace(target, old)
            try:
                os.replace(staging, target)
            except BaseException:
                os.replace(old, target)  # the old partition back, never none
                raise
            shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return target


def _remove_stale_staging(target: Path) -> None:
    """The hidden folders a killed writer left beside this partition (staging, set aside),
    which held a survey's rows that no reader sees and no one removed."""
    remove_stale(target.parent, f".{glob.escape(target.name)}.*")


def remove_partitions(root: str | Path, survey: str,
                      tables: Iterable[str] | None = None) -> list[str]:
    """Every table's partition of one survey (or those of `tables`), each moved aside under a
    hidden name, then deleted: a reader sees a survey's partition whole or not at all.
    Returns the tables."""
    removed = []
    found = sorted(p for p in Path(root).iterdir() if p.is_dir()) if Path(root).exists() else []
    for table in found:
        if tables is not None and table.name not in tables:
            continue
        target = partition_dir(root, table.name, survey)
        if target.is_dir():
            aside = Path(tempfile.mkdtemp(prefix=f".{target.name}.gone.", dir=table))
            os.replace(target, aside / target.name)
            shutil.rmtree(aside, ignore_errors=True)
            removed.append(table.name)
    return removed


def _exchange(a: Path, b: Path) -> bool:
    """Swap two folders in one step (Linux renameat2 RENAME_EXCHANGE), so a reader never
    finds the partition missing; False where the system or file system cannot."""
    import ctypes

    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    return renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0


def read_table(root: str | Path, table: str, survey: str | None = None) -> pd.DataFrame:
    """A table across surveys (with a `survey` column), or one survey's partition."""
    import pyarrow as pa
    import pyarrow.dataset as ds

    path = Path(root) / table if survey is None else partition_dir(root, table, survey)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such table or partition in the warehouse")
    # survey ids as written: "001" stays text, not 1, and nothing is URL-decoded
    hive = ds.HivePartitioning(pa.schema([(PARTITION_KEY, pa.string())]),
                               segment_encoding="none")
    part = hive if survey is None else None
    # every partition's file, each read or refused: an unreadable one was left out without a
    # word (`exclude_invalid_files`), so a survey went missing from the table, or its sets read
    # as none and every one of them "vanished" in the site's comparison
    files = _partition_files(path)

    def dataset_of(schema: pa.Schema | None = None) -> ds.Dataset:
        return ds.dataset([str(f) for f in files], format="parquet", partitioning=part,
                          schema=schema, partition_base_dir=str(path))

    try:
        dataset = dataset_of()
        # one schema for every survey's file: a dataset takes its first file's, and a survey
        # without north carries a column (`georeferenced`) that the others do not
        schemas = [f.physical_schema for f in dataset.get_fragments()]
        if len({s.remove_metadata() for s in schemas}) > 1:
            dataset = dataset_of(pa.unify_schemas([dataset.schema, *schemas],
                                                  promote_options="permissive"))
        return dataset.to_table().to_pandas()
    except (pa.ArrowException, OSError):
        for file in files:  # which file: Arrow's message names it only sometimes
            _read_schema(file)
        raise


def partition_metadata(root: str | Path, table: str, survey: str) -> dict[str, str]:
    """The key-value metadata of one survey's partition of `table` (`aras.joint_sets_run`,
    `aras.source`, ...), read from its file's footer alone."""
    files = _partition_files(partition_dir(root, table, survey))
    if not files:
        return {}
    meta = _read_schema(files[0]).metadata or {}
    return {k.decode(): v.decode() for k, v in meta.items() if not k.startswith(b"pandas")}


def _partition_files(path: Path) -> list[Path]:
    """The Parquet files of a table or a partition, outside the hidden staging and set-aside
    folders (`.survey=...`) a writer works in."""
    return sorted(f for f in path.rglob("*.parquet")
                  if not any(part.startswith((".", "_")) for part in f.relative_to(path).parts))


def _read_schema(file: Path):  # noqa: ANN202 - a pyarrow Schema, pyarrow imported late
    """The file's schema (its footer), or an error naming the file."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from aras.errors import InputError

    try:
        return pq.read_schema(file)
    except (pa.ArrowException, OSError) as exc:
        raise InputError(file, f"is not a readable Parquet file ({str(exc).splitlines()[0]}); "
                               "re-run the job that writes this table for that survey") from exc
