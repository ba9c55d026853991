"""Photo metadata a survey needs: EXIF GPS, focal length, and DJI's gimbal attitude in XMP.

Drones write their GPS fix into EXIF (WGS84 degrees, altitude in metres) and, for DJI, the
gimbal attitude and barometric relative altitude into an XMP packet (`drone-dji:` tags). The
gimbal pitch and roll fix the tilt that GPS alone leaves in a near-planar camera sheet, so
both are read here; the renderer writes the same tags so synthetic photos look like DJI's.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import datetime
from fractions import Fraction
from pathlib import Path

from aras.errors import InputError

IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png", ".tif", ".tiff"}
XMP_HEADER = b"http://ns.adobe.com/xap/1.0/\x00"


@dataclass
class PhotoMeta:
    """What one photo says about itself; None where the photo does not say."""

    path: Path
    width: int
    height: int
    lat: float | None = None
    lon: float | None = None
    alt: float | None = None
    focal_35mm: float | None = None
    focal_mm: float | None = None
    gimbal_pitch: float | None = None
    gimbal_roll: float | None = None
    gimbal_yaw: float | None = None
    relative_altitude: float | None = None
    timestamp: str | None = None
    gps_unusable: str | None = None  # why a GPS position the photo gives cannot be taken
    # optional tags present but unreadable (corrupt EXIF or XMP), taken as absent
    unreadable_tags: list[str] = field(default_factory=list)

    @property
    def has_gps(self) -> bool:
        return self.gps_problem is None

    @property
    def gps_problem(self) -> str | None:
        """Why the photo's EXIF GPS cannot place it, or None. A fix-less receiver writes 0, 0:
        taken for a position, it put the survey's UTM zone and origin off by 1,000 km."""
        if self.gps_unusable is not None:
            return self.gps_unusable
        if self.lat is None or self.lon is None:
            return "no EXIF GPS position"
        if self.lat == 0 and self.lon == 0:
            return "GPS 0, 0 (a receiver without a fix)"
        if self.alt is None:
            return "a GPS position but no GPS altitude"
        return None

    @property
    def has_gimbal(self) -> bool:
        return self.gimbal_pitch is not None and self.gimbal_roll is not None


def _rational(x: float, den: int = 1000000) -> tuple[int, int]:
    f = Fraction(x).limit_denominator(den)
    return f.numerator, f.denominator


def _dms(deg: float) -> tuple[tuple[int, int], tuple[int, int], tuple[int, int]]:
    deg = abs(deg)
    d = int(deg)
    m = int((deg - d) * 60)
    s = (deg - d - m / 60) * 3600
    return (d, 1), (m, 1), (int(round(s * 10000)), 10000)


def exif_bytes(lat: float, lon: float, alt: float, *, focal_mm: float, focal_35mm: float,
               timestamp: str, make: str = "ARAS", model: str = "aras-render") -> bytes:
    """An EXIF block with a GPS fix and the focal length, the tags COLMAP and GIS tools read."""
    import piexif

    gps = {
        piexif.GPSIFD.GPSVersionID: (2, 3, 0, 0),
        piexif.GPSIFD.GPSLatitudeRef: b"N" if lat >= 0 else b"S",
        piexif.GPSIFD.GPSLatitude: _dms(lat),
        piexif.GPSIFD.GPSLongitudeRef: b"E" if lon >= 0 else b"W",
        piexif.GPSIFD.GPSLongitude: _dms(lon),
        piexif.GPSIFD.GPSAltitudeRef: 0 if alt >= 0 else 1,
        piexif.GPSIFD.GPSAltitude: _rational(abs(alt), 1000),
    }
    zeroth = {piexif.ImageIFD.Make: make.encode(), piexif.ImageIFD.Model: model.encode()}
    exif = {
        piexif.ExifIFD.DateTimeOriginal: timestamp.encode(),
        piexif.ExifIFD.FocalLength: _rational(focal_mm, 1000),
        piexif.ExifIFD.FocalLengthIn35mmFilm: int(round(focal_35mm)),
    }
    return piexif.dump({"0th": zeroth, "Exif": exif, "GPS": gps})


