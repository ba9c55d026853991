"""Grouping indices by label: one sort instead of one mask per label."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def members_of(labels: NDArray, n: int) -> list[NDArray[np.int64]]:
    """Indices of the items of each label 0..n-1 (other labels, such as -1, are left out)."""
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(n + 1))
    return [order[bounds[k]:bounds[k + 1]] for k in range(n)]
