"""Photos -> cloud -> joint sets on a rendered survey, with time per stage (2 CPU cores).

Renders a facade flight of a generated slope (36 photos, 800x600 by default), runs
`ingest_images` (with or without the rendered GCPs), then the joint pipeline, and compares
camera centres and joint-set orientations with the scene's truth. Prints a JSON summary.

    .venv/bin/python bench/bench_photogrammetry.py --out /tmp/pg_bench [--gcp] [--seed 3]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--cols", type=int, default=12)
    ap.add_argument("--rows", type=int, default=3)
    ap.add_argument("--width", type=int, default=800, help="photo width in pixels")
    ap.add_argument("--height", type=int, default=600, help="photo height in pixels")
    ap.add_argument("--up-row", type=float, default=None, metavar="PITCH_DEG",
                    help="add a low row with the gimbal raised by PITCH_DEG (overhang undersides)")
    ap.add_argument("--gcp", action="store_true", help="refine with the rendered GCPs")
    ap.add_argument("--labeller", choices=("auto", "geometric", "pointnet"), default="auto",
                    help="as `aras extract --labeller` (auto: PointNet when its weights exist)")
    ap.add_argument("--reuse", action="store_true",
                    help="keep the survey and dense cloud already in --out; rerun the joints only")
    args = ap.parse_args()

    from aras.io import read_cloud
    from aras.labelling import make_labeller
    from aras.photogrammetry.ingest import ingest_images
    from aras.photogrammetry.render import render_survey
    from aras.pipeline import extract_joints

    labeller = make_labeller(None if args.labeller == "auto" else args.labeller)
    cloud_path = args.out / "cloud.laz"
    scene_path = args.out / "survey" / "scene.laz"
    if args.reuse and cloud_path.exists():
        meta = json.loads(cloud_path.with_suffix(".json").read_text())
        truth = json.loads((args.out / "survey" / "truth.json").read_text())
        t_render = None
    else:
        t0 = time.perf_counter()
        survey = render_survey(args.out / "survey", seed=args.seed, n_cols=args.cols,
                               n_rows=args.rows, width=args.width, height=args.height,
                               up_row_pitch_deg=args.up_row)
        t_render = time.perf_counter() - t0
        meta = ingest_images(survey.images_dir, cloud_path,
                             gcp=survey.gcp_path if args.gcp else None, seed=args.seed)
        truth = survey.truth
    tc = {c["name"]: np.array(c["position_real"]) for c in truth["cameras"]}
    err = np.array([np.linalg.norm(np.array(v) - tc[k]) for k, v in meta["camera_centres"].items()])

    t0 = time.perf_counter()
    result = extract_joints(read_cloud(cloud_path), labeller=labeller)
    t_extract = time.perf_counter() - t0
    set_err = _set_errors(result, truth)
    baseline = _set_errors(extract_joints(read_cloud(scene_path), labeller=labeller), truth)
    cams = truth["cameras"]  # what was flown, read from the survey (also under --reuse)
    up_pitch = [c["pitch_deg"] for c in cams if c["pitch_deg"] > 0]
    summary = {
        "seed": truth["seed"], "gcp": "gcps_used" in meta["alignment"],
        "photo_px": [cams[0]["width"], cams[0]["height"]],
        "up_row_pitch_deg": up_pitch[0] if up_pitch else None,
        "labeller": result.labeller, "images_given": meta["images_given"],
        "images_registered": meta["images_registered"],
        "camera_centre_error_m": {"max": float(err.max()), "median": float(np.median(err))},
        "alignment": {k: v for k, v in meta["alignment"].items() if not k.endswith("per_image_m")},
        "dense_points": meta["dense"]["n_points"], "density_pts_per_cm2": meta["density_pts_per_cm2"],
        "dense_method": meta["dense"]["method"], "sets_found": int(len(result.sets)),
        "set_errors": set_err,
        "max_set_error_deg": max((e["error_deg"] for e in set_err if e["error_deg"] is not None),
                                 default=None),
        "truth_sets_missed": sum(e["error_deg"] is None for e in set_err),
        "baseline_generator_cloud_set_errors_deg": [
            None if e["error_deg"] is None else round(e["error_deg"], 2) for e in baseline],
        "timings_s": {"render": t_render, **meta["timings_s"], "extract_joints": t_extract},
    }
    print(json.dumps(summary, indent=1))
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1))


def _set_errors(result, truth: dict) -> list[dict]:
    """Each exposed truth set against the found set matched to it one to one
    (`aras.compare.match_sets`, within 15 deg, as the evaluation scorer matches); a truth set
    left unmatched is reported missing (error None)."""
    import pandas as pd

    from aras.compare import match_sets
    from aras.orientation import axial_angle_deg

    exposed = [s for s in truth["sets"] if s["n_exposed_joints"] >= 3]
    n = np.array([s["normal"] for s in exposed]).reshape(-1, 3)
    truth_table = pd.DataFrame({"normal_x": n[:, 0], "normal_y": n[:, 1], "normal_z": n[:, 2]})
    found = result.sets
    pairs = dict((t, f) for f, t in match_sets(found, truth_table)) if len(found) else {}
    set_err = []
    for t, s in enumerate(exposed):
        row = {"truth_dip": s["dip"], "truth_dd": s["dip_direction"], "found_dip": None,
               "found_dd": None, "error_deg": None}
        if t in pairs:
            f = found.iloc[pairs[t]]
            row.update(found_dip=float(f["dip_deg"]), found_dd=float(f["dip_direction_deg"]),
                       error_deg=float(axial_angle_deg(
                           f[["normal_x", "normal_y", "normal_z"]].to_numpy(float), n[t])))
        set_err.append(row)
    return set_err


if __name__ == "__main__":
    main()
