"""Vegetation by colour: bushes are vegetation, their pale branches too; a green speck on rock
is not a bush, at any voxel size."""

import numpy as np
import pytest

from aras.features import Features
from aras.labelling import green_vegetation

GREY, GREEN, PALE = (0.47, 0.45, 0.42), (0.24, 0.43, 0.18), (0.37, 0.39, 0.29)


def _features(rgb: np.ndarray) -> Features:
    n = len(rgb)
    z = np.zeros(n)
    return Features(np.tile([0.0, 0.0, 1.0], (n, 1)), z, z, z, z, z, z, rgb=np.asarray(rgb))


def _grid(spacing: float, side: int = 20) -> np.ndarray:
    i, j = np.meshgrid(np.arange(side), np.arange(side))
    return np.column_stack([i.ravel(), j.ravel(), np.zeros(side * side)]) * spacing


@pytest.mark.parametrize("voxel_m", [0.08, 0.3])
def test_a_green_speck_on_rock_is_vegetation_but_no_bush(voxel_m):
    xyz = _grid(voxel_m)
    rgb = np.tile(GREY, (len(xyz), 1))
    rgb[210] = GREEN
    green = green_vegetation(_features(rgb), xyz, voxel_m)
    assert green.vegetation[210] and green.vegetation.sum() == 1
    assert not green.in_bush.any()  # a plane may still claim it (lichen, colour noise)


@pytest.mark.parametrize("voxel_m", [0.08, 0.3])
def test_pale_voxels_inside_a_bush_are_vegetation(voxel_m):
    xyz = _grid(voxel_m)
    rgb = np.tile(GREY, (len(xyz), 1))
    bush = np.linalg.norm(xyz[:, :2] - xyz[210, :2], axis=1) < 4.5 * voxel_m
    rgb[bush] = GREEN
    rgb[210] = PALE  # excess green 0.10: under the 0.15 of green
    green = green_vegetation(_features(rgb), xyz, voxel_m)
    assert green.vegetation[bush].all() and green.in_bush[210]
    assert not green.vegetation[~bush].any()


def test_no_colour_no_rule():
    f = _features(np.zeros((4, 3)))
    f.rgb = None
    assert green_vegetation(f, _grid(0.08, 2), 0.08) is None
