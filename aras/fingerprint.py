"""A short hash of a weights file: what tells two models of one name apart in a survey's
record (Parquet metadata, Dagster run tags and materialisations)."""

from __future__ import annotations

import hashlib
from pathlib import Path

SHA_CHARS = 12  # of the hex digest: a short hash that tells weights apart, read by a person
_SHA_CACHE: dict[tuple[str, int, int], str] = {}


def weights_sha256(path: str | Path) -> str:
    """A short sha256 of a weights file (SHA_CHARS hex digits), kept per (path, size, mtime):
    a schedule tick or a sensor request reads each file once per process."""
    p = Path(path).resolve()
    st = p.stat()
    key = (str(p), st.st_size, st.st_mtime_ns)
    if key not in _SHA_CACHE:
        with p.open("rb") as f:
            _SHA_CACHE[key] = hashlib.file_digest(f, "sha256").hexdigest()[:SHA_CHARS]
    return _SHA_CACHE[key]
