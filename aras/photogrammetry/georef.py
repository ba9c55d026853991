"""Georeferencing a reconstruction: a similarity transform to the photos' GPS positions.

The target frame is the survey's UTM zone (grid north) or a local East-North-Up frame, both
through pyproj. GPS alone fixes scale, heading and position, but a survey flown as one near-
planar sheet of camera positions leaves the model free to tilt by degrees within the GPS
noise. The gimbal's pitch and roll (DJI XMP) give each photo's gravity direction to a few
tenths of a degree, so when they are present the tilt comes from gravity and only heading,
scale and translation from GPS. Ground control points, when given with image observations,
are triangulated in the model and then fix the transform outright.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from aras.errors import ArasError, InputError
from aras.photogrammetry.exif import EXIF_TIME_FORMAT, PhotoMeta
from aras.photogrammetry.render import up_in_camera

GPS_SIGMA_V_M = 2.0  # a consumer drone's vertical GPS error, for weighting only
BARO_SIGMA_M = 0.15  # its barometer relative to take-off over one flight
# Photos this far apart in time belong to different flights (a battery swap, a second
# take-off), each with its own zero of the barometric relative altitude.
FLIGHT_GAP_S = 180.0
# Without gimbal attitude or GCPs the tilt rests on the spread of the GPS positions: beyond
# this uncertainty the cloud's up is refused as undetermined (a single strip of photos along
# a line leaves the roll about it free); beyond the warning level it is said in the JSON.
TILT_REFUSE_DEG = 10.0
TILT_WARN_DEG = 2.0


@dataclass
class Similarity:
    """x_target = scale * R @ x_model + t."""

    scale: float
    R: NDArray[np.float64]
    t: NDArray[np.float64]

    def apply(self, x: NDArray) -> NDArray:
        return self.scale * np.asarray(x) @ self.R.T + self.t

    def to_pycolmap(self):
        import pycolmap

        return pycolmap.Sim3d(self.scale, pycolmap.Rotation3d(self.R), self.t)


@dataclass
class Frame:
    """A metric target frame: `name` (utm | enu), CRS WKT, and a function from WGS84 to it."""

    name: str
    crs_wkt: str | None
    description: str
    epsg: int | None = None
    enu_ref: tuple[float, float, float] | None = None
    centre: tuple[float, float, float] | None = None  # the survey's (`survey_centre`)

    def local_origin(self) -> NDArray:
        """The origin the cloud's float work is about: the survey's centre in this frame, to
        the metre, so that a stale GPS fix does not move it as it moved the mean."""
        if self.centre is None:
            return np.zeros(3)
        lat, lon, alt = self.centre
        return np.round(self.from_wgs84([lat], [lon], [alt])[0])

    def from_wgs84(self, lat: NDArray, lon: NDArray, alt: NDArray) -> NDArray:
        from pyproj import Transformer

        lat, lon, alt = (np.asarray(a, dtype=np.float64) for a in (lat, lon, alt))
        if self.name == "utm":
            tr = Transformer.from_crs("EPSG:4326", f"EPSG:{self.epsg}", always_xy=True)
            e, n = tr.transform(lon, lat)
            return np.column_stack([e, n, alt])
        return _enu(lat, lon, alt, self.enu_ref)

    def from_projected(self, en: NDArray, crs: str) -> NDArray:
        """GCPs surveyed in a projected CRS (easting, northing, elevation: a UTM zone, a
        national grid) into this frame. The elevation keeps its datum but comes into metres:
        a grid in US survey feet gives its elevations in feet too (or in its vertical axis's
        unit, for a compound CRS)."""
        from pyproj import CRS

        from aras.crs import exact_transformer

        en = np.atleast_2d(np.asarray(en, dtype=np.float64))
        parsed = CRS.from_user_input(crs)
        if self.name == "utm" and parsed == CRS.from_epsg(self.epsg):
            return en.copy()
        tr = exact_transformer(parsed, "EPSG:4326", None, probe=(en[0, 0], en[0, 1]))
        lon, lat = tr.transform(en[:, 0], en[:, 1])
        return self.from_wgs84(lat, lon, en[:, 2] * elevation_unit_m(parsed))


def elevation_unit_m(crs) -> float:  # noqa: ANN001 - pyproj.CRS
    """Metres per unit of a projected CRS's elevations: its vertical axis's unit where it has
    one, else its grid's (surveyors in a feet grid give elevations in feet)."""
    axes = crs.axis_info
    up = [a for a in axes if a.direction == "up"]
    return float((up or axes)[0].unit_conversion_factor)


