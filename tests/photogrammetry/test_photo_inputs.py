"""Photos as surveys hand them over: EXIF and XMP as cameras write (and corrupt) them, survey
folders, stale GPS fixes, and the JSON beside a cloud. Tiny synthetic photos, no SfM."""

from __future__ import annotations

import io
import json
import struct
import warnings
from pathlib import Path

import numpy as np
import piexif
import pytest
from PIL import Image

from aras.errors import InputError
from aras.photogrammetry.exif import (
    PhotoMeta,
    dji_xmp,
    exif_bytes,
    insert_xmp,
    read_photo_meta,
)

G = piexif.GPSIFD
PIXELS = np.random.default_rng(0).integers(0, 255, (40, 60, 3), dtype=np.uint8)
XMP = dji_xmp(pitch=-30.0, roll=0.5, yaw=10.0, relative_altitude=20.0, absolute_altitude=500.0)


def _photo(path: Path, lat: float = 38.05, lon: float = -115.72) -> Path:
    """A 60 x 40 JPEG with EXIF GPS, focal length, capture time and DJI XMP."""
    buf = io.BytesIO()
    Image.fromarray(PIXELS).save(buf, format="JPEG", exif=exif_bytes(
        lat, lon, 1330.0, focal_mm=4.4, focal_35mm=26, timestamp="2026:06:01 10:00:00"))
    path.write_bytes(insert_xmp(buf.getvalue(), XMP))
    return path


def _gps_photo(path: Path, lat_ref: bytes, lon_ref: bytes) -> Path:
    gps = {G.GPSLatitudeRef: lat_ref, G.GPSLatitude: ((33, 1), (52, 1), (76, 10)),
           G.GPSLongitudeRef: lon_ref, G.GPSLongitude: ((70, 1), (30, 1), (0, 1)),
           G.GPSAltitudeRef: 0, G.GPSAltitude: (3000, 10)}
    Image.fromarray(PIXELS).save(path, format="JPEG", exif=piexif.dump({"GPS": gps}))
    return path


@pytest.mark.parametrize(("lat_ref", "lon_ref"), [(b"S\x00", b"W\x00"), (b"S ", b"w")])
def test_padded_hemisphere_refs_keep_their_hemisphere(tmp_path, lat_ref, lon_ref):
    """'S\\x00' was read as N: a survey in Chile came out in the northern hemisphere."""
    meta = read_photo_meta(_gps_photo(tmp_path / "p.jpg", lat_ref, lon_ref))
    assert meta.has_gps
    assert meta.lat == pytest.approx(-33.8688, abs=1e-4) and meta.lon == pytest.approx(-70.5)


@pytest.mark.parametrize("lat_ref", [b"", b"\x00", b"X", b"NS"])
def test_an_empty_or_unknown_hemisphere_ref_is_no_gps(tmp_path, lat_ref):
    """An empty ref (as some drones write) was taken as N; it says no hemisphere, as a
    missing ref, so the photo cannot be placed (refused, or reconstructed unreferenced)."""
    meta = read_photo_meta(_gps_photo(tmp_path / "p.jpg", lat_ref, b"W"))
    assert not meta.has_gps
    assert "without its hemispheres (GPSLatitudeRef" in meta.gps_problem
    assert "GPSLongitudeRef" not in meta.gps_problem  # W is a hemisphere


def _with_exif_ifd(path: Path, exif_ifd: dict, xmp: bytes = XMP) -> Path:
    gps = piexif.load(exif_bytes(38.05, -115.72, 1330.0, focal_mm=4.4, focal_35mm=26,
                                 timestamp="2026:06:01 10:00:00"))["GPS"]
    buf = io.BytesIO()
    Image.fromarray(PIXELS).save(buf, format="JPEG",
                                 exif=piexif.dump({"GPS": gps, "Exif": exif_ifd}))
    path.write_bytes(insert_xmp(buf.getvalue(), xmp))
    return path


