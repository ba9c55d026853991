"""`aras ingest IMAGES_DIR --out CLOUD.laz`: drone photos to a georeferenced dense cloud."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from aras.commands.options import add_photo_frame_options
from aras.commands.progress import PHOTO_UNITS, progress_bar, quiet_colmap

HELP = "reconstruct a folder of geotagged drone photos into a dense point cloud (LAZ + JSON)"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("ingest", help=HELP, description=HELP + ". Runs pycolmap SfM, aligns to the "
                       "EXIF GPS (gimbal attitude and GCPs where given), then dense stereo.")
    p.add_argument("images", type=Path, help="folder of JPEG / PNG / TIFF photos with EXIF GPS, "
                   "or a survey folder (its images/, with its gcp*.csv unless --gcp is given)")
    p.add_argument("--out", type=Path, required=True, help="output cloud (.laz); its metadata "
                   "goes beside it as .json")
    p.add_argument("--gcp", type=Path, default=None,
                   help="ground control points: CSV name,easting,northing,elevation,image,x,y "
                        "(one row per observation: the GCP's pixel x, y in that photo), in WGS 84 "
                        "/ UTM of the zone the photos' GPS falls in (the JSON's crs says which); "
                        "GCPs the photos contradict are refused by name")
    p.add_argument("--gcp-crs", default=None, metavar="CRS",
                   help="the CRS of the GCP coordinates when not that UTM zone, e.g. "
                        "EPSG:2193 (any projected CRS pyproj reads)")
    add_photo_frame_options(p)
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the reconstruction's random steps (0); COLMAP's two "
                        "threads still order their work by chance, so two runs differ by a "
                        "few points and millimetres")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--colmap-log", action="store_true", help="show COLMAP's own log lines")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from aras.photogrammetry.ingest import ingest_images, reconstruction_notes

    if not args.colmap_log:
        quiet_colmap()
    with progress_bar(args.quiet, PHOTO_UNITS) as bar:
        meta = ingest_images(args.images, args.out, gcp=args.gcp, gcp_crs=args.gcp_crs,
                             allow_unreferenced=args.allow_unreferenced, progress=bar,
                             seed=args.seed, frame=args.frame)
    gps = meta["alignment"].get("gps", {})
    density = meta["density_pts_per_cm2"]
    print(f"{args.images}: {meta['images_registered']} of {meta['images_given']} photos registered; "
          f"{meta['dense']['n_points']:,} dense points"
          + (f", {density:.2f} pts/cm^2" if density is not None else " (density: scale unknown)"))
    if meta["georeferenced"]:
        print(f"georeference: {meta['crs']['description']}; {meta['alignment']['method']}; "
              f"GPS residual RMS {gps.get('rms_3d_m', float('nan')):.2f} m")
        if "gcp" in meta["alignment"]:
            print(f"GCP residual RMS {meta['alignment']['gcp']['rms_3d_m']:.3f} m "
                  f"({meta['alignment']['gcps_used']} GCPs of {meta['gcp_file']})")
    else:
        print("NOT georeferenced: arbitrary frame; dip directions from this cloud mean nothing")
    for note in reconstruction_notes(meta):
        print(f"warning: {note}", file=sys.stderr)
    print("stage times (s): " + json.dumps({k: round(v, 1) for k, v in meta["timings_s"].items()}))
    print(f"wrote {args.out} and {args.out.with_suffix('.json')}", file=sys.stderr)
    return 0