def utm_epsg(lat: float, lon: float) -> int:
    """WGS 84 / UTM zone of a position, with the grid's exceptions: south-west Norway is zone
    32 (32V), and Svalbard's zones are 31, 33, 35 and 37 (X band), as surveyors there use."""
    zone = int(np.floor((lon + 180.0) / 6.0)) % 60 + 1
    if 56.0 <= lat < 64.0 and 3.0 <= lon < 12.0:
        zone = 32
    elif 72.0 <= lat < 84.0 and 0.0 <= lon < 42.0:
        zone = 31 + 2 * int(np.clip((lon + 3.0) // 12.0, 0, 3))
    return (32600 if lat >= 0 else 32700) + zone


def _enu(lat, lon, alt, ref) -> NDArray:
    from pyproj import Transformer

    ecef = Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)
    x, y, z = ecef.transform(lon, lat, alt)
    x0, y0, z0 = ecef.transform(ref[1], ref[0], ref[2])
    la, lo = np.radians(ref[0]), np.radians(ref[1])
    rot = np.array([[-np.sin(lo), np.cos(lo), 0],
                    [-np.sin(la) * np.cos(lo), -np.sin(la) * np.sin(lo), np.cos(la)],
                    [np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)]])
    d = np.column_stack([np.asarray(x) - x0, np.asarray(y) - y0, np.asarray(z) - z0])
    return d @ rot.T


def _mean_longitude(lon: NDArray) -> float:
    """The longitudes' mean on the circle: a survey across the antimeridian (179.995 to
    -179.995) had the arithmetic mean 0, UTM zone 31 and an ENU origin half a world away."""
    a = np.radians(lon)
    return float(np.degrees(np.arctan2(np.sin(a).mean(), np.cos(a).mean())))


def survey_centre(photos: list[PhotoMeta]) -> tuple[float, float, float]:
    """The photos' GPS centre: the median latitude, longitude and height, the longitudes
    taken about their mean on the circle (a survey across the antimeridian). The plain mean
    of every fix moved 140 km for one stale fix from London among 35 Nevada photos: the UTM
    zone can change with it, and an ENU frame about it tilted plumb by 1.2 deg."""
    lon = np.array([p.lon for p in photos], dtype=float)
    ref = _mean_longitude(lon)
    centre_lon = ref + float(np.median((lon - ref + 180.0) % 360.0 - 180.0))
    return (float(np.median([p.lat for p in photos])), (centre_lon + 180.0) % 360.0 - 180.0,
            float(np.median([p.alt for p in photos])))


def choose_frame(photos: list[PhotoMeta], frame: str = "utm") -> Frame:
    """The survey's UTM zone (from its GPS centre, `survey_centre`), or local ENU about it."""
    from pyproj import CRS

    lat, lon, alt = centre = survey_centre(photos)
    epsg = utm_epsg(lat, lon)
    if frame == "utm":
        crs = CRS.from_epsg(epsg)
        return Frame("utm", crs.to_wkt(), f"{crs.name} (EPSG:{epsg})",
                     epsg=epsg, centre=centre)
    if frame == "enu":
        return Frame("enu", None, f"local East-North-Up about lat {lat:.7f}, lon {lon:.7f}, "
                     f"h {alt:.2f} m (WGS84)", epsg=epsg, enu_ref=centre, centre=centre)
    raise ArasError(f"unknown georeference frame '{frame}' (expected utm or enu)")


