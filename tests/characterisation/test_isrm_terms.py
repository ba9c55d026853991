"""The ISRM (1978) terms the summary gives: spacing, persistence (trace length) and block
size, each from the figure the report prints beside it."""

from __future__ import annotations

import numpy as np
import pytest

from aras.isrm import BLOCK_CLASSES, PERSISTENCE_CLASSES, SPACING_CLASSES, classify


@pytest.mark.parametrize(("value", "term"), [
    (0.01, "extremely close"), (0.05, "very close"), (0.1, "close"), (0.4, "moderate"),
    (1.0, "wide"), (3.0, "very wide"), (7.0, "extremely wide")])
def test_spacing_terms(value, term):
    assert classify(value, SPACING_CLASSES) == term


@pytest.mark.parametrize(("value", "term"), [
    (0.5, "very low"), (2.0, "low"), (5.0, "medium"), (15.0, "high"), (25.0, "very high")])
def test_persistence_terms_of_the_trace_length(value, term):
    assert classify(value, PERSISTENCE_CLASSES) == term


@pytest.mark.parametrize(("value", "term"), [
    (0.0001, "very small"), (0.005, "small"), (0.05, "moderate"), (1.0, "large"),
    (20.0, "very large")])
def test_block_size_terms(value, term):
    assert classify(value, BLOCK_CLASSES) == term


def test_the_summary_names_each_set_by_its_own_figures(characterised):
    """Spacing class from the set's FP spacing (every plane of the set, as the block volume
    uses), the Terzaghi spacing only where there is no FP; persistence from the median trace
    length; the block's term from the block volume the summary gives."""
    summary = characterised.char.summary
    for r in summary.sets.itertuples():
        spacing = r.spacing_fp_mean_m if np.isfinite(r.spacing_fp_mean_m) else r.spacing_terzaghi_m
        assert r.spacing_class == classify(spacing, SPACING_CLASSES)
        assert r.persistence_class == classify(r.trace_length_median_m, PERSISTENCE_CLASSES)
    sv = summary.survey.iloc[0]
    assert sv.block_size_class == classify(sv.block_volume_m3, BLOCK_CLASSES)
