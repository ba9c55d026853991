"""The PointNet labeller in the labelling slot, and the default choice between labellers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from numpy.typing import NDArray

from aras.errors import InputError
from aras.features import Features
from aras.labelling import GeometricLabeller, LabelResult
from aras.pointnet.dataset import feature_block
from aras.pointnet.device import resolve_device
from aras.pointnet.infer import predict_probabilities
from aras.pointnet.model import ModelBundle, load_bundle

MODELS_DIR = Path(__file__).resolve().parents[2] / "data" / "models"
SHIPPED_WEIGHTS = MODELS_DIR / "pointnet-slim-v1.pt"


class PointNetLabeller:
    """Labels analysis voxels with a trained network; its name records the model version."""

    def __init__(self, bundle: ModelBundle, device: torch.device | str = "cpu", votes: int = 1,
                 threads: int | None = None):
        self.bundle = bundle
        self.device = torch.device(device)
        self.votes = votes
        self.threads = threads
        self.name = bundle.name
        bundle.model.to(self.device).eval()

    @classmethod
    def from_file(cls, path: str | Path, device: str = "cpu", **kw) -> PointNetLabeller:
        dev = resolve_device(device)
        return cls(load_bundle(path, dev), dev, **kw)

    def probabilities(self, xyz: NDArray[np.float64], features: Features) -> NDArray[np.float32]:
        if self.threads:
            torch.set_num_threads(self.threads)
        feats = feature_block(features, float(self.bundle.inputs["voxel_m"]))
        return predict_probabilities(self.bundle.model, xyz, feats, self.bundle.inputs,
                                     self.device, self.votes)

    def __call__(self, xyz: NDArray[np.float64], features: Features) -> LabelResult:
        cls = self.probabilities(xyz, features).argmax(axis=1).astype(np.int32)
        return LabelResult(cls, self.name)


def shipped_weights() -> Path | None:
    return SHIPPED_WEIGHTS if SHIPPED_WEIGHTS.exists() else None


def default_labeller(weights: Path | None, required: bool, device: str = "cpu"):
    """PointNet with the given or shipped weights; geometric when optional and none shipped.

    Given weights that cannot be used are always an error (naming the file): silently falling
    back would label a survey with a model the user did not choose.
    """
    if weights is not None:
        return PointNetLabeller.from_file(weights, device)
    shipped = shipped_weights()
    if shipped is None:
        if required:
            raise InputError(SHIPPED_WEIGHTS, "the shipped PointNet weights are missing; name "
                                              "others (--weights, or the extraction resource's "
                                              "model in Dagster) or train them with `aras train`")
        return GeometricLabeller()
    return PointNetLabeller.from_file(shipped, device)
