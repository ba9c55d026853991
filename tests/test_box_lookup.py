"""The plane stage's box lookup finds exactly the points a full scan finds, on a face that
runs east-west or north-south (it sorts along the longest extent)."""

from __future__ import annotations

import numpy as np
import pytest

from aras.pipeline import BoxLookup


@pytest.mark.parametrize(("stretch", "longest"), [((200.0, 5.0, 20.0), 0), ((5.0, 200.0, 20.0), 1),
                                                 ((3.0, 4.0, 90.0), 2)])
def test_box_lookup_matches_a_full_scan(stretch, longest):
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 1, (20000, 3)) * stretch
    pts[:50] = pts[50]  # ties along the sorted axis
    lookup = BoxLookup(pts)
    assert lookup.axis == longest  # a north-south face is cut along y, as an east-west one along x
    for _ in range(50):
        lo = rng.uniform(0, 1, 3) * stretch
        hi = lo + rng.uniform(0, 0.3, 3) * stretch
        brute = np.flatnonzero(np.all((pts >= lo) & (pts <= hi), axis=1))
        assert np.array_equal(lookup(lo, hi), brute)
    edge = pts[50]  # a box whose faces pass through points keeps them (<=, not <)
    assert 50 in lookup(edge, edge) and len(lookup(edge, edge)) == 51
    assert len(BoxLookup(np.zeros((0, 3)))(np.zeros(3), np.ones(3))) == 0
