"""A readers-and-writers review's reproductions: clouds as other tools write them, and outputs
that keep what the input had. Each failed on the code before."""

from __future__ import annotations

import laspy
import numpy as np
import pytest

from aras.errors import InputError
from aras.io import read_cloud
from aras.outputs import write_labelled_cloud, written_by_aras


def _xyz(n=300, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0, 5, (n, 3)) + [700000.0, 4350000.0, 1500.0]


def _table(xyz, rgb, header="", sep=",", bom=False):
    body = "\n".join(sep.join([*(f"{v:.4f}" for v in p), *(str(int(c)) for c in q)])
                     for p, q in zip(xyz, rgb, strict=True))
    return ("\ufeff" if bom else "") + header + body + "\n"


def test_a_bom_before_the_first_point_loses_no_point(tmp_path):
    xyz, rgb = _xyz(), np.full((300, 3), 100)
    (tmp_path / "bom.csv").write_text(_table(xyz, rgb, bom=True), encoding="utf-8")
    cloud = read_cloud(tmp_path / "bom.csv")
    assert len(cloud.xyz) == 300 and np.allclose(cloud.xyz[0], xyz[0], atol=1e-4)


def test_a_header_places_the_columns(tmp_path):
    """X,Y,Z,Intensity,R,G,B took intensity, R and G for the colour."""
    xyz = _xyz()
    intensity = np.arange(300) % 200
    rgb = np.tile([[10, 150, 240]], (300, 1))
    rows = np.column_stack([intensity, rgb])
    (tmp_path / "i.csv").write_text(_table(xyz, rows, header="X,Y,Z,Intensity,R,G,B\n"))
    cloud = read_cloud(tmp_path / "i.csv")
    assert (cloud.rgb // 257 == [10, 150, 240]).all()
    # headerless, seven columns: no guess at which three are colour
    (tmp_path / "i.txt").write_text(_table(xyz, rows, sep=" "))
    assert read_cloud(tmp_path / "i.txt").rgb is None


def test_each_scan_of_a_pts_file_is_read(tmp_path):
    xyz, rgb = _xyz(), np.full((300, 3), 90)
    rows = np.column_stack([np.full(300, 7), rgb])
    text = "150\n" + _table(xyz[:150], rows[:150], sep=" ") + "150\n" + _table(
        xyz[150:], rows[150:], sep=" ")
    (tmp_path / "two.pts").write_text(text)
    cloud = read_cloud(tmp_path / "two.pts")
    assert len(cloud.xyz) == 300 and (cloud.rgb // 257 == 90).all()


@pytest.mark.parametrize("text", ["611998,032;4212003,477;1328,007\n" * 200,
                                  "611998,032 4212003,477 1328,007\n" * 200])
def test_decimal_commas_are_named(tmp_path, text):
    (tmp_path / "d.txt").write_text(text)
    with pytest.raises(InputError, match="decimal commas"):
        read_cloud(tmp_path / "d.txt")


@pytest.mark.parametrize(("kind", "values"), [("ushort", [34438, 22359, 42148]),
                                              ("float", [0.52, 0.34, 0.64])])
def test_ply_colours_of_every_type(tmp_path, kind, values):
    """Open3D divides every colour by 255: 16-bit colours wrapped, 0..1 floats came out black."""
    xyz = _xyz()
    path = tmp_path / f"{kind}.ply"
    head = ("ply\nformat ascii 1.0\nelement vertex 300\nproperty double x\nproperty double y\n"
            f"property double z\nproperty {kind} red\nproperty {kind} green\nproperty {kind} blue\n"
            "end_header\n")
    path.write_text(head + "\n".join(" ".join([*(f"{v:.4f}" for v in p), *map(str, values)])
                                     for p in xyz) + "\n")
    rgb = read_cloud(path).rgb
    expect = np.array(values) if kind == "ushort" else np.array(values) * 65535
    assert np.abs(rgb[0] - expect).max() <= 1


def test_a_crs_pyproj_cannot_parse_leaves_the_points_readable(tmp_path):
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales, header.offsets = [0.001] * 3, [700000.0, 4350000.0, 1500.0]
    header.vlrs.append(laspy.vlrs.known.WktCoordinateSystemVlr(
        'PROJCS["my local grid",GEOGCS["x"],UNIT["metre",1]]'))
    las = laspy.LasData(header)
    xyz = _xyz()
    las.x, las.y, las.z = xyz.T
    las.write(tmp_path / "grid.las")
    cloud = read_cloud(tmp_path / "grid.las")
    assert len(cloud.xyz) == 300 and cloud.crs_wkt is None


def test_labelled_cloud_keeps_the_inputs_records(tmp_path):
    """labelled.laz was rewritten at 1 mm in format 7: a 0.1 mm survey lost its precision,
    and its intensity, GPS time, returns and own fields were dropped."""
    header = laspy.LasHeader(point_format=1, version="1.2")
    header.scales, header.offsets = [0.0001] * 3, [700000.123, 4350000.456, 1500.0]
    header.add_extra_dim(laspy.ExtraBytesParams(name="myfield", type=np.float32))
    las = laspy.LasData(header)
    xyz = _xyz() + np.random.default_rng(1).uniform(0, 1e-3, (300, 3))
    las.x, las.y, las.z = xyz.T
    las.intensity = np.arange(300)
    las.gps_time = np.linspace(0, 10, 300)
    las.classification = np.full(300, 2)
    las["myfield"] = np.linspace(0, 1, 300).astype(np.float32)
    las.write(tmp_path / "survey.las")
    cloud = read_cloud(tmp_path / "survey.las")
    write_labelled_cloud(tmp_path / "labelled.laz", cloud, np.ones(300, dtype=np.uint8),
                         np.arange(300) % 5, np.zeros(300))
    out, inp = laspy.read(tmp_path / "labelled.laz"), laspy.read(tmp_path / "survey.las")
    assert (np.asarray(out.X) == np.asarray(inp.X)).all() and out.header.scales[0] == 0.0001
    for name in ("intensity", "gps_time", "myfield"):
        assert np.array_equal(np.asarray(out[name]), np.asarray(inp[name])), name
    assert (np.asarray(out.classification) == 1).all()
    assert (np.asarray(out["input_classification"]) == 2).all()
    assert (np.asarray(out["joint_id"]) == np.arange(300) % 5).all()


def test_a_header_may_name_the_axes_easting_northing_height(tmp_path):
    xyz = _xyz()
    rows = np.column_stack([np.arange(300), xyz])
    text = "id,easting,northing,height\n" + "\n".join(
        f"{int(r[0])},{r[1]:.4f},{r[2]:.4f},{r[3]:.4f}" for r in rows) + "\n"
    (tmp_path / "en.csv").write_text(text)
    assert np.allclose(read_cloud(tmp_path / "en.csv").xyz, xyz, atol=1e-4)
    # a header whose names hold commas' neighbours: not decimal commas
    (tmp_path / "u.csv").write_text("X (m),Y (m),Z (m)\n" + "\n".join(
        f"{p[0]:.4f},{p[1]:.4f},{p[2]:.4f}" for p in xyz) + "\n")
    assert np.allclose(read_cloud(tmp_path / "u.csv").xyz, xyz, atol=1e-4)


def test_an_input_field_of_another_type_is_replaced_not_wrapped(tmp_path):
    """The input's uint8 set_id stored -1 as 255 on every point in no set."""
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales, header.offsets = [0.001] * 3, [700000.0, 4350000.0, 1500.0]
    header.add_extra_dim(laspy.ExtraBytesParams(name="set_id", type=np.uint8))
    las = laspy.LasData(header)
    las.x, las.y, las.z = _xyz().T
    las.write(tmp_path / "in.las")
    cloud = read_cloud(tmp_path / "in.las")
    write_labelled_cloud(tmp_path / "out.laz", cloud, np.zeros(300, dtype=np.uint8),
                         np.full(300, -1), np.full(300, -1))
    assert (np.asarray(laspy.read(tmp_path / "out.laz")["set_id"]) == -1).all()


def test_an_inputs_own_joint_ids_are_kept_beside_ours(tmp_path):
    """An `aras synth` cloud holds its truth as joint_id / set_id: labelled.laz wrote ours
    over them, and the truth a user meant to compare with in CloudCompare was gone."""
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales, header.offsets = [0.001] * 3, [700000.0, 4350000.0, 1500.0]
    for name in ("joint_id", "set_id"):
        header.add_extra_dim(laspy.ExtraBytesParams(name=name, type=np.int32))
    las = laspy.LasData(header)
    las.x, las.y, las.z = _xyz().T
    truth = np.arange(300) % 7 - 1
    las["joint_id"], las["set_id"] = truth, truth % 3
    las.write(tmp_path / "scene.las")
    cloud = read_cloud(tmp_path / "scene.las")
    ours = np.arange(300) % 4 - 1
    write_labelled_cloud(tmp_path / "out.laz", cloud, np.zeros(300, dtype=np.uint8), ours,
                         np.zeros(300))
    out = laspy.read(tmp_path / "out.laz")
    assert np.array_equal(out["joint_id"], ours)
    assert np.array_equal(out["input_joint_id"], truth)
    assert np.array_equal(out["input_set_id"], truth % 3)
    # ours as ARAS describes them, so a later run knows the file for its own
    # (`--no-labelled-cloud` removes an earlier run's labelled.laz, never another program's)
    dims = {d.name: d for d in out.point_format.extra_dimensions}
    assert dims["joint_id"].description.startswith("ARAS")
    assert written_by_aras(tmp_path / "out.laz")


def test_an_input_changed_since_it_was_read_is_not_written_over_the_points(tmp_path):
    """Only the point count was checked: an input moved by 50 m since reading gave a
    labelled.laz 50 m off the points that were labelled."""
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales, header.offsets = [0.001] * 3, [700000.0, 4350000.0, 1500.0]
    las = laspy.LasData(header)
    xyz = _xyz()
    las.x, las.y, las.z = xyz.T
    las.write(tmp_path / "in.las")
    cloud = read_cloud(tmp_path / "in.las")
    las.x = xyz[:, 0] + 50.0
    las.write(tmp_path / "in.las")
    write_labelled_cloud(tmp_path / "out.laz", cloud, np.zeros(300, dtype=np.uint8),
                         np.full(300, -1), np.full(300, -1))
    out = laspy.read(tmp_path / "out.laz")
    assert np.allclose(np.column_stack([out.x, out.y, out.z]), xyz, atol=1e-3)


def test_a_header_after_comment_lines_and_both_axis_families(tmp_path):
    """The first row of numbers was looked for in five lines only; x,y,z,easting,northing,
    elevation mixed axes from both triples, by the hash seed of the day."""
    xyz = _xyz()
    local = xyz - [700000.0, 4350000.0, 1500.0]
    rows = "\n".join(f"{a[0]:.4f},{a[1]:.4f},{a[2]:.4f},{b[0]:.4f},{b[1]:.4f},{b[2]:.4f}"
                     for a, b in zip(local, xyz, strict=True))
    text = "# a\n# b\n# c\n# d\nx,y,z,easting,northing,elevation\n\n" + rows + "\n"
    (tmp_path / "both.csv").write_text(text)
    assert np.allclose(read_cloud(tmp_path / "both.csv").xyz, local, atol=1e-4)


def test_a_fresh_las_numbers_its_returns_and_states_its_crs_in_wkt1(tmp_path):
    """LAS 1.4 formats 6-10 number returns from 1 (all zeros left a PDAL returns filter
    nothing to select) and state the CRS in OGC WKT 1, which PDAL writes and older readers
    parse (laspy writes WKT 2)."""
    from pyproj import CRS

    from aras.lasout import write_las

    utm = CRS.from_epsg(32611)
    write_las(tmp_path / "c.laz", _xyz(), crs_wkt=utm.to_wkt())
    las = laspy.read(tmp_path / "c.laz")
    assert set(las.return_number) == {1} and set(las.number_of_returns) == {1}
    wkt = next(v for v in las.header.vlrs if isinstance(v, laspy.vlrs.known.WktCoordinateSystemVlr))
    assert wkt.string.startswith("PROJCS[") and las.header.global_encoding.wkt
    assert las.header.parse_crs() == utm
