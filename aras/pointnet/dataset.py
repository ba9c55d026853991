"""Training data for the PointNet labeller: labelled analysis voxels cut into tiles.

A sample is one voxel tile: a cube of `core + 2 * halo` metres (the support of a
`aras.tiling` tile), holding at least 2048 analysis voxels, of which 2048 are drawn per forward
pass. Training and inference cut tiles the same way, so the network always sees the context
size it was trained on. Sources: scenes from the project's generator (randomised set and face
orientations, noise and clutter) and users' labelled clouds (LAS classification codes or a
named extra dimension, mapped to ARAS classes).
"""

from __future__ import annotations

import hashlib
import json
import warnings
import zipfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from aras.atomic import atomic_path
from aras.errors import InputError
from aras.features import Features
from aras.io import read_cloud
from aras.lasout import is_aras_las
from aras.pipeline import ExtractParams, analyse_geometry
from aras.synthetic.slope import CLASS_NAMES, JOINT, generate_slope, random_spec

N_CLASSES = 5
POINTS_PER_SAMPLE = 2048
TILE_CORE_M = 3.0
TILE_HALO_M = 1.0
IGNORE = -1
# Per-point inputs after the 3 normalised coordinates: the pipeline's own features (free at
# inference: they are computed anyway) plus the small-scale roughness in voxel units.
FEATURE_INPUTS = ("nx", "ny", "nz", "curv_small", "curv_large", "planarity_small",
                  "planarity_large", "normal_agreement", "verticality", "rms_small_vox")
N_INPUTS = 3 + len(FEATURE_INPUTS)
# ARAS's own codes (what `aras extract` writes) map to themselves.
IDENTITY_MAP = {c: c for c in CLASS_NAMES}
ARAS_MAP_NAME = "aras"  # `--class-map aras`: the cloud's codes are ARAS's own (IDENTITY_MAP)
CLASSES_TEXT = ", ".join(f"{k} {v}" for k, v in CLASS_NAMES.items())


def feature_block(features: Features, voxel_m: float) -> NDArray[np.float32]:
    """The per-voxel feature columns the network reads (FEATURE_INPUTS order)."""
    rms = np.clip(features.rms_small / voxel_m, 0.0, 3.0)
    return np.column_stack([features.matrix(), rms]).astype(np.float32)


def tile_geometry(voxel_m: float) -> dict:
    return {"core_m": TILE_CORE_M, "halo_m": TILE_HALO_M, "points": POINTS_PER_SAMPLE,
            "voxel_m": voxel_m, "features": list(FEATURE_INPUTS)}


def normalise_xyz(xyz: NDArray, box_centre: NDArray, radius: float) -> NDArray[np.float32]:
    """Centred on the tile's box and scaled so the whole box fits the unit sphere.

    A fixed radius (not each sample's own extent) keeps one metre the same size in every tile.
    """
    return ((xyz - box_centre) / radius).astype(np.float32)


@dataclass
class LabelledCloud:
    """Analysis voxels of one cloud with their features and class (-1: unlabelled)."""

    name: str
    xyz: NDArray[np.float32]  # local coordinates, metres
    feats: NDArray[np.float32]  # (V, len(FEATURE_INPUTS))
    labels: NDArray[np.int64]
    # a user's cloud: the file it was read from and how it was labelled (`cloud_source`);
    # None for generated scenes and for clouds of training sets saved before it was recorded
    source: dict | None = None

    def __len__(self) -> int:
        return len(self.xyz)


@dataclass
class TrainingSet:
    train: list[LabelledCloud]
    val: list[LabelledCloud]
    meta: dict = field(default_factory=dict)

    def summary(self) -> dict:
        def counts(clouds: list[LabelledCloud]) -> dict:
            lab = np.concatenate([c.labels for c in clouds]) if clouds else np.zeros(0, int)
            return {CLASS_NAMES[k]: int((lab == k).sum()) for k in CLASS_NAMES}

        return {"n_train_clouds": len(self.train), "n_val_clouds": len(self.val),
                "train_voxels": int(sum(len(c) for c in self.train)),
                "val_voxels": int(sum(len(c) for c in self.val)),
                "train_class_voxels": counts(self.train), "val_class_voxels": counts(self.val),
                **self.meta}


def voxel_majority(inverse: NDArray[np.int64], point_cls: NDArray, n_voxels: int) -> NDArray[np.int64]:
    """Class of each voxel: the most common class of its points (ignored points do not vote)."""
    ok = (point_cls >= 0) & (point_cls < N_CLASSES)
    votes = np.bincount(inverse[ok] * N_CLASSES + point_cls[ok].astype(np.int64),
                        minlength=n_voxels * N_CLASSES).reshape(n_voxels, N_CLASSES)
    out = votes.argmax(axis=1).astype(np.int64)
    out[votes.sum(axis=1) == 0] = IGNORE
    return out


