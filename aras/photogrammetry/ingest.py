"""Photos to a georeferenced dense cloud: the one entry point the CLI and Dagster call.

images -> metadata checks -> pycolmap SfM -> similarity to GPS (+ gimbal gravity, barometric
heights, GCPs) -> dense stereo -> LAZ + JSON metadata beside it. Work files live in a hidden
temporary folder next to the output and are removed; outputs are renamed into place only
when everything succeeded, so a failure leaves nothing half-written.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from aras.atomic import atomic_path, check_output_file, scratch_folder
from aras.errors import ArasError, InputError
from aras.io import photos_and_gcps
from aras.lasout import write_las
from aras.photogrammetry.dense import densify, density_pts_per_cm2
from aras.photogrammetry.exif import PhotoMeta, list_photos, read_photo_meta
from aras.photogrammetry.georef import align, choose_frame, read_gcp_csv
from aras.photogrammetry.sfm import colmap_still_running, run_sfm

MIN_PHOTOS = 5
MIN_REGISTERED = 3
# Raised when a change to the georeference or the dense step changes the clouds made, so
# that a survey's reconstruction kept for reuse is made again.
RECONSTRUCTION_VERSION = 3  # 3: the frame about the median fix, XMP read wherever it lies


GCP_TOLERANCE_M = 0.5  # a GCP farther than this from where the photos put it is mistyped
GPS_AFTER_GCP_TOLERANCE_M = 25.0  # drone GPS is metres off horizontally, not tens of metres


def reconstruction_notes(meta: dict) -> list[str]:
    """What the user of a reconstruction must be told, from its metadata: the georeference's
    warnings and why the dense stereo ran on the CPU where CUDA was there. The CLI prints
    them, Dagster logs them on every run that uses the cloud."""
    notes = list(meta.get("warnings", []))
    fallback = (meta.get("dense") or {}).get("cuda_fallback")
    if fallback:
        notes.append(f"dense stereo ran on the CPU: {fallback}")
    return notes


def unreadable_tags_note(photos: list[PhotoMeta]) -> list[str]:
    """Optional tags that were there but unreadable (corrupt EXIF or XMP) and were taken as
    absent (`exif._read_optional`): said, so that a photo left without its gimbal attitude
    or focal length is not left so without a word."""
    hit = [p for p in photos if p.unreadable_tags]
    if not hit:
        return []
    tags = sorted({t for p in hit for t in p.unreadable_tags})
    return [f"{len(hit)} photo{'s' if len(hit) > 1 else ''} had unreadable {', '.join(tags)} "
            f"(corrupt EXIF or XMP?), taken as absent (first: {hit[0].path.name}: "
            f"{', '.join(hit[0].unreadable_tags)})"]


def _earlier_ingest_meta(path: Path) -> dict | None:
    """The metadata an earlier ingest wrote at `path`, or None where the file is not that."""
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, TypeError):
        return None
    return meta if isinstance(meta, dict) and "images_registered" in meta else None


def check_replaceable(out_cloud: Path) -> None:
    """The cloud and the JSON an ingest writes must not replace files of the user's (a
    Metashape cloud of the same name), nor another cloud's metadata: only an earlier ingest's
    cloud, named by its JSON beside it, and that JSON are replaced. X.las and X.laz share
    X.json (the name `read_cloud`, Dagster and the README give it): an ingest to X.las beside
    an earlier X.laz had replaced X.laz's JSON, its CRS, residuals and warnings with it."""
    out_cloud = Path(out_cloud)
    meta_path = out_cloud.with_suffix(".json")
    meta = _earlier_ingest_meta(meta_path) if meta_path.exists() else None
    if meta_path.exists() and meta is None:
        raise InputError(meta_path, "exists and is not an earlier ingest's metadata, but the "
                                    "cloud's JSON would be written there; choose another --out")
    other = meta.get("cloud") if meta else None
    if isinstance(other, str) and other != out_cloud.name and (out_cloud.parent / other).exists():
        raise InputError(meta_path, f"is the metadata of {other} beside it (its CRS, residuals "
                                    f"and warnings), which writing {out_cloud.name} would replace: "
                                    f"choose another --out, or move {other} and its JSON away")
    if out_cloud.exists() and (meta is None or meta.get("cloud") != out_cloud.name):
        raise InputError(out_cloud, "exists and is not a cloud an earlier ingest made (no ingest "
                                    "JSON beside it names it); it would be replaced: move it or "
                                    "choose another --out")