def test_corrupt_optional_tags_are_taken_as_absent_and_said(tmp_path):
    """A FocalLength of 2 values (a corrupted count) was `TypeError: float() argument must
    be ... not 'tuple'`, and a gimbal pitch 'E30.00' a ValueError: tracebacks, not a photo.
    The photo is kept with those tags absent, and the ingest's warnings name them."""
    E = piexif.ExifIFD
    path = _with_exif_ifd(tmp_path / "DJI_0007.JPG", {
        E.FocalLength: ((44, 10), (7, 1)), E.FocalLengthIn35mmFilm: 26,
        E.DateTimeOriginal: b"2026:06:01 10:n0:00"},
        xmp=XMP.replace(b'GimbalPitchDegree="-30.00"', b'GimbalPitchDegree="E30.00"'))
    meta = read_photo_meta(path)
    assert meta.has_gps and meta.focal_35mm == 26
    assert (meta.focal_mm, meta.gimbal_pitch, meta.timestamp) == (None, None, None)
    assert (meta.gimbal_roll, meta.relative_altitude) == (0.5, 20.0)  # the rest still read
    assert set(meta.unreadable_tags) == {"FocalLength", "DateTimeOriginal", "GimbalPitchDegree"}
    from aras.photogrammetry.ingest import unreadable_tags_note

    note = unreadable_tags_note([PhotoMeta(Path("DJI_0001.JPG"), 60, 40), meta])
    assert len(note) == 1 and "1 photo had unreadable" in note[0]
    assert "DJI_0007.JPG" in note[0] and "GimbalPitchDegree" in note[0]
    assert unreadable_tags_note([PhotoMeta(Path("DJI_0001.JPG"), 60, 40)]) == []


@pytest.mark.filterwarnings("ignore::UserWarning")  # Pillow's "Corrupt EXIF data", as it should
def test_randomly_corrupted_metadata_is_a_photo_or_an_input_error(tmp_path):
    """Bytes flipped in the EXIF and XMP: each read gives a photo or an InputError naming
    it, never another exception (the review's fuzzing found a TypeError and a ValueError)."""
    data = _photo(tmp_path / "good.jpg").read_bytes()
    metadata_end = data.find(b"\xff\xdb")  # EXIF and XMP lie before the quantisation tables
    rng = np.random.default_rng(1)
    path = tmp_path / "fz.jpg"
    for _ in range(300):
        b = bytearray(data)
        for k in rng.integers(2, metadata_end, size=rng.integers(1, 4)):
            b[k] = int(rng.integers(0, 256))
        path.write_bytes(bytes(b))
        try:
            read_photo_meta(path)
        except InputError as exc:
            assert exc.path == path


