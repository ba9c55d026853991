"""Users' labelled clouds (classification codes or an extra dimension) and fine-tuning."""

from __future__ import annotations

import json

import numpy as np
import pytest

from aras.cli import main
from aras.errors import InputError
from aras.lasout import write_las
from aras.pointnet.dataset import (
    parse_class_map,
    training_seeds,
    training_spec,
    user_cloud,
    validation_seeds,
)
from aras.pointnet.model import load_bundle
from aras.synthetic.slope import generate_slope

from .conftest import SMALL


@pytest.fixture(scope="module")
def labelled_las(tmp_path_factory):
    """A small scene written the way a user would label it: ASPRS-ish codes and an extra dim."""
    scene = generate_slope(training_spec(31, **SMALL))
    codes = np.array([1, 20, 5, 8, 2])[scene.cls].astype(np.uint8)  # user's own code list
    folder = tmp_path_factory.mktemp("user")
    path = folder / "labelled.laz"
    write_las(path, scene.xyz, rgb=scene.rgb, classification=codes,
              extra={"rockclass": scene.cls.astype(np.uint8)})
    ours = folder / "ours.laz"  # the same points with ARAS's own class codes, as ARAS writes
    write_las(ours, scene.xyz, rgb=scene.rgb, classification=scene.cls.astype(np.uint8),
              extra={"joint_id": scene.joint_id, "set_id": scene.set_id})  # them: its fields
    return path, ours, scene


def test_classification_codes_are_mapped(labelled_las):
    path, ours, _ = labelled_las
    mapping = parse_class_map('{"1": 0, "20": 1, "5": 2, "8": 3, "2": 4}')
    cloud = user_cloud(path, "classification", mapping)
    # the user's code list, mapped, gives the labels ARAS's own codes give
    np.testing.assert_array_equal(cloud.labels, user_cloud(ours).labels)
    assert set(np.unique(cloud.labels)) == {0, 1, 2, 3, 4}


def test_extra_dimension_and_unmapped_codes(labelled_las):
    path, ours, _ = labelled_las
    cloud = user_cloud(path, "rockclass", {1: 1, 0: 0})  # vegetation, debris, floor ignored
    np.testing.assert_array_equal(cloud.labels, user_cloud(ours, "classification",
                                                           {1: 1, 0: 0}).labels)
    assert set(np.unique(cloud.labels)) == {-1, 0, 1}


def test_missing_extra_dimension_names_the_file(labelled_las):
    path, *_ = labelled_las
    with pytest.raises(InputError, match="labelled.laz: has no extra dimension 'labels'"):
        user_cloud(path, "labels")


def test_a_map_sending_every_code_to_ignore_says_so(labelled_las):
    path, *_ = labelled_las  # codes 1, 20, 5, 8, 2: each named, each ignored
    with pytest.raises(InputError, match="every class code of its points maps to ignore"):
        user_cloud(path, "classification", {1: -1, 20: -1, 5: -1, 8: -1, 2: -1})


def test_a_truncated_training_set_is_one_error_naming_it(tmp_path, capsys):
    """A cut-off .npz ended in a 27-line BadZipFile traceback."""
    saved = tmp_path / "ts.npz"
    saved.write_bytes(b"PK\x03\x04 cut off")
    rc = main(["train", "--training-set", str(saved), "--out", str(tmp_path / "m.pt")])
    err = capsys.readouterr().err
    assert rc == 2 and "ts.npz: not a readable ARAS training set" in err and "Traceback" not in err


def test_bad_class_map_is_refused():
    with pytest.raises(ValueError, match="not ARAS classes"):
        parse_class_map('{"2": 9}')
    with pytest.raises(ValueError, match="integer codes"):  # int(1.9) made it 1 silently
        parse_class_map('{"1": 1.9}')


def test_class_map_from_a_file_names_the_file(tmp_path):
    good, bad = tmp_path / "map.json", tmp_path / "bad.json"
    good.write_text('{"20": 1, "2": 4}')
    bad.write_text('{"20": 7}')
    assert parse_class_map(str(good)) == {20: 1, 2: 4}
    bom = tmp_path / "bom.json"  # as Windows' Notepad saves it
    bom.write_bytes(b"\xef\xbb\xbf" + b'{"20": 1}')
    assert parse_class_map(str(bom)) == {20: 1}
    with pytest.raises(ValueError, match="bad.json: class map targets"):
        parse_class_map(str(bad))


def test_train_refuses_an_out_folder_before_training(tmp_path, capsys):
    """It trained for the whole run, then refused to write onto the folder."""
    from aras.cli import main

    (tmp_path / "model.pt").mkdir()
    assert main(["train", "--out", str(tmp_path / "model.pt"), "--scenes", "1",
                 "--val-scenes", "1", "--epochs", "1"]) == 2
    captured = capsys.readouterr()
    assert "model.pt: is a folder" in captured.err and "epoch=" not in captured.err