def _check_gcp_crs(crs: str, gcp: Path, gcps: list) -> None:
    """A --gcp-crs that pyproj does not know, is not projected, or ties to WGS84 only by a
    ballpark (`aras.crs.exact_transformer`), refused before the reconstruction's minutes and
    named: the last was found after them, naming the images folder."""
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    from aras.crs import exact_transformer

    try:
        parsed = CRS.from_user_input(crs)
    except CRSError as exc:
        raise InputError(None, f"--gcp-crs {crs}: not a CRS pyproj knows ({exc})") from exc
    if not parsed.is_projected:
        raise InputError(None, f"--gcp-crs {crs}: {parsed.name} is not projected; GCPs are "
                               "easting, northing, elevation in its units (metres or feet)")
    if gcps:
        exact_transformer(parsed, "EPSG:4326", gcp, probe=tuple(gcps[0].xyz[:2]))


UTM_EASTINGS_M = (100_000.0, 900_000.0)  # every UTM easting lies within these


def _check_utm_eastings(gcp: Path, gcps: list) -> None:
    """GCPs without --gcp-crs are in the photos' UTM zone: an easting no UTM zone has
    (degrees of longitude, a local site grid) is refused before the reconstruction, where it
    was found only after it, as a fit metres or kilometres off."""
    for g in gcps:
        if not UTM_EASTINGS_M[0] <= g.xyz[0] <= UTM_EASTINGS_M[1]:
            raise InputError(gcp, f"GCP {g.name}: easting {g.xyz[0]:.6g} is no UTM easting "
                                  f"({UTM_EASTINGS_M[0]:,.0f} to {UTM_EASTINGS_M[1]:,.0f} m): "
                                  "degrees, or another grid? Name its CRS with --gcp-crs")


def _check_gcp_fit(gcp: Path, residuals: dict, frame: str) -> None:
    """GCPs replace the GPS fit whole: one mistyped coordinate rescaled the cloud 60 times,
    and GCPs of another UTM zone moved it 527 km under this zone's CRS, each without a word."""
    if not residuals.get("gcps_used"):
        raise InputError(gcp, f"none of its {residuals.get('gcps_given', 0)} GCPs could be placed "
                              "in the model (each needs image, x, y observations in registered "
                              "photos): the georeference would be GPS alone")
    # each GCP against the fit of the others (`gcp_check_m`) where there are enough to fit
    # without it; three can only say that they disagree, not which of them is wrong
    check, fit = residuals.get("gcp_check_m"), residuals.get("gcp_per_point_m", {})
    if check:
        name, worst = max(check.items(), key=lambda kv: kv[1])
        if worst > GCP_TOLERANCE_M:
            raise InputError(gcp, f"GCP {name} lies {worst:.2f} m from where the photos and the "
                                  f"other GCPs put it (tolerance {GCP_TOLERANCE_M} m): check its "
                                  "coordinates and observations")
    elif fit:
        name, worst = max(fit.items(), key=lambda kv: kv[1])
        if worst > GCP_TOLERANCE_M:
            raise InputError(gcp, f"the GCPs {', '.join(fit)} disagree: fitted together they "
                                  f"leave {worst:.2f} m at {name} (tolerance {GCP_TOLERANCE_M} "
                                  f"m), and {len(fit)} GCPs cannot tell which is mistyped: check "
                                  "each one's coordinates and observations, or add another")
    # horizontal only: drone EXIF heights are often tens of metres off (barometer, geoid), and
    # the GCPs' heights are what the fit is for; another zone's GCPs are 100s of km off
    gps = residuals.get("gps", {}).get("rms_horizontal_m", 0.0)
    if gps > GPS_AFTER_GCP_TOLERANCE_M:
        raise InputError(gcp, f"fitted to the GCPs, the photos lie {gps:.0f} m (horizontal RMS) "
                              f"from their GPS positions: are the GCPs in {frame}? (name their "
                              "CRS with --gcp-crs)")


