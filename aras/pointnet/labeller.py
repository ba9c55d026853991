"""The PointNet labeller in the labelling slot, and the default choice between labellers."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import torch
from numpy.typing import NDArray

from aras.errors import InputError
from aras.features import Features
from aras.fingerprint import weights_sha256
from aras.labelling import GeometricLabeller, LabelResult
from aras.pointnet.dataset import feature_block
from aras.pointnet.device import resolve_device
from aras.pointnet.infer import predict_probabilities
from aras.pointnet.model import ModelBundle, load_bundle

MODELS_DIR = Path(__file__).resolve().parents[2] / "data" / "models"
SHIPPED_WEIGHTS = MODELS_DIR / "pointnet-slim-v1.pt"


# Warn beyond this ratio either way between the analysis voxel and the model's `voxel_m`: a
# sparse cloud's automatic coarsening (1.5 x its point spacing: 0.08 -> 0.107 to 0.149 m at 100
# to 50 points/m^2, 1.3 to 1.9 x) stays inside it, while the shipped model's joint IoU had
# fallen from 0.61 to 0.35 at 0.2 m (2.5 x) and to 0.06 at 0.3 m (3.75 x), without a word.
VOXEL_RATIO_WARN = 2.0


class PointNetLabeller:
    """Labels analysis voxels with a trained network; its name records the model version."""

    def __init__(self, bundle: ModelBundle, device: torch.device | str = "cpu", votes: int = 1,
                 threads: int | None = None, name: str | None = None,
                 sha256: str | None = None):
        self.bundle = bundle
        self.sha256 = sha256  # of the weights file (`from_file`); None for weights in memory
        # resolved as `aras extract --device` is: "cuda" on a machine without one labels on
        # the CPU with a warning (it was an AssertionError from torch), and a malformed
        # device ("cuda:x", "gpu") is a ValueError naming it
        self.device = resolve_device(device)
        self.votes = votes
        self.threads = threads
        self.name = name or bundle.name
        bundle.model.to(self.device).eval()

    @classmethod
    def from_file(cls, path: str | Path, device: str = "cpu", **kw) -> PointNetLabeller:
        """The labeller of a weights file, named by the file's name (its stem), which is what
        the model store, the extraction resource's `model` and the schedule know it by: the
        name inside the weights (what training called them) was recorded before, so a file
        copied in as pointnet-slim-v3.pt labelled surveys as the pointnet-slim-v2 it had been
        trained as, and the schedule took them for labelled with v2. Where the two differ it
        is said."""
        dev = resolve_device(device)
        bundle = load_bundle(path, dev)
        stem = Path(path).stem
        if bundle.name != stem:
            warnings.warn(f"{path}: the weights call themselves '{bundle.name}', but the file "
                          f"is named '{stem}': surveys labelled with it record '{stem}'",
                          stacklevel=2)
        return cls(bundle, dev, name=stem, sha256=weights_sha256(path), **kw)

    def voxel_mismatch(self, voxel_m: float) -> str | None:
        """A note when the analysis voxel `voxel_m` differs from the model's training voxel
        by more than VOXEL_RATIO_WARN (2 x) either way; None when it fits. Why 2 x: the
        automatic coarsening of an ordinary sparse cloud (0.08 -> 0.107 to 0.149 m, 1.3 to
        1.9 x) must not warn on every survey, while 0.2 m (2.5 x; joint IoU 0.61 -> 0.35) and
        0.3 m (3.75 x; 0.06) must; and a voxel under half the model's gives neighbourhoods and
        roughness (in voxels) it never saw. `aras.labelling.label_voxels` asks it."""
        trained = float(self.bundle.inputs["voxel_m"])
        ratio = voxel_m / trained
        if 1 / VOXEL_RATIO_WARN <= ratio <= VOXEL_RATIO_WARN:
            return None
        return (f"PointNet model '{self.name}' was trained on {trained:g} m voxels, but these "
                f"analysis voxels are about {voxel_m:.2g} m ({ratio:.2g} x, beyond "
                f"1/{VOXEL_RATIO_WARN:g} to {VOXEL_RATIO_WARN:g} x): its labels are unreliable "
                "there (at 3.75 x the shipped model labelled almost no joint); use an analysis "
                f"voxel near {trained:g} m, weights trained at about this one, or the geometric "
                "labeller")

    def probabilities(self, xyz: NDArray[np.float64], features: Features) -> NDArray[np.float32]:
        if self.threads:
            torch.set_num_threads(self.threads)
        feats = feature_block(features, float(self.bundle.inputs["voxel_m"]))
        return predict_probabilities(self.bundle.model, xyz, feats, self.bundle.inputs,
                                     self.device, self.votes)

    def __call__(self, xyz: NDArray[np.float64], features: Features) -> LabelResult:
        cls = self.probabilities(xyz, features).argmax(axis=1).astype(np.int32)
        return LabelResult(cls, self.name, labeller_sha256=self.sha256)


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