def dji_xmp(*, pitch: float, roll: float, yaw: float, relative_altitude: float,
            absolute_altitude: float) -> bytes:
    """An XMP packet with DJI's gimbal and altitude tags (as a Mavic writes them)."""
    body = (
        '<x:xmpmeta xmlns:x="adobe:ns:meta/"><rdf:RDF '
        'xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#">'
        '<rdf:Description rdf:about="" xmlns:drone-dji="http://www.dji.com/drone-dji/1.0/" '
        f'drone-dji:AbsoluteAltitude="{absolute_altitude:+.3f}" '
        f'drone-dji:RelativeAltitude="{relative_altitude:+.3f}" '
        f'drone-dji:GimbalRollDegree="{roll:+.2f}" drone-dji:GimbalYawDegree="{yaw:+.2f}" '
        f'drone-dji:GimbalPitchDegree="{pitch:+.2f}" drone-dji:FlightRollDegree="+0.00" '
        f'drone-dji:FlightYawDegree="{yaw:+.2f}" drone-dji:FlightPitchDegree="+0.00"/>'
        "</rdf:RDF></x:xmpmeta>"
    )
    return f'<?xpacket begin="" id="W5M0MpCehiHzreSzNTczkc9d"?>{body}<?xpacket end="w"?>'.encode()


def insert_xmp(jpeg: bytes, xmp: bytes) -> bytes:
    """Put an XMP APP1 segment right after SOI (and after an EXIF APP1 if there is one)."""
    if jpeg[:2] != b"\xff\xd8":
        raise ValueError("not a JPEG")
    payload = XMP_HEADER + xmp
    segment = b"\xff\xe1" + (len(payload) + 2).to_bytes(2, "big") + payload
    pos = 2
    while jpeg[pos:pos + 2] in (b"\xff\xe0", b"\xff\xe1"):
        pos += 2 + int.from_bytes(jpeg[pos + 2:pos + 4], "big")
    return jpeg[:pos] + segment + jpeg[pos:]


# Survey cameras take photos of 100 to 280 MP (a Phase One iXM-RS280F); a file claiming
# more than this is no photo (a decompression bomb, a corrupt header).
MAX_PHOTO_PIXELS = 1_000_000_000
EXIF_TIME_FORMAT = "%Y:%m:%d %H:%M:%S"  # DateTimeOriginal, as the EXIF standard writes it
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


@contextmanager
def survey_photo_pixels() -> Iterator[None]:
    """Pillow's decompression-bomb guard lifted for one read: it warns from 89 MP and refuses
    from 179 MP (web images), and survey cameras take 100 to 280 MP photos, which then ended in
    a traceback. The guard is put back after (it is process-wide while lifted); the caller
    checks `MAX_PHOTO_PIXELS` itself (`check_photo_pixels`) before any pixel is decoded."""
    from PIL import Image

    before = Image.MAX_IMAGE_PIXELS
    Image.MAX_IMAGE_PIXELS = None
    try:
        yield
    finally:
        Image.MAX_IMAGE_PIXELS = before


def check_photo_pixels(path: Path, size: tuple[int, int]) -> None:
    """The size Pillow read from a photo's header, refused past `MAX_PHOTO_PIXELS` before its
    pixels are decoded (what the bomb guard was for)."""
    if size[0] * size[1] > MAX_PHOTO_PIXELS:
        raise InputError(path, f"claims {size[0]} x {size[1]} pixels ({size[0] * size[1] / 1e6:,.0f} "
                               f"MP), more than any survey camera's (at most "
                               f"{MAX_PHOTO_PIXELS / 1e6:,.0f} MP are read): a corrupt header?")


def _xmp_text(info: dict) -> str:
    """The XMP packet Pillow found (a JPEG's APP1, a PNG's iTXt, a TIFF's tag 700), wherever it
    lies in the file: a scan of the first 256 KB missed a TIFF's written after its pixels, and
    its gimbal tags with it."""
    xmp = info.get("xmp") or info.get("XML:com.adobe.xmp") or b""
    return xmp.decode("utf-8", errors="replace") if isinstance(xmp, bytes) else str(xmp)


