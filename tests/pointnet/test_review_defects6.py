"""A review's PointNet training and labelling defects: the class map's guard from the CLI and
the assets, a saved training set's clouds known by file, small clouds in every epoch, one-class
training, bad weights files, the model's voxel, model identity, and the labeller's device."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import torch

from aras.cli import main
from aras.errors import InputError
from aras.lasout import write_las
from aras.pointnet.dataset import (
    FEATURE_INPUTS,
    LabelledCloud,
    TrainingSet,
    load_training_set,
    parse_class_map,
    save_training_set,
    tile_geometry,
    training_spec,
    user_cloud,
)
from aras.pointnet.model import ModelBundle, PointNetConfig, PointNetSeg, load_bundle, save_bundle
from aras.synthetic.slope import generate_slope

from .conftest import SMALL

QUICK = ["--val-scenes", "0", "--epochs", "1"]
ARAS = parse_class_map("aras")  # these clouds' codes are ARAS's, though ARAS did not write them


@pytest.fixture(scope="module")
def scene():
    return generate_slope(training_spec(31, **SMALL))


def _patch(scene, half: float, at: float = 0.5) -> np.ndarray:
    """Points of a square patch of `half` metres about a point `at` of the way across x."""
    lo, hi = scene.xyz.min(axis=0), scene.xyz.max(axis=0)
    joint = scene.xyz[scene.cls == 1]
    centre = joint[np.argmin(np.abs(joint[:, 0] - (lo[0] + at * (hi[0] - lo[0]))))]
    return np.all(np.abs(scene.xyz[:, :2] - centre[:2]) < half, axis=1)


@pytest.fixture(scope="module")
def asprs_las(scene, tmp_path_factory):
    """The scene in a survey's ASPRS codes (1 unclassified, 20, 5, 6, 2), with set ids."""
    path = tmp_path_factory.mktemp("asprs") / "survey.laz"
    write_las(path, scene.xyz, classification=np.array([1, 20, 5, 6, 2])[scene.cls].astype(np.uint8),
              extra={"set_id": scene.set_id.astype(np.int16)})
    return path


def _untrained(tmp_path, name: str = "m.pt", inner: str | None = None):
    model = PointNetSeg(PointNetConfig.variant("slim", 3 + len(FEATURE_INPUTS)))
    bundle = ModelBundle(model, inner or name.removesuffix(".pt"), tile_geometry(0.08), {})
    return bundle, save_bundle(bundle, tmp_path / name)


# 1. no --class-map: codes beyond ARAS's own are refused from the CLI and the assets too


def test_parse_class_map_of_nothing_is_no_map():
    assert parse_class_map(None) is None


@pytest.mark.parametrize("how", [["--finetune"], ["--scenes", "0", "--labelled"]])
def test_the_cli_refuses_asprs_codes_without_a_class_map(asprs_las, tmp_path, capsys, how):
    """`aras train --finetune survey.laz` fine-tuned and wrote weights: parse_class_map(None)
    was an identity map, so ASPRS 'unclassified' (1) trained as joint and ground as road."""
    out = tmp_path / "x.pt"
    args = ["train", *how, str(asprs_las), "--out", str(out), *QUICK]
    if how == ["--finetune"]:
        args += ["--mix-scenes", "0"]
    rc = main(args)
    err = capsys.readouterr().err
    assert rc == 2 and "survey.laz: its 'classification' holds codes [5, 6, 20] beyond ARAS's " \
        "own classes" in err and "give --class-map" in err, err
    assert not out.exists() and not out.with_suffix(".json").exists()
    rc = main(["train", "--finetune", str(asprs_las), "--label-source", "set_id", "--out",
               str(out), "--mix-scenes", "0", *QUICK])  # set ids are no classes either
    err = capsys.readouterr().err
    assert rc == 2 and "survey.laz: its 'set_id' holds codes [-1" in err, err
    assert not out.exists()


