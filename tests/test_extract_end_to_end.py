"""A generated scene through the whole chain: sets within tolerance of the truth."""

import subprocess
import sys

import laspy
import numpy as np
import pandas as pd
import pytest

from aras.io import read_cloud
from aras.orientation import axial_angle_deg
from aras.pipeline import ExtractParams, extract_joints


def _match(found: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Angle from each true set to its nearest found set."""
    return np.array([axial_angle_deg(found, t).min() for t in truth])


def test_sets_match_truth_on_generated_scene(small_scene_dir, small_scene):
    cloud = read_cloud(small_scene_dir / "cloud.laz")
    result = extract_joints(cloud)
    truth = np.array([s["normal"] for s in small_scene.truth["sets"]])
    found = result.sets[["normal_x", "normal_y", "normal_z"]].to_numpy()
    errors = _match(found, truth)
    assert len(found) == len(truth), result.sets
    assert errors.max() < 3.0, errors
    assert (result.sets["normal_z"] >= 0).all()
    # the table's dip and dip direction, what an engineer reads, are its normal's (DOMAIN.md)
    # and agree with the truth's
    n = result.sets[["normal_x", "normal_y", "normal_z"]].to_numpy()
    assert np.allclose(result.sets["dip_deg"], np.degrees(np.arccos(n[:, 2])), atol=1e-6)
    assert np.allclose(result.sets["dip_direction_deg"],
                       np.degrees(np.arctan2(n[:, 0], n[:, 1])) % 360, atol=1e-6)
    for s in small_scene.truth["sets"]:
        row = result.sets.iloc[int(np.argmin(axial_angle_deg(found, np.array(s["normal"]))))]
        assert abs(row.dip_deg - s["dip"]) < 3.0, (row, s)
        if s["dip"] > 20:  # a gentle set's dip direction is ill-defined: judged by its normal
            assert abs((row.dip_direction_deg - s["dip_direction"] + 180) % 360 - 180) < 5.0
    # a set's counts are its joints'
    for row in result.sets.itertuples():
        members = result.joints[result.joints["set_id"] == row.set_id]
        assert row.n_joints == len(members) and row.n_points == members["n_points"].sum()
    # spacing per set within 40% of the exposed truth: a small face shows few planes per set
    for t, s in zip(truth, small_scene.truth["sets"], strict=True):
        sid = int(np.argmin(axial_angle_deg(found, t)))
        sp = result.spacing
        fp = sp[(sp["set_id"] == sid) & (sp["kind"] == "FP")]["mean_m"].iloc[0]
        assert abs(fp / s["spacing_exposed_mean_m"] - 1) < 0.4, (s, fp)


def test_extraction_is_deterministic(small_scene_dir):
    cloud = read_cloud(small_scene_dir / "cloud.laz")
    a, b = extract_joints(cloud), extract_joints(cloud)
    pd.testing.assert_frame_equal(a.sets, b.sets)
    assert (a.point_joint_id == b.point_joint_id).all()


def test_dissertation_set_clustering_finds_true_sets(small_scene_dir, small_scene):
    """The dissertation's DBSCAN over sin^2 of the angle between normals (eps 0.021, min 5),
    which the user can choose instead of the mixture: no set it reports is spurious. (It
    misses the gentle set of this small face, which has 7 exposed joints; BENCHMARKS.md
    section 1 compares the methods on the evaluation scenes.)"""
    result = extract_joints(read_cloud(small_scene_dir / "cloud.laz"),
                            ExtractParams(set_method="dbscan"))
    truth = np.array([s["normal"] for s in small_scene.truth["sets"]])
    found = result.sets[["normal_x", "normal_y", "normal_z"]].to_numpy()
    assert len(found) >= 2, result.sets
    assert max(axial_angle_deg(truth, f).min() for f in found) < 5.0, result.sets


def test_dissertation_segmentation_gives_planes_of_true_sets(small_scene_dir, small_scene):
    """DBSCAN on the joint points (the dissertation's segmentation) merges touching joints
    into few segments, but the planes it fits lie on true sets: most of their points on
    planes within 10 deg of one."""
    result = extract_joints(read_cloud(small_scene_dir / "cloud.laz"),
                            ExtractParams(segmentation="dbscan", dbscan_min_points=30))
    truth = np.array([s["normal"] for s in small_scene.truth["sets"]])
    joints = result.joints
    near = np.array([axial_angle_deg(truth, n).min() < 10.0
                     for n in joints[["normal_x", "normal_y", "normal_z"]].to_numpy()])
    assert joints["n_points"][near].sum() >= 0.8 * joints["n_points"].sum(), joints


def test_cli_writes_tables_that_pandas_and_laspy_read(tmp_path, small_scene_dir):
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "aras.cli", "extract",
                           str(small_scene_dir / "cloud.laz"), "--out", str(out), "--quiet",
                           "--labeller", "geometric"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "| set |" in proc.stdout
    sets = pd.read_parquet(out / "sets.parquet")
    assert list(sets.columns) == ["set_id", "dip_deg", "dip_direction_deg", "normal_x", "normal_y",
                                  "normal_z", "n_joints", "n_points", "fisher_k", "alpha95_deg"]
    joints = pd.read_parquet(out / "joints.parquet")
    assert {"joint_id", "set_id", "d", "rmse_m", "area_m2"} <= set(joints.columns)
    # n . p + d = 0 holds in the input's own (UTM) coordinates
    c = joints[["centroid_x", "centroid_y", "centroid_z"]].to_numpy()
    n = joints[["normal_x", "normal_y", "normal_z"]].to_numpy()
    assert np.abs((c * n).sum(axis=1) + joints["d"]).max() < 0.01
    spacing = pd.read_parquet(out / "spacing.parquet")
    assert set(spacing["kind"]) == {"FP", "NP"}
    src = laspy.read(small_scene_dir / "cloud.laz")
    las = laspy.read(out / "labelled.laz")
    assert las.header.point_count == src.header.point_count
    assert np.allclose(las.x, src.x) and np.allclose(las.y, src.y)  # the input's order
    assert {"joint_id", "set_id"} <= set(las.point_format.extra_dimension_names)
    # each point's set is its joint's, and the input's CRS is carried
    set_of = dict(zip(joints["joint_id"], joints["set_id"], strict=True))
    pj, ps = np.asarray(las["joint_id"]), np.asarray(las["set_id"])
    on = pj >= 0
    assert np.array_equal(ps[on], [set_of[j] for j in pj[on]]) and (ps[~on] == -1).all()
    assert las.header.parse_crs() == src.header.parse_crs() is not None
    # labelled joint points mostly lie on true joints
    is_joint = np.asarray(las.classification) == 1
    assert (np.asarray(src.classification)[is_joint] == 1).mean() > 0.85
    assert (out / "stereonet.png").read_bytes()[:4] == b"\x89PNG"
    # a joint's centroid and rmse are of the points labelled with it (they were of the
    # RANSAC inliers before its rims and other exposures joined: 0.4 m off)
    xyz = np.column_stack([las.x, las.y, las.z])
    jid = np.asarray(las["joint_id"])
    for row in joints.itertuples():
        pts = xyz[jid == row.joint_id]
        normal = np.array([row.normal_x, row.normal_y, row.normal_z])
        dist = pts @ normal + row.d
        assert len(pts) == row.n_points
        mean = pts.mean(axis=0) - dist.mean() * normal  # onto the plane
        assert np.allclose([row.centroid_x, row.centroid_y, row.centroid_z], mean, atol=1e-3)
        assert row.rmse_m == pytest.approx(np.sqrt(np.mean(dist**2)), abs=1e-4)


def test_green_vegetation_is_never_a_joint(small_scene):
    """A flat green canopy is planar, but the colour rule keeps it out of the joints."""
    from aras.features import Features
    from aras.labelling import GeometricLabeller, label_voxels
    from aras.pipeline import ExtractParams, analyse_geometry

    local = small_scene.xyz - small_scene.xyz.min(axis=0)
    grid, feats = analyse_geometry(local, ExtractParams(), rgb=small_scene.rgb)
    assert isinstance(feats, Features) and feats.rgb is not None
    labels = label_voxels(GeometricLabeller(), grid.centres, feats, grid.size)
    counts = np.zeros((len(grid.centres), 5))
    np.add.at(counts, (grid.inverse, small_scene.cls), 1)
    vegetation = counts.argmax(axis=1) == 2
    assert (labels.cls[vegetation] == 1).mean() < 0.02
    assert (labels.cls[vegetation] == 2).mean() > 0.8


def test_a_cloud_without_north_reports_no_dip_directions(small_scene_dir):
    cloud = read_cloud(small_scene_dir / "cloud.laz")
    cloud.georeferenced = False  # as a reconstruction from photos without GPS
    result = extract_joints(cloud)
    for table in (result.sets, result.joints):
        assert table["dip_direction_deg"].isna().all()
    for table in (result.sets, result.joints, result.spacing):  # no scale either: spacing too
        assert (~table["georeferenced"]).all()
    assert result.sets["dip_deg"].notna().all()


def test_a_survey_folder_is_read_as_dagster_reads_it(tmp_path, small_scene_dir, capsys):
    """`aras extract SURVEY_FOLDER` took the folder for photos ("only 0 photos found"); it
    reads the folder's cloud, as the survey assets do."""
    from aras.cli import main

    out = tmp_path / "out"
    assert main(["extract", str(small_scene_dir), "--out", str(out), "--quiet",
                 "--labeller", "geometric", "--no-labelled-cloud"]) == 0
    assert f"{small_scene_dir / 'cloud.laz'}:" in capsys.readouterr().out
    assert len(pd.read_parquet(out / "sets.parquet")) >= 2
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["extract", str(empty), "--out", str(tmp_path / "o2"), "--quiet"]) == 2
    assert "holds no point cloud" in capsys.readouterr().err