def _xmp_value(xmp: str, tag: str) -> str | None:
    """A drone-dji tag's text, as an attribute or an element; None where the packet lacks it."""
    m = re.search(rf'drone-dji:{tag}\s*=\s*"([^"]*)"', xmp) or re.search(
        rf"<drone-dji:{tag}>([^<]*)</drone-dji:{tag}>", xmp)
    return m.group(1) if m else None


def _number(raw: object) -> float | None:
    """One finite number from a tag's value (an EXIF rational or integer, or XMP text), else
    None: a count or type corruption changed (FocalLength read as 16 rationals) or text that is
    no number ('E30.00')."""
    if isinstance(raw, str):
        raw = raw.strip("\x00 ")
        if not _NUMBER.fullmatch(raw):
            return None
    elif isinstance(raw, bool) or not isinstance(raw, numbers.Real):
        return None
    value = float(raw)
    return value if math.isfinite(value) else None


def _timestamp(raw: object) -> str | None:
    """DateTimeOriginal where it reads as a time (`EXIF_TIME_FORMAT`), else None."""
    if not isinstance(raw, str):
        return None
    raw = raw.strip("\x00 ")
    try:
        datetime.strptime(raw, EXIF_TIME_FORMAT)
    except ValueError:
        return None
    return raw


def _positive(raw: object) -> float | None:
    """A focal length: one positive number, else None."""
    value = _number(raw)
    return value if value is not None and value > 0 else None


# optional tags: (PhotoMeta field, EXIF sub-IFD tag, its name, how it is read)
EXIF_OPTIONAL = (("focal_35mm", 0xA405, "FocalLengthIn35mmFilm", _positive),
                 ("focal_mm", 0x920A, "FocalLength", _positive),
                 ("timestamp", 0x9003, "DateTimeOriginal", _timestamp))
# (PhotoMeta field, DJI XMP tag), each a number
XMP_OPTIONAL = (("gimbal_pitch", "GimbalPitchDegree"), ("gimbal_roll", "GimbalRollDegree"),
                ("gimbal_yaw", "GimbalYawDegree"), ("relative_altitude", "RelativeAltitude"))


def _read_optional(meta: PhotoMeta, exif, xmp: str) -> None:  # noqa: ANN001 - PIL.Image.Exif
    """Focal length, capture time and DJI gimbal and barometer tags. Each is optional: a
    corrupt one is taken as absent and named in `meta.unreadable_tags` (the ingest's JSON
    warns of it), not refused: the survey is reconstructed without it (the focal length then
    starts from a default and the SfM refines it; the gimbal and the barometer are used where
    enough photos carry them), and one corrupt tag should not reject a survey of hundreds of
    photos. A zero focal length is a camera's "unknown", absent without a word."""
    sub = exif.get_ifd(0x8769) if exif else {}
    for attr, tag, name, parse in EXIF_OPTIONAL:
        raw = sub.get(tag)
        if raw is not None and _number(raw) != 0:
            _set_optional(meta, attr, name, parse(raw))
    for attr, tag in XMP_OPTIONAL:
        raw = _xmp_value(xmp, tag)
        if raw is not None:
            _set_optional(meta, attr, tag, _number(raw))


def _set_optional(meta: PhotoMeta, attr: str, name: str, value: float | str | None) -> None:
    setattr(meta, attr, value)
    if value is None:
        meta.unreadable_tags.append(name)


def _hemisphere(ref: object, positive: str, negative: str) -> int | None:
    """+1 or -1 for a GPSLatitudeRef (N, S) or GPSLongitudeRef (E, W), NUL and blank padding
    stripped; None for anything else. Drones write empty and NUL-padded refs ('S\\x00'): read
    as N / E, a southern or western survey came out mirrored on the globe."""
    text = ref.decode("latin-1") if isinstance(ref, bytes) else ref if isinstance(ref, str) else ""
    return {positive: 1, negative: -1}.get(text.strip("\x00 ").upper())


