"""Model store (versioned PointNet weights) and the compute device for training and labelling."""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from dagster import ConfigurableResource
from pydantic import PrivateAttr

from aras.atomic import atomic_path
from aras.errors import InputError

if TYPE_CHECKING:  # torch and the network are imported where a step uses them, not at load
    import torch

    from aras.pointnet.model import ModelBundle

VERSIONED_NAME = re.compile(r"(.+)-v(\d+)\.pt")  # `<family>-v<N>.pt`: a published version
LABELLER_TAG = "aras/labeller"  # run tags: the labeller a run's `point_labels` used ...
LABELLER_SHA_TAG = "aras/labeller_sha256"  # ... and a short sha256 of its weights ("": none)


@dataclass(frozen=True)
class LabellerIdentity:
    """What tells labellers apart: the name a survey records (`pointnet-slim-v1`, the weights'
    file name; `geometric-v2`) and a short sha256 of the weights' file (None: no weights, the
    geometric labeller). A name alone does not identify weights: a fresh model store
    (ARAS_MODEL_STORE) publishes its first model as `pointnet-slim-v1`, the shipped model's
    name, and its surveys recorded the same labeller as those the shipped model labelled."""

    name: str
    sha256: str | None = None

    def __str__(self) -> str:
        return self.name if self.sha256 is None else f"{self.name} (sha256 {self.sha256})"

    def tags(self) -> dict[str, str]:
        return {LABELLER_TAG: self.name, LABELLER_SHA_TAG: self.sha256 or ""}

    @classmethod
    def recorded(cls, name: str, tags: dict[str, str] | None) -> LabellerIdentity:
        """The identity a survey recorded: the `labeller` name of its `point_labels`
        materialisation, and the weights' hash its run's tags hold where they name that same
        labeller (None for a run from before the hash was recorded)."""
        tags = tags or {}
        sha = tags.get(LABELLER_SHA_TAG) if tags.get(LABELLER_TAG) == name else None
        return cls(name, sha or None)

    def differs_from(self, recorded: LabellerIdentity) -> bool:
        """Another labeller than `recorded`: another name, or the same name with other weights.
        A survey whose record holds no hash (labelled before it was recorded) is compared by
        name only, so an upgrade re-labels nothing by itself."""
        return self.name != recorded.name or (
            self.sha256 is not None and recorded.sha256 is not None
            and self.sha256 != recorded.sha256)


class ModelStore(ConfigurableResource):
    """A folder of versioned weights: `<family>-v<N>.pt` with `<family>-v<N>.json` metrics.

    Versions only grow and files are never overwritten, so the model name a labelled survey
    records (e.g. `pointnet-slim-v3`) points at the weights that labelled it within one store.
    Across stores it does not (the shipped model and a fresh ARAS_MODEL_STORE's first model are
    both `pointnet-slim-v1`), so a labelling run also records the weights' hash
    (`LabellerIdentity`, `record_labeller`), and the schedule compares both.
    """

    root: str = str(Path(__file__).resolve().parents[1] / "data" / "models")
    # the run this resource was set up for (None outside a run: a schedule tick, a sensor)
    _instance: object = PrivateAttr(default=None)
    _run_id: str | None = PrivateAttr(default=None)

    def setup_for_execution(self, context) -> None:  # noqa: ANN001 - dagster's context type
        run = getattr(context, "run", None)
        self._instance, self._run_id = context.instance, run.run_id if run is not None else None

    def record_labeller(self, identity: LabellerIdentity) -> None:
        """Tag the run this resource serves with the labeller and its weights' hash
        (`LABELLER_TAG`, `LABELLER_SHA_TAG`): the survey's `point_labels` records the name,
        and the schedule reads the hash from the tags of the run that labelled it, whichever
        way the run was launched (sensor, schedule, backfill, the UI, in-process)."""
        if self._instance is not None and self._run_id:
            self._instance.add_run_tags(self._run_id, identity.tags())  # type: ignore[attr-defined]

    def _root(self) -> Path:
        return Path(self.root)

    def versions(self, family: str = "pointnet-slim") -> list[int]:
        found = (VERSIONED_NAME.fullmatch(p.name) for p in self._root().glob(f"{family}-v*.pt"))
        return sorted(int(m.group(2)) for m in found if m and m.group(1) == family)

    def newest(self) -> Path | None:
        """The weights published last, of any family (`<family>-v<N>.pt`), by the time the
        metrics JSON records (`published_ns`); where times tie, the higher version. A store
        copied (`cp -r`, a restored backup) has every file's time of the copy, and "latest"
        became whichever was copied last; so weights that record no time (published before
        it was recorded, or the shipped model) rank below every one that does, by file time
        among themselves."""
        found = [(*_published(p), int(m.group(2)), p) for p in self._root().glob("*-v*.pt")
                 if (m := VERSIONED_NAME.fullmatch(p.name))]
        return max(found, key=lambda f: f[:3])[3] if found else None

    def path(self, name: str) -> Path:
        """The weights of the model `name` (a file name in the store, without `.pt`). A name
        with a path separator or `..` is refused: `../elsewhere/a` resolved outside the store,
        and a survey then recorded a model the store does not hold."""
        _check_model_name(name, self._root())
        p = self._root() / f"{name}.pt"
        if not p.exists():
            raise InputError(p, f"model '{name}' is not in the model store {self._root()}")
        return p

    def weights(self, choice: str) -> Path | None:
        """The weights the `extraction` resource's `model` names: "" the shipped model (None),
        "latest" the one published here last (`newest`, of any family: slim, wide, a
        fine-tune), or a version's name."""
        if not choice:
            return None
        if choice == "latest":
            latest = self.newest()
            if latest is None:
                raise InputError(self._root(), "no model is published in the model store "
                                               "('latest' was asked for)")
            return latest
        return self.path(choice)

    def next_name(self, family: str = "pointnet-slim") -> str:
        v = self.versions(family)
        return f"{family}-v{(v[-1] + 1) if v else 1}"

    def publish(self, bundle: ModelBundle, family: str = "pointnet-slim",
                curve_png: Path | None = None) -> tuple[str, Path]:
        """Store a trained model as the next version, named inside the weights too. The
        version is claimed by linking the finished weights to its name, which fails where that
        name exists: two runs publishing at once took the same name and replaced each other's
        weights (and metrics), so a survey's recorded model no longer named its weights.
        The metrics JSON records when (`write_metrics`, as `aras train` writes it)."""
        from aras.pointnet.model import write_metrics

        _check_model_name(family, self._root())
        name, dest = self._claim(bundle, family)
        write_metrics(dest.with_suffix(".json"), name, bundle.metrics)
        if curve_png is not None:
            with atomic_path(self._root() / f"{name}-curve.png") as tmp:
                shutil.copyfile(curve_png, tmp)
        return name, dest

    def _claim(self, bundle: ModelBundle, family: str) -> tuple[str, Path]:
        from aras.pointnet.model import ModelBundle, save_bundle

        self._root().mkdir(parents=True, exist_ok=True)
        for _ in range(1000):
            name = self.next_name(family)
            dest = self._root() / f"{name}.pt"
            with tempfile.TemporaryDirectory(dir=self._root(), prefix=".publish-") as tmp:
                staged = save_bundle(ModelBundle(bundle.model, name, bundle.inputs,
                                                 bundle.metrics), Path(tmp) / dest.name)
                try:
                    _place_new(staged, dest)
                except FileExistsError:
                    continue  # another run published this version first: take the next
            return name, dest
        raise RuntimeError(f"{self._root()}: no free version of {family} after 1000 tries")


