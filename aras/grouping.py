"""Grouping indices by label (one sort instead of one mask per label) and by links."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def members_of(labels: NDArray, n: int) -> list[NDArray[np.int64]]:
    """Indices of the items of each label 0..n-1 (other labels, such as -1, are left out)."""
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(n + 1))
    return [order[bounds[k]:bounds[k + 1]] for k in range(n)]


def pair_components(pairs: NDArray, n: int) -> NDArray[np.int64]:
    """Component label of each of `n` items linked by index `pairs` (k, 2), as from
    `cKDTree.query_pairs(..., output_type="ndarray")`."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    graph = coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])),
                       shape=(n, n))
    return connected_components(graph, directed=False)[1].astype(np.int64)


def join_within_sets(pairs: NDArray, set_ids: NDArray) -> NDArray[np.int64]:
    """Components of items linked by `pairs`, taken in the order given, in which no component
    holds two sets: a link that would join two different sets (ids >= 0), directly or
    through items in no set (-1), is left out."""
    parent = np.arange(len(set_ids))
    component_set = np.asarray(set_ids, dtype=np.int64).copy()

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, j in np.asarray(pairs, dtype=np.int64).reshape(-1, 2):
        a, b = root(int(i)), root(int(j))
        if a == b or (component_set[a] >= 0 and component_set[b] >= 0
                      and component_set[a] != component_set[b]):
            continue
        parent[b] = a
        component_set[a] = max(component_set[a], component_set[b])
    return np.unique([root(i) for i in range(len(set_ids))], return_inverse=True)[1].astype(np.int64)
