"""Writing a synthetic scene the way a survey arrives: a LAS/LAZ cloud and its truth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from aras.atomic import atomic_dir
from aras.errors import InputError
from aras.lasout import write_las
from aras.synthetic.slope import GENERATOR, SCENE_CRS, SyntheticScene

LABELS, TRUTH = "labels.npz", "truth.json"


def write_scene(scene: SyntheticScene, out_dir: str | Path, name: str = "cloud.laz") -> dict[str, Path]:
    """The cloud, its per-point labels and its truth, moved into `out_dir` together: a
    failed write leaves no cloud without its truth."""
    out_dir = Path(out_dir)
    _refuse_replacing_other_files(out_dir, (name, LABELS, TRUTH))
    with atomic_dir(out_dir) as tmp:
        write_las(tmp / name, scene.xyz, rgb=scene.rgb, classification=scene.cls,
                  extra={"joint_id": scene.joint_id, "set_id": scene.set_id},
                  crs_wkt=SCENE_CRS)
        with open(tmp / LABELS, "wb") as fh:  # per-point truth in the cloud's order
            np.savez_compressed(fh, cls=scene.cls, joint_id=scene.joint_id, set_id=scene.set_id,
                                facet_id=np.full(len(scene.cls), -1, dtype=np.int32))
        (tmp / TRUTH).write_text(json.dumps(scene.truth, indent=1))
    return {"cloud": out_dir / name, "truth": out_dir / TRUTH, "labels": out_dir / LABELS}


def _refuse_replacing_other_files(out_dir: Path, names: tuple[str, ...]) -> None:
    """Only an earlier generated scene is replaced (its truth.json says it was generated):
    `aras synth --out` a survey's folder must not write over the survey's own cloud."""
    present = [n for n in names if (out_dir / n).exists()]
    if not present:
        return
    try:
        ours = json.loads((out_dir / TRUTH).read_text(encoding="utf-8")).get("generator") \
            == GENERATOR
    except (OSError, ValueError, AttributeError):
        ours = False
    if not ours:
        raise InputError(out_dir / present[0], "exists and is not part of a scene aras synth "
                                               "generated; it would be replaced: choose another --out")