def umeyama(src: NDArray, dst: NDArray, w: NDArray | None = None) -> Similarity:
    """Weighted least-squares similarity src -> dst (Umeyama 1991)."""
    w = np.ones(len(src)) if w is None else np.asarray(w, dtype=np.float64)
    w = w / w.sum()
    ms, md = w @ src, w @ dst
    a, b = src - ms, dst - md
    cov = (b * w[:, None]).T @ a
    u, s, vt = np.linalg.svd(cov)
    d = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        d[2, 2] = -1
    r = u @ d @ vt
    var = w @ (a * a).sum(axis=1)
    scale = float(np.trace(np.diag(s) @ d) / var)
    return Similarity(scale, r, md - scale * r @ ms)


def _rotation_between(a: NDArray, b: NDArray) -> NDArray:
    """The smallest rotation taking unit vector a onto unit vector b."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    v, c = np.cross(a, b), float(a @ b)
    if c < -1 + 1e-12:
        axis = np.cross(a, [1.0, 0, 0]) if abs(a[0]) < 0.9 else np.cross(a, [0, 1.0, 0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def gravity_similarity(src: NDArray, dst: NDArray, up_model: NDArray,
                       w: NDArray | None = None, axis_w: tuple[float, float, float] = (1, 1, 1),
                       groups: NDArray | None = None) -> Similarity:
    """Similarity whose rotation maps `up_model` to +z; heading, scale, shift from the points.

    `axis_w` weighs the axes in the scale estimate (1/sigma^2): a barometric height is far
    more precise than GPS, so it dominates the scale when it is there. `groups` (a flight
    per point): heights are precise only within a group, each having its own offset, so
    the scale takes the height differences within groups alone.
    """
    w = np.ones(len(src)) if w is None else np.asarray(w, dtype=np.float64)
    w = w / w.sum()
    tilt = _rotation_between(up_model, np.array([0.0, 0.0, 1.0]))
    s_l = src @ tilt.T
    ms, md = w @ s_l, w @ dst
    a, b = s_l - ms, dst - md
    # heading: 2D Procrustes on the horizontal components
    sxx = w @ (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])
    sxy = w @ (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    th = np.arctan2(sxy, sxx)
    rz = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1.0]])
    r = rz @ tilt
    a_r = a @ rz.T
    if groups is not None:  # heights about each group's own mean
        a_r, b = a_r.copy(), b.copy()
        for g in np.unique(groups):
            on = groups == g
            a_r[on, 2] -= np.average(a_r[on, 2], weights=w[on])
            b[on, 2] -= np.average(b[on, 2], weights=w[on])
    aw = np.asarray(axis_w, dtype=np.float64)
    scale = float((w @ (a_r * b * aw).sum(axis=1)) / (w @ (a_r * a_r * aw).sum(axis=1)))
    return Similarity(scale, r, md - scale * r @ (w @ src))


def robust_fit(src: NDArray, dst: NDArray, up_model: NDArray | None, *, iterations: int = 5,
               axis_w: tuple[float, float, float] = (1, 1, 1), groups: NDArray | None = None
               ) -> tuple[Similarity, NDArray[np.bool_]]:
    """Fit, drop GPS outliers beyond 3 robust sigmas (a bad fix, a multipath jump), refit."""
    keep = np.ones(len(src), dtype=bool)
    sim = None
    for _ in range(iterations):
        sim = umeyama(src[keep], dst[keep]) if up_model is None else \
            gravity_similarity(src[keep], dst[keep], up_model, axis_w=axis_w,
                               groups=None if groups is None else groups[keep])
        res = np.linalg.norm(sim.apply(src) - dst, axis=1)
        sigma = 1.4826 * np.median(res[keep]) + 1e-6
        new = res < max(3 * sigma, 0.5)
        if new.sum() < 3 or np.array_equal(new, keep):
            break
        keep = new
    return sim, keep


# Beyond this many robust sigmas a GPS height is a bad fix. At 3, the MAD's sigma from a few
# dozen photos is often low enough to trim honest tail values: on rendered flights of 36
# photos that moved the height by 0.12 to 0.21 m, against 0.25 m for the whole mean's error.
GPS_OUTLIER_SIGMAS = 5.0


def _robust_mean(x: NDArray) -> float:
    """Mean of the values within `GPS_OUTLIER_SIGMAS` robust sigmas of the median: the plain
    mean of honest fixes, not fooled by one bad fix (a multipath jump of metres)."""
    med = np.median(x)
    sigma = 1.4826 * np.median(np.abs(x - med)) + 1e-9
    return float(np.mean(x[np.abs(x - med) <= GPS_OUTLIER_SIGMAS * sigma]))


def flights(photos: list[PhotoMeta]) -> list[int]:
    """A flight number per photo: a new flight after a gap of `FLIGHT_GAP_S` in the capture
    times. Photos without a readable time are all one flight."""
    from datetime import datetime

    try:
        times = [datetime.strptime(p.timestamp or "", EXIF_TIME_FORMAT) for p in photos]
    except ValueError:
        return [0] * len(photos)
    order = sorted(range(len(photos)), key=lambda k: times[k])
    out, flight = [0] * len(photos), 0
    for a, b in zip(order, order[1:], strict=False):
        if (times[b] - times[a]).total_seconds() > FLIGHT_GAP_S:
            flight += 1
        out[b] = flight
    return out


def barometric_heights(gps_z: NDArray, baro: NDArray, flight: list[int]) -> NDArray:
    """Barometric heights on the GPS datum: one offset per flight (each take-off zeroes the
    barometer), the robust mean of GPS minus barometer over that flight's photos."""
    flight_arr = np.asarray(flight)
    heights = np.empty(len(baro))
    for f in np.unique(flight_arr):
        on = flight_arr == f
        heights[on] = baro[on] + _robust_mean(gps_z[on] - baro[on])
    return heights


