"""PointNet segmentation network and its weights file.

Shared per-point MLPs, a global max-pooled feature joined back onto every point, a per-point
head. The join is done as `W_local @ local + W_global @ global` (the same maths as
concatenating and applying one layer) so the global half is computed once per sample, not
once per point: that keeps the slim CPU variant fast.
"""

from __future__ import annotations

import json
import math
import re
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch
from torch import nn

from aras.atomic import atomic_path
from aras.errors import InputError

WEIGHTS_FORMAT = "aras-pointnet"
WEIGHTS_VERSION = 1
WIDTHS = {  # the named network shapes: slim for CPUs, wide for GPUs
    "slim": dict(local_widths=(32, 64), global_widths=(128,), head_widths=(64,)),
    "wide": dict(local_widths=(64, 64), global_widths=(128, 1024), head_widths=(256, 128)),
}


@dataclass
class PointNetConfig:
    """Network shape; `slim` is the CPU default, `wide` the GPU variant."""

    in_features: int
    n_classes: int = 5
    local_widths: tuple[int, ...] = (32, 64)
    global_widths: tuple[int, ...] = (128,)
    head_widths: tuple[int, ...] = (64,)
    dropout: float = 0.1

    @classmethod
    def variant(cls, name: str, in_features: int, n_classes: int = 5) -> PointNetConfig:
        if name not in WIDTHS:
            raise ValueError(f"unknown PointNet width '{name}' (slim or wide)")
        return cls(in_features=in_features, n_classes=n_classes, **WIDTHS[name])

    @property
    def width(self) -> str:
        """`slim`, `wide`, or `custom` for any other shape."""
        shape = dict(local_widths=self.local_widths, global_widths=self.global_widths,
                     head_widths=self.head_widths)
        return next((name for name, s in WIDTHS.items() if s == shape), "custom")

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> PointNetConfig:
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