def labelled_from_points(name: str, xyz: NDArray[np.float64], point_cls: NDArray,
                         params: ExtractParams | None = None) -> LabelledCloud:
    """Voxelise and featurise exactly as `aras extract` does, then label each voxel."""
    params = params or ExtractParams()
    local = xyz - np.floor(xyz.min(axis=0))
    grid, feats = analyse_geometry(local, params)
    labels = voxel_majority(grid.inverse, np.asarray(point_cls), len(grid.centres))
    return LabelledCloud(name, grid.centres.astype(np.float32), feature_block(feats, params.voxel_m),
                         labels)


def hold_out_strip(cloud: LabelledCloud, fraction: float
                   ) -> tuple[LabelledCloud, LabelledCloud | None, LabelledCloud | None]:
    """`cloud` cut across its longest horizontal extent: the last `fraction` of its voxels
    along it are held out, as two strips of half that each (None for 0): the first, next to
    what is trained on, to pick a fine-tune's epoch by, the far one to report how it labels
    ground it never saw. Strips rather than voxels drawn at random: a drawn voxel sits beside
    voxels the network trained on, so it reports the fit; and a figure from the strip that
    picked the epoch is the best of several tries, not one measurement."""
    if fraction <= 0:
        return cloud, None, None
    xy = cloud.xyz[:, :2].astype(np.float64)
    xy = xy - xy.mean(axis=0)
    axis = np.linalg.eigh(xy.T @ xy)[1][:, -1]  # the horizontal direction of widest spread
    along = xy @ axis
    start, middle = np.quantile(along, [1.0 - fraction, 1.0 - fraction / 2])

    def part(mask: NDArray[np.bool_], name: str) -> LabelledCloud:
        return LabelledCloud(name, cloud.xyz[mask], cloud.feats[mask], cloud.labels[mask])

    return (part(along <= start, cloud.name),
            part((along > start) & (along <= middle), f"{cloud.name} (selection strip)"),
            part(along > middle, f"{cloud.name} (held-out strip)"))


def training_spec(seed: int, **overrides):
    """A generated scene with wider randomisation than the default: noise, clutter, density."""
    rng = np.random.default_rng(10_000 + seed)
    spec = random_spec(seed, noise_m=float(rng.uniform(0.002, 0.016)),
                       rough_fraction=float(rng.uniform(0.2, 0.45)),
                       debris_height_m=float(rng.uniform(0.5, 2.0)),
                       density_pts_m2=float(rng.uniform(350, 900)),
                       n_bushes=int(rng.integers(1, 8)))
    for k, v in overrides.items():
        setattr(spec, k, v)
    return spec


def generated_cloud(seed: int, params: ExtractParams | None = None, **overrides) -> LabelledCloud:
    """One generated scene as labelled voxels; `overrides` set SlopeSpec fields (e.g. width_m)."""
    scene = generate_slope(training_spec(seed, **overrides), joint_areas=False)
    return labelled_from_points(f"generated-{seed}", scene.xyz, scene.cls, params)


def parse_class_map(text: str | dict | None) -> dict[int, int] | None:
    """'{"2": 4, "5": 2}', a JSON file holding that, a dict, or "aras" (ARAS's own codes 0-4,
    each to itself): source code -> ARAS class; codes not named are ignored (`user_cloud`
    warns of them). None (no map given) stays None, so that `user_cloud` reads ARAS's own
    codes only from a cloud ARAS wrote: an identity map returned here had made every
    caller's "no map" a map, and an ASPRS-coded cloud (1 unclassified, 2 ground) trained as
    joint and vegetation without a word."""
    if text is None:
        return None
    if isinstance(text, str) and text.strip().lower() == ARAS_MAP_NAME:
        return dict(IDENTITY_MAP)
    if isinstance(text, str) and not text.lstrip().startswith("{") and Path(text).is_file():
        try:
            return parse_class_map(json.loads(Path(text).read_text(encoding="utf-8-sig")))
        except (ValueError, UnicodeDecodeError) as exc:
            raise ValueError(f"{text}: {exc}") from exc
    try:
        raw = json.loads(text) if isinstance(text, str) else text
    except ValueError as exc:
        raise ValueError(f"not JSON ({exc}), not a file and not '{ARAS_MAP_NAME}': "
                         f"{text!r}") from exc
    try:
        mapping = {int(k): _whole(v) for k, v in raw.items()}
    except (AttributeError, TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"class map must be a JSON object of integer codes, got {text!r} "
                         f"({exc})") from exc
    bad = {v for v in mapping.values() if v not in CLASS_NAMES and v != IGNORE}
    if bad:
        raise ValueError(f"class map targets {sorted(bad)} are not ARAS classes "
                         f"({CLASSES_TEXT}, -1 ignore)")
    return mapping


