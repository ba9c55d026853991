"""Clouds and settings as users bring them: sparse surveys, stray points, Leica PTS, cut-short
PCD, out-of-range flags and output folders holding an earlier run. Each either works or ends
in one clear message, and no run leaves an earlier run's files mixed with its own."""

import subprocess
import sys

import laspy
import numpy as np
import open3d as o3d
import pytest

from aras.errors import InputError, ParameterError
from aras.io import read_cloud
from aras.lasout import write_las
from aras.pipeline import ExtractParams, analyse_geometry


def _aras(*args):
    return subprocess.run([sys.executable, "-m", "aras.cli", *map(str, args)],
                          capture_output=True, text=True)


def test_a_sparse_cloud_gets_tiles_that_hold_its_wider_neighbourhoods():
    """At 0.7 points per m^2 the voxel, and so the feature radius, grows past what the
    default 8 m tile holds: this raised "tile size must exceed twice the halo"."""
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 40, (1200, 2))
    xyz = np.c_[xy, 0.5 * xy[:, 0] + rng.normal(0, 0.01, len(xy))]
    grid, feats = analyse_geometry(xyz, ExtractParams())
    assert grid.size > 0.8 and len(feats.normals) == len(grid.centres)
    tilted = np.array([-0.5, 0.0, 1.0]) / np.sqrt(1.25)
    assert np.median(np.abs(feats.normals @ tilted)) > 0.99  # a plane, measured as one


def test_a_stray_point_at_zero_does_not_stop_the_labelled_cloud(tmp_path):
    """A UTM cloud with one (0, 0, 0) point spans more than LAS's integers hold at 1 mm; the
    writer failed at the very end of an extraction."""
    xyz = np.vstack([np.random.default_rng(1).uniform(0, 5, (300, 3))
                     + [700000.0, 4350000.0, 1500.0], [[0.0, 0.0, 0.0]]])
    write_las(tmp_path / "c.laz", xyz)
    back = laspy.read(tmp_path / "c.laz")
    assert np.abs(np.c_[back.x, back.y, back.z] - xyz).max() <= 0.0011  # a 2 mm grid