def test_the_training_set_asset_refuses_asprs_codes_without_a_class_map(asprs_las):
    from dagster import DagsterInstance, materialize

    from assets.survey.training import _scene_config, training_set

    assert _scene_config("training_set", "", 0, 0, 0)[0] is None
    result = materialize([training_set], instance=DagsterInstance.ephemeral(),
                         raise_on_error=False, run_config={"ops": {"training_set": {"config": {
                             "n_scenes": 0, "val_scenes": 0, "class_map": "",
                             "labelled_clouds": [str(asprs_las)]}}}})
    assert not result.success
    failures = [e.step_failure_data.error.message for e in result.all_events
                if e.is_step_failure]
    assert any("survey.laz: its 'classification' holds codes [5, 6, 20]" in f for f in failures)


# 2. a saved training set knows its clouds by file and labelling, not by name


def test_a_saved_training_set_takes_another_cloud_of_the_same_name_and_a_relabelled_one(
        scene, tmp_path, capsys):
    """`--labelled small/cloud.laz sp100/cloud.laz` on a set holding small/cloud.laz logged
    "(2 labelled cloud(s) already in it)" and never used sp100/cloud.laz; a cloud relabelled
    under its name kept its old labels."""
    a, b = tmp_path / "a" / "cloud.laz", tmp_path / "b" / "cloud.laz"
    a.parent.mkdir(), b.parent.mkdir()
    for path, at in ((a, 0.3), (b, 0.7)):
        sel = _patch(scene, 2.6, at)
        write_las(path, scene.xyz[sel], classification=scene.cls[sel].astype(np.uint8))
    ts = tmp_path / "ts.npz"

    def train(k: int, *clouds) -> dict:
        rc = main(["train", "--labelled", *map(str, clouds), "--class-map", "aras",
                   "--training-set", str(ts), "--scenes", "0", *QUICK, "--out",
                   str(tmp_path / f"m{k}.pt")])
        assert rc == 0
        return json.loads((tmp_path / f"m{k}.json").read_text())["training_set"]

    train(0, a)
    used = train(1, a, b)
    assert "(1 labelled cloud(s) already in it; 1 added)" in capsys.readouterr().err
    assert used["n_train_clouds"] == 2
    assert [f["path"] for f in used["user_cloud_files"]] == [str(a.resolve()), str(b.resolve())]
    sel = _patch(scene, 2.6, 0.3)
    relabelled = np.where(scene.cls[sel] == 3, 0, scene.cls[sel]).astype(np.uint8)  # no debris
    write_las(a, scene.xyz[sel], classification=relabelled)
    used = train(2, a)
    assert "1 re-read (changed" in capsys.readouterr().err
    assert used["n_train_clouds"] == 1 and used["train_class_voxels"]["debris"] == 0
    assert used["train_class_voxels"] == TrainingSet([user_cloud(a, class_map=ARAS)], []).summary()[
        "train_class_voxels"]


def test_a_training_set_saved_before_files_were_recorded_matches_by_name_with_a_warning(
        scene, tmp_path):
    from aras.pointnet.dataset import add_user_clouds

    path = tmp_path / "cloud.laz"
    sel = _patch(scene, 2.0)
    write_las(path, scene.xyz[sel], classification=scene.cls[sel].astype(np.uint8))
    cloud = user_cloud(path, class_map=ARAS)
    saved = save_training_set(TrainingSet([cloud], [], {"user_clouds": ["cloud"]}),
                              tmp_path / "ts.npz")
    data = dict(np.load(saved))
    meta = json.loads(str(data["meta"]))
    del meta["sources"]  # as an earlier ARAS saved it: names only
    data["meta"] = np.array(json.dumps(meta))
    np.savez(tmp_path / "old.npz", **data)
    old = load_training_set(tmp_path / "old.npz")
    assert old.train[0].source is None
    with pytest.warns(UserWarning, match="old.npz: saved before ARAS recorded .* by name only"):
        assert add_user_clouds(old, [cloud], tmp_path / "old.npz") == (1, 0, 0)
    assert len(old.train) == 1
    again = load_training_set(saved)  # a set that records them: matched by content, silently
    assert again.train[0].source == cloud.source
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert add_user_clouds(again, [cloud]) == (1, 0, 0)


