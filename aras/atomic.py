"""Write to a temporary name, then rename: a failed step leaves nothing half-written."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

_UMASK = os.umask(0)
os.umask(_UMASK)
# What a plain open() or mkdir() would give: mkstemp and mkdtemp make 0600 / 0700, which
# would hide every output from the other accounts (a Dagster run launcher, a GIS, Spark).
FILE_MODE = 0o666 & ~_UMASK
DIR_MODE = 0o777 & ~_UMASK


@contextlib.contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yield a temporary sibling path; rename it onto `target` only if the block succeeds."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.chmod(tmp_path, FILE_MODE)
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


@contextlib.contextmanager
def atomic_dir(target: str | Path) -> Iterator[Path]:
    """Yield a temporary sibling folder; swap it in for `target` only if the block succeeds.

    Files already in `target` that the block does not write are kept.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    try:
        yield tmp
        target.mkdir(parents=True, exist_ok=True)
        for item in tmp.iterdir():
            os.replace(item, target / item.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def refuse_overwriting(source: str | Path | None, out_dir: str | Path, names: Iterable[str]) -> None:
    """An output written into `out_dir` must not replace the input it was made from (`aras
    extract DIR/labelled.laz --out DIR` would): raise before any work is done."""
    from aras.errors import InputError

    if source is None:
        return
    source = Path(source).resolve()
    for name in names:
        if (Path(out_dir) / name).resolve() == source:
            raise InputError(source, f"the output {name} in {out_dir} would overwrite this "
                                     "input; choose another --out folder")
