"""Writing a synthetic scene the way a survey arrives: a LAS/LAZ cloud and its truth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from aras.atomic import atomic_path
from aras.lasout import write_las
from aras.synthetic.slope import SyntheticScene


def write_scene(scene: SyntheticScene, out_dir: str | Path, name: str = "cloud.laz") -> dict[str, Path]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cloud = write_las(out_dir / name, scene.xyz, rgb=scene.rgb, classification=scene.cls,
                      extra={"joint_id": scene.joint_id, "set_id": scene.set_id})
    labels = out_dir / "labels.npz"  # per-point truth in the cloud's order, as scorers expect
    with atomic_path(labels) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, cls=scene.cls, joint_id=scene.joint_id, set_id=scene.set_id,
                                facet_id=np.full(len(scene.cls), -1, dtype=np.int32))
    truth = out_dir / "truth.json"
    with atomic_path(truth) as tmp:
        tmp.write_text(json.dumps(scene.truth, indent=1))
    return {"cloud": cloud, "truth": truth, "labels": labels}