# 3. a small cloud that passes the tile check trains in every epoch; no sample is dropped


def _plane_patch(side_m: float = 3.6, step_m: float = 0.075, labels=None) -> LabelledCloud:
    """A flat labelled patch: one 5 m tile on the unshifted grid holds all its 2304 voxels,
    a shifted grid only in about one epoch of five."""
    g = np.arange(0.0, side_m, step_m)
    xx, yy = np.meshgrid(g, g)
    xyz = np.column_stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)]).astype(np.float32)
    feats = np.zeros((len(xyz), len(FEATURE_INPUTS)), np.float32)
    feats[:, 2] = 1.0  # upward normals
    cls = (xyz[:, 0] > side_m / 2).astype(np.int64) if labels is None else labels(xyz)
    return LabelledCloud("patch", xyz, feats, cls)


def test_a_small_cloud_that_passes_the_tile_check_trains_in_every_epoch():
    """A 3.6 m patch passed the check (unshifted grid) but gave samples in 2 epochs of 8 on
    the shifted grids; the others recorded n_batches=0 and a NaN loss, and its lone sample of
    an epoch was dropped (`if len(batch_x) > 1`)."""
    from aras.pointnet.train import TrainConfig, _epoch_samples, train_model

    patch = _plane_patch()
    rng = np.random.default_rng(0)
    per_epoch = [sum(1 for _ in _epoch_samples([patch], TrainConfig(), rng, 3.0, 1.0, 4.33))
                 for _ in range(8)]
    assert min(per_epoch) >= 1, per_epoch
    ts = TrainingSet([patch], [], {"user_clouds": ["patch"]})
    _, history = train_model(ts, TrainConfig(epochs=4, batch_size=12, seed=0))
    for row in history.epochs:
        assert row["n_batches"] == 1 and row["n_samples"] == 1, row
        assert np.isfinite(row["loss"]), row


def test_a_lone_sample_left_over_joins_the_last_batch():
    from aras.pointnet.train import _batch_sizes

    assert _batch_sizes(25, 12) == [12, 13]
    assert _batch_sizes(13, 12) == [13]
    assert _batch_sizes(1, 12) == [1]
    assert _batch_sizes(26, 12) == [12, 12, 2]
    assert _batch_sizes(24, 12) == [12, 12]
    assert _batch_sizes(0, 12) == []
    assert sum(_batch_sizes(37, 4)) == 37


def test_an_epoch_without_a_batch_is_said_not_a_silent_nan(monkeypatch):
    from aras.pointnet import train as train_mod

    real, calls = train_mod._epoch_tiles, []

    def none_after_the_first(*args):
        calls.append(1)
        return real(*args) if len(calls) == 1 else []

    monkeypatch.setattr(train_mod, "_epoch_tiles", none_after_the_first)
    ts = TrainingSet([_plane_patch()], [], {"user_clouds": ["patch"]})
    logged: list[str] = []
    with pytest.warns(UserWarning, match="epoch 2 gave no batch to train on"):
        _, history = train_mod.train_model(ts, train_mod.TrainConfig(epochs=2, batch_size=4),
                                           log=logged.append)
    assert history.epochs[1]["n_batches"] == 0
    assert any(line.startswith("warning: epoch 2 gave no batch") for line in logged)


# 4. one class to train on, and a map naming codes the cloud lacks


def test_a_training_set_of_one_class_is_refused():
    from aras.pointnet.train import TrainConfig, train_model

    joint_only = _plane_patch(labels=lambda xyz: np.ones(len(xyz), np.int64))
    with pytest.raises(InputError, match="every labelled voxel of the training set is joint"):
        train_model(TrainingSet([joint_only], [], {"user_clouds": ["patch"]}),
                    TrainConfig(epochs=1, batch_size=4))


