"""Tables with their documented column types, rows or none.

A table built from an empty list of rows has untyped (object) columns, which Parquet stores as
type null; a warehouse read across surveys then cannot merge a survey with fewer than three
sets (no block) with one that has a block.
"""

from __future__ import annotations

import numpy as np
import pandas as pd


def figure(value: float, spec: str, missing: str = "") -> str:
    """A number as `spec` formats it, or `missing` where there is none (a set of one plane
    has no Fisher K): "inf" or "nan" in a table reads as text."""
    return format(value, spec) if np.isfinite(value) else missing


def typed_frame(rows: list[dict], columns: list[str], types: dict[str, str]) -> pd.DataFrame:
    """`rows` as a table of `columns`; each column of the type `types` names, float64 if not
    named."""
    return pd.DataFrame(rows, columns=columns).astype(
        {c: types.get(c, "float64") for c in columns})