def _whole(value: object) -> int:
    """A class code as given: 1.9 is no code (int() would make it 1 without a word)."""
    if isinstance(value, bool) or not float(value).is_integer():
        raise ValueError(f"{value!r} is not a whole class code")
    return int(value)


def user_cloud(path: str | Path, label_source: str = "classification",
               class_map: dict[int, int] | None = None,
               params: ExtractParams | None = None) -> LabelledCloud:
    """A user's labelled cloud: LAS classification codes or a named extra dimension, mapped
    by `class_map`; without one, read as ARAS's own classes where they are known to be
    (`_check_codes_are_aras`)."""
    path = Path(path)
    cloud = read_cloud(path)
    codes = _label_codes(path, cloud, label_source)
    lookup = np.unique(codes)  # any integer codes (a uint16 field's 1000 was dropped)
    if class_map is None:
        _check_codes_are_aras(path, label_source, lookup.tolist())
    mapping = IDENTITY_MAP if class_map is None else class_map
    to_cls = np.array([mapping.get(int(c), IGNORE) for c in lookup], dtype=np.int64)
    point_cls = to_cls[np.searchsorted(lookup, codes)]
    if not (point_cls >= 0).any():
        named = np.isin(codes, [src for src in mapping])
        if named.any():
            raise InputError(path, f"every class code of its points maps to ignore (-1) in the "
                                   f"mapping {mapping}: nothing to learn from")
        raise InputError(path, f"no point has a class code named in the mapping {mapping}")
    if not (point_cls == JOINT).any():
        raise InputError(path, "no point is labelled joint after mapping: nothing to learn joints from")
    if class_map is not None:
        _warn_of_map_misfits(path, label_source, codes, class_map)
    present = sorted(set(np.unique(point_cls).tolist()) - {IGNORE})
    if len(present) == 1:
        warnings.warn(f"{path}: every labelled point is {CLASS_NAMES[present[0]]} (class "
                      f"{present[0]}) after mapping: this cloud teaches that one class only "
                      "(training on it alone is refused)", stacklevel=2)
    out = labelled_from_points(path.stem, cloud.xyz, point_cls, params)
    if path.is_file():
        out.source = cloud_source(path, label_source, class_map)
    return out


def _label_codes(path: Path, cloud, label_source: str) -> NDArray[np.int64]:  # noqa: ANN001
    """The class codes of every point, from the classification or the extra dimension
    `label_source` names (a float field's NaN: -1); one error naming the file otherwise."""
    if label_source == "classification":
        codes = cloud.classification
        if codes is None:
            raise InputError(path, "has no classification field to train from")
    else:
        if label_source not in cloud.extra:
            have = ", ".join(sorted(cloud.extra)) or "none"
            raise InputError(path, f"has no extra dimension '{label_source}' (extra dimensions: "
                                   f"{have})")
        codes = cloud.extra[label_source]
    raw = np.asarray(codes)
    if raw.dtype.kind == "f" and not np.all(np.isnan(raw) | (raw == np.round(raw))):
        raise InputError(path, f"its '{label_source}' holds values that are not whole class "
                               "codes (a float field?); name a field of class codes")
    return np.where(np.isnan(raw), -1, raw).astype(np.int64) if raw.dtype.kind == "f" \
        else raw.astype(np.int64)


