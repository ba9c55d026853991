"""Command-line flags shared by commands that run the extraction chain."""

from __future__ import annotations

import argparse
from dataclasses import fields
from pathlib import Path

from aras.pipeline import ExtractParams

CHOICES = {"segmentation": ["region", "dbscan"], "set_method": ["watson", "dbscan"]}
HELP = {"sparse_surfaces": "also grow planes on sparse joint surfaces region growing cannot "
                           "link (with --segmentation region only) ",
        "coplanar_exposures": "also claim sparse exposures of a fitted plane anywhere on the "
                              "face (a persistent joint seen edge-on elsewhere) ",
        "max_rmse_ratio": "a plane scattering more than this times a typical joint is broken "
                          "rock, and an exposure claimed for a joint may scatter no more; 0 "
                          "keeps every plane and every exposure ",
        "sets_eps": "sin^2 radius of the dissertation's set DBSCAN (--set-method dbscan "
                    "only) ",
        "sets_min_joints": "joints a set needs (--set-method dbscan only) ",
        "dbscan_eps_m": "(--segmentation dbscan only) ",
        "dbscan_min_points": "(--segmentation dbscan only) ",
        "voxel_m": "analysis voxel (m): a cloud sparser than this gets 1.5 x its point spacing "}


def add_extract_options(parser: argparse.ArgumentParser, note: str = "") -> None:
    """One flag per ExtractParams field (--voxel-m, --segmentation, ...), library defaults."""
    defaults = ExtractParams()
    for f in fields(ExtractParams):
        value = getattr(defaults, f.name)
        flag = "--" + f.name.replace("_", "-")
        if isinstance(value, bool):
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=value,
                                help=f"{note}{HELP.get(f.name, '')}(default {value})")
            continue
        parser.add_argument(flag, type=type(value), default=value,
                            choices=CHOICES.get(f.name),
                            help=f"{note}{HELP.get(f.name, '')}(default {value})")


def add_labeller_options(parser: argparse.ArgumentParser) -> None:
    """--labeller, --weights and --device: which labeller, and where PointNet runs."""
    parser.add_argument("--labeller", choices=["geometric", "pointnet"], default=None,
                        help="joint / non-joint labeller (default: pointnet when its weights "
                             "exist)")
    parser.add_argument("--weights", type=Path, default=None, help="PointNet weights file")
    add_device_option(parser, "where PointNet labels")


def device_choice(value: str) -> str:
    """cpu, cuda, cuda:N or auto: checked when the command line is read, not deep in a run."""
    if value in ("cpu", "cuda", "auto") or (value.startswith("cuda:") and value[5:].isdigit()):
        return value
    raise argparse.ArgumentTypeError(f"unknown device '{value}' (cpu, cuda, cuda:N or auto)")


def add_device_option(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument("--device", type=device_choice, default="cpu",
                        help=f"{what}: cpu (default), cuda (the CPU, with a warning, when no GPU "
                             "works), cuda:N or auto")


def labeller_from_args(args: argparse.Namespace):  # noqa: ANN201 - aras.labelling.Labeller
    from aras.labelling import make_labeller

    return make_labeller(args.labeller, args.weights, args.device)


def extract_params(args: argparse.Namespace) -> ExtractParams:
    """The flags as ExtractParams, checked before any cloud is read."""
    params = ExtractParams(**{f.name: getattr(args, f.name) for f in fields(ExtractParams)})
    params.validate({f.name: "--" + f.name.replace("_", "-") for f in fields(ExtractParams)})
    return params


def warn_if_unreferenced(cloud) -> None:  # noqa: ANN001 - aras.io.PointCloud
    """Say it on the terminal too: the tables' blank dip directions are easy to miss."""
    import sys

    if not cloud.georeferenced:
        print(f"warning: {cloud.source} is not georeferenced (an arbitrary frame, no north): "
              "dip directions are left blank; a reconstruction from photos without GPS has no "
              "scale or up either, so its spacings, areas and dips are in the model's own units "
              "and axes", file=sys.stderr)


def add_photo_frame_options(p: argparse.ArgumentParser, prefix: str = "") -> None:
    """The frame of a cloud made from photos, for `aras ingest` and `aras extract PHOTOS`
    alike (the survey_root resource's photo_frame and photo_allow_unreferenced); `prefix`
    says when they apply where the command takes clouds too."""
    p.add_argument("--frame", choices=("utm", "enu"), default="utm",
                   help=f"{prefix}the cloud's coordinates, the photos' UTM zone (grid north; "
                        "default) or local East-North-Up about their median GPS position (true north; "
                        "the LAZ then holds no CRS, the JSON says where the origin is)")
    p.add_argument("--allow-unreferenced", action="store_true",
                   help=f"{prefix}reconstruct photos without GPS in an arbitrary frame "
                        "(marked not georeferenced)")