@pytest.mark.parametrize("fmt", ["JPEG", "PNG", "TIFF"])
def test_photos_past_pillows_bomb_limit_are_read_without_a_word(tmp_path, monkeypatch, fmt):
    """Survey cameras take 100 to 280 MP photos; Pillow's guard (warned at 89 MP, refused at
    179 MP: a DecompressionBombError traceback) is for web images. Scaled down here: the
    guard set to 1,000 pixels, the photo of 2,400 is read, without a warning, and the guard
    is back after. A photo past ARAS's own limit is refused by name."""
    import aras.photogrammetry.exif as exif

    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 1000)
    path = tmp_path / f"P0001.{fmt.lower()}"
    Image.fromarray(PIXELS).save(path, format=fmt, exif=exif_bytes(
        38.05, -115.72, 1330.0, focal_mm=4.4, focal_35mm=26, timestamp="2026:06:01 10:00:00"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        meta = read_photo_meta(path)
    assert (meta.width, meta.height) == (60, 40) and meta.has_gps
    assert Image.MAX_IMAGE_PIXELS == 1000
    monkeypatch.setattr(exif, "MAX_PHOTO_PIXELS", 2000)
    with pytest.raises(InputError, match=rf"P0001.{fmt.lower()}: claims 60 x 40 pixels"):
        read_photo_meta(path)
    assert Image.MAX_IMAGE_PIXELS == 1000


def _move_tiff_tag_to_end(path: Path, tag: int) -> None:
    """Rewrite a little-endian TIFF with `tag`'s data after the pixels, as libtiff-based
    writers lay files out (strips first, the directory's data after)."""
    b = bytearray(path.read_bytes())
    assert b[:2] == b"II"
    ifd = struct.unpack_from("<I", b, 4)[0]
    for k in range(struct.unpack_from("<H", b, ifd)[0]):
        entry = ifd + 2 + 12 * k
        found, _, count, offset = struct.unpack_from("<HHII", b, entry)
        if found == tag:
            data = bytes(b[offset:offset + count])
            b[offset:offset + count] = b"\x00" * count
            struct.pack_into("<I", b, entry + 8, len(b))
            b += data
    path.write_bytes(bytes(b))


def test_xmp_past_the_first_256_kb_of_a_tiff_is_read(tmp_path):
    """Only the first 256 KB were searched for XMP: a TIFF with its XMP after the pixels lost
    its gimbal and barometer tags, and the survey was refused for 'no gimbal attitude'."""
    path = tmp_path / "IMG_0001.tif"
    pixels = np.random.default_rng(0).integers(0, 255, (300, 320, 3), dtype=np.uint8)  # 288 KB
    tags = Image.Exif()
    tags[700] = XMP
    Image.fromarray(pixels).save(path, format="TIFF", exif=tags)
    _move_tiff_tag_to_end(path, 700)
    assert path.read_bytes().find(b"GimbalPitchDegree") > 256 * 1024
    meta = read_photo_meta(path)
    assert (meta.gimbal_pitch, meta.gimbal_roll, meta.gimbal_yaw) == (-30.0, 0.5, 10.0)
    assert meta.relative_altitude == 20.0


def _survey_folder(root: Path, n: int = 6, overview: bool = True) -> Path:
    """A survey folder: `images/` of `n` photos, and a site overview photo beside it."""
    (root / "images").mkdir(parents=True)
    for k in range(n):
        _photo(root / "images" / f"DJI_{k:04d}.JPG", lat=38.05 + k * 1e-5)
    if overview:
        _photo(root / "site_overview.jpg")
    return root


@pytest.fixture()
def photos_given(monkeypatch):
    """What reaches the reconstruction (the photos' folder and names); it stops there."""
    import aras.photogrammetry.ingest as ingest

    given: dict = {}

    def stop(images_dir, photos, *args, **kwargs):
        given.update(images=images_dir, photos=[p.path.name for p in photos])
        raise InputError(images_dir, "stopped before the reconstruction")

    monkeypatch.setattr(ingest, "run_sfm", stop)
    return given


def test_a_survey_folder_is_its_images_whatever_lies_beside_them(tmp_path, photos_given,
                                                                  monkeypatch, capsys):
    """images/ with 6 photos and a site_overview.jpg beside it: `aras ingest` and `aras
    extract` saw a survey of 1 photo and refused it, while Dagster read images/."""
    import aras.commands.extract as extract_cmd
    from aras.cli import main
    from aras.io import folder_cloud

    survey = _survey_folder(tmp_path / "pit__2026-07-01")
    assert main(["ingest", str(survey), "--out", str(tmp_path / "c.laz"), "--quiet"]) == 2
    assert "stopped before the reconstruction" in capsys.readouterr().err
    assert photos_given["images"] == survey / "images"
    assert photos_given["photos"] == [f"DJI_{k:04d}.JPG" for k in range(6)]
    seen = {}

    def fake_photos(args, out):
        seen["images"] = args.cloud
        raise InputError(args.cloud, "stop here")

    monkeypatch.setattr(extract_cmd, "_cloud_from_photos", fake_photos)
    assert main(["extract", str(survey), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert seen["images"] == survey / "images"
    assert folder_cloud(survey) == survey / "images"  # as Dagster's survey_cloud reads it


def test_aras_ingest_takes_a_survey_folders_gcp_file(tmp_path, photos_given, capsys):
    """The tilt refusal says "--gcp, or a gcp.csv in the survey folder", but `aras ingest`
    ignored the folder's gcp.csv (only `aras extract` and Dagster read it)."""
    from aras.cli import main

    survey = _survey_folder(tmp_path / "pit__2026-07-01", n=5, overview=False)
    (survey / "gcp.csv").write_text("name,easting,northing,elevation,image,x,y\n"
                                    "G1,612001.5,4212002.5,1321.0,DJI_9999.JPG,10,20\n")
    assert main(["ingest", str(survey), "--out", str(tmp_path / "c.laz"), "--quiet"]) == 2
    assert "gcp.csv: GCP G1: image DJI_9999.JPG is not among" in capsys.readouterr().err
    given = tmp_path / "mine.csv"  # a --gcp given is taken over the folder's
    given.write_text("name,easting,northing,elevation,image,x,y\n"
                     "G1,612001.5,4212002.5,1321.0,DJI_0000.JPG,10,20\n"
                     "G1,612001.5,4212002.5,1321.0,DJI_0001.JPG,12,20\n")
    assert main(["ingest", str(survey), "--out", str(tmp_path / "c.laz"), "--quiet",
                 "--gcp", str(given)]) == 2
    assert "stopped before the reconstruction" in capsys.readouterr().err


def test_a_stale_gps_fix_does_not_move_the_frame():
    """One London fix among 35 Nevada photos: the mean moved the ENU reference 140 km (its
    plumb tilted 1.2 deg against the site's) and, for a site 30 km inside UTM zone 11, the
    zone to 12; the cloud's local origin moved with the mean too."""
    from pyproj import Transformer

    from aras.photogrammetry.georef import choose_frame

    lat0, lon0 = 38.05, -114.4
    rng = np.random.default_rng(0)
    photos = [PhotoMeta(Path(f"p{k}.jpg"), 60, 40, lat=lat0 + rng.normal(0, 2e-4),
                        lon=lon0 + rng.normal(0, 2e-4), alt=1330.0 + rng.normal(0, 2))
              for k in range(35)]
    photos.insert(7, PhotoMeta(Path("stale.jpg"), 60, 40, lat=51.5, lon=-0.12, alt=30.0))
    lat, lon, h = choose_frame(photos, "enu").enu_ref
    assert abs(lat - lat0) < 5e-4 and abs(lon - lon0) < 5e-4 and abs(h - 1330.0) < 3.0
    utm = choose_frame(photos)
    assert utm.epsg == 32611
    site = Transformer.from_crs("EPSG:4326", "EPSG:32611", always_xy=True).transform(lon0, lat0)
    assert np.linalg.norm(utm.local_origin() - [*site, 1330.0]) < 50.0


def test_an_ingest_to_x_las_keeps_the_json_of_x_laz(tmp_path):
    """X.las and X.laz share X.json: an ingest to X.las beside an earlier X.laz replaced
    X.laz's JSON (its CRS, residuals and warnings). Refused, before any photo is read; once
    X.laz is gone, its JSON may be replaced."""
    from aras.photogrammetry.ingest import check_replaceable, ingest_images

    (tmp_path / "X.laz").write_bytes(b"an earlier ingest's cloud")
    earlier = {"images_registered": 8, "cloud": "X.laz", "crs": {"epsg": 32611}}
    (tmp_path / "X.json").write_text(json.dumps(earlier))
    with pytest.raises(InputError, match=r"X.json: is the metadata of X.laz .* writing X.las "
                                         "would replace"):
        ingest_images(tmp_path / "no-photos-needed", tmp_path / "X.las")
    assert json.loads((tmp_path / "X.json").read_text()) == earlier
    assert sorted(p.name for p in tmp_path.iterdir()) == ["X.json", "X.laz"]
    check_replaceable(tmp_path / "X.laz")  # its own cloud: replaced as before
    (tmp_path / "X.laz").unlink()
    check_replaceable(tmp_path / "X.las")
