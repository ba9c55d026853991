"""Camera maths, DEM reading and the photo lines on a generated pit, against its true surface."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aras.errors import InputError
from aras.missions.benches import bench_lines
from aras.missions.camera import PlanningError, gsd_at, height_for_gsd, imaging_plan
from aras.missions.dem import Geodesy, check_area, read_dem
from aras.missions.faces import face_lines
from aras.missions.grid import area_grid
from aras.missions.profiles import DRONES
from aras.missions.synthetic_dem import write_pit

MAVIC = DRONES["mavic-pro"]


def test_gsd_height_and_spacing_follow_the_dissertation_formulas():
    cam = MAVIC.camera
    h = height_for_gsd(cam, 0.0127)
    assert gsd_at(cam, h) == pytest.approx(0.0127)
    # the pinhole's own form, independent of the angle of view: GSD = pixel pitch x h / f
    pitch_m = cam.sensor_width_mm / 1000 / cam.image_width_px
    assert h == pytest.approx(0.0127 * cam.focal_mm / 1000 / pitch_m)
    plan = imaging_plan(cam, 0.01, 0.8, 0.7)
    assert plan.footprint_across_m == pytest.approx(0.01 * cam.image_width_px)
    assert plan.footprint_along_m == pytest.approx(plan.footprint_across_m * 3 / 4)
    assert plan.spacing_along_m == pytest.approx(plan.footprint_along_m * 0.2)
    assert plan.spacing_across_m == pytest.approx(plan.footprint_across_m * 0.3)
    # one photo per b metres at the trigger interval, and under half a pixel of blur
    assert plan.speed_mps <= plan.spacing_along_m / cam.min_trigger_interval_s + 1e-9
    assert plan.speed_mps * cam.exposure_s <= 0.5 * plan.gsd_m + 1e-12


def test_every_profile_reaches_one_centimetre_under_the_cap():
    for drone in DRONES.values():
        plan = imaging_plan(drone.camera, 0.01)
        assert 5 < plan.height_m < 120, drone.key
        assert drone.battery_j > 1e5


def test_gsd_beyond_the_cap_is_refused_with_the_reachable_one():
    with pytest.raises(PlanningError, match="over the 120 m cap"):
        imaging_plan(MAVIC.camera, 0.05)


def test_dem_states_its_datum_and_geoid_is_applied(pit_tif):
    dem = read_dem(pit_tif)
    assert dem.vertical_datum == "egm96"
    geo = Geodesy(dem.crs, dem.vertical_datum)
    lon, lat, h_ell, h_egm = geo.to_wgs84(np.array([450_000.0]), np.array([4_400_000.0]),
                                          np.array([1500.0]))
    # EGM96 undulation in central Nevada is about -21 m: never a silent zero shift
    assert h_egm[0] == 1500.0
    assert -25 < h_ell[0] - h_egm[0] < -18
    x, y = geo.from_lonlat(lon, lat)
    assert abs(x[0] - 450_000) < 1e-3 and abs(y[0] - 4_400_000) < 1e-3


def test_dem_without_datum_needs_it_said(pit, tmp_path):
    import rasterio

    path = write_pit(pit, tmp_path / "plain.tif", vertical="ellipsoid")
    with rasterio.open(path, "r+") as d:
        d.update_tags(ARAS_VERTICAL_DATUM="")
    with pytest.raises(InputError, match="vertical datum"):
        read_dem(path)
    assert read_dem(path, "ellipsoid").vertical_datum == "ellipsoid"


def test_a_corrupt_dem_says_what_gdal_found(pit, tmp_path):
    """rasterio's own message is "Read failed. See previous exception for details."."""
    import rasterio

    path = write_pit(pit, tmp_path / "pit.tif")
    with rasterio.open(path) as src:
        profile, z = src.profile, src.read(1)
    profile.update(compress="deflate")
    with rasterio.open(tmp_path / "deflate.tif", "w", **profile) as dst:
        dst.write(z, 1)
    data = bytearray((tmp_path / "deflate.tif").read_bytes())
    data[3000:23000] = np.random.default_rng(0).bytes(20000)  # the compressed strips
    (tmp_path / "deflate.tif").write_bytes(bytes(data))
    with pytest.raises(InputError) as err:
        read_dem(tmp_path / "deflate.tif")
    message = str(err.value)
    assert "deflate.tif" in message and "previous exception" not in message
    assert len(message.split("cannot read as a raster: ", 1)[1]) > 20  # GDAL's own cause


def test_heights_no_ground_has_are_refused(pit, tmp_path):
    """An undeclared nodata value (-9999) or garbage cells would be flown as ground."""
    import rasterio

    path = write_pit(pit, tmp_path / "pit.tif")
    with rasterio.open(path, "r+") as dst:
        dst.nodata = None
        z = dst.read(1)
        z[:5, :5] = -9999.0
        dst.write(z, 1)
    with pytest.raises(InputError, match=r"pit.tif: heights from -9999 to .* are no ground"):
        read_dem(path)


