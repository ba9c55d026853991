"""The training assets materialise: a training set, then a model published in the store."""

from __future__ import annotations

import json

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

    trained = load_bundle(out["path"])
    assert trained.metrics["config"]["width"] == "slim" and "name" not in trained.metrics["config"]
    # the newest model of any family is what a fine-tune starts from by default (it took the
    # newest pointnet-slim only, and failed on a store of wide or site models)
    store.publish(trained, "pointnet-site")
    labelled = tmp_path / "mine.laz"  # a user's labelled cloud, ARAS class codes
    scene = generate_slope(training_spec(31, **SMALL))
    write_las(labelled, scene.xyz, classification=scene.cls.astype("uint8"))
    tuned = materialize([pointnet_finetuned], resources={
        "model_store": store, "compute_device": ComputeDevice()}, run_config={"ops": {
            "pointnet_finetuned": {"config": {"cloud": str(labelled), "class_map": "aras",
                                              "epochs": 1, "mix_scenes": 1}}}})
    assert tuned.success
    out = tuned.output_for_node("pointnet_finetuned")
    assert out["from"] == "pointnet-site-v1" and out["name"] == "pointnet-site-ft-v1"
    assert load_bundle(out["path"]).metrics["finetune_cloud"] == str(labelled)


def _publish_many(root: str, tag: str, n: int, start_at: float) -> list[str]:
    import time

    from aras.pointnet.dataset import tile_geometry
    from aras.pointnet.model import ModelBundle, PointNetConfig, PointNetSeg

    store = ModelStore(root=root)
    model = PointNetSeg(PointNetConfig.variant("slim", 13))
    time.sleep(max(0.0, start_at - time.time()))  # both runs publish at the same moment
    return [store.publish(ModelBundle(model, "x", tile_geometry(0.08),
                                             {"tag": f"{tag}{k}"}))[0]
            for k in range(n)]


def test_two_runs_publishing_at_once_keep_every_model(tmp_path):
    """Two runs publishing into one store took the same next version and replaced each
    other's weights, and a version's metrics JSON could belong to other weights."""
    import time
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    root = str(tmp_path / "models")
    with ProcessPoolExecutor(max_workers=2, mp_context=get_context("spawn")) as pool:
        start_at = time.time() + 8.0  # after both workers have imported torch
        runs = [pool.submit(_publish_many, root, tag, 15, start_at) for tag in "AB"]
        names = [name for r in runs for name in r.result()]
    assert sorted(names) == sorted(f"pointnet-slim-v{k}" for k in range(1, 31))
    for name in names:
        saved = load_bundle(tmp_path / "models" / f"{name}.pt")
        beside = json.loads((tmp_path / "models" / f"{name}.json").read_text())
        assert saved.name == name and saved.metrics["tag"] == beside["tag"]