def test_a_cut_short_pcd_names_the_file(tmp_path):
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(
        np.random.default_rng(2).uniform(0, 5, (500, 3))))
    for ascii_ in (True, False):
        whole = tmp_path / f"whole_{ascii_}.pcd"
        o3d.io.write_point_cloud(str(whole), pcd, write_ascii=ascii_)
        assert len(read_cloud(whole)) == 500
        cut = tmp_path / f"cut_{ascii_}.pcd"
        cut.write_bytes(whole.read_bytes()[: whole.stat().st_size * 6 // 10])
        with pytest.raises(InputError, match=f"cut_{ascii_}.pcd: truncated: its header "
                                             "declares 500 points"):
            read_cloud(cut)


def test_leica_pts_and_a_header_after_a_blank_line(tmp_path):
    rows = np.random.default_rng(3).uniform(0, 5, (200, 3))
    body = "\n".join(f"{x:.3f} {y:.3f} {z:.3f} -120 10 200 30" for x, y, z in rows)
    (tmp_path / "scan.pts").write_text(f"# exported from the scanner\n{len(rows)}\n{body}\n")
    pts = read_cloud(tmp_path / "scan.pts")  # count line, then x y z intensity r g b
    assert len(pts) == 200 and np.allclose(pts.xyz, rows, atol=1e-3)
    assert pts.rgb is not None and tuple(pts.rgb[0]) == (10 * 257, 200 * 257, 30 * 257)
    csv = "\n".join(f"{x:.3f},{y:.3f},{z:.3f}" for x, y, z in rows)
    (tmp_path / "c.csv").write_text(f"\nx,y,z\n{csv}\n")
    assert len(read_cloud(tmp_path / "c.csv")) == 200


@pytest.mark.parametrize(("flag", "value", "name"), [
    ("--voxel-m", "0", "voxel_m"), ("--voxel-m", "nan", "voxel_m"),
    ("--min-inlier-fraction", "2", "min_inlier_fraction"), ("--tile-m", "-1", "tile_m")])
def test_a_setting_out_of_range_is_refused_before_the_cloud_is_read(tmp_path, flag, value,
                                                                      name):
    proc = _aras("extract", tmp_path / "not_read.laz", "--out", tmp_path / "out", flag, value)
    # the command line names its flag; the library and the Dagster settings their field
    assert proc.returncode == 2 and f"{flag} must be" in proc.stderr \
        and "Traceback" not in proc.stderr, proc.stderr
    assert not (tmp_path / "out").exists()
    with pytest.raises(ParameterError, match=name):
        ExtractParams(**{name: float(value)}).validate()
    from resources.settings import ExtractionSettings  # the Dagster launchpad's settings

    with pytest.raises(ParameterError, match=name):
        ExtractionSettings(**{name: float(value)}).params()


def test_an_earlier_runs_labelled_cloud_does_not_stay_beside_new_tables(tmp_path,
                                                                         small_scene_dir):
    """An earlier run's labelled.laz goes with the run that writes none; a file of that name
    that ARAS did not write (another program's) is the user's, and stays."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("the engineer's own file")
    run = ("extract", small_scene_dir / "cloud.laz", "--out", out, "--quiet", "--labeller",
           "geometric")
    assert _aras(*run).returncode == 0
    assert (out / "labelled.laz").exists()
    proc = _aras(*run, "--no-labelled-cloud")
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["joints.parquet", "notes.txt",
                                                     "sets.parquet", "spacing.parquet",
                                                     "stereonet.png"]
    (out / "labelled.laz").write_bytes(b"another program's labels")
    assert _aras(*run, "--no-labelled-cloud").returncode == 0
    assert (out / "labelled.laz").read_bytes() == b"another program's labels"


def test_synth_refuses_bad_values_and_writes_a_scene_whole_or_not_at_all(tmp_path):
    for args, said in ((["--benches", "0"], "--benches"), (["--density", "0"], "--density"),
                       (["--noise", "-0.01"], "--noise"), (["--width", "nan"], "--width")):
        proc = _aras("synth", "--out", tmp_path / "bad", *args)
        assert proc.returncode == 2 and said in proc.stderr and "Traceback" not in proc.stderr, \
            proc.stderr
    assert not (tmp_path / "bad").exists()
    blocked = tmp_path / "blocked"
    (blocked / "truth.json").mkdir(parents=True)
    proc = _aras("synth", "--out", blocked, "--width", "6", "--density", "100")
    assert proc.returncode == 2 and "truth.json" in proc.stderr, proc.stderr
    assert [p.name for p in blocked.iterdir()] == ["truth.json"]  # no cloud without its truth


def test_synth_replaces_its_own_scene_but_not_a_users_cloud(tmp_path):
    """`aras synth --out` a survey's folder wrote over the survey's own cloud.laz."""
    survey = tmp_path / "survey"
    survey.mkdir()
    (survey / "cloud.laz").write_bytes(b"the user's own cloud")
    proc = _aras("synth", "--out", survey, "--width", "6", "--density", "100")
    assert proc.returncode == 2 and "cloud.laz: exists and is not part of a scene" in proc.stderr
    assert (survey / "cloud.laz").read_bytes() == b"the user's own cloud"
    assert sorted(p.name for p in survey.iterdir()) == ["cloud.laz"]
    scene = tmp_path / "scene"
    for seed in ("1", "2"):  # an earlier generated scene is replaced
        proc = _aras("synth", "--out", scene, "--width", "6", "--density", "100", "--seed", seed)
        assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize(("flag", "value"), [("--scan-azimuth", "nan"), ("--coplanar-gap", "-1"),
                                             ("--sample-interval", "0"), ("--scan-band", "0")])
def test_characterise_refuses_a_setting_out_of_range_before_any_work(tmp_path, flag, value):
    """--scan-azimuth nan gave an all-NaN Terzaghi table and exit 0; --coplanar-gap -1 was
    taken, and changed a block volume from 72 to 2 m^3."""
    proc = _aras("characterise", tmp_path / "not_read.laz", "--out", tmp_path / "out", flag,
                 value)
    assert proc.returncode == 2 and flag in proc.stderr and "Traceback" not in proc.stderr, \
        proc.stderr
    assert not (tmp_path / "out").exists()


def test_weights_given_to_the_geometric_labeller_are_not_ignored_silently(tmp_path,
                                                                          small_scene_dir):
    proc = _aras("extract", small_scene_dir / "cloud.laz", "--out", tmp_path / "out",
                 "--labeller", "geometric", "--weights", tmp_path / "mine.pt")
    assert proc.returncode == 2 and "mine.pt is for the pointnet labeller" in proc.stderr, \
        proc.stderr


def _refuse(name: str) -> None:
    raise InputError(name, "2 points have NaN coordinates")


def test_a_refusal_raised_in_a_worker_process_arrives_whole(tmp_path):
    """InputError did not unpickle (its __init__ takes path and reason), so a refusal raised
    in a process pool came back as a TypeError about arguments, not the file and its fault."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    with ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn")) as pool:
        with pytest.raises(InputError, match="cloud.laz: 2 points have NaN") as caught:
            pool.submit(_refuse, str(tmp_path / "cloud.laz")).result()
    assert caught.value.path == tmp_path / "cloud.laz"


def test_gcps_given_with_a_cloud_are_refused_not_ignored(tmp_path, small_scene_dir):
    gcp = tmp_path / "gcp.csv"
    gcp.write_text("name,easting,northing,elevation\nG1,1,2,3\n")
    proc = _aras("extract", small_scene_dir / "cloud.laz", "--gcp", gcp, "--out", tmp_path / "o")
    assert proc.returncode == 2 and "--gcp is for a folder of photos" in proc.stderr, proc.stderr
    assert not (tmp_path / "o").exists()


def test_a_failed_photo_extraction_leaves_no_folder_it_made(tmp_path):
    """`--out newA/newB/out` left newA/newB behind when the photos could not be used."""
    (tmp_path / "photos").mkdir()
    proc = _aras("extract", tmp_path / "photos", "--out", tmp_path / "newA" / "newB" / "out")
    assert proc.returncode == 2 and "photos" in proc.stderr, proc.stderr
    assert not (tmp_path / "newA").exists()