def _check_codes_are_aras(path: Path, label_source: str, held: list[int]) -> None:
    """Without a class map, codes are read as ARAS's own classes only where they are known to
    be: a LAS classification means ASPRS classes (1 unclassified, 2 ground, 3-5 vegetation)
    unless ARAS wrote the file (`aras.lasout.is_aras_las`); `input_classification` is an
    input's classification that ARAS set aside; another extra dimension is the user's own
    field, named as holding the classes. An ASPRS cloud of codes 1-4 only trained as joint,
    vegetation, debris and road without a word."""
    hint = ("give --class-map (class_map in Dagster config), a JSON object from code to "
            "class (-1 ignores a code), e.g. --class-map '{\"1\": 0, \"2\": 4, \"3\": 2}', "
            f"or --class-map {ARAS_MAP_NAME} to declare the codes ARAS's own")
    beyond = sorted(set(held) - set(IDENTITY_MAP))
    if beyond:
        # a survey LAS in ASPRS codes (1 unclassified, 2 ground, ...) read as ARAS's own 0-4
        # made every unclassified point a joint
        raise InputError(path, f"its '{label_source}' holds codes {beyond[:8]} beyond ARAS's own "
                               f"classes 0-4 ({CLASSES_TEXT}): {hint}")
    if label_source == "classification" and not is_aras_las(path):
        why = ("ARAS did not write this cloud (it has no ARAS joint_id / set_id fields), and a "
               "LAS classification holds ASPRS classes (1 unclassified, 2 ground, 3-5 "
               "vegetation)")
    elif label_source == "input_classification":
        why = "it is the classification of the cloud ARAS read, set aside, not ARAS's classes"
    else:
        return
    raise InputError(path, f"its '{label_source}' (codes {held[:8]}) is not known to hold "
                           f"ARAS's classes ({CLASSES_TEXT}): {why}; {hint}")


def _warn_of_map_misfits(path: Path, label_source: str, codes: NDArray[np.int64],
                         class_map: dict[int, int]) -> None:
    """Warn of codes the cloud holds that the map does not name (their points are ignored: a
    forgotten code dropped a class's points without a word), and of codes the map names that
    no point holds (a mistyped code, or another cloud's map; not for the identity map of
    `--class-map aras`, which names every ARAS class whether present or not)."""
    held, counts = np.unique(codes, return_counts=True)
    unnamed = [(int(c), int(n)) for c, n in zip(held, counts, strict=True)
               if int(c) not in class_map]
    if unnamed:
        listed = ", ".join(f"code {c} ({n} points)" for c, n in unnamed[:8])
        more = f" and {len(unnamed) - 8} more codes" if len(unnamed) > 8 else ""
        warnings.warn(f"{path}: its '{label_source}' holds codes the class map does not name, "
                      f"so their points are ignored: {listed}{more}; name them in the map "
                      "(-1 to ignore them knowingly)", stacklevel=3)
    absent = sorted(set(class_map) - set(held.tolist()))
    if absent and class_map != IDENTITY_MAP:
        warnings.warn(f"{path}: the class map names codes {absent[:8]} that no point's "
                      f"'{label_source}' holds (its codes: {held.tolist()[:12]}): a "
                      "mistyped code, or another cloud's map?", stacklevel=3)


def cloud_source(path: str | Path, label_source: str,
                 class_map: dict[int, int] | None) -> dict:
    """What a user's labelled cloud was read from: the resolved file, its size and SHA-256,
    and the label source and map that labelled it. A saved training set knows its clouds by
    this: by name (the file's stem) alone, sp100/cloud.laz was taken for small/cloud.laz,
    and a cloud relabelled under its name kept its old labels."""
    path = Path(path).resolve()
    with open(path, "rb") as fh:
        digest = hashlib.file_digest(fh, "sha256")
    return {"path": str(path), "size": path.stat().st_size, "sha256": digest.hexdigest(),
            "label_source": label_source,
            "class_map": None if class_map is None else sorted(
                [int(k), int(v)] for k, v in class_map.items())}


def _same_labelled_cloud(a: dict | None, b: dict | None) -> bool:
    """The same file content read the same way (wherever the file lies now)."""
    keys = ("sha256", "label_source", "class_map")
    return a is not None and b is not None and all(a.get(k) == b.get(k) for k in keys)


def add_user_clouds(ts: TrainingSet, clouds: Iterable[LabelledCloud],
                    where: str | Path | None = None) -> tuple[int, int, int]:
    """Add users' labelled clouds to a saved training set `ts` (in place): a cloud already in
    it (the same content, label source and map) is not added twice; one read from a file the
    set holds a cloud of, since changed or labelled another way, replaces that cloud; any
    other is added, whatever its name. Returns (already in it, added, re-read). A set saved
    before the clouds' files were recorded knows them by name only: a cloud of that name is
    taken for the same one, with a warning (`where` names the set in it)."""
    names = list(ts.meta.get("user_clouds", []))
    n_generated = len(ts.train) - len(names)  # users' clouds come after the generated scenes
    held = list(ts.train[n_generated:])
    kept = added = reread = 0
    for c in clouds:
        if any(_same_labelled_cloud(h.source, c.source) for h in held):
            kept += 1
            continue
        if any(h.source is None and h.name == c.name for h in held):
            warnings.warn(f"{where or 'the training set'}: saved before ARAS recorded its "
                          f"labelled clouds' files, it knows '{c.name}' by name only: taken "
                          f"for {c.source['path'] if c.source else c.name} unchecked; if that "
                          "is another cloud, or relabelled since, build a new training set",
                          stacklevel=2)
            kept += 1
            continue
        stale = [h for h in held if h.source is not None and c.source is not None
                 and h.source["path"] == c.source["path"]]
        held = [h for h in held if not any(h is s for s in stale)]
        reread, added = reread + bool(stale), added + (not stale)
        held.append(c)
    ts.train = [*ts.train[:n_generated], *held]
    ts.meta["user_clouds"] = [h.name for h in held]
    ts.meta["user_cloud_files"] = [h.source for h in held]
    return kept, added, reread


