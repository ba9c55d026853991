"""`aras extract CLOUD --out DIR`: joint sets, joints and spacing from a point cloud."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import fields
from pathlib import Path

from aras.commands.progress import ProgressBar
from aras.io import read_cloud
from aras.labelling import make_labeller
from aras.outputs import format_set_table, write_extraction
from aras.pipeline import ExtractParams, extract_joints

HELP = "find joints, joint sets and spacing in a point cloud (LAS/LAZ, PLY, PCD, E57, XYZ/CSV)"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("extract", help=HELP, description=HELP + ". Writes sets.parquet, "
                       "joints.parquet, spacing.parquet, labelled.laz and stereonet.png into DIR.")
    p.add_argument("cloud", type=Path, help="the survey's point cloud")
    p.add_argument("--out", type=Path, required=True, help="output folder (created)")
    p.add_argument("--labeller", choices=["geometric", "pointnet"], default=None,
                   help="joint / non-joint labeller (default: pointnet when its weights exist)")
    p.add_argument("--weights", type=Path, default=None, help="PointNet weights file")
    p.add_argument("--no-labelled-cloud", action="store_true", help="skip labelled.laz")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    defaults = ExtractParams()
    for f in fields(ExtractParams):
        flag = "--" + f.name.replace("_", "-")
        p.add_argument(flag, type=type(getattr(defaults, f.name)), default=getattr(defaults, f.name),
                       help=f"(default {getattr(defaults, f.name)})")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    params = ExtractParams(**{f.name: getattr(args, f.name) for f in fields(ExtractParams)})
    cloud = read_cloud(args.cloud)
    labeller = make_labeller(args.labeller, args.weights)
    bar = None if args.quiet else ProgressBar(len(cloud))
    result = extract_joints(cloud, params, labeller, progress=bar)
    if bar is not None:
        bar.close()
    written = write_extraction(result, cloud, args.out, labelled_cloud=not args.no_labelled_cloud)
    print(f"{args.cloud}: {len(cloud):,} points, {len(result.joints)} joints, "
          f"{len(result.sets)} sets (labeller {result.labeller})")
    print(format_set_table(result.sets, result.spacing))
    print("stage times (s): " + json.dumps(result.timings_s))
    print(f"wrote {', '.join(sorted(written))} to {args.out}", file=sys.stderr)
    return 0
