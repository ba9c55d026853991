"""Training the PointNet labeller as assets: training set -> model (versioned in the store).

`pointnet_model` and `pointnet_finetuned` publish a new version in the model store; the
version name is inside the weights, and every survey labelled with it records that name.
"""

import base64
import json
import tempfile
from pathlib import Path

from dagster import AssetExecutionContext, Config, MetadataValue, asset

from aras.errors import InputError, ParameterError
from aras.pointnet import HOLDOUT, MIX_SCENES
from aras.pointnet.dataset import (
    TrainingSet,
    build_training_set,
    parse_class_map,
    training_seeds,
    user_cloud,
    validation_seeds,
)
from assets.survey.common import user_errors
from resources.model import ComputeDevice, ModelStore


class TrainingSetConfig(Config):
    """Generated scenes (seeds from `seed`) plus users' labelled clouds."""

    n_scenes: int = 24
    val_scenes: int = 2
    seed: int = 0
    labelled_clouds: list[str] = []
    label_source: str = "classification"  # or the name of an extra dimension
    class_map: str = ""  # JSON {source code: ARAS class}, or "aras" (the codes are ARAS's
    # own); empty: none, and a classification is read as ARAS's codes 0-4 only from a LAS
    # ARAS wrote: another (a survey's ASPRS classes), or other codes, is refused
    scene_width_m: float = 0.0  # 0: the generator's default slope width


class TrainModelConfig(Config):
    width: str = "slim"
    epochs: int = 8
    lr: float = 3e-3
    batch_size: int = 12
    tilt_deg: float = 0.0
    time_budget_min: float = 0.0
    seed: int = 0


class FinetuneConfig(Config):
    cloud: str
    from_model: str = ""  # a model-store name (e.g. pointnet-slim-v1); empty: the newest of any
    # family (slim, wide or a fine-tune), as the extraction resource's "latest"
    label_source: str = "classification"
    class_map: str = ""  # as TrainingSetConfig's ("aras", or empty: ARAS-written LAS only)
    epochs: int = 4
    lr: float = 5e-4
    mix_scenes: int = MIX_SCENES
    val_scenes: int = 2  # held-out generated scenes, as `aras train --val-scenes`
    holdout: float = HOLDOUT  # of the cloud, two strips: the epoch's and the fit's (`--holdout`)
    seed: int = 0


def _scene_config(asset: str, class_map: str, seed: int, n_scenes: int, val_scenes: int
                  ) -> tuple[dict | None, list[int], list[int]]:
    """The class map (None where the config gives none: `user_cloud` then reads ARAS's own
    codes only from a LAS ARAS wrote) and the generated scenes' seeds of a training config, or one clear
    error naming the config (as `aras train` names its flags)."""
    try:
        return (parse_class_map(class_map or None), training_seeds(seed, n_scenes),
                validation_seeds(val_scenes))
    except ValueError as exc:
        raise InputError(None, f"{asset} config (class_map, seed, scenes, val_scenes): "
                               f"{exc}") from exc


def _curve_markdown(png: Path) -> MetadataValue:
    data = base64.b64encode(png.read_bytes()).decode("ascii")
    return MetadataValue.md(f"![training curve](data:image/png;base64,{data})")


def _model_metadata(name: str, path: Path, metrics: dict, png: Path) -> dict:
    val = metrics.get("val", {})
    return {"model": name, "weights": MetadataValue.path(str(path)),
            "val_accuracy": float(val.get("accuracy", float("nan"))),
            "val_joint_iou": float(val.get("joint_iou", float("nan"))),
            "train_time_s": float(metrics["train_time_s"]),
            "epoch_kept": int(metrics["epoch_kept"]),
            **({"finetune_cloud_joint_iou":
                float(metrics["finetune_cloud_fit"].get("joint_iou", float("nan")))}
               if "finetune_cloud_fit" in metrics else {}),
            "metrics": MetadataValue.json(json.loads(json.dumps(metrics, default=str))),
            "training_curve": _curve_markdown(png)}


