"""The prepared CUDA check (issue 3): PointNet training and inference on the CPU and on CUDA,
side by side in one process, for a session lent a GPU machine.

    python3 bench/gpu_check.py --out DIR [--train-scenes 3] [--epochs 2] [--threads 16]

On the device machine (its image has torch, numpy, scipy, pandas, pyarrow and tqdm, and no
network; this script needs nothing else), from the copied repo's root:

    PYTHONPATH=. python3 bench/gpu_check.py --out $OUT --threads 16

Here, without CUDA, it runs the CPU half and records that CUDA is absent, so it can be checked
before a lease. Writes DIR/gpu_check.json: torch version and devices; scene generation time;
per device the training wall time, batches per second and held-out accuracy / joint IoU (same
seed, same samples); per device the shipped weights' inference time and voxels per second on a
held-out scene, features excluded; and the share of voxels whose CPU and CUDA labels agree.
COLMAP's PatchMatch is not checked here: it needs a CUDA build of pycolmap, which the PyPI
wheel is not and the device image does not hold (BENCHMARKS.md section 5).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aras.atomic import atomic_path  # noqa: E402
from aras.pointnet.dataset import build_training_set  # noqa: E402
from aras.pointnet.device import cuda_usable  # noqa: E402
from aras.pointnet.infer import predict_probabilities  # noqa: E402
from aras.pointnet.labeller import SHIPPED_WEIGHTS  # noqa: E402
from aras.pointnet.model import load_bundle  # noqa: E402
from aras.pointnet.train import TrainConfig, train_model  # noqa: E402

VAL_SEED = 900_001  # a held-out generated scene: never among the training seeds


def synchronise(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def train_on(ts, device: str, epochs: int, threads: int, width: str) -> dict:
    cfg = TrainConfig(epochs=epochs, threads=threads, seed=0, width=width,
                      name=f"gpu-check-{width}")
    t0 = time.perf_counter()
    bundle, history = train_model(ts, cfg, device)
    synchronise(device)
    wall = time.perf_counter() - t0
    batches = sum(row["n_batches"] for row in history.epochs)
    train_s = sum(row["epoch_s"] for row in history.epochs)
    val = bundle.metrics["val"]
    return {"device": device, "width": width, "wall_s": round(wall, 2),
            "batches_per_s": round(batches / max(train_s, 1e-9), 2), "epochs": history.epochs,
            "val_accuracy": val.get("accuracy"), "val_joint_iou": val.get("joint_iou")}


def infer_on(cloud, device: str, repeats: int = 3) -> tuple[dict, np.ndarray]:
    bundle = load_bundle(SHIPPED_WEIGHTS, torch.device(device))
    predict_probabilities(bundle.model, cloud.xyz, cloud.feats, bundle.inputs, device)  # warm-up
    times = []
    for _ in range(repeats):
        synchronise(device)
        t0 = time.perf_counter()
        prob = predict_probabilities(bundle.model, cloud.xyz, cloud.feats, bundle.inputs, device)
        synchronise(device)
        times.append(time.perf_counter() - t0)
    best = min(times)
    return ({"device": device, "voxels": len(cloud), "seconds": [round(t, 3) for t in times],
             "voxels_per_s": round(len(cloud) / best)}, prob.argmax(axis=1))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--train-scenes", type=int, default=3)
    ap.add_argument("--epochs", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    ap.add_argument("--wide", action="store_true", help="also train the wide variant on CUDA")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cuda = cuda_usable()
    devices = ["cpu"] + (["cuda"] if cuda else [])
    report: dict = {"torch": torch.__version__, "python": platform.python_version(),
                    "cuda": cuda, "cuda_device": torch.cuda.get_device_name(0) if cuda else None,
                    "threads": args.threads}
    t0 = time.perf_counter()
    ts = build_training_set(range(1, 1 + args.train_scenes), [VAL_SEED])
    report["scenes_s"] = round(time.perf_counter() - t0, 1)
    report["training_set"] = {"train_voxels": sum(len(c) for c in ts.train),
                              "val_voxels": sum(len(c) for c in ts.val)}
    report["training"] = [train_on(ts, d, args.epochs, args.threads, "slim") for d in devices]
    if args.wide and cuda:
        report["training"].append(train_on(ts, "cuda", args.epochs, args.threads, "wide"))
    labels = {}
    report["inference"] = []
    for d in devices:
        row, labels[d] = infer_on(ts.val[0], d)
        report["inference"].append(row)
    if cuda:
        report["cpu_cuda_label_agreement"] = float(np.mean(labels["cpu"] == labels["cuda"]))
    args.out.mkdir(parents=True, exist_ok=True)
    with atomic_path(args.out / "gpu_check.json") as tmp:
        tmp.write_text(json.dumps(report, indent=1))
    for row in report["training"]:
        print(f"train {row['width']} on {row['device']}: {row['wall_s']} s, "
              f"{row['batches_per_s']} batches/s, held-out accuracy {row['val_accuracy']:.3f}, "
              f"joint IoU {row['val_joint_iou']:.3f}")
    for row in report["inference"]:
        print(f"infer on {row['device']}: {row['voxels_per_s']:,} voxels/s ({row['voxels']:,})")
    if cuda:
        print(f"CPU and CUDA labels agree on {report['cpu_cuda_label_agreement']:.2%} of voxels")
    else:
        print("CUDA not available here: the CPU half only")
    return 0


if __name__ == "__main__":
    sys.exit(main())
