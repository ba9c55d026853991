"""Characterisation against the generator's truth: persistence, spacing (Terzaghi), block
volume, roughness. Prints markdown (and writes JSON with --json PATH).

    .venv/bin/python bench/bench_characterisation.py [--seeds 1000 1001] [--json out.json]

The default scenes are random_spec(1000..1003): seeds the PointNet training never draws
(`aras.pointnet.dataset.training_seeds`); seeds 1 to 24 are the shipped model's own scenes.

Truth used:
- persistence: each truth joint (a generated plane; all its exposures share its id) measured
  on the scene's own points with that joint (fragments under 30 points, which no extraction
  can find, left out), in the true plane's coordinates, with the same
  outline method; a measured plane is matched to the truth joint holding most of its points.
- spacing: the generator's mean spacing along each set's generating normal (all generated
  planes) and over the exposed planes only.
- block volume: Cai et al. with the generator's set spacings and generating normals.
- roughness: the same scene with noise_m = 0, truth joints, same profiles (noise-free Z2).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from itertools import combinations
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aras.blocks import block_volume, terzaghi_spacing  # noqa: E402
from aras.characterise import characterise  # noqa: E402
from aras.compare import match_sets  # noqa: E402
from aras.errors import NoResultError  # noqa: E402
from aras.io import PointCloud  # noqa: E402
from aras.labelling import Labeller, make_labeller  # noqa: E402
from aras.persistence import PersistenceParams, connected_exposures, measure_outline, plane_uv  # noqa: E402
from aras.pipeline import ExtractParams, extract_joints  # noqa: E402
from aras.roughness import RoughnessParams, measure_roughness  # noqa: E402
from aras.synthetic.presets import truth_joints_table, truth_point_rows, well_exposed_spec  # noqa: E402
from aras.synthetic.slope import generate_slope, random_spec  # noqa: E402

TRUTH_GAP_M = 0.25  # truth exposures: points linked within this distance in the plane
MIN_JOINT_POINTS = 30  # ExtractParams.min_joint_points
# Rough joints need a RANSAC band wider than the roughness: one setting for the whole sweep
# and the residual filter for broken rock off (it takes rough joints for broken rock)
ROUGH_EXTRACT = ExtractParams(ransac_threshold_m=0.06, min_inlier_fraction=0.5, max_rmse_ratio=0.0)


def matched_truth_sets(measured: pd.DataFrame, truth_sets: list[dict],
                       max_deg: float = 15.0) -> dict[int, int]:
    """Measured set id -> truth set index, one to one (`aras.compare.match_sets`)."""
    n = np.array([t["normal"] for t in truth_sets]).reshape(-1, 3)
    truth = pd.DataFrame({"normal_x": n[:, 0], "normal_y": n[:, 1], "normal_z": n[:, 2]})
    return {int(measured["set_id"].iloc[i]): j for i, j in match_sets(measured, truth, max_deg)}


def persistence_rows(scene, result, char, params: PersistenceParams, min_points: int = 500) -> list[dict]:
    rows = []
    plane_of_point = np.where(result.point_joint_id >= 0,
                              char.persistence.joint_plane[np.maximum(result.point_joint_id, 0)], -1)
    planes = char.persistence.planes
    for j in scene.truth["joints"]:
        if j["n_points"] < min_points:
            continue
        mine = np.flatnonzero(scene.joint_id == j["joint_id"])
        normal = np.asarray(j["normal"])
        # fragments of the plane smaller than the extractor's smallest joint cannot be found
        keep = connected_exposures(plane_uv(scene.xyz[mine] - result.origin, normal),
                                   TRUTH_GAP_M, MIN_JOINT_POINTS)
        truth = measure_outline(scene.xyz[mine[keep]] - result.origin, normal, params)
        hit = plane_of_point[mine]
        hit = hit[hit >= 0]
        if not len(hit):
            rows.append({"joint_id": j["joint_id"], "found": False})
            continue
        plane = int(np.bincount(hit).argmax())
        p = planes.iloc[plane]
        recall = float(np.mean(plane_of_point[mine[keep]] == plane))
        rows.append({
            "joint_id": j["joint_id"], "found": True, "n_points": j["n_points"], "recall": recall,
            "strike_err": p.strike_extent_m / truth.strike_extent_m - 1,
            "dip_err": p.dip_extent_m / truth.dip_extent_m - 1,
            "area_err": p.area_m2 / truth.area_m2 - 1,
            "area_convex_err": p.area_convex_m2 / truth.area_convex_m2 - 1,
            "area_vs_generator_err": truth.area_m2 / j["area_m2"] - 1,
            "area_convex_vs_generator_err": truth.area_convex_m2 / j["area_m2"] - 1,
        })
    return rows


def spacing_and_block_rows(scene, result, char) -> tuple[list[dict], list[dict], list[dict]]:
    tsets = scene.truth["sets"]
    match = matched_truth_sets(result.sets, tsets)
    terz = char.terzaghi.set_index("set_id")
    fp = result.spacing[result.spacing["kind"] == "FP"].set_index("set_id")["mean_m"]
    spacing_rows = []
    for m, t in match.items():
        ts = tsets[t]
        spacing_rows.append({
            "set": m, "truth_all_m": ts["spacing_mean_m"], "truth_exposed_m": ts["spacing_exposed_mean_m"],
            "normal_fp_m": float(fp.get(m, np.nan)),
            "scanline_apparent_m": float(terz.loc[m, "apparent_mean_m"]),
            "scanline_terzaghi_m": float(terz.loc[m, "corrected_mean_m"]),
            "angle_to_planes_deg": float(terz.loc[m, "angle_to_planes_deg"]),
            "blind": bool(terz.loc[m, "blind_zone"]),
        })
    # the correction alone: the generator's exposed planes on the same scanline
    tj = truth_joints_table(scene)
    tset_table = pd.DataFrame([{"set_id": s["set_id"], "normal_x": s["normal_generating"][0],
                                "normal_y": s["normal_generating"][1],
                                "normal_z": s["normal_generating"][2]} for s in tsets])
    az = float(terz["scan_azimuth_deg"].iloc[0])
    from aras.blocks import scan_direction

    ref = np.asarray(scene.xyz.mean(axis=0))
    truth_terz = terzaghi_spacing(tj, tset_table, scan_direction(az), ref)
    oracle_rows = [{"truth_set": int(r.set_id),
                    "truth_exposed_m": tsets[int(r.set_id)]["spacing_exposed_mean_m"],
                    "apparent_m": r.apparent_mean_m, "terzaghi_m": r.corrected_mean_m,
                    "angle_to_planes_deg": r.angle_to_planes_deg, "blind": bool(r.blind_zone)}
                   for r in truth_terz.itertuples()]
    block_rows = []
    measured = char.blocks
    for trio in combinations(sorted(match), 3):
        tt = [match[s] for s in trio]
        true_v = block_volume(np.array([tsets[t]["normal_generating"] for t in tt]),
                              np.array([tsets[t]["spacing_mean_m"] for t in tt]))["volume_m3"]
        row = measured[(measured["set_a"] == trio[0]) & (measured["set_b"] == trio[1])
                       & (measured["set_c"] == trio[2])]
        if not len(row):
            continue
        sets = result.sets.set_index("set_id").loc[list(trio)]
        scan = [terz.loc[s, "corrected_mean_m"] if terz.loc[s, "usable"] else np.nan for s in trio]
        v_scan = block_volume(sets[["normal_x", "normal_y", "normal_z"]].to_numpy(float),
                              np.array(scan, dtype=float))["volume_m3"]
        block_rows.append({"sets": trio, "truth_m3": true_v,
                           "measured_m3": float(row["volume_m3"].iloc[0]),  # set-normal FP
                           "scanline_terzaghi_m3": v_scan, "shape": row["shape"].iloc[0]})
    return spacing_rows, oracle_rows, block_rows


def roughness_rows(amplitudes: list[float], sample_m: float, labeller: Labeller) -> list[dict]:
    """Each amplitude with the default extraction and with the setting for rough joints."""
    rows = []
    params = RoughnessParams(sample_m=sample_m)
    for amp in amplitudes:
        scene = generate_slope(well_exposed_spec(joint_roughness_m=amp, noise_m=0.005))
        clean = generate_slope(well_exposed_spec(joint_roughness_m=amp, noise_m=0.0))
        tj = truth_joints_table(clean)
        truth = measure_roughness(clean.xyz, truth_point_rows(clean, tj), tj, None, params)
        tbig = truth.joints[truth.joints["n_points"] >= 300]
        cloud = PointCloud(scene.xyz)
        for setting, extract in (("default", ExtractParams()), ("rough", ROUGH_EXTRACT)):
            row = {"amplitude_m": amp, "extraction": setting,
                   "z2_noise_free_truth": float(np.nanmedian(tbig[["z2_dip", "z2_strike"]])),
                   "jrc_truth": float(np.nanmedian(tbig[["jrc_dip", "jrc_strike"]]))}
            try:
                result = extract_joints(cloud, extract, labeller)
            except NoResultError as exc:
                print(f"amplitude {amp}, {setting}: {exc}", file=sys.stderr)
                rows.append({**row, "n_joints": 0})
                continue
            rough = measure_roughness(cloud.xyz, result.point_joint_id, result.joints, result.origin,
                                      params)
            big = rough.joints[rough.joints["n_points"] >= 300]
            if not len(big):
                rows.append({**row, "n_joints": 0})
                continue
            rows.append({**row, "n_joints": len(big),
                         "z2_raw": float(np.nanmedian(big[["z2_dip_raw", "z2_strike_raw"]])),
                         "z2": float(np.nanmedian(big[["z2_dip", "z2_strike"]])),
                         "jrc_dip": float(big["jrc_dip"].median()),
                         "jrc_strike": float(big["jrc_strike"].median()),
                         "asperity_rms_m": float(big["asperity_rms_m"].median())})
    return rows


def md(df: pd.DataFrame) -> str:
    return df.to_markdown(index=False, floatfmt=".3f")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="*", default=[1000, 1001, 1002, 1003])
    ap.add_argument("--amplitudes", type=float, nargs="*", default=[0.003, 0.01, 0.02, 0.03, 0.045])
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--labeller", choices=("auto", "geometric", "pointnet"), default="auto",
                    help="as `aras extract --labeller` (auto: PointNet when its weights exist)")
    args = ap.parse_args()
    labeller = make_labeller(None if args.labeller == "auto" else args.labeller)
    t0 = time.perf_counter()
    pers, spacing, oracle, blocks, timings = [], [], [], [], []
    scenes = [("small_spec(3)", well_exposed_spec())] + [(f"random_spec({s}, width 16 m)",
                                                   random_spec(s, width_m=16.0, n_benches=1))
                                                  for s in args.seeds]
    for name, spec in scenes:
        print(name, file=sys.stderr)
        scene = generate_slope(spec)
        cloud = PointCloud(scene.xyz)
        t = time.perf_counter()
        result = extract_joints(cloud, labeller=labeller)
        t_extract = time.perf_counter() - t
        t = time.perf_counter()
        char = characterise(result, cloud)
        t_char = time.perf_counter() - t
        for outline in ("concave", "convex"):
            params = PersistenceParams(outline=outline)
            if outline != "concave":
                char_o = characterise(result, cloud, _with_outline(outline))
            else:
                char_o = char
            for r in persistence_rows(scene, result, char_o, params):
                pers.append({"scene": name, "outline": outline, **r})
        s_rows, o_rows, b_rows = spacing_and_block_rows(scene, result, char)
        spacing += [{"scene": name, **r} for r in s_rows]
        oracle += [{"scene": name, **r} for r in o_rows]
        blocks += [{"scene": name, **r} for r in b_rows]
        timings.append({"scene": name, "points": len(cloud), "joints": len(result.joints),
                        "sets": len(result.sets), "extract_s": t_extract, "characterise_s": t_char})
    rough = roughness_rows(args.amplitudes, RoughnessParams().sample_m, labeller)
    out = {"persistence": pers, "spacing": spacing, "terzaghi_truth_planes": oracle,
           "blocks": blocks, "roughness": rough, "timings": timings,
           "total_s": time.perf_counter() - t0}
    pdf = pd.DataFrame(pers)
    found = pdf[pdf["found"]]
    print("## Persistence (truth joints of >= 500 points)\n")
    summary = []
    for outline, g in found.groupby("outline"):
        missed = int((~pdf[pdf.outline == outline]["found"]).sum())
        row = {"outline": outline, "joints": len(g), "missed": missed}
        for k in ("strike_err", "dip_err", "area_err"):
            row[f"{k} median |e|"] = float(g[k].abs().median())
            row[f"{k} within 20%"] = float((g[k].abs() <= 0.2).mean())
        row["all three within 20%"] = float(((g["strike_err"].abs() <= 0.2)
                                              & (g["dip_err"].abs() <= 0.2)
                                              & (g["area_err"].abs() <= 0.2)).mean())
        row["truth area vs generator area, median e"] = float(
            g["area_vs_generator_err" if outline == "concave" else "area_convex_vs_generator_err"].median())
        summary.append(row)
    print(md(pd.DataFrame(summary)) + "\n")
    conc = found[found["outline"] == "concave"].copy()
    conc["recall >= 0.8"] = conc["recall"] >= 0.8
    per = conc.groupby(["scene", "recall >= 0.8"]).agg(
        joints=("joint_id", "size"), recall=("recall", "median"),
        strike=("strike_err", lambda e: float(e.abs().median())),
        dip=("dip_err", lambda e: float(e.abs().median())),
        area=("area_err", lambda e: float(e.abs().median())),
        within_20pct_all_three=("strike_err", lambda e: float(
            ((e.abs() <= 0.2) & (conc.loc[e.index, "dip_err"].abs() <= 0.2)
             & (conc.loc[e.index, "area_err"].abs() <= 0.2)).mean()))).reset_index()
    print("### Concave outline per scene, by recall (truth points found in the matched plane); "
          "median |relative error|\n\n" + md(per) + "\n")
    print("## Spacing per matched set (m)\n\n" + md(pd.DataFrame(spacing)) + "\n")
    print("## Terzaghi on the generator's own exposed planes (m)\n\n" + md(pd.DataFrame(oracle)) + "\n")
    print("## Block volume (m3)\n\n" + md(pd.DataFrame(blocks)) + "\n")
    print("## Roughness vs generated amplitude (noise 5 mm, sampling 0.1 m)\n\n"
          + md(pd.DataFrame(rough)) + "\n")
    print("## Timings\n\n" + md(pd.DataFrame(timings)) + f"\n\ntotal {out['total_s']:.0f} s")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1, default=str))


def _with_outline(outline: str):
    from aras.characterise import CharacteriseParams

    return CharacteriseParams(persistence=PersistenceParams(outline=outline))


if __name__ == "__main__":
    main()