def _mlp(widths: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in zip(widths[:-1], widths[1:], strict=True):
        layers += [nn.Conv1d(a, b, 1, bias=False), nn.BatchNorm1d(b), nn.ReLU(inplace=True)]
    return nn.Sequential(*layers)


class PointNetSeg(nn.Module):
    """Input (B, C, N) per-point features; output (B, classes, N) logits."""

    def __init__(self, config: PointNetConfig):
        super().__init__()
        self.config = config
        local = [config.in_features, *config.local_widths]
        self.local = _mlp(local)
        self.glob = _mlp([local[-1], *config.global_widths])
        h0 = config.head_widths[0]
        self.join_local = nn.Conv1d(local[-1], h0, 1, bias=False)
        self.join_global = nn.Linear(config.global_widths[-1], h0, bias=False)
        self.join_norm = nn.BatchNorm1d(h0)
        rest: list[nn.Module] = [nn.ReLU(inplace=True)]
        widths = list(config.head_widths)
        for a, b in zip(widths[:-1], widths[1:], strict=True):
            rest += [nn.Conv1d(a, b, 1, bias=False), nn.BatchNorm1d(b), nn.ReLU(inplace=True)]
        rest += [nn.Dropout(config.dropout), nn.Conv1d(widths[-1], config.n_classes, 1)]
        self.head = nn.Sequential(*rest)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        local = self.local(x)
        g = self.glob(local).amax(dim=2)  # (B, G): the tile's context
        joined = self.join_local(local) + self.join_global(g)[:, :, None]
        return self.head(self.join_norm(joined))


def n_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


@dataclass
class ModelBundle:
    """A trained network plus what inference needs to feed it exactly as in training."""

    model: PointNetSeg
    name: str
    inputs: dict  # tile geometry and feature list used in training
    metrics: dict = field(default_factory=dict)


def save_bundle(bundle: ModelBundle, path: str | Path) -> Path:
    path = Path(path)
    payload = {
        "format": WEIGHTS_FORMAT, "version": WEIGHTS_VERSION, "name": bundle.name,
        "config": bundle.model.config.to_dict(), "inputs": bundle.inputs,
        "metrics": bundle.metrics,
        "state_dict": {k: v.detach().cpu() for k, v in bundle.model.state_dict().items()},
    }
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
    return path


def load_bundle(path: str | Path, device: torch.device | str = "cpu") -> ModelBundle:
    """Load weights; every failure names the file and says what is wrong with it."""
    path = Path(path)
    if not path.exists():
        raise InputError(path, "PointNet weights file not found")
    if path.is_dir():
        raise InputError(path, "is a folder, not a PointNet weights file")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unpickling failure means an unusable file
        raise InputError(path, _unreadable(exc)) from exc
    if not isinstance(payload, dict) or payload.get("format") != WEIGHTS_FORMAT:
        raise InputError(path, "incompatible weights: not an ARAS PointNet weights file")
    if payload.get("version") != WEIGHTS_VERSION:
        raise InputError(path, f"incompatible weights: format version {payload.get('version')}, "
                               f"this ARAS reads version {WEIGHTS_VERSION}")
    for key, kind in (("config", dict), ("state_dict", dict), ("inputs", dict)):
        if not isinstance(payload.get(key), kind):
            raise InputError(path, f"incompatible weights: its '{key}' is "
                                   f"{_kind(payload.get(key))}, not a mapping")
    metrics = payload.get("metrics", {})
    if not isinstance(metrics, dict):  # was a ValueError from dict() outside the checks
        raise InputError(path, f"incompatible weights: its 'metrics' are {_kind(metrics)}, "
                               "not a mapping")
    name = payload.get("name", path.stem)
    if not isinstance(name, str) or not name.strip():  # a dict was a survey's model name
        raise InputError(path, f"incompatible weights: its model name is {_kind(name)}, not "
                               "text")
    config = _config(path, payload["config"])
    try:
        model = PointNetSeg(config)
    except (TypeError, ValueError, IndexError, RuntimeError) as exc:
        raise InputError(path, f"incompatible weights: no network of the shape it records "
                               f"({config}): {type(exc).__name__}: {exc}") from exc
    try:
        model.load_state_dict(payload["state_dict"], strict=True)
    except (TypeError, RuntimeError, ValueError) as exc:
        raise InputError(path, f"incompatible weights: its tensors do not fit the network "
                               f"shape it records ({config.width}): {_mismatch(exc)}") from exc
    _check_tensors(path, payload["state_dict"])
    inputs = dict(payload["inputs"])
    _check_fits_this_aras(path, config, inputs)
    model.to(device).eval()
    return ModelBundle(model, name, inputs, dict(metrics))


def _check_tensors(path: Path, state_dict: dict) -> None:
    """Tensors that fit the network can still not work: NaN weights labelled every point the
    first class without a word, and a negative BatchNorm running variance (its square root is
    taken) failed at the first tile with an error naming no file."""
    broken = [k for k, t in state_dict.items()
              if torch.is_tensor(t) and t.is_floating_point() and not torch.isfinite(t).all()]
    if broken:
        raise InputError(path, f"corrupt weights: {len(broken)} tensor(s) hold NaN or infinite "
                               f"values ({', '.join(broken[:3])})")
    negative = [k for k, t in state_dict.items()
                if k.endswith("running_var") and torch.is_tensor(t) and bool((t < 0).any())]
    if negative:
        raise InputError(path, f"corrupt weights: {len(negative)} BatchNorm running variance(s) "
                               f"below 0, which no training gives ({', '.join(negative[:3])})")


def write_metrics(path: str | Path, name: str, metrics: dict) -> Path:
    """The metrics JSON beside weights (`aras train`'s and the model store's, one writer):
    their name, when they were written (`published_ns`, by which the model store's "latest"
    ranks: weights `aras train` wrote into a store without it ranked below every published
    model) and the metrics, a NaN as null (a bare NaN is no JSON: strict parsers refuse it)."""
    record = _finite({"name": name, "published_ns": time.time_ns(), **metrics})
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(record, indent=2, default=str, allow_nan=False))
    return Path(path)