def gcp_check_residuals(model_pts: NDArray, target: NDArray,
                        up_model: NDArray | None) -> NDArray:
    """How far each GCP lies from where the others put it: the fit without it, at it (a
    check point's residual). In the fit of them all a mistyped GCP pulls the others, and the
    largest residual may be another's: that one was named."""
    out = np.empty(len(target))
    for i in range(len(target)):
        rest = np.arange(len(target)) != i
        sim = umeyama(model_pts[rest], target[rest]) if up_model is None else \
            gravity_similarity(model_pts[rest], target[rest], up_model)
        out[i] = np.linalg.norm(sim.apply(model_pts[i:i + 1])[0] - target[i])
    return out


GCP_SIGMA_FLOOR_M = 0.02  # a GCP's position in the photos is no better than this
GCP_SHIFT_WARN_M = 10.0  # a drone's GPS is metres off; a shift beyond this is a GCP's doubt
GCP_PAIR_WARN_M = 2.0  # two GCPs asking for shifts this far apart disagree


def _check_gcp_spread(gcps_m: NDArray, residuals: dict, warnings: list[str]) -> None:
    """GCPs along one line (a bench toe) leave the cloud free to turn about it: fitted
    alone, 5 GCPs 5 cm off a 22 m line tilted it by 18 to 117 deg, with a GCP residual of a
    few cm and no word. Their tilt uncertainty is taken as the cameras' is, with their own
    residual (at least `GCP_SIGMA_FLOOR_M`) for the error."""
    sigma = max(residuals["gcp"]["rms_3d_m"], GCP_SIGMA_FLOOR_M)
    tilt, _ = tilt_uncertainty_deg(gcps_m, sigma)
    residuals["gcp_tilt_uncertainty_deg"] = tilt
    if tilt > TILT_REFUSE_DEG:
        raise ArasError(f"the GCPs lie too close to one line to fix the cloud's tilt about it "
                        f"(uncertain by {tilt:.0f} deg, no gimbal attitude in the photos): add "
                        "GCPs off that line (up the face, on the crest), or give photos with "
                        "the drone's gimbal tags")
    if tilt > TILT_WARN_DEG:
        warnings.append(f"the GCPs lie near one line: they fix the cloud's tilt about it to "
                        f"about {tilt:.1f} deg, and every dip with it; GCPs off that line would "
                        "fix it")


