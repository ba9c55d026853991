"""The training assets materialise: a training set, then a model published in the store."""

from __future__ import annotations

from dagster import materialize

from aras.lasout import write_las
from aras.pointnet.dataset import training_spec
from aras.pointnet.model import load_bundle
from aras.synthetic.slope import generate_slope
from assets.survey.training import pointnet_finetuned, pointnet_model, training_set
from resources.model import ComputeDevice, ModelStore

from .conftest import SMALL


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

    labelled = tmp_path / "mine.laz"  # a user's labelled cloud, ARAS class codes
    scene = generate_slope(training_spec(31, **SMALL))
    write_las(labelled, scene.xyz, classification=scene.cls.astype("uint8"))
    tuned = materialize([pointnet_finetuned], resources={
        "model_store": store, "compute_device": ComputeDevice()}, run_config={"ops": {
            "pointnet_finetuned": {"config": {"cloud": str(labelled), "epochs": 1,
                                              "mix_scenes": 1}}}})
    assert tuned.success
    out = tuned.output_for_node("pointnet_finetuned")
    assert out["name"] == "pointnet-slim-ft-v1"
    assert load_bundle(out["path"]).metrics["finetune_cloud"] == str(labelled)