TRAIN_SEED_BLOCK = 1_000_000  # training seed s draws scenes s * block + 1, s * block + 2, ...
MAX_SCENES = 999  # so seed 0's scenes (1..999) stay clear of the benches' 1000..9999
VAL_SEED_BASE = 900_000  # held-out generated scenes: never among the training seeds


def training_seeds(seed: int, n_scenes: int) -> list[int]:
    """Generated-scene seeds for training seed `seed`. Disjoint from the validation scenes and
    from the scenes the benches hold out (1000..9999); seed 0 keeps the shipped model's
    scenes 1..n."""
    if seed < 0:
        raise ValueError(f"training seed must be 0 or more (got {seed})")
    if not 0 <= n_scenes <= MAX_SCENES:
        raise ValueError(f"the number of generated scenes must lie in 0..{MAX_SCENES} "
                         f"(got {n_scenes})")
    start = TRAIN_SEED_BLOCK * seed + 1
    return list(range(start, start + n_scenes))


def validation_seeds(n_scenes: int) -> list[int]:
    if not 0 <= n_scenes <= MAX_SCENES:
        raise ValueError(f"the number of held-out scenes must lie in 0..{MAX_SCENES} "
                         f"(got {n_scenes})")
    return list(range(VAL_SEED_BASE + 1, VAL_SEED_BASE + 1 + n_scenes))


def build_training_set(train_seeds: Iterable[int], val_seeds: Iterable[int],
                       user_clouds: Iterable[LabelledCloud] = (),
                       params: ExtractParams | None = None,
                       progress: Callable[[str], None] | None = None,
                       scene_overrides: dict | None = None) -> TrainingSet:
    train, val = [], []
    train_seeds, val_seeds = list(train_seeds), list(val_seeds)
    over = scene_overrides or {}
    for seed in train_seeds:
        train.append(generated_cloud(seed, params, **over))
        if progress:
            progress(f"generated training scene {seed}: {len(train[-1])} voxels")
    for seed in val_seeds:
        val.append(generated_cloud(seed, params, **over))
    users = list(user_clouds)
    train.extend(users)
    meta = {"train_seeds": train_seeds, "val_seeds": val_seeds, "scene_overrides": over,
            "user_clouds": [c.name for c in users],
            "user_cloud_files": [c.source for c in users],
            "voxel_m": (params or ExtractParams()).voxel_m}
    return TrainingSet(train, val, meta)


def save_training_set(ts: TrainingSet, path: str | Path) -> Path:
    arrays: dict[str, NDArray] = {}
    for part in ("train", "val"):
        for i, c in enumerate(getattr(ts, part)):
            arrays[f"{part}_{i}_xyz"], arrays[f"{part}_{i}_feats"] = c.xyz, c.feats
            arrays[f"{part}_{i}_labels"] = c.labels.astype(np.int8)
    meta = {**ts.meta, "names": {p: [c.name for c in getattr(ts, p)] for p in ("train", "val")},
            "sources": {p: [c.source for c in getattr(ts, p)] for p in ("train", "val")}}
    arrays["meta"] = np.array(json.dumps(meta))
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
    return Path(path)


def load_training_set(path: str | Path) -> TrainingSet:
    path = Path(path)
    try:
        data = np.load(path)
        meta = json.loads(str(data["meta"]))
        sources = meta.pop("sources", None) or {}  # absent: saved before it was recorded

        def source(part: str, i: int) -> dict | None:
            known = sources.get(part) or []
            return known[i] if i < len(known) else None

        parts = {p: [LabelledCloud(name, data[f"{p}_{i}_xyz"], data[f"{p}_{i}_feats"],
                                   data[f"{p}_{i}_labels"].astype(np.int64), source(p, i))
                     for i, name in enumerate(meta["names"][p])] for p in ("train", "val")}
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(path, f"not a readable ARAS training set: {exc}") from exc
    meta.pop("names")
    return TrainingSet(parts["train"], parts["val"], meta)
