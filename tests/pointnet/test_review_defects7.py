"""A review's PointNet defects: a LAS classification read as ARAS's classes only from a cloud
ARAS wrote, codes a class map leaves out warned of, weights `aras train` writes into the store
its latest, --scenes with a fine-tune refused, the device resource reaching labelling and
training, weights that failed later refused at load, a thread count torch cannot take, and
metrics JSON that strict parsers read."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import torch

from aras.cli import main
from aras.errors import InputError, ParameterError
from aras.io import read_cloud
from aras.lasout import write_las
from aras.outputs import write_labelled_cloud
from aras.pointnet.dataset import (
    FEATURE_INPUTS,
    TrainingSet,
    parse_class_map,
    tile_geometry,
    training_spec,
    user_cloud,
)
from aras.pointnet.model import ModelBundle, PointNetConfig, PointNetSeg, load_bundle, save_bundle
from aras.synthetic.io import write_scene
from aras.synthetic.slope import generate_slope
from resources.model import ComputeDevice, ModelStore

from .conftest import SMALL

QUICK = ["--val-scenes", "0", "--epochs", "1", "--batch-size", "4", "--threads", "1"]


@pytest.fixture(scope="module")
def scene():
    return generate_slope(training_spec(31, **SMALL))


@pytest.fixture(scope="module")
def clouds(scene, tmp_path_factory):
    """The scene in ASPRS codes 1-3 only (1 unclassified: rock and debris; 2 ground: the
    floor; 3 low vegetation), as `aras synth` writes it, and as `aras extract`'s labelled.laz
    written on the ASPRS file's records."""
    folder = tmp_path_factory.mktemp("defects7")
    asprs = write_las(folder / "asprs.las", scene.xyz,
                      classification=np.select([scene.cls == 4, scene.cls == 2], [2, 3], 1))
    synth = write_scene(scene, folder / "synth")["cloud"]
    labelled = write_labelled_cloud(folder / "labelled.laz", read_cloud(asprs), scene.cls,
                                    scene.joint_id, scene.set_id)
    return asprs, synth, labelled


def _untrained(path, metrics: dict | None = None) -> ModelBundle:
    model = PointNetSeg(PointNetConfig.variant("slim", 3 + len(FEATURE_INPUTS)))
    bundle = ModelBundle(model, path.stem, tile_geometry(0.08), metrics or {})
    save_bundle(bundle, path)
    return bundle


def _strict_json(path) -> dict:
    def refuse(constant: str):
        raise ValueError(f"{path.name}: {constant} is not JSON")

    return json.loads(path.read_text(encoding="utf-8"), parse_constant=refuse)


# 1. a LAS classification is ARAS's only where ARAS wrote the cloud, or the user says so


def test_an_asprs_cloud_of_codes_within_0_to_4_needs_a_class_map(clouds):
    """Codes 1 unclassified, 2 ground, 3 vegetation trained as joint, vegetation and debris."""
    asprs, *_ = clouds
    with pytest.raises(InputError, match=r"asprs.las: its 'classification' \(codes \[1, 2, 3\]\) "
                                         r"is not known to hold ARAS's classes.*ASPRS.*"
                                         r"--class-map aras to declare"):
        user_cloud(asprs)
    declared = user_cloud(asprs, class_map=parse_class_map("aras"))  # the user says they are
    assert set(np.unique(declared.labels)) == {1, 2, 3}


def test_clouds_aras_wrote_are_read_as_its_classes_without_a_map(clouds, scene):
    asprs, synth, labelled = clouds
    ours = user_cloud(synth)
    assert set(np.unique(ours.labels)) == {0, 1, 2, 3, 4}
    np.testing.assert_array_equal(ours.labels, user_cloud(labelled).labels)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # ARAS's codes, all present: nothing to warn of
        same = user_cloud(synth, class_map=parse_class_map("aras"))
    np.testing.assert_array_equal(same.labels, ours.labels)
    # labelled.laz keeps the ASPRS input's own classification aside: not ARAS's classes
    with pytest.raises(InputError, match="its 'input_classification'.*set aside"):
        user_cloud(labelled, "input_classification")