def _shift_doubts(names: list[str], offsets: NDArray, shift: NDArray) -> list[str]:
    """What one or two GCPs, which only shift the GPS fit, leave in doubt: a shift larger
    than a drone's GPS is off (a mistyped coordinate, the wrong CRS), or two GCPs that ask
    for different shifts. Neither can say which GCP is wrong, so they are said, not refused."""
    doubts = []
    # horizontally: a drone's altitudes are tens of metres off a GCP's orthometric elevation
    # by the geoid (`ingest._check_gcp_fit` judges the fit the same way)
    if np.linalg.norm(shift[:2]) > GCP_SHIFT_WARN_M:
        doubts.append(f"the GCP{'s' if len(names) > 1 else ''} {', '.join(names)} moved the "
                      f"cloud {np.linalg.norm(shift[:2]):.1f} m across from where the drone's GPS "
                      "put it: check their coordinates and CRS")
    if len(names) == 2 and np.linalg.norm(offsets[0] - offsets[1]) > GCP_PAIR_WARN_M:
        doubts.append(f"the GCPs {names[0]} and {names[1]} disagree by "
                      f"{np.linalg.norm(offsets[0] - offsets[1]):.1f} m about where the cloud "
                      "lies: one of them is mistyped; give a third")
    return doubts


GIMBAL_CHECK_DEG = 5.0  # GPS fixes the tilt well enough to check the gimbal's below this
GIMBAL_DOUBT_DEG = 3.0  # the gimbal's up and the GPS's that differ by more are said
# GPS errors are not independent between photos: a flight's drift, its offset from another's.
# The check takes at least this error in common over the cameras' rms lever, not a white
# noise's 1 / sqrt(N): with that, a correct gimbal over an 80 x 60 m grid of two flights 3 m
# apart in GPS height was said to be 3.2 deg off (a review)
GPS_SYSTEMATIC_M = 1.0


def _gimbal_doubts(centres: NDArray, gps: NDArray, up_model: NDArray, residuals: dict,
                   flight: list[int] | None) -> list[str]:
    """The gimbal's up against the one the GPS positions give on their own, where their
    spread fixes it well: a constant error in the pitch tags (a gimbal calibration, another
    convention) has no spread between photos, and tilted the cloud by 20 deg unremarked.
    One flight only: each take-off's GPS height offset tilts a fit of several. Over two
    benches 80 m apart, each its own flight, GPS heights 10 m apart tilted the GPS fit by
    6.5 deg against its 1.8 deg doubt, and a correct gimbal was said to be off. (Over one
    grid split between two flights the threshold alone hides an offset: the tilt it gives
    grows with it as fast as the doubt it adds to, so it stays under 3 times the doubt.)"""
    if flight is not None and max(flight) > 0:
        return []
    free, keep = robust_fit(centres, gps, None)
    white = float(np.sqrt(((free.apply(centres[keep]) - gps[keep]) ** 2).sum(axis=1).mean() / 3))
    lever, _ = tilt_lever_m(free.scale * centres[keep])
    lever_rms = lever / np.sqrt(keep.sum())
    doubt = float(np.degrees(np.arctan2(max(white, GPS_SYSTEMATIC_M), lever_rms)))
    if doubt > GIMBAL_CHECK_DEG:
        return []
    world_up = free.R @ (up_model / np.linalg.norm(up_model))
    apart = float(np.degrees(np.arccos(np.clip(world_up[2], -1.0, 1.0))))
    residuals["gimbal_vs_gps_up_deg"] = apart
    residuals["gps_tilt_uncertainty_deg"] = doubt
    if apart <= max(GIMBAL_DOUBT_DEG, 3.0 * doubt):
        return []
    return [f"the gimbal tags put up {apart:.1f} deg from where the GPS positions do (which fix "
            f"it to {doubt:.1f} deg): a gimbal off its calibration, or pitch tags in another "
            "convention; every dip may be off by as much (GCPs would settle it)"]


def tilt_lever_m(centres_m: NDArray) -> tuple[float, NDArray]:
    """The positions' worst-determined axis of rotation, and their root-sum-square distance
    from it: the lever any error of theirs turns the model by."""
    c = centres_m - centres_m.mean(axis=0)
    _, spread, axes = np.linalg.svd(c, full_matrices=False)  # sqrt of sums of squares
    return float(np.hypot(spread[1], spread[2])), axes[0]