@asset(group_name="training", code_version="3")
@user_errors()
def training_set(context: AssetExecutionContext, config: TrainingSetConfig) -> TrainingSet:
    """Voxel clouds of generated slopes and users' labelled clouds, with held-out scenes."""
    mapping, seeds, val = _scene_config("training_set", config.class_map, config.seed,
                                        config.n_scenes, config.val_scenes)
    users = [user_cloud(p, config.label_source, mapping) for p in config.labelled_clouds]
    over = {"width_m": config.scene_width_m} if config.scene_width_m > 0 else None
    ts = build_training_set(seeds, val, users, progress=context.log.info, scene_overrides=over)
    context.add_output_metadata({"summary": MetadataValue.json(ts.summary())})
    return ts


@asset(group_name="training", code_version="3")
@user_errors()
def pointnet_model(context: AssetExecutionContext, config: TrainModelConfig, training_set: TrainingSet,
                   model_store: ModelStore, compute_device: ComputeDevice) -> dict:
    """Train from scratch and publish the next `pointnet-<width>-vN` in the model store."""
    from aras.pointnet.model import WIDTHS  # torch (the network's modules), in this step only
    from aras.pointnet.train import TrainConfig, check_train_settings, plot_history, train_model

    check_train_settings({name: getattr(config, name) for name in (
        "epochs", "lr", "batch_size", "tilt_deg", "time_budget_min")})
    if config.width not in WIDTHS:
        raise ParameterError(f"width must be one of {', '.join(WIDTHS)}, not {config.width!r}")
    cfg = TrainConfig(width=config.width, epochs=config.epochs, lr=config.lr,
                      batch_size=config.batch_size, tilt_deg=config.tilt_deg,
                      time_budget_s=config.time_budget_min * 60, seed=config.seed,
                      threads=compute_device.threads)
    bundle, history = train_model(training_set, cfg, compute_device.torch_device(),
                                  log=context.log.info)
    with tempfile.TemporaryDirectory() as tmp:
        png = plot_history(history, Path(tmp) / "curve.png")
        name, path = model_store.publish(bundle, f"pointnet-{config.width}", png)
        context.add_output_metadata(_model_metadata(name, path, bundle.metrics, png))
    return {"name": name, "path": str(path), "val": bundle.metrics.get("val", {})}


@asset(group_name="training", code_version="6")
@user_errors()
def pointnet_finetuned(context: AssetExecutionContext, config: FinetuneConfig, model_store: ModelStore,
                       compute_device: ComputeDevice) -> dict:
    """Fine-tune a stored model on a user's labelled cloud; publish `<family>-ft-vN`."""
    from aras.pointnet.model import load_bundle  # torch, in this step only
    from aras.pointnet.train import TrainConfig, check_train_settings, finetune_model, plot_history

    check_train_settings({name: getattr(config, name)
                          for name in ("epochs", "lr", "mix_scenes", "holdout")})
    device = compute_device.torch_device()
    src = model_store.path(config.from_model) if config.from_model else model_store.newest()
    if src is None:
        raise InputError(model_store.root, "no model in the model store to fine-tune (name one "
                                           "with from_model, or publish one first)")
    init = load_bundle(src, device)
    mapping, seeds, val = _scene_config("pointnet_finetuned", config.class_map, config.seed,
                                        config.mix_scenes, config.val_scenes)
    cloud = user_cloud(config.cloud, config.label_source, mapping)
    mix = build_training_set(seeds, val)
    cfg = TrainConfig(epochs=config.epochs, lr=config.lr, seed=config.seed,
                      threads=compute_device.threads)
    bundle, history = finetune_model(init, cloud, mix, cfg, device, config.holdout,
                                     context.log.info)
    bundle.metrics["finetune_cloud"] = config.cloud
    family = src.stem.rsplit("-v", 1)[0]
    family = family if family.endswith("-ft") else family + "-ft"
    with tempfile.TemporaryDirectory() as tmp:
        png = plot_history(history, Path(tmp) / "curve.png")
        name, path = model_store.publish(bundle, family, png)
        context.add_output_metadata(_model_metadata(name, path, bundle.metrics, png))
    return {"name": name, "path": str(path), "from": src.stem}