def _check_model_name(name: str, root: Path) -> None:
    if not isinstance(name, str) or not name.strip() or "/" in name or "\\" in name \
            or ".." in name or name.startswith(".") or Path(name).is_absolute():
        raise InputError(root, f"model name {name!r} is not a model of the store: name one by "
                               "its file name in the store without '.pt' (e.g. "
                               "pointnet-slim-v2), with no path separator or '..'")


def _published(weights: Path) -> tuple[bool, int]:
    """(whether the time is recorded, when `weights` was published): its metrics JSON's
    `published_ns`, else the file's time (weights published before the JSON recorded it, or
    without a JSON)."""
    try:
        recorded = json.loads(weights.with_suffix(".json").read_text(encoding="utf-8"))
        return True, int(recorded["published_ns"])
    except (OSError, ValueError, TypeError, KeyError):
        return False, weights.stat().st_mtime_ns


def _place_new(staged: Path, dest: Path) -> None:
    """`staged` at `dest`, never over an existing file (FileExistsError): a hard link, atomic;
    where the file system has none (FAT, exFAT, some shares), an exclusive create and a
    copy, which a reader may see half-written for a moment but no publisher can overwrite."""
    try:
        os.link(staged, dest)
        return
    except FileExistsError:
        raise
    except OSError:  # EPERM / ENOTSUP / EXDEV: no hard links here
        pass
    with open(dest, "xb") as out, open(staged, "rb") as src:
        shutil.copyfileobj(src, out)


class ComputeDevice(ConfigurableResource):
    """`cpu` (default), `cuda` or `auto`; resolved once in setup, cpu when no GPU works."""

    device: str = "cpu"
    threads: int = 2
    _resolved: str = PrivateAttr(default="cpu")

    def setup_for_execution(self, context) -> None:  # noqa: ANN001 - dagster's context type
        """Resolve the device, after refusing a thread count torch cannot take (0 was torch's
        bare RuntimeError, naming no setting)."""
        import torch

        from aras.pointnet.device import resolve_device
        from aras.pointnet.train import check_train_settings

        check_train_settings({"threads": self.threads},
                             label=lambda name: f"the compute_device resource's {name}")
        self._resolved = str(resolve_device(self.device))
        torch.set_num_threads(self.threads)

    def torch_device(self) -> torch.device:
        import torch

        return torch.device(self._resolved)


def labeller_for(extraction, model_store: ModelStore, device: str = "cpu"):  # noqa: ANN001, ANN201
    """The labeller a survey run uses: the `extraction` resource's choice (auto, geometric,
    pointnet) with the weights its `model` names (`ModelStore.weights`). In a run, the run is
    tagged with its identity (`ModelStore.record_labeller`)."""
    labeller, identity = _labeller_and_identity(extraction, model_store, device)
    model_store.record_labeller(identity)
    return labeller


def labeller_identity(extraction, model_store: ModelStore) -> LabellerIdentity:  # noqa: ANN001
    """The identity (name and weights' hash) of the labeller a run would use now."""
    return _labeller_and_identity(extraction, model_store, "cpu")[1]


def _labeller_and_identity(extraction, model_store: ModelStore, device: str):  # noqa: ANN001, ANN202
    from aras.labelling import make_labeller

    choice = None if extraction.labeller == "auto" else extraction.labeller
    weights = None if choice == "geometric" else model_store.weights(extraction.model)
    labeller = make_labeller(choice, weights, device)
    # the PointNet labeller hashed the file it loaded (given weights, else the shipped ones)
    return labeller, LabellerIdentity(labeller.name, getattr(labeller, "sha256", None))
