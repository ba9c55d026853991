"""`aras extract CLOUD --out DIR`: joint sets, joints and spacing from a point cloud."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from aras.atomic import refuse_overwriting
from aras.commands.options import (
    add_extract_options,
    add_labeller_options,
    extract_params,
    labeller_from_args,
    warn_if_unreferenced,
)
from aras.commands.progress import PHOTO_UNITS, progress_bar, quiet_colmap
from aras.errors import InputError
from aras.io import read_cloud
from aras.outputs import LABELLED_CLOUD, format_set_table, write_extraction
from aras.pipeline import ExtractParams, extract_joints

PHOTO_CLOUD_FILES = ("cloud.laz", "cloud.json")
HELP = ("find joints, joint sets and spacing in a point cloud (LAS/LAZ, PLY, PCD, E57, XYZ/CSV/TXT, "
        "Leica PTS)")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("extract", help=HELP, description=HELP + ". Writes sets.parquet, "
                       "joints.parquet, spacing.parquet, labelled.laz and stereonet.png into DIR.")
    p.add_argument("cloud", type=Path, help="the survey's point cloud, or a folder of geotagged "
                   "photos (reconstructed first, as `aras ingest` does)")
    p.add_argument("--gcp", type=Path, default=None, help="ground control points CSV (photos "
                   "only; as `aras ingest --gcp`)")
    p.add_argument("--gcp-crs", default=None, metavar="CRS",
                   help="the CRS of the GCP coordinates (as `aras ingest --gcp-crs`)")
    p.add_argument("--out", type=Path, required=True, help="output folder (created)")
    add_labeller_options(p)
    p.add_argument("--no-labelled-cloud", action="store_true", help="skip labelled.laz")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_extract_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    params = extract_params(args)
    refuse_overwriting(args.cloud, args.out, [LABELLED_CLOUD])  # before the work, not after
    if args.gcp is not None and not args.cloud.is_dir():
        raise InputError(args.gcp, f"--gcp is for a folder of photos; {args.cloud} is a point "
                                   "cloud, whose georeference is its own (nothing would use it)")
    if args.cloud.is_dir():
        from aras.atomic import scratch_folder
        from aras.photogrammetry.sfm import colmap_still_running

        with scratch_folder(args.out.parent, ".aras-photos-", colmap_still_running) as tmp:
            cloud = _cloud_from_photos(args.cloud, tmp, args.gcp, args.gcp_crs, quiet=args.quiet)
            dense = {name: tmp / name for name in PHOTO_CLOUD_FILES
                     if (tmp / name).exists()}  # the dense cloud joins the results
            return _extract_and_write(args, params, cloud, also=dense)
    return _extract_and_write(args, params, read_cloud(args.cloud))


def _extract_and_write(args: argparse.Namespace, params: ExtractParams, cloud,
                       also: dict[str, Path] | None = None) -> int:
    labeller = labeller_from_args(args)
    warn_if_unreferenced(cloud)
    with progress_bar(args.quiet) as bar:
        result = extract_joints(cloud, params, labeller, progress=bar)
    written = write_extraction(result, cloud, args.out, labelled_cloud=not args.no_labelled_cloud,
                               also=also)
    print(f"{args.cloud}: {len(cloud):,} points, {len(result.joints)} joints, "
          f"{len(result.sets)} sets (labeller {result.labeller})")
    print(format_set_table(result.sets, result.spacing))
    print("stage times (s): " + json.dumps(result.timings_s))
    print(f"wrote {', '.join(sorted(written))} to {args.out}", file=sys.stderr)
    return 0


def _cloud_from_photos(images: Path, out: Path, gcp: Path | None, gcp_crs: str | None,
                       quiet: bool):
    """Photos -> dense cloud (cloud.laz + cloud.json in `out`), read back and marked
    georeferenced or not."""
    from aras.photogrammetry.ingest import ingest_images

    quiet_colmap()
    target = out / "cloud.laz"
    with progress_bar(quiet, PHOTO_UNITS) as bar:
        ingest_images(images, target, gcp=gcp, gcp_crs=gcp_crs, progress=bar)
    return read_cloud(target)  # not georeferenced when the JSON beside it says so
