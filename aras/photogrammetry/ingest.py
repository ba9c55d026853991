"""Photos to a georeferenced dense cloud: the one entry point the CLI and Dagster call.

images -> metadata checks -> pycolmap SfM -> similarity to GPS (+ gimbal gravity, barometric
heights, GCPs) -> dense stereo -> LAZ + JSON metadata beside it. Work files live in a hidden
temporary folder next to the output and are removed; outputs are renamed into place only
when everything succeeded, so a failure leaves nothing half-written.
"""

from __future__ import annotations

import contextlib
import json
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from aras.atomic import atomic_path, check_output_file
from aras.errors import ArasError, InputError
from aras.lasout import write_las
from aras.photogrammetry.dense import densify, density_pts_per_cm2
from aras.photogrammetry.exif import list_photos, read_photo_meta
from aras.photogrammetry.georef import align, choose_frame, read_gcp_csv
from aras.photogrammetry.sfm import run_sfm

MIN_PHOTOS = 5
MIN_REGISTERED = 3


def ingest_images(images_dir: Path, out_cloud: Path, *, gcp: Path | None = None,
                  allow_unreferenced: bool = False,
                  progress: Callable[[str, int, int], None] | None = None,
                  seed: int = 0) -> dict:
    """Reconstruct the photos in `images_dir` into `out_cloud` (LAZ) and its JSON metadata."""
    images_dir, out_cloud = Path(images_dir), Path(out_cloud)
    check_output_file(out_cloud, (".laz", ".las"))  # before minutes of reconstruction
    t_start = time.perf_counter()
    paths = list_photos(images_dir)
    if not paths and (images_dir / "images").is_dir():  # a survey folder holding images/
        images_dir = images_dir / "images"
        paths = list_photos(images_dir)
    if len(paths) < MIN_PHOTOS:
        raise InputError(images_dir, f"only {len(paths)} photos (JPEG, PNG or TIFF) found; at least "
                                     f"{MIN_PHOTOS} overlapping photos are needed to reconstruct")
    gcps = read_gcp_csv(gcp) if gcp is not None else None  # a bad CSV before every photo
    photos = []
    for k, p in enumerate(paths):
        photos.append(read_photo_meta(p))
        if progress is not None:
            progress("reading photos", k + 1, len(paths))
    no_gps = [p.path.name for p in photos if not p.has_gps]
    georeferenced = not no_gps
    if no_gps and not allow_unreferenced:
        raise InputError(images_dir, f"{len(no_gps)} of {len(photos)} photos have no EXIF GPS "
                                     f"position (first: {no_gps[0]}); without it the cloud has no "
                                     "scale, north or up. Add GPS tags, or ask for an unreferenced "
                                     "reconstruction (allow_unreferenced / --allow-unreferenced), "
                                     "whose outputs are then marked not georeferenced")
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

    made = [p for p in (out_cloud.parent, *out_cloud.parent.parents) if not p.exists()]
    out_cloud.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{out_cloud.stem}.ingest.", dir=out_cloud.parent))
    done = False
    try:
        sfm = run_sfm(images_dir, photos, work, progress=progress, seed=seed)
        recon = sfm.reconstruction
        if sfm.n_registered < MIN_REGISTERED:
            raise ArasError(f"{images_dir}: only {sfm.n_registered} of {len(photos)} photos could be "
                            "placed in one model; the photos do not overlap enough")
        timings = dict(sfm.timings_s)
        meta: dict = {"source": str(images_dir), "georeferenced": georeferenced,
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
            frame = choose_frame(photos)
            gps_xyz = frame.from_wgs84([p.lat for p in photos], [p.lon for p in photos],
                                       [p.alt for p in photos])
            origin = np.floor(gps_xyz.mean(axis=0))
            alignment = align(recon, photos, frame, origin=origin, gcps=gcps)
            recon.transform(alignment.similarity.to_pycolmap())
            meta["crs"] = {"frame": frame.name, "epsg": frame.epsg, "wkt": frame.crs_wkt,
                           "description": frame.description,
                           "north": "grid north of the UTM zone" if frame.name == "utm"
                           else "true north at the ENU origin"}
            meta["alignment"] = {"method": alignment.method, **alignment.residuals}
        else:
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
                      crs_wkt=meta["crs"]["wkt"] if meta["crs"] else None)
        done = True
        return meta
    except (ArasError, KeyboardInterrupt):
        raise
    except Exception as exc:  # noqa: BLE001 - a pycolmap/OpenCV failure becomes one message
        raise ArasError(f"{images_dir}: reconstruction failed: {exc}") from exc
    finally:
        shutil.rmtree(work, ignore_errors=True)
        for folder in [] if done else made:  # a failed run leaves no folder it made either
            with contextlib.suppress(OSError):  # not empty: something else was put there
                folder.rmdir()
