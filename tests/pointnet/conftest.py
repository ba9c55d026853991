"""Tiny PointNet fixtures: small generated scenes and a model trained briefly on them."""

from __future__ import annotations

import pytest
import torch

from aras.pointnet.dataset import TrainingSet, build_training_set
from aras.pointnet.train import TrainConfig, train_model

SMALL = {"width_m": 8.0, "n_benches": 1, "density_pts_m2": 300.0}


@pytest.fixture(scope="session")
def tiny_set():
    torch.set_num_threads(2)
    return build_training_set([1, 2], [900_001], scene_overrides=SMALL)


@pytest.fixture(scope="session")
def tiny_trained(tiny_set):
    """Two short epochs without per-epoch validation: enough to check mechanics, not quality."""
    no_val = TrainingSet(tiny_set.train, [], tiny_set.meta)
    return train_model(no_val, TrainConfig(epochs=2, batch_size=4, lr=3e-3, seed=0))