def test_aras_train_refuses_an_asprs_cloud_without_a_map(clouds, tmp_path, capsys):
    asprs, *_ = clouds
    out = tmp_path / "m.pt"
    rc = main(["train", "--scenes", "0", "--labelled", str(asprs), "--out", str(out), *QUICK])
    err = capsys.readouterr().err
    assert rc == 2 and "asprs.las: its 'classification'" in err and "--class-map aras" in err
    assert not out.exists() and not out.with_suffix(".json").exists()


# 4. codes the cloud holds that the map does not name are ignored, and said


def test_codes_a_class_map_does_not_name_are_warned_of_with_their_points(clouds):
    asprs, *_ = clouds
    n_veg = int((read_cloud(asprs).classification == 3).sum())
    with pytest.warns(UserWarning, match=rf"asprs.las: its 'classification' holds codes the "
                                         rf"class map does not name, so their points are "
                                         rf"ignored: code 3 \({n_veg} points\)"):
        cloud = user_cloud(asprs, "classification", parse_class_map('{"1": 1, "2": 4}'))
    assert set(np.unique(cloud.labels)) == {-1, 1, 4}


def test_help_says_unnamed_codes_are_ignored_and_scenes_is_not_for_a_finetune(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "codes the map does not name are ignored, with a warning" in text
    assert "not with --finetune, which mixes in --mix-scenes" in text
    assert "'aras' (the codes are ARAS's own)" in text


# 2 and 8. `aras train` into the store: its latest; the metrics JSON is strict JSON


def test_weights_aras_train_writes_into_the_store_are_its_latest(clouds, tmp_path):
    """`aras train` wrote no published_ns, so the v2 its own refusal message advised ranked
    below v1 and 'latest' stayed v1."""
    _, synth, _ = clouds
    store = ModelStore(root=str(tmp_path / "store"))
    _, v1 = store.publish(_untrained(tmp_path / "base.pt"))
    assert v1.name == "pointnet-slim-v1.pt"
    v2 = tmp_path / "store" / "pointnet-slim-v2.pt"
    assert main(["train", "--scenes", "0", "--labelled", str(synth), "--out", str(v2),
                 *QUICK]) == 0
    assert store.weights("latest") == v2 and store.next_name() == "pointnet-slim-v3"
    record = _strict_json(v2.with_suffix(".json"))
    assert record["name"] == "pointnet-slim-v2" and "train_time_s" in record


def test_metrics_json_holds_null_not_nan(tmp_path):
    """A metric that could not be measured was written as a bare NaN, which strict JSON
    parsers refuse."""
    store = ModelStore(root=str(tmp_path))
    metrics = {"val": {"accuracy": float("nan"), "joint_iou": 0.5},
               "history": [{"loss": float("inf")}]}
    _, path = store.publish(_untrained(tmp_path / "m.pt", metrics))
    record = _strict_json(path.with_suffix(".json"))
    assert record["val"] == {"accuracy": None, "joint_iou": 0.5}
    assert record["history"] == [{"loss": None}]
    assert store.weights("latest") == path


# 3. --scenes with --finetune is refused, as the reverse case is


def test_scenes_with_a_finetune_is_refused_not_ignored(clouds, tmp_path, capsys):
    _, synth, _ = clouds
    out = tmp_path / "ft.pt"
    rc = main(["train", "--finetune", str(synth), "--scenes", "3", "--out", str(out), *QUICK])
    err = capsys.readouterr().err
    assert rc == 2 and "--scenes is for training from scratch" in err
    assert "give --mix-scenes 3 instead" in err
    assert not out.exists()


# 5. the device resource reaches the labeller and the training


def test_the_device_resource_reaches_labelling_and_training(monkeypatch, tmp_path):
    """Every test forced the CPU, so a resource that ignored its `device`, or a point_labels
    that labelled on the CPU whatever it said, passed."""
    from dagster import DagsterInstance, asset, materialize

    import aras.labelling
    import aras.pointnet.train
    import assets.survey.training as training
    from aras.pointnet import device as dev
    from assets.survey.common import survey_partitions
    from assets.survey.labels import point_labels
    from resources.settings import ExtractionSettings

    monkeypatch.setattr(dev, "cuda_usable", lambda: True)  # a GPU that runs a kernel
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    resource = ComputeDevice(device="cuda", threads=1)
    resource.setup_for_execution(None)
    assert resource.torch_device() == torch.device("cuda")

    reached: dict[str, str] = {}

    def labeller_spy(name=None, weights=None, device="cpu"):  # noqa: ANN001, ANN202
        reached["labelling"] = str(device)
        raise RuntimeError("spy: no labelling here")

    def training_spy(ts, cfg, device, log=None):  # noqa: ANN001, ANN202
        reached["training"] = str(device)
        raise RuntimeError("spy: no training here")

    monkeypatch.setattr(aras.labelling, "make_labeller", labeller_spy)
    monkeypatch.setattr(aras.pointnet.train, "train_model", training_spy)  # the asset imports it

    @asset(name="analysis_voxels", partitions_def=survey_partitions)
    def voxels() -> dict:
        return {}

    @asset(name="training_set")
    def no_scenes() -> TrainingSet:
        return TrainingSet([], [])

    instance = DagsterInstance.ephemeral()
    instance.add_dynamic_partitions("survey", ["s1"])
    resources = {"compute_device": ComputeDevice(device="cuda", threads=1),
                 "model_store": ModelStore(root=str(tmp_path)),
                 "extraction": ExtractionSettings()}
    materialize([voxels, point_labels], partition_key="s1", instance=instance,
                resources=resources, raise_on_error=False)
    materialize([no_scenes, training.pointnet_model], instance=instance, resources=resources,
                raise_on_error=False)
    assert reached == {"labelling": "cuda", "training": "cuda"}


# 6. weights that loaded and failed later are refused at load, naming the file


def _negative_running_var(payload: dict) -> None:
    key = next(k for k in payload["state_dict"] if k.endswith("running_var"))
    payload["state_dict"][key] = -payload["state_dict"][key]


@pytest.mark.parametrize(("mutate", "said"), [
    (lambda p: p["inputs"].update(core_m=0.5, halo_m=0.5),
     "tile geometry: tile size 0.5 m must exceed twice the halo 0.5 m"),
    (lambda p: p["inputs"].update(features=5), "its input features are int 5, not a list"),
    (_negative_running_var, "1 BatchNorm running variance"),
])
def test_weights_that_failed_later_are_refused_at_load_naming_the_file(tmp_path, mutate, said):
    """A tile no wider than twice its halo was a ValueError at the first cloud, a number as
    the features a TypeError traceback, and a negative running variance NaN probabilities in
    an error naming no file."""
    good = tmp_path / "good.pt"
    _untrained(good)
    payload = torch.load(good, weights_only=True)
    payload["inputs"], payload["state_dict"] = dict(payload["inputs"]), dict(payload["state_dict"])
    mutate(payload)
    bad = tmp_path / "bad.pt"
    torch.save(payload, bad)
    with pytest.raises(InputError, match=rf"bad.pt: (incompatible|corrupt) weights: .*{said}"):
        load_bundle(bad)


# 7. a thread count torch cannot take is a config error naming it


@pytest.mark.parametrize("threads", [0, -2])
def test_a_thread_count_torch_cannot_take_is_refused_naming_the_setting(threads):
    with pytest.raises(ParameterError, match=rf"compute_device resource's threads must be in "
                                             rf"\[1, 1024\], not {threads}"):
        ComputeDevice(threads=threads).setup_for_execution(None)
