"""Georeference of flights GPS alone cannot settle: a strip along one line, two take-offs."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from pyproj import Transformer

from aras.errors import ArasError
from aras.photogrammetry.exif import PhotoMeta
from aras.photogrammetry.georef import Frame, align, flights
from aras.photogrammetry.render import world_from_camera

ORIGIN = np.array([612000.0, 4212000.0, 1300.0])
FRAME = Frame("utm", None, "WGS 84 / UTM zone 11N", epsg=32611)
# the model's own frame: SfM's arbitrary scale, rotation and shift of the world
MODEL_SCALE, MODEL_SHIFT = 0.37, np.array([4.0, -2.0, 9.0])
_a = np.radians(33.0)
MODEL_R = np.array([[np.cos(_a), -np.sin(_a), 0], [np.sin(_a), np.cos(_a), 0], [0, 0, 1.0]]) @ \
    np.array([[1, 0, 0], [0, np.cos(0.4), -np.sin(0.4)], [0, np.sin(0.4), np.cos(0.4)]])


def _survey(positions: np.ndarray, *, gimbal: bool, baro_zero: np.ndarray | None = None,
            minutes: np.ndarray | None = None, seed: int = 0):
    """A fake registered model of photos at `positions` (world, metres from ORIGIN) facing
    north, and their photo tags: GPS with 1 m / 1.5 m noise, optionally gimbal and barometer."""
    rng = np.random.default_rng(seed)
    to_wgs = Transformer.from_crs("EPSG:32611", "EPSG:4326", always_xy=True)
    r_wc = world_from_camera(0.0, 0.0, 0.0)  # camera axes in the world, looking north
    images, photos = {}, []
    for k, p in enumerate(positions):
        gps = ORIGIN + p + rng.normal(0, [1.0, 1.0, 1.5])
        lon, lat = to_wgs.transform(gps[0], gps[1])
        stamp = f"2026:06:01 10:{int(minutes[k]) if minutes is not None else 0:02d}:{k % 60:02d}"
        meta = PhotoMeta(Path(f"IMG_{k:04d}.JPG"), 1600, 1200, lat=lat, lon=lon, alt=gps[2],
                         timestamp=stamp)
        if gimbal:
            meta.gimbal_pitch, meta.gimbal_roll = 0.0, 0.0
        if baro_zero is not None:
            meta.relative_altitude = p[2] - baro_zero[k] + rng.normal(0, 0.05)
        photos.append(meta)
        centre = MODEL_SCALE * MODEL_R.T @ p + MODEL_SHIFT  # world -> model
        r_cw = (MODEL_R.T @ r_wc).T  # camera from model
        pose = SimpleNamespace(rotation=SimpleNamespace(matrix=lambda r=r_cw: r))
        images[k] = SimpleNamespace(name=meta.path.name, has_pose=True,
                                    projection_center=lambda c=centre: c,
                                    cam_from_world=lambda q=pose: q)
    return SimpleNamespace(images=images), photos


def _camera_errors(recon, alignment) -> np.ndarray:
    model = np.array([im.projection_center() for im in recon.images.values()])
    world = (model - MODEL_SHIFT) @ MODEL_R.T / MODEL_SCALE
    return np.linalg.norm(alignment.similarity.apply(model) - world, axis=1)


def _facade(rows: tuple[float, ...], cols: int = 12, span_m: float = 24.0) -> np.ndarray:
    return np.array([[x, 0.0, z] for z in rows for x in np.linspace(0, span_m, cols)])


def test_a_single_strip_without_gimbal_is_refused_not_tilted_at_random():
    strip = _facade((6.0,))
    strip[:, 1] += np.linspace(0, 0.05, len(strip))  # a flight's wobble off the line
    recon, photos = _survey(strip, gimbal=False)
    with pytest.raises(ArasError, match="too close to one line .* its tilt about that line"):
        align(recon, photos, FRAME, origin=ORIGIN)


def test_a_column_up_a_cliff_without_gimbal_is_refused_for_its_heading():
    """Photos taken climbing straight up: GPS fixes the tilt but not the heading."""
    column = np.array([[0.0, 0.0, z] for z in np.linspace(2, 40, 20)])
    column[:, 0] += np.linspace(0, 0.05, len(column))
    recon, photos = _survey(column, gimbal=False)
    with pytest.raises(ArasError, match="too close to one line .* its heading"):
        align(recon, photos, FRAME, origin=ORIGIN)


def test_a_facade_without_gimbal_is_aligned_and_its_tilt_doubt_said():
    recon, photos = _survey(_facade((3.5, 7.5, 11.5)), gimbal=False)
    alignment = align(recon, photos, FRAME, origin=ORIGIN)
    # three rows 8 m apart under GPS of 1 / 1.5 m noise: about 3 deg of doubt (3.15 when written),
    # warned of (over 2 deg) and not refused (over 10)
    assert 2.0 < alignment.residuals["tilt_uncertainty_deg"] < 5.0
    assert any("fixes the cloud's up to about" in w for w in alignment.warnings)
    assert _camera_errors(recon, alignment).max() < 1.0  # and aligned: 0.73 m when written


def test_two_take_offs_give_the_barometer_two_zeros():
    """Three rows, the top one flown after a battery swap from a take-off 3 m lower: one
    offset for all photos shrank the model by 14 % while every photo looked an inlier."""
    pos = _facade((3.5, 7.5, 11.5))
    second = pos[:, 2] > 10
    baro_zero = np.where(second, -3.0, 0.0)
    minutes = np.where(second, 40, 0)
    recon, photos = _survey(pos, gimbal=True, baro_zero=baro_zero, minutes=minutes)
    assert flights(photos) == [int(s) for s in second]
    alignment = align(recon, photos, FRAME, origin=ORIGIN)
    assert alignment.residuals["flights"] == 2
    assert abs(alignment.similarity.scale / (1 / MODEL_SCALE) - 1) < 0.01
    assert _camera_errors(recon, alignment).max() < 0.6


def test_gcps_along_one_line_are_refused_without_gimbal_tags():
    """Five GCPs along a 22 m bench toe, 5 cm off one line: fitted alone they tilted the
    cloud by 18 to 117 deg, with a GCP residual of a few cm and no word."""
    from aras.photogrammetry.georef import _check_gcp_spread

    rng = np.random.default_rng(0)
    along = np.column_stack([np.linspace(0, 22, 5), rng.normal(0, 0.05, 5), np.zeros(5)])
    residuals = {"gcp": {"rms_3d_m": 0.04}}
    with pytest.raises(ArasError, match="too close to one line"):
        _check_gcp_spread(along, residuals, [])
    spread = np.array([[0, 0, 0], [22, 0, 0], [0, 0, 10], [22, 3, 12]], dtype=float)
    said: list[str] = []
    _check_gcp_spread(spread, residuals, said)
    assert residuals["gcp_tilt_uncertainty_deg"] < 1.0 and said == []


def test_one_or_two_gcps_that_move_the_cloud_far_are_said():
    """A 15 m typo in one GCP's easting moved the cloud 15 m, accepted without a word."""
    from aras.photogrammetry.georef import _shift_doubts

    one = np.array([[15.0, 0.2, 0.1]])
    assert "moved the cloud 15.0 m" in " ".join(_shift_doubts(["G1"], one, one.mean(axis=0)))
    two = np.array([[15.0, 0.0, 0.0], [0.3, 0.2, 0.0]])
    said = " ".join(_shift_doubts(["G1", "G2"], two, two.mean(axis=0)))
    assert "G1 and G2 disagree by 14.7 m" in said
    honest = np.array([[1.5, -0.8, 0.4], [1.6, -0.7, 0.3]])
    assert _shift_doubts(["G1", "G2"], honest, honest.mean(axis=0)) == []