def test_a_cloud_of_one_class_and_a_map_naming_absent_codes_are_said(scene, asprs_las,
                                                                     tmp_path, capsys):
    all_joint = tmp_path / "alljoint.laz"
    sel = _patch(scene, 2.6)
    write_las(all_joint, scene.xyz[sel], classification=np.ones(int(sel.sum()), np.uint8))
    with pytest.warns(UserWarning, match="alljoint.laz: every labelled point is joint"):
        user_cloud(all_joint, class_map=ARAS)
    with pytest.warns(UserWarning, match=r"survey.laz: the class map names codes \[98, 99\] "
                                         r"that no point's 'classification' holds"):
        user_cloud(asprs_las, "classification",
                   parse_class_map('{"1": 0, "20": 1, "5": 2, "99": 3, "98": 4}'))
    out = tmp_path / "x.pt"  # alone in a fine-tune: refused, nothing written
    rc = main(["train", "--finetune", str(all_joint), "--class-map", "aras", "--mix-scenes",
               "0", "--holdout", "0", "--out", str(out), *QUICK])
    err = capsys.readouterr().err
    assert rc == 2 and "every labelled voxel of the training set is joint" in err, err
    assert not out.exists()


# 5. bad weights files: each a clear error naming the file and what is wrong


def _bad_weights(tmp_path) -> dict[str, str]:
    _, good = _untrained(tmp_path, "good.pt")
    payload = torch.load(good, weights_only=True)
    cases = {"metrics.pt": ({"metrics": "abc"}, r"its 'metrics' are str 'abc', not a mapping"),
             "noglobal.pt": ({"config": dict(payload["config"], global_widths=[])},
                             r"its network shape's global_widths is \[\]"),
             "nohead.pt": ({"config": dict(payload["config"], head_widths=[])},
                           r"its network shape's head_widths is \[\]"),
             "named.pt": ({"name": {"x": 1}}, r"its model name is dict \{'x': 1\}, not text")}
    wide = PointNetSeg(PointNetConfig.variant("wide", 3 + len(FEATURE_INPUTS)))
    cases["mismatch.pt"] = ({"state_dict": wide.state_dict()},
                            r"its tensors do not fit the network shape it records \(slim\): .*"
                            r"size mismatch for local\.0\.weight: copying a param with shape")
    said = {}
    for name, (change, message) in cases.items():
        torch.save({**payload, **change}, tmp_path / name)
        said[name] = message
    torch.save(wide, tmp_path / "module.pt")
    said["module.pt"] = (r"not an ARAS PointNet weights file: it holds pickled Python objects "
                         r"\(aras\.pointnet\.model\.PointNetSeg\) \(a whole network saved with "
                         r"torch\.save\(model\)\?\)")
    return said


def test_bad_weights_files_are_each_a_clear_error_naming_the_file(tmp_path, capsys):
    """A metrics entry that is no dict was a ValueError, empty widths an IndexError; a size
    mismatch kept only "Error(s) in loading state_dict", a whole pickled module was "truncated
    or corrupt?", and a dict was taken as the survey's model name."""
    for name, message in _bad_weights(tmp_path).items():
        with pytest.raises(InputError, match=f"{name}: (incompatible weights: )?{message}"):
            load_bundle(tmp_path / name)
        rc = main(["train", "--finetune", str(tmp_path / "mine.laz"), "--from",
                   str(tmp_path / name), "--out", str(tmp_path / "x.pt")])
        err = capsys.readouterr().err
        assert rc == 2 and f"{name}: " in err and "Traceback" not in err, (name, err)


# 6. the model's training voxel against the extraction's