def _to_deg(value) -> float:  # noqa: ANN001 - degrees, minutes, seconds as EXIF rationals
    d, m, s = (float(v) for v in value)
    return d + m / 60 + s / 3600


def _read_gps(path: Path, exif, meta: PhotoMeta) -> None:  # noqa: ANN001 - PIL.Image.Exif
    """Latitude, longitude and altitude. A position without its hemispheres is no position
    (`gps_unusable`); GPS tags that cannot be read at all are an InputError."""
    gps = exif.get_ifd(0x8825) if exif else {}
    try:
        if gps and 2 in gps and 4 in gps:
            lat_sign, lon_sign = _hemisphere(gps.get(1), "N", "S"), _hemisphere(gps.get(3), "E", "W")
            meta.lat = _to_deg(gps[2]) * (lat_sign or 1)
            meta.lon = _to_deg(gps[4]) * (lon_sign or 1)
            if None in (lat_sign, lon_sign) and math.isfinite(meta.lat + meta.lon) and (
                    meta.lat, meta.lon) != (0, 0):
                meta.gps_unusable = "a GPS position without its hemispheres (" + ", ".join(
                    f"{name} {'missing' if gps.get(tag) is None else repr(gps.get(tag))}"
                    for name, tag, sign in (("GPSLatitudeRef", 1, lat_sign),
                                            ("GPSLongitudeRef", 3, lon_sign)) if sign is None
                ) + "; expected N or S, E or W)"
            if 6 in gps:
                alt = float(gps[6])
                meta.alt = -alt if gps.get(5, 0) in (1, b"\x01") else alt
    except (TypeError, ValueError, ZeroDivisionError) as exc:
        raise InputError(path, f"EXIF GPS tags are malformed: {exc}") from exc
    if meta.lat is not None and meta.lon is not None and not (
            math.isfinite(meta.lat) and math.isfinite(meta.lon)):
        meta.lat = meta.lon = meta.alt = None  # 0/0 rationals: a camera's "no fix yet"
    elif meta.lat is not None and meta.lon is not None and not (
            -90 <= meta.lat <= 90 and -180 <= meta.lon <= 180):
        raise InputError(path, f"EXIF GPS position {meta.lat:.6f}, {meta.lon:.6f} lies off the "
                               "Earth (latitude within +-90, longitude within +-180)")
    if meta.alt is not None and not math.isfinite(meta.alt):
        meta.alt = None


def _open_photo(path: Path):  # noqa: ANN202 - (width, height, PIL.Image.Exif, XMP text)
    """Size, EXIF and XMP of a photo whose pixels decode whole; a corrupt file is an InputError."""
    from PIL import Image, UnidentifiedImageError

    try:
        with survey_photo_pixels():
            with Image.open(path) as im:
                check_photo_pixels(path, im.size)
                im.verify()
            with Image.open(path) as im:
                im.load()  # verify() misses truncated pixel data; decoding catches it
                return im.size[0], im.size[1], im.getexif(), _xmp_text(im.info)
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        raise InputError(path, f"not a readable image (corrupt or truncated?): {exc}") from exc


def read_photo_meta(path: str | Path) -> PhotoMeta:
    """Read size, GPS, focal length and DJI gimbal tags; a corrupt file or GPS tags that
    cannot be read are an InputError, a corrupt optional tag is absent (`_read_optional`)."""
    path = Path(path)
    width, height, exif, xmp = _open_photo(path)
    meta = PhotoMeta(path, width, height)
    _read_gps(path, exif, meta)
    _read_optional(meta, exif, xmp)
    return meta


def list_photos(images_dir: str | Path) -> list[Path]:
    """The survey's photos in name order (the flight order when the drone numbers them)."""
    images_dir = Path(images_dir)
    if not images_dir.exists():
        raise InputError(images_dir, "not found: no such folder of photos")
    if not images_dir.is_dir():
        raise InputError(images_dir, "is not a folder of photos")
    return sorted(p for p in images_dir.iterdir()
                  if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES and not p.name.startswith("."))
