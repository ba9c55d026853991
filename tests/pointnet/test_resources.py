"""Device choice with a clean CPU fallback; the model store versions what it publishes."""

from __future__ import annotations

import pytest
import torch

from aras.pointnet.device import resolve_device
from aras.pointnet.model import load_bundle
from resources.model import ComputeDevice, ModelStore


def test_cpu_by_default_and_cuda_falls_back_cleanly(monkeypatch):
    assert resolve_device() == torch.device("cpu")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device("cuda") == torch.device("cpu")
    assert resolve_device("auto") == torch.device("cpu")
    with pytest.raises(ValueError, match="unknown device 'tpu'"):
        resolve_device("tpu")


def test_a_gpu_index_the_machine_lacks_falls_back_to_the_cpu(monkeypatch):
    """cuda:1 on a one-GPU machine passed the check (only device 0 was tried) and then
    failed inside torch."""
    from aras.pointnet import device as dev

    monkeypatch.setattr(dev, "cuda_usable", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    assert resolve_device("cuda:1") == torch.device("cpu")
    assert resolve_device("cuda:0") == torch.device("cuda:0")


def test_device_resource_decides_in_setup(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    res = ComputeDevice(device="cuda")
    res.setup_for_execution(None)
    assert res.torch_device() == torch.device("cpu")


def test_store_publishes_new_versions_named_inside(tiny_trained, tmp_path):
    store = ModelStore(root=str(tmp_path))
    bundle, _ = tiny_trained
    n1, p1 = store.publish(bundle)
    n2, p2 = store.publish(bundle)
    assert (n1, n2) == ("pointnet-slim-v1", "pointnet-slim-v2")
    assert store.newest() == p2 and store.weights("latest") == p2
    assert load_bundle(p1).name == "pointnet-slim-v1"
    assert p1.with_suffix(".json").exists()


def test_latest_is_the_model_published_last_even_in_a_copied_store(tiny_trained, tmp_path):
    """"latest" went by file time: in a store copied file by file, whatever was copied last."""
    import os
    import shutil

    store = ModelStore(root=str(tmp_path / "store"))
    store.publish(tiny_trained[0], "pointnet-site")
    _, last = store.publish(tiny_trained[0], "pointnet-slim")
    copy = ModelStore(root=str(tmp_path / "copy"))
    shutil.copytree(store.root, copy.root)  # copied: every file's time is the copy's
    later = last.stat().st_mtime + 60
    os.utime(tmp_path / "copy" / "pointnet-site-v1.pt", (later, later))
    assert copy.weights("latest").name == last.name


def test_pointnet_asked_for_cuda_without_one_labels_on_the_cpu(monkeypatch, small_scene_dir):
    import numpy as np

    from aras.io import read_cloud
    from aras.labelling import make_labeller
    from aras.pipeline import ExtractParams, analyse_geometry

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    cloud = read_cloud(small_scene_dir / "cloud.laz")
    grid, feats = analyse_geometry(cloud.xyz - cloud.origin, ExtractParams())
    asked_cuda = make_labeller("pointnet", device="cuda")
    assert asked_cuda.device == torch.device("cpu")
    np.testing.assert_array_equal(asked_cuda(grid.centres, feats).cls,
                                  make_labeller("pointnet")(grid.centres, feats).cls)
    with pytest.raises(ValueError, match="unknown device 'bogus'"):  # the choice reaches torch
        make_labeller("pointnet", device="bogus")


def test_cli_refuses_an_unknown_device_before_doing_anything(tmp_path):
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "aras.cli", "extract", "missing.laz", "--out",
                           str(tmp_path / "out"), "--device", "gpu"], capture_output=True, text=True)
    assert proc.returncode == 2 and "unknown device 'gpu'" in proc.stderr, proc.stderr
    assert not (tmp_path / "out").exists()


def test_surveys_label_with_the_model_the_extraction_resource_names(tiny_trained, tmp_path):
    """Weights the training assets published were never used: point_labels always loaded the
    shipped model, whatever the store held."""
    from resources.model import labeller_for
    from resources.settings import ExtractionSettings

    store = ModelStore(root=str(tmp_path / "models"))
    from aras.errors import InputError

    with pytest.raises(InputError, match="no model is published"):
        labeller_for(ExtractionSettings(model="latest"), store)
    bundle, _ = tiny_trained
    store.publish(bundle)
    store.publish(bundle)
    assert labeller_for(ExtractionSettings(), store).name == "pointnet-slim-v1"  # shipped
    assert labeller_for(ExtractionSettings(model="latest"), store).name == "pointnet-slim-v2"
    assert labeller_for(ExtractionSettings(model="pointnet-slim-v1"), store).name \
        == "pointnet-slim-v1"
    from aras.errors import ParameterError

    with pytest.raises(ParameterError, match="'latest' is for the pointnet labeller"):
        ExtractionSettings(labeller="geometric", model="latest").params()  # not ignored
    store.publish(bundle, "pointnet-slim-ft")  # a fine-tune published after: it is the latest
    assert labeller_for(ExtractionSettings(model="latest"), store).name == "pointnet-slim-ft-v1"


@pytest.mark.parametrize("name", ["Geometric", "rule-based", "none"])
def test_a_mistyped_labeller_is_refused_not_taken_for_pointnet(name):
    """`labeller: Geometric` in the Dagster settings labelled with PointNet without a word."""
    from aras.errors import ParameterError
    from aras.labelling import make_labeller
    from resources.settings import ExtractionSettings

    with pytest.raises(ParameterError, match=f"labeller '{name}' is none of"):
        ExtractionSettings(labeller=name).params()
    with pytest.raises(ParameterError, match=f"labeller '{name}' is none of"):
        make_labeller(name)


def test_a_store_without_hard_links_still_publishes(tiny_trained, tmp_path, monkeypatch):
    """On FAT / exFAT or a share without hard links the publish failed with EPERM and the
    trained weights were lost."""
    import errno
    import os

    def no_links(src, dst):
        raise PermissionError(errno.EPERM, "Operation not permitted", str(src), None, str(dst))

    monkeypatch.setattr(os, "link", no_links)
    store = ModelStore(root=str(tmp_path))
    names = [store.publish(tiny_trained[0])[0] for _ in range(2)]
    assert names == ["pointnet-slim-v1", "pointnet-slim-v2"]
    assert load_bundle(tmp_path / "pointnet-slim-v2.pt").name == "pointnet-slim-v2"


def test_latest_ranks_a_model_that_records_its_time_above_one_that_does_not(tiny_trained,
                                                                          tmp_path):
    """In a copied store, an old-style model (no published_ns) copied last read as latest."""
    import json
    import os

    store = ModelStore(root=str(tmp_path))
    _, old = store.publish(tiny_trained[0], "pointnet-site")
    meta = json.loads(old.with_suffix(".json").read_text())
    del meta["published_ns"]  # as published before the time was recorded
    old.with_suffix(".json").write_text(json.dumps(meta))
    _, new = store.publish(tiny_trained[0], "pointnet-slim")
    later = new.stat().st_mtime + 60
    os.utime(old, (later, later))  # copied after the new one
    assert store.weights("latest") == new
