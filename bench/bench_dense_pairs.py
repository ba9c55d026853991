"""What pairing photos down their columns adds to the CPU dense stereo.

Renders the small test survey (8 photos, 640 x 480, two rows of four), ingests it as flown
(landscape) and again with every photo turned a quarter (portrait: gimbal roll +90 deg), and
prints the dense points and depth maps of each. `--rows-only` pairs photos only side by side
in the image, as the dense step did before the thirteenth session.

    .venv/bin/python bench/bench_dense_pairs.py [--rows-only]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path


def main() -> None:
    from aras.photogrammetry import dense
    from aras.photogrammetry.ingest import ingest_images
    from aras.photogrammetry.render import render_survey, turn_photos_portrait

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows-only", action="store_true")
    args = ap.parse_args()
    if args.rows_only:
        dense._along_rows_or_columns = lambda b: b[0] > 2 * abs(b[1])
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        survey = render_survey(d / "survey", seed=3, n_cols=4, n_rows=2, width=640, height=480,
                               n_gcps=0, span_m=8.0)
        turn_photos_portrait(survey.images_dir, d / "portrait")
        for name, images in (("landscape", survey.images_dir), ("portrait", d / "portrait")):
            try:
                meta = ingest_images(images, d / f"{name}.laz")
                out[name] = {"dense_points": meta["dense"]["n_points"],
                             "depth_maps": meta["dense"]["n_depth_maps"],
                             "registered": meta["images_registered"]}
            except Exception as exc:  # noqa: BLE001 - a bench reports what failed
                out[name] = {"failed": str(exc)}
    print(json.dumps({"rows_only": args.rows_only, **out}, indent=1))


if __name__ == "__main__":
    main()