def test_labelling_voxels_far_coarser_than_the_models_is_warned_of(scene):
    """0.3 m analysis voxels on 0.08 m weights labelled almost nothing joint, without a word;
    the coarsening of an ordinary sparse cloud (to 0.107 - 0.149 m) is not warned of."""
    from aras.labelling import label_voxels
    from aras.pipeline import ExtractParams, analyse_geometry
    from aras.pointnet.labeller import PointNetLabeller, shipped_weights

    labeller = PointNetLabeller.from_file(shipped_weights())
    local = scene.xyz - scene.xyz.min(axis=0)
    for voxel in (0.08, 0.15):
        grid, _ = analyse_geometry(local, ExtractParams(voxel_m=voxel))
        assert labeller.voxel_mismatch(grid.size) is None, voxel
    grid, feats = analyse_geometry(local, ExtractParams(voxel_m=0.3))
    with pytest.warns(UserWarning, match=r"'pointnet-slim-v1' was trained on 0.08 m voxels, "
                                         r"but these analysis voxels are about 0\.\d+ m"):
        label_voxels(labeller, grid.centres, feats, grid.size)


# 7. model identity: no name outside the store, no version replaced, the file's name recorded


def test_the_store_refuses_a_name_outside_it(tmp_path):
    from resources.model import ModelStore

    (tmp_path / "store").mkdir()
    _untrained(tmp_path, "a.pt")  # beside the store, reachable as ../a
    store = ModelStore(root=str(tmp_path / "store"))
    for bad in ("../a", "sub/a", "..", "/abs/a"):
        with pytest.raises(InputError, match="is not a model of the store: .* no path separator"):
            store.weights(bad)


def test_train_never_replaces_a_model_version(tmp_path, capsys):
    """`aras train --out store/pointnet-slim-v1.pt --overwrite` replaced published weights
    under their name: surveys labelled with v1 were never relabelled."""
    _, published = _untrained(tmp_path, "pointnet-slim-v1.pt")
    _untrained(tmp_path, "pointnet-slim-v2.pt")
    before = published.read_bytes()
    rc = main(["train", "--out", str(published), "--overwrite", "--scenes", "1", *QUICK])
    err = capsys.readouterr().err
    assert rc == 2 and "pointnet-slim-v1.pt: is the model version 'pointnet-slim-v1'" in err
    assert "write a new version, e.g. --out" in err and "pointnet-slim-v3.pt" in err, err
    assert published.read_bytes() == before and "epoch=" not in err


def test_a_labeller_is_named_by_its_file_as_the_store_knows_it(tmp_path):
    """A file copied into the store as pointnet-slim-v3.pt labelled surveys under the name
    inside it, so the schedule took them for labelled with that other version."""
    from resources.model import ModelStore, labeller_for
    from resources.settings import ExtractionSettings

    (tmp_path / "store").mkdir()
    _untrained(tmp_path / "store", "pointnet-slim-v3.pt", inner="pointnet-slim-v2")
    store = ModelStore(root=str(tmp_path / "store"))
    with pytest.warns(UserWarning, match="call themselves 'pointnet-slim-v2', but the file is "
                                         "named 'pointnet-slim-v3'"):
        labeller = labeller_for(ExtractionSettings(model="pointnet-slim-v3"), store)
    assert labeller.name == "pointnet-slim-v3"


# 8. the labeller resolves its device


def test_a_labeller_asked_for_cuda_without_one_labels_on_the_cpu(monkeypatch, tmp_path):
    from aras.pointnet.device import resolve_device
    from aras.pointnet.labeller import PointNetLabeller

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    bundle, _ = _untrained(tmp_path)
    labeller = PointNetLabeller(bundle, "cuda")  # was AssertionError: not compiled with CUDA
    assert labeller.device == torch.device("cpu")
    assert next(bundle.model.parameters()).device == torch.device("cpu")
    for bad in ("cuda:x", "cuda:", "cuda:-1", "gpu"):
        with pytest.raises(ValueError, match=f"unknown device '{bad}'"):
            resolve_device(bad)
    with pytest.raises(ValueError, match="unknown device 'cuda:x'"):
        PointNetLabeller(bundle, "cuda:x")