def test_finetune_from_the_cli(labelled_las, tiny_trained, tmp_path, capsys):
    from aras.pointnet.model import save_bundle

    path, *_ = labelled_las
    base = save_bundle(tiny_trained[0], tmp_path / "base.pt")
    out = tmp_path / "mine.pt"
    rc = main(["train", "--finetune", str(path), "--from", str(base), "--label-source", "rockclass",
               "--mix-scenes", "0", "--val-scenes", "0", "--epochs", "2", "--out", str(out)])
    assert rc == 0
    tuned = load_bundle(out)
    assert tuned.name == "mine"
    metrics = json.loads(out.with_suffix(".json").read_text())
    assert metrics["finetuned_from"] == tiny_trained[0].name
    assert 0.0 <= metrics["finetune_cloud_fit"]["accuracy"] <= 1.0
    assert 0.0 <= metrics["finetune_cloud_fit_before"]["accuracy"] <= 1.0
    assert out.with_name("mine-curve.png").read_bytes()[:4] == b"\x89PNG"


def test_cli_reports_unusable_weights(labelled_las, tmp_path, capsys):
    path, *_ = labelled_las
    rc = main(["train", "--finetune", str(path), "--from", str(tmp_path / "gone.pt"),
               "--out", str(tmp_path / "x.pt")])
    assert rc == 2
    assert "gone.pt: PointNet weights file not found" in capsys.readouterr().err


@pytest.mark.parametrize(("args", "said"), [
    (["--scenes", "0", "--val-scenes", "0", "--epochs", "1"], "nothing to train on"),
    (["--epochs", "0"], "--epochs must be in"), (["--lr", "-1"], "--lr must be in"),
    (["--threads", "0"], "--threads must be in"),
    (["--seed", "-1"], "training seed must be 0 or more"),
    (["--scenes", "1000"], "generated scenes must lie in 0..999"),
    (["--holdout", "0.3"], "--holdout is for a fine-tune"),
    (["--finetune", "mine.laz", "--holdout", "1"], "--holdout must be in")])
