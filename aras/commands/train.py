"""`aras train`: train the PointNet labeller, or fine-tune it on a user's labelled cloud.

    aras train --out retrain/pointnet-slim.pt                   # the shipped model's recipe
    aras train --finetune mine.laz --from data/models/pointnet-slim-v1.pt --out mine.pt

Writes the weights, a metrics JSON beside them (same name, .json) and a training-curve PNG
(same name, -curve.png).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from aras.atomic import check_output_file
from aras.commands.options import add_device_option
from aras.pointnet import HOLDOUT, MIX_SCENES

SCENES = 24  # generated training scenes of a training from scratch (the shipped model's)
HELP = "train the PointNet joint labeller (or fine-tune it on your own labelled cloud)"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help=HELP, description=HELP + ". Writes WEIGHTS.pt, WEIGHTS.json "
                       "(metrics) and WEIGHTS-curve.png.")
    p.add_argument("--out", type=Path, required=True, help="weights file to write (.pt)")
    p.add_argument("--scenes", type=int, default=None,
                   help=f"generated training scenes (default {SCENES}, at most 999); not with "
                        "--finetune, which mixes in --mix-scenes generated scenes instead")
    p.add_argument("--val-scenes", type=int, default=2,
                   help="held-out generated scenes (default 2, at most 999)")
    p.add_argument("--labelled", type=Path, nargs="*", default=[],
                   help="your labelled clouds (LAS/LAZ) to add to the training set")
    p.add_argument("--label-source", default="classification",
                   help="'classification' or the name of an extra dimension holding the classes")
    p.add_argument("--class-map", default=None,
                   help="JSON {source code: ARAS class}, inline or a .json file, or 'aras' "
                        "(the codes are ARAS's own); ARAS classes 0 other rock, 1 joint, "
                        "2 vegetation, 3 debris, 4 road/bench floor, -1 ignore; codes the map "
                        "does not name are ignored, with a warning naming them (default: none: "
                        "codes are read as ARAS's 0-4 from the classification of a LAS ARAS "
                        "wrote (aras synth, aras extract's labelled.laz) and from an extra "
                        "dimension --label-source names, input_classification aside; another "
                        "cloud's classification, or codes beyond 0-4, is refused)")
    p.add_argument("--finetune", type=Path, default=None, metavar="CLOUD",
                   help="fine-tune on this labelled cloud instead of training from scratch")
    p.add_argument("--from", dest="from_weights", type=Path, default=None, metavar="WEIGHTS",
                   help="weights to fine-tune (default: the shipped model)")
    p.add_argument("--mix-scenes", type=int, default=None,
                   help="generated scenes mixed into fine-tuning so the model keeps what it knew "
                        f"(default {MIX_SCENES})")
    p.add_argument("--holdout", type=float, default=None,
                   help="share of the fine-tune's cloud set aside at one end of its longest "
                        "extent, as two strips: the nearer picks the epoch kept, the far one "
                        f"reports the fit before and after (default {HOLDOUT:g}; 0 trains on all "
                        "of it and reports the fit to it)")
    p.add_argument("--width", choices=["slim", "wide"], default=None,
                   help="network width (default slim; a fine-tune keeps its model's)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the weights file --out names when it exists already")
    p.add_argument("--epochs", type=int, default=None,
                   help="epochs (default 8; 4 when fine-tuning)")
    p.add_argument("--lr", type=float, default=None, help="learning rate (default 3e-3; 5e-4 "
                   "when fine-tuning)")
    p.add_argument("--batch-size", type=int, default=12, help="tiles per batch (default 12)")
    p.add_argument("--tilt-deg", type=float, default=0.0,
                   help="random tilt about horizontal axes in augmentation (default 0)")
    p.add_argument("--time-budget-min", type=float, default=0.0,
                   help="stop after the epoch that passes this many minutes (0: no limit)")
    add_device_option(p, "where it trains")
    p.add_argument("--threads", type=int, default=2, help="CPU threads for torch (default 2)")
    p.add_argument("--training-set", type=Path, default=None,
                   help="a saved training set (.npz) to use, or to write when it does not exist")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the weights, the sampling and the generated scenes: seed S "
                        "trains on scenes S*1000000+1.. (0: scenes 1..N, the shipped model's); "
                        "never the benches' held-out scenes (1000..9999)")
    p.set_defaults(func=run)


def _paths(out: Path) -> tuple[Path, Path]:
    return out.with_suffix(".json"), out.with_name(out.stem + "-curve.png")


def _check_outputs(out: Path, overwrite: bool) -> None:
    """Before any work: weights already there are replaced only with --overwrite, and never
    a model version's (`<family>-v<N>.pt`, the model store's names: surveys record the name
    they were labelled with, and a version names one set of weights); the metrics JSON and
    curve beside them only when they are an earlier training's (a cloud's georeference JSON
    of the same name, `aras ingest`'s, was overwritten, so a cloud without north then read as
    georeferenced)."""
    from aras.errors import InputError

    check_output_file(out, (".pt",))
    for beside in _paths(out):
        check_output_file(beside)
    from resources.model import VERSIONED_NAME, ModelStore

    version = VERSIONED_NAME.fullmatch(out.name)
    if out.exists() and version:
        free = out.with_name(ModelStore(root=str(out.parent)).next_name(version.group(1)) + ".pt")
        raise InputError(out, f"is the model version '{out.stem}': surveys labelled with it "
                              "record that name; so that a version names one set of weights, "
                              "they are never replaced (not even with --overwrite); write a "
                              f"new version, e.g. --out {free}")
    if out.exists() and not overwrite:
        raise InputError(out, "exists already; give --overwrite to replace it, or another --out")
    metrics, curve = _paths(out)
    if metrics.exists() and not _is_training_metrics(metrics):
        raise InputError(metrics, f"exists and is not the metrics of a training, but the metrics "
                                  f"of {out.name} would be written there; choose another --out")
    if curve.exists() and not out.exists():
        raise InputError(curve, f"exists, but no {out.name} beside it: the training curve would "
                                "replace it; choose another --out")


def _check_mode_flags(args: argparse.Namespace) -> None:
    """Flags of the other kind of training are refused, not ignored: --from, --mix-scenes
    and --holdout without --finetune trained a fresh model, and --scenes with it was
    dropped (a fine-tune mixes in --mix-scenes generated scenes)."""
    from aras.errors import InputError

    if args.finetune is not None:
        if args.scenes is not None:
            raise InputError(None, "--scenes is for training from scratch; a fine-tune mixes "
                                   f"in --mix-scenes generated scenes (default {MIX_SCENES}): "
                                   f"give --mix-scenes {args.scenes} instead")
        return
    given = [flag for flag, value in (("--from", args.from_weights),
                                      ("--mix-scenes", args.mix_scenes),
                                      ("--holdout", args.holdout)) if value is not None]
    if given:
        verb = "is" if len(given) == 1 else "are"
        raise InputError(None, f"{', '.join(given)} {verb} for a fine-tune (--finetune CLOUD); "
                               "without it a model is trained from scratch")


def _is_training_metrics(path: Path) -> bool:
    try:
        return "train_time_s" in json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, TypeError):
        return False


def run(args: argparse.Namespace) -> int:
    from aras.errors import InputError
    from aras.pointnet.dataset import (
        add_user_clouds,
        build_training_set,
        load_training_set,
        parse_class_map,
        save_training_set,
        training_seeds,
        user_cloud,
        validation_seeds,
    )
    from aras.pointnet.device import resolve_device
    from aras.pointnet.labeller import SHIPPED_WEIGHTS
    from aras.pointnet.model import load_bundle, save_bundle, write_metrics
    from aras.pointnet.train import (
        TrainConfig,
        check_train_settings,
        finetune_model,
        plot_history,
        train_model,
    )

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    _check_outputs(args.out, args.overwrite)
    _check_mode_flags(args)
    scenes = SCENES if args.scenes is None else args.scenes
    if not args.finetune and not args.labelled and not scenes and (
            args.training_set is None or not args.training_set.exists()):
        raise InputError(None, "nothing to train on: --scenes 0 and no --labelled cloud or "
                               "saved --training-set")
    if args.finetune is not None and args.training_set is not None:
        raise InputError(args.training_set, "--training-set is for training from scratch; a "
                                            "fine-tune builds its own from --finetune and "
                                            "--mix-scenes (drop one of the two)")
    check_train_settings({name: getattr(args, name) for name in (
        "epochs", "lr", "batch_size", "threads", "tilt_deg", "time_budget_min", "holdout")},
        label=lambda name: "--" + name.replace("_", "-"))
    finetune = args.finetune is not None
    mix_scenes = MIX_SCENES if args.mix_scenes is None else args.mix_scenes
    try:
        train_seeds = training_seeds(args.seed, mix_scenes if finetune else scenes)
        val_seeds = validation_seeds(args.val_scenes)
    except ValueError as exc:
        raise InputError(None, f"--seed, --scenes, --mix-scenes, --val-scenes: {exc}") from exc
    try:
        class_map = parse_class_map(args.class_map)
    except ValueError as exc:
        raise InputError(None, f"--class-map: {exc}") from exc
    device = resolve_device(args.device)
    init = load_bundle(args.from_weights or SHIPPED_WEIGHTS, device) if finetune else None
    width = args.width or (init.model.config.width if init is not None else "slim")
    if init is not None and width != init.model.config.width:
        raise InputError(None, f"--width {width}: a fine-tune keeps the width of the model it "
                               f"starts from ({init.name} is {init.model.config.width})")
    users = [user_cloud(p, args.label_source, class_map) for p in args.labelled]
    own = user_cloud(args.finetune, args.label_source, class_map) if finetune else None
    if args.training_set is not None and args.training_set.exists() and not finetune:
        ts = load_training_set(args.training_set)
        if (ts.meta.get("train_seeds"), ts.meta.get("val_seeds")) != (train_seeds, val_seeds):
            raise InputError(args.training_set, "was built from other generated scenes than "
                                                "--seed, --scenes and --val-scenes name; give "
                                                "the same ones, or another --training-set")
        # by file content and labelling, not name: a rerun added them a second time, and by
        # name sp100/cloud.laz was taken for small/cloud.laz
        kept, added, reread = add_user_clouds(ts, users, args.training_set)
        said = [f"{kept} labelled cloud(s) already in it" if kept else "",
                f"{added} added" if added else "",
                f"{reread} re-read (changed, or labelled another way, since it was saved)"
                if reread else ""]
        said = [part for part in said if part]
        log(f"training set from {args.training_set}" + (f" ({'; '.join(said)})" if said else ""))
    else:
        ts = build_training_set(train_seeds, val_seeds, users, progress=log)
        if args.training_set is not None and not finetune:
            save_training_set(ts, args.training_set)
    cfg = TrainConfig(width=width,
                      epochs=args.epochs if args.epochs is not None else (4 if finetune else 8),
                      lr=args.lr if args.lr is not None else (5e-4 if finetune else 3e-3),
                      batch_size=args.batch_size,
                      tilt_deg=args.tilt_deg, time_budget_s=args.time_budget_min * 60,
                      seed=args.seed, threads=args.threads, name=args.out.stem)
    if own is not None:
        bundle, history = finetune_model(init, own, ts, cfg, device,
                                         HOLDOUT if args.holdout is None else args.holdout, log)
        bundle.metrics["finetune_cloud"] = str(args.finetune)
    else:
        bundle, history = train_model(ts, cfg, device, log=log)
    metrics_path, curve_path = _paths(args.out)
    save_bundle(bundle, args.out)
    # with the time written, as the model store's own: weights written into a store as its
    # next version (as `_check_outputs` advises) are its "latest"
    write_metrics(metrics_path, args.out.stem, bundle.metrics)
    plot_history(history, curve_path)
    val = bundle.metrics.get("val", {})
    print(f"{args.out}: {bundle.metrics['epochs_run']} epochs in {bundle.metrics['train_time_s']} s "
          f"(kept epoch {bundle.metrics['epoch_kept']}); held-out scenes: accuracy "
          f"{val.get('accuracy', float('nan')):.4f}, joint IoU "
          f"{val.get('joint_iou', float('nan')):.4f}")
    if own is not None:
        before, after = (bundle.metrics[k] for k in ("finetune_cloud_fit_before",
                                                     "finetune_cloud_fit"))
        print(f"{bundle.metrics['finetune_judged_on']}: accuracy {before['accuracy']:.4f} -> "
              f"{after['accuracy']:.4f}, joint IoU {before['joint_iou']:.4f} -> "
              f"{after['joint_iou']:.4f} (before -> after the fine-tune)")
    print(f"wrote {args.out}, {metrics_path}, {curve_path}", file=sys.stderr)
    return 0
