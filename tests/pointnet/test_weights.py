"""Saved models reload identically; unusable weights files give an error naming the file."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from aras.errors import InputError
from aras.labelling import GeometricLabeller
from aras.pointnet import labeller as labeller_mod
from aras.pointnet.labeller import PointNetLabeller, default_labeller
from aras.pointnet.model import PointNetConfig, PointNetSeg, load_bundle, save_bundle


def test_saved_and_reloaded_model_labels_identically(tiny_trained, tiny_set, tmp_path):
    bundle, _ = tiny_trained
    path = save_bundle(bundle, tmp_path / "m.pt")
    again = load_bundle(path)
    assert again.name == bundle.name and again.inputs == bundle.inputs
    cloud = tiny_set.val[0]
    from aras.pointnet.infer import predict_classes, predict_probabilities

    a = predict_classes(bundle.model, cloud.xyz, cloud.feats, bundle.inputs)
    b = predict_classes(again.model, cloud.xyz, cloud.feats, again.inputs)
    np.testing.assert_array_equal(a, b)
    # the probabilities too: a tiny model may give one class everywhere, its scores differ
    np.testing.assert_array_equal(
        predict_probabilities(bundle.model, cloud.xyz, cloud.feats, bundle.inputs),
        predict_probabilities(again.model, cloud.xyz, cloud.feats, again.inputs))


def test_missing_weights_name_the_file(tmp_path):
    path = tmp_path / "nope.pt"
    with pytest.raises(InputError, match="nope.pt: PointNet weights file not found"):
        default_labeller(path, required=True)


def test_corrupt_weights_name_the_file(tmp_path):
    path = tmp_path / "broken.pt"
    path.write_bytes(b"\x80\x04 this is not a torch file")
    with pytest.raises(InputError, match="broken.pt: not a readable PointNet weights file"):
        PointNetLabeller.from_file(path)


def test_truncated_weights_name_the_file(tiny_trained, tmp_path):
    good = save_bundle(tiny_trained[0], tmp_path / "good.pt")
    cut = tmp_path / "cut.pt"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(InputError, match="cut.pt: not a readable"):
        load_bundle(cut)


def test_incompatible_weights_name_the_file(tmp_path):
    other = tmp_path / "other.pt"
    torch.save({"some": "checkpoint"}, other)
    with pytest.raises(InputError, match="other.pt: incompatible weights"):
        load_bundle(other)
    wrong_shape = tmp_path / "shape.pt"
    model = PointNetSeg(PointNetConfig.variant("slim", 13))
    state = model.state_dict()
    state["local.0.weight"] = torch.zeros(32, 7, 1)
    torch.save({"format": "aras-pointnet", "version": 1, "name": "x", "inputs": {},
                "config": model.config.to_dict(), "state_dict": state}, wrong_shape)
    with pytest.raises(InputError, match="shape.pt: incompatible weights"):
        load_bundle(wrong_shape)
    future = tmp_path / "future.pt"
    torch.save({"format": "aras-pointnet", "version": 99}, future)
    with pytest.raises(InputError, match="future.pt: incompatible weights: format version 99"):
        load_bundle(future)


def test_default_labeller_falls_back_only_when_pointnet_is_optional(monkeypatch, tmp_path):
    monkeypatch.setattr(labeller_mod, "SHIPPED_WEIGHTS", tmp_path / "pointnet-slim-v1.pt")
    assert isinstance(default_labeller(None, required=False), GeometricLabeller)
    with pytest.raises(InputError, match="shipped PointNet weights are missing"):
        default_labeller(None, required=True)


def test_shipped_weights_are_the_default():
    lab = default_labeller(None, required=False)
    assert isinstance(lab, PointNetLabeller)
    assert lab.name == "pointnet-slim-v1"


def test_weights_for_another_input_or_class_count_name_the_file(tmp_path):
    """A 10-input model failed deep in inference with a torch traceback; a 7-class one ran and
    wrote class codes no reader knows; missing tile geometry was a KeyError."""
    cases = {"inputs10.pt": (PointNetConfig.variant("slim", 10), {"voxel_m": 0.08, "core_m": 3.0,
                                                                  "halo_m": 1.0}),
             "classes7.pt": (PointNetConfig.variant("slim", 13, n_classes=7),
                             {"voxel_m": 0.08, "core_m": 3.0, "halo_m": 1.0}),
             "nogeometry.pt": (PointNetConfig.variant("slim", 13), {})}
    for name, (config, inputs) in cases.items():
        model = PointNetSeg(config)
        torch.save({"format": "aras-pointnet", "version": 1, "name": "x", "inputs": inputs,
                    "config": config.to_dict(), "state_dict": model.state_dict()}, tmp_path / name)
        with pytest.raises(InputError, match=f"{name}: incompatible weights"):
            load_bundle(tmp_path / name)