def test_training_that_cannot_train_writes_nothing(tmp_path, capsys, args, said):
    """With no tile to train on, `aras train` saved the random initial weights as a model and
    exited 0; --epochs 0 ran 4 epochs (`or` took 0 for unset); --lr -1 was a traceback."""
    out = tmp_path / "m.pt"
    rc = main(["train", *args, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and said in err, err
    assert not out.exists() and not out.with_suffix(".json").exists()


def test_weights_named_json_are_refused_before_training(tmp_path, capsys):
    """--out w.json wrote the weights, then the metrics over them (WEIGHTS.json)."""
    rc = main(["train", "--scenes", "0", "--out", str(tmp_path / "w.json")])
    assert rc == 2 and "unsupported output type '.json'" in capsys.readouterr().err


def test_a_training_set_file_with_a_finetune_is_refused_not_ignored(labelled_las, tmp_path,
                                                                    capsys):
    path, *_ = labelled_las
    rc = main(["train", "--finetune", str(path), "--training-set", str(tmp_path / "ts.npz"),
               "--out", str(tmp_path / "x.pt")])
    assert rc == 2 and "--training-set is for training from scratch" in capsys.readouterr().err


def test_a_training_set_that_gives_no_batch_is_an_error_not_a_model(tiny_set):
    """A labelled cloud whose tiles are all too small gave n_batches=0 and the initial weights
    were saved as the fine-tuned model."""
    from aras.pointnet.train import TrainConfig, TrainingSet, train_model

    with pytest.raises(InputError, match="gave no batch to train on"):
        train_model(TrainingSet([], [], tiny_set.meta), TrainConfig(epochs=1, batch_size=4))


def test_no_training_seed_draws_a_held_out_scene():
    """Seed S trained on scenes 1000 S + 1..: seeds 1 and 3 drew the benches' held-out scenes
    gen_1001.. and hard_3001.., so a model trained with them was scored on its own scenes."""
    assert training_seeds(0, 24) == list(range(1, 25))  # the shipped model's scenes, kept
    held_out = set(range(1000, 10_000)) | set(validation_seeds(999))
    for seed in range(0, 50):
        assert not held_out & set(training_seeds(seed, 999)), seed


def test_train_keeps_a_json_it_did_not_write_and_weights_already_there(tmp_path, capsys):
    """`--out site/cloud.pt` overwrote site/cloud.json, the cloud's georeference from `aras
    ingest` (georeferenced false became the metrics' keys), and replaced existing weights."""
    beside = tmp_path / "cloud.json"
    beside.write_text('{"georeferenced": false}')
    rc = main(["train", "--out", str(tmp_path / "cloud.pt"), "--scenes", "1", "--epochs", "1"])
    assert rc == 2 and "cloud.json: exists and is not the metrics of a training" in \
        capsys.readouterr().err
    assert json.loads(beside.read_text()) == {"georeferenced": False}
    weights = tmp_path / "model.pt"
    weights.write_bytes(b"mine")
    rc = main(["train", "--out", str(weights), "--scenes", "1", "--epochs", "1"])
    assert rc == 2 and "give --overwrite" in capsys.readouterr().err
    assert weights.read_bytes() == b"mine"


def test_a_finetune_keeps_its_models_width_and_refuses_a_cloud_too_small(labelled_las,
                                                                          tiny_trained,
                                                                          tmp_path, capsys):
    """--width wide on a slim fine-tune was written into its metrics; and a cloud too small
    for one tile was left out without a word while mixed scenes trained the model."""
    from aras.pointnet.model import save_bundle

    path, _, scene = labelled_las
    base = save_bundle(tiny_trained[0], tmp_path / "base.pt")
    args = ["train", "--from", str(base), "--label-source", "rockclass", "--val-scenes", "0",
            "--epochs", "1"]
    rc = main([*args, "--finetune", str(path), "--width", "wide", "--mix-scenes", "0",
               "--out", str(tmp_path / "w.pt")])
    assert rc == 2 and "a fine-tune keeps the width" in capsys.readouterr().err
    centre = scene.xyz[np.argmin(np.linalg.norm(scene.xyz - scene.xyz.mean(axis=0), axis=1))]
    corner = np.all(np.abs(scene.xyz - centre) < 1.0, axis=1)  # a 2 m patch of the face
    small = tmp_path / "small.laz"
    write_las(small, scene.xyz[corner], extra={"rockclass": scene.cls[corner].astype(np.uint8)})
    rc = main([*args, "--finetune", str(small), "--mix-scenes", "1", "--out",
               str(tmp_path / "s.pt")])
    assert rc == 2 and "labelled cloud 'small' gives no training tile" in \
        capsys.readouterr().err
    assert not (tmp_path / "s.pt").exists()


def test_codes_beyond_aras_classes_need_a_map_and_any_code_can_be_mapped(labelled_las, tmp_path):
    """A survey LAS in ASPRS codes read with the default map made every unclassified point a
    joint; a code of 300 in a uint16 field was dropped without a word."""
    path, ours, scene = labelled_las
    with pytest.raises(InputError, match=r"labelled.laz: its 'classification' holds codes "
                                         r"\[5, 8, 20\] beyond ARAS's own classes"):
        user_cloud(path)  # codes 1, 20, 5, 8, 2
    wide = tmp_path / "wide.laz"
    write_las(wide, scene.xyz, extra={"code": (np.array([100, 300, 200, 400, 500])[scene.cls]
                                               .astype(np.uint16))})
    mapped = user_cloud(wide, "code", parse_class_map('{"100": 0, "300": 1, "200": 2, "400": 3, '
                                                      '"500": 4}'))
    np.testing.assert_array_equal(mapped.labels, user_cloud(ours).labels)


def test_finetune_flags_without_a_finetune_are_refused(tmp_path, capsys):
    """`aras train --from W.pt` trained a fresh model from scratch."""
    rc = main(["train", "--from", str(tmp_path / "w.pt"), "--mix-scenes", "2",
               "--out", str(tmp_path / "x.pt")])
    assert rc == 2 and "--from, --mix-scenes are for a fine-tune" in capsys.readouterr().err


def test_a_saved_training_set_takes_a_labelled_cloud_once_and_its_own_scenes(labelled_las,
                                                                            tmp_path, capsys):
    """A rerun of the same command added the user's cloud to the saved set a second time,
    and a changed --scenes was ignored without a word."""
    _, ours, _ = labelled_las
    ts = tmp_path / "ts.npz"
    base = ["train", "--labelled", str(ours), "--training-set", str(ts), "--scenes", "0",
            "--val-scenes", "0", "--epochs", "1"]
    for k in range(2):
        assert main([*base, "--out", str(tmp_path / f"m{k}.pt")]) == 0
    assert "1 labelled cloud(s) already in it" in capsys.readouterr().err
    for k in range(2):  # the rerun trained on the cloud once, as the first run did
        used = json.loads((tmp_path / f"m{k}.json").read_text())["training_set"]
        assert used["n_train_clouds"] == 1 and used["user_clouds"] == ["ours"]
    rc = main(["train", "--labelled", str(ours), "--training-set", str(ts), "--scenes", "2",
               "--val-scenes", "0", "--out", str(tmp_path / "m2.pt")])
    assert rc == 2 and "was built from other generated scenes" in capsys.readouterr().err