def tilt_uncertainty_deg(centres_m: NDArray, sigma_m: float) -> tuple[float, NDArray]:
    """How far GPS alone leaves the model free to rotate about its worst-determined axis (1
    sigma), and that axis: the GPS error per axis over the root-sum-square distance of the
    cameras from it (`tilt_lever_m`). Along a strip it is the roll about the strip; up a
    column, the heading."""
    lever, axis = tilt_lever_m(centres_m)
    return float(np.degrees(np.arctan2(sigma_m, lever))), axis


def model_up_from_gimbal(recon, photos_by_name: dict[str, PhotoMeta]) -> tuple[NDArray, float, int] | None:
    """Gravity in model coordinates: each photo's up (from gimbal pitch/roll) through its pose.

    Returns the mean direction, the spread between photos in degrees, and how many photos gave
    one; None when fewer than 3 registered photos carry gimbal tags.
    """
    ups = []
    for image in recon.images.values():
        if not image.has_pose:
            continue
        meta = photos_by_name.get(image.name)
        if meta is None or not meta.has_gimbal:
            continue
        r_cw = image.cam_from_world().rotation.matrix()
        ups.append(r_cw.T @ up_in_camera(meta.gimbal_pitch, meta.gimbal_roll))
    if len(ups) < 3:
        return None
    ups = np.array(ups)
    mean = ups.mean(axis=0)
    mean /= np.linalg.norm(mean)
    spread = float(np.degrees(np.median(np.arccos(np.clip(ups @ mean, -1, 1)))))
    return mean, spread, len(ups)


@dataclass
class GCP:
    name: str
    xyz: NDArray[np.float64]  # easting, northing, elevation: in --gcp-crs, else the photos' zone
    observations: list[tuple[str, float, float]] = field(default_factory=list)