def _true_agl(pit, xyz):
    return xyz[:, 2] - pit.height(xyz[:, 0], xyz[:, 1])


def test_bench_waypoints_hold_height_and_sit_mid_bench(pit, pit_tif):
    dem = read_dem(pit_tif)
    mask = check_area(dem, dem.valid_area())
    plan = imaging_plan(MAVIC.camera, 0.01)
    lines = bench_lines(dem, mask, plan)
    assert len(lines) == pit.spec.n_benches - 1  # every bench between two faces, ramp-cut
    for ln in lines:
        err = np.abs(_true_agl(pit, ln.xyz) - plan.height_m)
        assert err.max() < 0.5
        step = np.hypot(*np.diff(ln.xyz[:, :2], axis=0).T)
        assert step.max() <= plan.spacing_along_m + 1e-6
    s = pit.spec
    run = s.bench_height / math.tan(math.radians(s.face_angle_deg))
    xy = np.concatenate([ln.xyz[:, :2] for ln in lines])
    rho = np.hypot((xy[:, 0] - s.centre_e) / s.ellipticity, xy[:, 1] - s.centre_n)
    t = rho - s.floor_radius - run  # distance past the first face
    within = np.mod(t, run + s.bench_width)
    # centreline mid-floor: half a bench width from the toe, to within 2.5 m
    assert np.median(np.abs(within - s.bench_width / 2)) < 1.0
    assert np.percentile(np.abs(within - s.bench_width / 2), 95) < 2.5


def test_area_grid_keeps_height_and_overlaps(pit, pit_tif):
    dem = read_dem(pit_tif)
    area = dem.valid_area()
    plan = imaging_plan(MAVIC.camera, 0.01)
    lines = area_grid(dem, area, plan)
    xyz = np.concatenate([ln.xyz for ln in lines])
    err = np.abs(_true_agl(pit, xyz) - plan.height_m)
    assert err.max() < 1.0
    assert np.percentile(err, 99) < 0.5
    for ln in lines:
        assert np.hypot(*np.diff(ln.xyz[:, :2], axis=0).T).max() <= plan.spacing_along_m + 1e-6
    # neighbouring lines no further apart than the side-overlap spacing
    mids = np.array([ln.xyz[len(ln) // 2, :2] for ln in lines])
    direction = lines[0].xyz[-1, :2] - lines[0].xyz[0, :2]
    d = direction / np.linalg.norm(direction)
    offsets = np.unique(np.round(mids @ np.array([d[1], -d[0]]), 3))
    assert np.diff(offsets).max() <= plan.spacing_across_m + 1e-3


def test_face_passes_look_square_onto_steep_faces_at_the_gsd_range(pit, pit_tif):
    dem = read_dem(pit_tif)
    mask = check_area(dem, dem.valid_area())
    plan = imaging_plan(MAVIC.camera, 0.01)
    lines = face_lines(dem, mask, plan)
    assert len(lines) >= pit.spec.n_benches
    ranges = []
    for ln in lines:
        h = np.radians(ln.heading)
        p = np.radians(ln.pitch)
        view = np.stack([np.sin(h) * np.cos(p), np.cos(h) * np.cos(p), np.sin(p)], axis=1)
        t = np.arange(0, 3 * plan.height_m, 0.05)
        ray = ln.xyz[:, None, :] + t[None, :, None] * view[:, None, :]
        below = ray[..., 2] < pit.height(ray[..., 0], ray[..., 1])
        hit = np.argmax(below, axis=1)
        ranges.append(t[hit[below.any(axis=1)]])
    r = np.concatenate(ranges)
    # the camera axis meets the face at the range that gives the GSD (face dip estimated)
    assert np.median(np.abs(r - plan.height_m)) < 1.0
    assert abs(lines[0].pitch[0] + (90 - pit.spec.face_angle_deg)) < 4


@pytest.mark.parametrize("crs", ["EPSG:2227", "EPSG:32611+6360"])
def test_a_dem_in_feet_is_refused_not_flown_as_metres(pit, tmp_path, crs):
    """A state-plane DEM in US survey feet (California zone 3) was planned as metres: home
    3,440 m up, really 1,049 m, and waypoints below the take-off point underground. Heights
    in feet under metric UTM (NAVD88 height in feet) are as wrong."""
    import rasterio
    from pyproj import CRS

    path = write_pit(pit, tmp_path / "pit.tif")
    with rasterio.open(path, "r+") as dst:
        dst.crs = rasterio.crs.CRS.from_wkt(CRS.from_user_input(crs).to_wkt())
    with pytest.raises(InputError, match=r"pit.tif: the DEM's CRS .* is in US survey foot"):
        read_dem(path)