def ingest_images(images_dir: Path, out_cloud: Path, *, gcp: Path | None = None,
                  gcp_crs: str | None = None, allow_unreferenced: bool = False,
                  progress: Callable[[str, int, int], None] | None = None,
                  seed: int = 0, frame: str = "utm") -> dict:
    """Reconstruct the photos in `images_dir` (or in a survey folder's `images/`, with its
    `gcp*.csv` where `gcp` is not given) into `out_cloud` (LAZ) and its JSON metadata, in
    the photos' UTM zone (`frame` "utm") or East-North-Up about their centre ("enu")."""
    images_dir, out_cloud = Path(images_dir), Path(out_cloud)
    check_output_file(out_cloud, (".laz", ".las"))  # before minutes of reconstruction
    if frame not in ("utm", "enu"):
        raise InputError(None, f"unknown georeference frame '{frame}' (expected utm or enu)")
    check_replaceable(out_cloud)
    t_start = time.perf_counter()
    images_dir, gcp = photos_and_gcps(images_dir, gcp)  # a survey folder's images/, gcp*.csv
    paths = list_photos(images_dir)
    if len(paths) < MIN_PHOTOS:
        raise InputError(images_dir, f"only {len(paths)} photos (JPEG, PNG or TIFF) found; at least "
                                     f"{MIN_PHOTOS} overlapping photos are needed to reconstruct")
    gcps = read_gcp_csv(gcp) if gcp is not None else None  # a bad CSV before every photo
    if gcps and gcp_crs is None:
        _check_utm_eastings(gcp, gcps)
    if gcp_crs is not None:
        if gcp is None:
            raise InputError(None, f"--gcp-crs {gcp_crs} names the CRS of GCPs, but no --gcp "
                                   "file is given")
        _check_gcp_crs(gcp_crs, gcp, gcps)
    photos = []
    for k, p in enumerate(paths):
        photos.append(read_photo_meta(p))
        if progress is not None:
            progress("reading photos", k + 1, len(paths))
    no_gps = [p for p in photos if not p.has_gps]
    georeferenced = not no_gps
    if no_gps and not allow_unreferenced:
        raise InputError(images_dir, f"{len(no_gps)} of {len(photos)} photos cannot be placed by "
                                     f"GPS (first: {no_gps[0].path.name}, {no_gps[0].gps_problem});"
                                     " without it the cloud has no scale, north or up. Fix the "
                                     "GPS tags, or ask for an unreferenced reconstruction "
                                     "(`aras ingest --allow-unreferenced`; in Dagster the "
                                     "survey_root resource's photo_allow_unreferenced), whose "
                                     "outputs are then "
                                     "marked not georeferenced")
    if gcps is not None and not georeferenced:
        raise InputError(gcp, "GCPs need photos with GPS here (the UTM zone comes from the GPS)")
    sizes = {p.path.name: (p.width, p.height) for p in photos}
    for g in gcps or []:  # an observation no photo holds would be dropped without a word
        for image, x, y in g.observations:
            if image not in sizes:
                raise InputError(gcp, f"GCP {g.name}: image {image} is not among the photos in "
                                      f"{images_dir}")
            if x >= sizes[image][0] or y >= sizes[image][1]:
                raise InputError(gcp, f"GCP {g.name}: pixel {x:g}, {y:g} lies outside {image} "
                                      f"({sizes[image][0]} x {sizes[image][1]})")
    if gcps is not None and not any(len({o[0] for o in g.observations}) >= 2 for g in gcps):
        raise InputError(gcp, "no GCP is observed in 2 or more photos (rows image, x, y), so none "
                              "can be placed in the model; the georeference would be GPS alone")

    with scratch_folder(out_cloud.parent, f".{out_cloud.stem}.ingest.",
                        colmap_still_running) as work:
        try:
            sfm = run_sfm(images_dir, photos, work, progress=progress, seed=seed)
            recon = sfm.reconstruction
            if sfm.n_registered < MIN_REGISTERED:
                raise ArasError(f"{images_dir}: only {sfm.n_registered} of {len(photos)} photos could be "
                                "placed in one model; the photos do not overlap enough")
            timings = dict(sfm.timings_s)
            meta: dict = {"source": str(images_dir), "gcp_file": None if gcp is None else str(gcp),
                          "georeferenced": georeferenced,
                          "images_given": len(photos), "images_registered": sfm.n_registered,
                          "registered_fraction": sfm.n_registered / len(photos),
                          "unregistered_images": sorted({p.path.name for p in photos}
                                                        - {im.name for im in recon.images.values()
                                                           if im.has_pose}),
                          "matcher": sfm.matcher, "verified_pairs": sfm.n_verified_pairs,
                          "sparse_points": recon.num_points3D(),
                          "mean_reprojection_error_px": recon.compute_mean_reprojection_error()}
            t0 = time.perf_counter()
            if georeferenced:
                target = choose_frame(photos, frame)
                origin = target.local_origin()
                try:
                    alignment = align(recon, photos, target, origin=origin, gcps=gcps,
                                      gcp_crs=gcp_crs)
                except ArasError as exc:
                    raise ArasError(f"{images_dir}: {exc}") from exc
                if gcps is not None:
                    _check_gcp_fit(gcp, alignment.residuals, gcp_crs or (
                        target.description if target.name == "utm"
                        else f"the photos' UTM zone (EPSG:{target.epsg})"))
                recon.transform(alignment.similarity.to_pycolmap())
                meta["crs"] = {"frame": target.name, "wkt": target.crs_wkt,
                               "epsg": target.epsg if target.name == "utm" else None,
                               "description": f"{target.description}; {alignment.heights}",
                               "north": "grid north of the UTM zone" if target.name == "utm"
                               else "true north at the ENU origin"}
                meta["alignment"] = {"method": alignment.method, **alignment.residuals}
                meta["warnings"] = alignment.warnings + unreadable_tags_note(photos)
            else:
                meta["warnings"] = unreadable_tags_note(photos)
                origin = np.zeros(3)
                meta["crs"] = None
                meta["alignment"] = {"method": "none: arbitrary SfM frame (no GPS); scale, north and "
                                               "up are unknown, so dips and dip directions are not "
                                               "meaningful"}
            meta["origin"] = origin.tolist()
            timings["georeference"] = time.perf_counter() - t0
            meta["camera_centres"] = {im.name: (np.asarray(im.projection_center()) + origin).tolist()
                                      for im in recon.images.values() if im.has_pose}

            dense = densify(recon, images_dir, work, progress=progress)
            timings.update({f"dense_{k}": v for k, v in dense.timings_s.items()
                            if isinstance(v, float)})
            t0 = time.perf_counter()
            # without GPS the frame has no metric scale, so a density per cm^2 would be invented
            density = density_pts_per_cm2(dense.xyz, seed=seed) if georeferenced else None
            meta["dense"] = {"method": dense.method, "n_points": int(len(dense.xyz)),
                             "n_depth_maps": dense.n_depth_maps, "density_pts_per_cm2": density,
                             "cuda_fallback": dense.cuda_fallback,
                             "density_note": "median points within a 5 cm disc, per cm^2" if georeferenced
                             else "unknown: the unreferenced frame has no metric scale"}
            meta["density_pts_per_cm2"] = density
            timings["density"] = time.perf_counter() - t0
            timings["total"] = time.perf_counter() - t_start
            meta["timings_s"] = timings
            import pycolmap

            meta["software"] = {"pycolmap": pycolmap.__version__, "pycolmap_cuda": bool(pycolmap.has_cuda)}
            meta["cloud"] = out_cloud.name

            meta_path = out_cloud.with_suffix(".json")
            with atomic_path(meta_path) as tmp_meta:
                tmp_meta.write_text(json.dumps(meta, indent=1))
                write_las(out_cloud, dense.xyz + origin, rgb=dense.rgb,
                          crs_wkt=meta["crs"]["wkt"] if meta["crs"] else None,
                          georeferenced=georeferenced)
            return meta
        except (ArasError, KeyboardInterrupt):
            raise
        except Exception as exc:  # noqa: BLE001 - a pycolmap/OpenCV failure becomes one message
            raise ArasError(f"{images_dir}: reconstruction failed: {exc}") from exc
