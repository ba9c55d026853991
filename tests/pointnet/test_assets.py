"""The training assets materialise: a training set, then a model published in the store."""

from __future__ import annotations

from dagster import materialize

from aras.pointnet.model import load_bundle
from assets.survey.training import pointnet_model, training_set
from resources.model import ComputeDevice, ModelStore


def test_training_assets_publish_a_versioned_model(tmp_path):
    store = ModelStore(root=str(tmp_path / "models"))
    run_config = {"ops": {
        "training_set": {"config": {"n_scenes": 1, "val_scenes": 0, "scene_width_m": 8.0}},
        "pointnet_model": {"config": {"epochs": 1}},
    }}
    result = materialize([training_set, pointnet_model], run_config=run_config,
                         resources={"model_store": store, "compute_device": ComputeDevice()})
    assert result.success
    out = result.output_for_node("pointnet_model")
    assert out["name"] == "pointnet-slim-v1"
    assert load_bundle(out["path"]).name == "pointnet-slim-v1"
    meta = result.asset_materializations_for_node("pointnet_model")[0].metadata
    assert "data:image/png;base64," in meta["training_curve"].value
    assert (tmp_path / "models" / "pointnet-slim-v1.json").exists()