def read_gcp_csv(path: Path) -> list[GCP]:
    """CSV `name,easting,northing,elevation[,image,x,y]`, one row per observation."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "GCP file not found")
    gcps: dict[str, GCP] = {}
    try:
        with open(path, encoding="utf-8-sig", newline="") as fh:
            reader = csv.DictReader(fh)
            fields = {f.strip().lower() for f in (reader.fieldnames or [])}
            need = {"name", "easting", "northing", "elevation"}
            if not need <= fields:
                raise InputError(path, f"GCP CSV needs columns {sorted(need)} (and image, x, y for "
                                       f"observations); found {sorted(fields)}")
            for k, row in enumerate(reader, start=2):
                if None in row:  # DictReader files fields beyond the header under None
                    raise InputError(path, f"line {k}: more fields than the header's "
                                           f"{len(reader.fieldnames or [])}")
                row = {(key or "").strip().lower(): (v or "").strip() for key, v in row.items()}
                try:
                    xyz = np.array([float(row["easting"]), float(row["northing"]),
                                    float(row["elevation"])])
                except ValueError as exc:
                    raise InputError(path, f"line {k}: {exc}") from exc
                g = gcps.setdefault(row["name"], GCP(row["name"], xyz))
                if np.linalg.norm(g.xyz - xyz) > 1e-3:
                    raise InputError(path, f"line {k}: GCP {row['name']} has two different "
                                           "coordinates")
                if not row["name"] or not np.all(np.isfinite(xyz)):
                    raise InputError(path, f"line {k}: a GCP needs a name and finite easting, "
                                           "northing and elevation")
                if row.get("image"):
                    if not {"x", "y"} <= fields:
                        raise InputError(path, f"line {k}: an image observation needs columns x "
                                               "and y (the GCP's pixel in that photo)")
                    try:
                        x, y = float(row["x"]), float(row["y"])
                    except ValueError as exc:
                        raise InputError(path, f"line {k}: {exc}") from exc
                    if not (np.isfinite(x) and np.isfinite(y) and x >= 0 and y >= 0):
                        raise InputError(path, f"line {k}: pixel {x}, {y} of {row['image']} is not "
                                               "in a photo (pixels count from 0 at the top left)")
                    g.observations.append((row["image"], x, y))
    except (ValueError, KeyError) as exc:
        raise InputError(path, f"malformed GCP CSV: {exc}") from exc
    if not gcps:
        raise InputError(path, "GCP CSV holds no points")
    return list(gcps.values())


def triangulate_gcp(recon, gcp: GCP) -> NDArray | None:
    """Linear multi-view triangulation of a GCP from its image observations (model frame)."""
    by_name = {im.name: im for im in recon.images.values() if im.has_pose}
    rows = []
    for name, x, y in gcp.observations:
        im = by_name.get(name)
        if im is None:
            continue
        cam = recon.cameras[im.camera_id]
        xn = cam.cam_from_img(np.array([x, y]))
        p = im.cam_from_world().matrix()
        rows.append(xn[0] * p[2] - p[0])
        rows.append(xn[1] * p[2] - p[1])
    if len(rows) < 4:
        return None
    _, _, vt = np.linalg.svd(np.array(rows))
    h = vt[-1]
    return h[:3] / h[3]


@dataclass
class Alignment:
    similarity: Similarity
    frame: Frame
    method: str
    residuals: dict
    inliers: list[str]
    warnings: list[str] = field(default_factory=list)

    @property
    def heights(self) -> str:
        """Which datum the cloud's heights are in: the GCPs' where they placed it."""
        if self.residuals.get("gcps_used"):
            return "heights from the GCPs' elevations (their datum)"
        if self.residuals.get("barometric_heights"):
            return "heights from the barometer, offset to the EXIF GPS heights"
        return "heights as in EXIF GPS"


def camera_centres(recon) -> tuple[list[str], NDArray]:
    names, centres = [], []
    for im in sorted(recon.images.values(), key=lambda i: i.name):
        if im.has_pose:
            names.append(im.name)
            centres.append(im.projection_center())
    return names, np.array(centres)


def _stats(d: NDArray) -> dict:
    return {"rms_3d_m": float(np.sqrt((d**2).sum(axis=1).mean())),
            "rms_horizontal_m": float(np.sqrt((d[:, :2] ** 2).sum(axis=1).mean())),
            "rms_vertical_m": float(np.sqrt((d[:, 2] ** 2).mean())),
            "max_3d_m": float(np.linalg.norm(d, axis=1).max())}


def align(recon, photos: list[PhotoMeta], frame: Frame, *, origin: NDArray,
          gcps: list[GCP] | None = None, use_gimbal: bool = True,
          gcp_crs: str | None = None) -> Alignment:
    """Fit the transform model -> (frame - origin) and report GPS (and GCP) residuals. GCPs
    are in `gcp_crs` (any projected CRS pyproj reads), else in the frame's UTM zone."""
    by_name = {p.path.name: p for p in photos}
    names, centres = camera_centres(recon)
    gps = frame.from_wgs84([by_name[n].lat for n in names], [by_name[n].lon for n in names],
                           [by_name[n].alt for n in names]) - origin
    if len(names) < 3:
        raise ArasError("fewer than 3 photos registered; cannot fit a georeference")
    up = model_up_from_gimbal(recon, by_name) if use_gimbal else None
    residuals: dict = {}
    warnings: list[str] = []
    target = gps.copy()
    axis_w = (1.0, 1.0, 1.0)
    flight = None
    baro = [by_name[n].relative_altitude for n in names]
    if up is not None and all(b is not None for b in baro):
        # barometric heights are precise relative to take-off; GPS gives each flight's offset
        flight = flights([by_name[n] for n in names])
        target[:, 2] = barometric_heights(gps[:, 2], np.asarray(baro, dtype=np.float64), flight)
        axis_w = (1.0, 1.0, (GPS_SIGMA_V_M / BARO_SIGMA_M) ** 2)
        residuals["barometric_heights"] = True
        residuals["flights"] = max(flight) + 1
    sim, keep = robust_fit(centres, target, None if up is None else up[0], axis_w=axis_w,
                           groups=None if flight is None or max(flight) == 0 else np.asarray(flight))
    # without gimbal gravity, the GPS noise about this fit (before GCPs shift it onto their
    # datum) is what the tilt check below weighs the cameras' spread against
    gps_sigma = (float(np.sqrt(((sim.apply(centres[keep]) - gps[keep]) ** 2).sum(axis=1).mean()
                               / 3)) if up is None else None)
    method = "GPS similarity" if up is None else "GPS heading/scale/position + gimbal gravity"
    if residuals.get("barometric_heights"):
        method += " + barometric heights"
    if up is not None:
        residuals["gimbal_up_spread_deg"] = up[1]
        residuals["gimbal_photos"] = up[2]
        warnings.extend(_gimbal_doubts(centres, gps, up[0], residuals,
                                       flights([by_name[n] for n in names])))
    if gcps:
        crs = gcp_crs or (f"EPSG:{frame.epsg}" if frame.epsg else None)  # the photos' zone
        if crs is None:
            raise ArasError("GCPs in a local East-North-Up frame need their CRS named")
        placed = [(g, x) for g in gcps if (x := triangulate_gcp(recon, g)) is not None]
        used = [g.name for g, _ in placed]
        model_pts = np.array([x for _, x in placed]).reshape(-1, 3)
        # one transform for them all (the CRS is parsed once)
        target = (frame.from_projected(np.array([g.xyz for g, _ in placed]), crs) - origin
                  if placed else np.empty((0, 3)))
        residuals["gcps_given"] = len(gcps)
        residuals["gcps_used"] = len(used)
        if len(used) >= 3:
            sim = umeyama(model_pts, target) if up is None else \
                gravity_similarity(model_pts, target, up[0])
            method = "GCP similarity" + ("" if up is None else " + gimbal gravity")
            d = sim.apply(model_pts) - target
            residuals["gcp"] = _stats(d)
            residuals["gcp_per_point_m"] = {n: float(np.linalg.norm(v)) for n, v in zip(used, d, strict=True)}
            if len(used) >= 4:
                check = gcp_check_residuals(model_pts, target, None if up is None else up[0])
                residuals["gcp_check_m"] = dict(zip(used, map(float, check), strict=True))
            if up is None:  # the tilt rests on the GCPs' spread alone
                _check_gcp_spread(target, residuals, warnings)
        elif used:
            offsets = target - sim.apply(model_pts)  # each GCP against the GPS fit
            shift = np.mean(offsets, axis=0)
            sim = Similarity(sim.scale, sim.R, sim.t + shift)
            method += f" + shift to {len(used)} GCP(s)"
            residuals["gcp_shift_m"] = [float(v) for v in shift]
            residuals["gcp_offset_from_gps_m"] = {n: float(np.linalg.norm(v))
                                                  for n, v in zip(used, offsets, strict=True)}
            warnings.extend(_shift_doubts(used, offsets, shift))
    d = sim.apply(centres) - gps
    residuals["gps"] = _stats(d[keep]) | {"n": int(keep.sum()), "outliers": int((~keep).sum())}
    if up is None and residuals.get("gcp") is None:  # the tilt rests on the GPS spread alone
        tilt, axis = tilt_uncertainty_deg(sim.scale * centres[keep], gps_sigma)
        residuals["tilt_uncertainty_deg"] = tilt
        if tilt > TILT_REFUSE_DEG:
            upright = abs(float((sim.R @ axis)[2])) > np.cos(np.radians(30))  # in the world
            what = ("its heading, and every dip direction with it" if upright else
                    "its tilt about that line, and every dip with it")
            raise ArasError(
                f"the camera positions lie too close to one line for GPS alone to fix {what} "
                f"(uncertain by {tilt:.0f} deg, no gimbal attitude in the photos). Give 3 or "
                "more GCPs not on one line (`--gcp`, or a gcp.csv in the survey folder), photos "
                "with the drone's gimbal tags, or fly a second line beside this one")
        if tilt > TILT_WARN_DEG:
            warnings.append(f"no gimbal attitude in the photos: GPS alone fixes the cloud's up "
                            f"to about {tilt:.1f} deg, and every dip with it; GCPs or gimbal tags "
                            "would fix it")
    residuals["gps_per_image_m"] = {n: float(np.linalg.norm(v)) for n, v in zip(names, d, strict=True)}
    residuals["scale"] = sim.scale
    return Alignment(sim, frame, method, residuals, [n for n, k in zip(names, keep, strict=True) if k],
                     warnings)