def test_photos_of_two_cameras_of_one_sensor_size_are_two_cameras():
    """A 24 mm and a 162 mm camera of one 4000 x 3000 sensor shared one focal length."""
    from aras.photogrammetry.sfm import one_camera

    wide = [PhotoMeta(Path(f"w{i}.jpg"), 4000, 3000, focal_35mm=24.0) for i in range(3)]
    long = [PhotoMeta(Path(f"t{i}.jpg"), 4000, 3000, focal_35mm=162.0) for i in range(3)]
    assert one_camera(wide) and not one_camera(wide + long)


def test_gimbal_tags_the_gps_contradicts_are_said():
    """Pitch tags 20 deg off on every photo have no spread between photos: the cloud was
    tilted by 20 deg without a word, where five rows up a 45 m face fix the tilt by GPS."""
    face = _facade((5.0, 15.0, 25.0, 35.0, 45.0), cols=12, span_m=60.0)
    for wrong, said in ((0.0, False), (20.0, True)):
        recon, photos = _survey(face, gimbal=True)
        for p in photos:
            p.gimbal_pitch = wrong  # the truth is level, looking north
        a = align(recon, photos, FRAME, origin=ORIGIN)
        assert any("from where the GPS positions do" in w for w in a.warnings) == said
        assert a.residuals["gimbal_vs_gps_up_deg"] == pytest.approx(wrong, abs=5.0)


def test_a_correct_gimbal_is_not_doubted_over_two_flights():
    """Two flights whose GPS heights differ tilt a GPS-only fit: a correct gimbal was said to
    be off (a review); the check is left to single flights. Over two benches 80 m apart,
    each flown level in a flight of its own, GPS heights 10 m apart tilt that fit by 6.5 deg
    against its 1.8 deg doubt: past the warning's 3 times the doubt, so only the flights keep
    it quiet. (A facade, or one grid split between two flights, never gets there: the test
    passed with the exemption removed.)"""
    benches = np.array([[x, y, 40.0] for y in (0.0, 10.0, 20.0, 80.0, 90.0, 100.0)
                        for x in np.linspace(0.0, 120.0, 9)])
    second = benches[:, 1] > 50.0
    for minutes, said in ((np.where(second, 20, 0), False), (np.zeros(len(benches)), True)):
        recon, photos = _survey(benches, gimbal=True, minutes=minutes)
        for p, later in zip(photos, second, strict=True):
            p.alt += 10.0 if later else 0.0
        a = align(recon, photos, FRAME, origin=ORIGIN)
        assert any("from where the GPS positions do" in w for w in a.warnings) == said


def test_a_mistyped_gcp_is_the_one_the_others_put_elsewhere():
    """In the fit of all five a mistyped GCP pulls the others, and the largest residual was
    another's: the message named the wrong point."""
    from aras.photogrammetry.georef import gcp_check_residuals, umeyama

    rng = np.random.default_rng(4)
    world = np.array([[0, 0, 0], [30, 2, 1], [5, 20, 12], [28, 25, 15], [15, 10, 30.0]])
    model = (world - world.mean(axis=0)) @ MODEL_R * MODEL_SCALE + MODEL_SHIFT
    typed = world + rng.normal(0, 0.01, world.shape)
    typed[0] += [1.5, 0.0, 0.0]  # G1's easting mistyped
    fit = umeyama(model, typed)
    whole = np.linalg.norm(fit.apply(model) - typed, axis=1)
    check = gcp_check_residuals(model, typed, None)
    assert int(np.argmax(check)) == 0 and check[0] > 1.0
    assert whole[0] < check[0]  # the fit of all spreads its error over the others