def _finite(value: object) -> object:
    """`value` with every NaN or infinite float, however deep in dicts and lists, as None."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def _kind(value: object) -> str:
    text = repr(value)
    return f"{type(value).__name__} {text[:60] + '...' if len(text) > 60 else text}"


def _unreadable(exc: BaseException) -> str:
    """Why torch could not read a weights file: a whole pickled module (`torch.save(model)`)
    was called "truncated or corrupt?", which sent its owner looking for a disk fault."""
    found = re.search(r"Unsupported global: GLOBAL ([\w.]+)", str(exc))
    if found:
        what = found.group(1)
        guess = (" (a whole network saved with torch.save(model)?)"
                 if what.rsplit(".", 1)[-1] in ("PointNetSeg", "Module", "Sequential")
                 or what.startswith("torch.nn.") else "")
        return (f"not an ARAS PointNet weights file: it holds pickled Python objects ({what})"
                f"{guess}, which ARAS does not load, as loading them could run code from the "
                "file; save a model with aras.pointnet.model.save_bundle (as `aras train` does)")
    return f"not a readable PointNet weights file (truncated or corrupt?): {type(exc).__name__}"


def _mismatch(exc: BaseException) -> str:
    """A state-dict error with its details: its first line ("Error(s) in loading state_dict
    for PointNetSeg:") was all that was kept, so which tensors did not fit was lost."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    details = [ln if len(ln) <= 300 else ln[:300] + "..." for ln in lines[1:]] or lines[:1]
    more = len(details) - 3
    return "; ".join(details[:3]) + (f" (and {more} more)" if more > 0 else "")


def _config(path: Path, raw: dict) -> PointNetConfig:
    """The network shape a weights file records, checked: empty global or head widths were an
    IndexError from building the network, and other odd values a torch error."""
    try:
        config = PointNetConfig.from_dict(raw)
    except TypeError as exc:
        raise InputError(path, f"incompatible weights: its network shape {_kind(raw)} is not "
                               f"one this ARAS builds ({exc})") from exc

    def whole(value: object) -> bool:
        return isinstance(value, int) and not isinstance(value, bool) and value > 0

    for key in ("local_widths", "global_widths", "head_widths"):
        widths = getattr(config, key)
        if not isinstance(widths, tuple) or not widths or not all(whole(w) for w in widths):
            raise InputError(path, f"incompatible weights: its network shape's {key} is "
                                   f"{list(widths) if isinstance(widths, tuple) else widths!r}; "
                                   "a network needs at least one layer width there, each a "
                                   "whole number above 0")
    for key in ("in_features", "n_classes"):
        if not whole(getattr(config, key)):
            raise InputError(path, f"incompatible weights: its network shape's {key} is "
                                   f"{getattr(config, key)!r}")
    dropout = config.dropout
    if isinstance(dropout, bool) or not isinstance(dropout, int | float) or not 0 <= dropout < 1:
        raise InputError(path, f"incompatible weights: its network shape's dropout is "
                               f"{dropout!r}")
    return config


def _check_fits_this_aras(path: Path, config: PointNetConfig, inputs: dict) -> None:
    """Weights that load can still not fit: another number of inputs or classes, or tile
    geometry missing or unusable, would fail deep in inference (or emit unknown classes)."""
    from aras.pointnet.dataset import N_CLASSES, N_INPUTS

    if config.in_features != N_INPUTS or config.n_classes != N_CLASSES:
        raise InputError(path, f"incompatible weights: a model of {config.in_features} inputs and "
                               f"{config.n_classes} classes; this ARAS feeds {N_INPUTS} inputs "
                               f"and labels {N_CLASSES} classes")
    for key, low in (("voxel_m", 0.0), ("core_m", 0.0), ("halo_m", -1e-12)):
        value = inputs.get(key)
        if isinstance(value, bool) or not isinstance(value, int | float) or not (
                low < value < float("inf")):
            raise InputError(path, f"incompatible weights: tile geometry '{key}' is {value!r}")
    from aras.tiling import check_tile_geometry

    try:  # a tile no wider than twice its halo was a ValueError at the first cloud labelled
        check_tile_geometry(inputs["core_m"], inputs["halo_m"])
    except ValueError as exc:
        raise InputError(path, f"incompatible weights: tile geometry: {exc}") from exc
    _check_feature_names(path, inputs)


def _check_feature_names(path: Path, inputs: dict) -> None:
    """The per-point inputs the weights were trained on, where they record them, must be this
    ARAS's (`FEATURE_INPUTS`): a number there was a TypeError traceback."""
    from aras.pointnet.dataset import FEATURE_INPUTS

    if "features" not in inputs:
        return
    names = inputs["features"]
    if not isinstance(names, list | tuple) or not all(isinstance(n, str) for n in names):
        raise InputError(path, f"incompatible weights: its input features are {_kind(names)}, "
                               "not a list of feature names")
    if list(names) != list(FEATURE_INPUTS):
        raise InputError(path, f"incompatible weights: trained on the inputs {list(names)}, "
                               f"this ARAS feeds {list(FEATURE_INPUTS)}")
