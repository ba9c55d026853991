"""A third readers-and-writers review's reproductions (fourteenth session): a binary PCD of
doubles, an E57 with 16-bit colours, a text header that names no axes, a LAS cut at a
record's end, and the photos' dense cloud when the outputs fail. Each failed on the code
before."""

from __future__ import annotations

import laspy
import numpy as np
import pandas as pd
import pytest

from aras.errors import ArasError, InputError
from aras.io import PointCloud, read_cloud
from aras.lasout import write_las

UTM = np.array([700000.0, 4350000.0, 1500.0])


def _xyz(n=500, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0, 50, (n, 3)) + UTM + rng.uniform(0, 1, 3)


def test_a_binary_pcd_of_doubles_keeps_its_utm_coordinates(tmp_path):
    """Open3D's legacy reader gave every point of such a file as 0, 0, 0, and the cloud then
    had 'no planar surface'."""
    xyz = _xyz()
    rgb = np.random.default_rng(1).integers(0, 256, (len(xyz), 3))
    packed = ((rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]).astype(np.uint32)
    records = np.zeros(len(xyz), dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8"),
                                        ("rgb", "<u4")])
    records["x"], records["y"], records["z"], records["rgb"] = *xyz.T, packed
    header = (f"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z rgb\nSIZE 8 8 8 4\nTYPE F F F U\n"
              f"COUNT 1 1 1 1\nWIDTH {len(xyz)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n"
              f"POINTS {len(xyz)}\nDATA binary\n")
    path = tmp_path / "survey.pcd"
    path.write_bytes(header.encode() + records.tobytes())
    cloud = read_cloud(path)
    assert np.abs(cloud.xyz - xyz).max() < 1e-6
    assert cloud.rgb is not None and np.abs(cloud.rgb / 257.0 - rgb).max() < 0.51


def _e57_written_as(path, xyz, colour, integer_node, dtype, monkeypatch):
    """A one-scan E57 written by pye57 with its libe57 `IntegerNode` replaced (pye57 writes
    colour as 0..255 integers only) and its colour buffers of `dtype`; pye57 is as it was
    before the file is read."""
    import pye57
    import pye57.e57 as e57_module

    real = e57_module.libe57

    class Writer:
        def __getattr__(self, name):
            return getattr(real, name)

        @staticmethod
        def IntegerNode(image, *args):  # noqa: N802 - libe57's name
            return integer_node(real, image, *args)

    with monkeypatch.context() as m:
        m.setattr(e57_module, "libe57", Writer())
        for f in ("colorRed", "colorGreen", "colorBlue"):
            m.setitem(e57_module.SUPPORTED_POINT_FIELDS, f, dtype)
        w = pye57.E57(str(path), mode="w")
        w.write_scan_raw({"cartesianX": xyz[:, 0], "cartesianY": xyz[:, 1],
                          "cartesianZ": xyz[:, 2], "colorRed": colour[:, 0],
                          "colorGreen": colour[:, 1], "colorBlue": colour[:, 2]}, name="scan")
        w.close()
    return path


def test_an_e57_with_16_bit_colours_reads_them_at_their_range(tmp_path, monkeypatch):
    """E57 allows colours of 0..65535 (colorLimits says which); pye57 reads colour into
    bytes, so such a scan failed as 'truncated or corrupt'."""
    def sixteen_bit_limits(real, image, *args):  # the prototype's and the limits' 255 -> 65535
        args = [65535 if (a == 255 and i == len(args) - 1) else a for i, a in enumerate(args)]
        return real.IntegerNode(image, *args)

    rng = np.random.default_rng(0)
    xyz = rng.uniform(0, 20, (1000, 3))
    rgb = rng.integers(0, 65536, (1000, 3)).astype(np.uint16)
    path = _e57_written_as(tmp_path / "scan.e57", xyz, rgb, sixteen_bit_limits, "H", monkeypatch)
    cloud = read_cloud(path)
    assert np.abs(cloud.xyz - xyz).max() < 1e-6
    assert (cloud.rgb == rgb).all()


def test_an_e57_with_float_colours_and_no_limit_reads_them_as_0_to_1(tmp_path, monkeypatch):
    """Colours stored as floats of 0..1 with no usable colorLimits came out as 0..257 of
    65535: nearly black."""
    def float_colours(real, image, *args):  # float colour, a colorLimits maximum of 0
        if args == (0, 0, 255):
            return real.FloatNode(image, 0.0, real.E57_SINGLE, 0.0, 1.0)
        if args == (255,):
            return real.FloatNode(image, 0.0)
        return real.IntegerNode(image, *args)

    rng = np.random.default_rng(0)
    xyz, colour = rng.uniform(0, 20, (1000, 3)), rng.uniform(0, 1, (1000, 3))
    path = _e57_written_as(tmp_path / "scan.e57", xyz, colour, float_colours, "d", monkeypatch)
    cloud = read_cloud(path)
    assert np.abs(cloud.rgb / 65535.0 - colour).max() < 1e-3


def _table(path, header, cols):
    path.write_text(header + "\n" + "\n".join(",".join(f"{v:.3f}" for v in row)
                                              for row in cols) + "\n")
    return path


@pytest.mark.parametrize("header", ["PointID,Easting,Northing,RL",
                                    "PointID,Easting,Northing,RL,",  # a spreadsheet's comma
                                    "id,X[m],Y[m],Z[m]", "n,x (m),y (m),elevation_m"])
def test_a_header_places_the_axes_by_their_names(tmp_path, header):
    """PointID, Easting, Northing, RL (RL: reduced level, the mines' elevation) took the
    point numbers for x, easting for y and northing for z, without a word; with a trailing
    comma, or names with units, as well."""
    xyz = _xyz()
    rows = np.column_stack([np.arange(len(xyz)), xyz])
    cloud = read_cloud(_table(tmp_path / "pickup.csv", header, rows))
    assert np.abs(cloud.xyz - xyz).max() < 1e-3


@pytest.mark.parametrize("header, cause", [
    ("a,b,c,d", r"its header \(a, b, c, d\) names no x, y, z columns"),
    ("lat,lon,alt,id", r"holds latitude and longitude \(degrees\)"),
    ("a,b,c", r"its header \(a, b, c\) names no x, y, z columns.*names 3 columns for rows "
              r"of 4"),
])
def test_a_header_that_names_no_axes_is_refused(tmp_path, header, cause):
    rows = np.column_stack([_xyz(), np.zeros(500)])
    path = _table(tmp_path / "points.csv", header, rows)
    with pytest.raises(InputError, match=f"points.csv: {cause}"):
        read_cloud(path)


def test_a_las_cut_at_a_record_end_is_truncated(tmp_path):
    """laspy reads the whole records there are: a file cut between two came back as a
    smaller cloud."""
    full = write_las(tmp_path / "full.las", _xyz(3000))
    header = laspy.read(full).header
    cut = header.offset_to_point_data + 1500 * header.point_format.size
    path = tmp_path / "cut.las"
    path.write_bytes(full.read_bytes()[:cut])
    with pytest.raises(InputError, match="cut.las: is truncated: its header declares 3000 "
                                         "points, the file holds 1500"):
        read_cloud(path)


def test_the_photos_dense_cloud_stays_when_the_outputs_fail(tmp_path):
    """The dense cloud was moved into the outputs' temporary folder and went with it, so
    `aras extract PHOTOS` had nothing left to keep for a rerun."""
    from types import SimpleNamespace

    from aras.outputs import write_extraction

    scratch, out = tmp_path / "scratch", tmp_path / "out"
    scratch.mkdir()
    (out / "stereonet.png").mkdir(parents=True)  # a folder where an output goes: refused
    dense = {"cloud.laz": scratch / "cloud.laz", "cloud.json": scratch / "cloud.json"}
    dense["cloud.laz"].write_bytes(b"minutes of reconstruction")
    dense["cloud.json"].write_text("{}")
    unit = {"normal_x": [0.0], "normal_y": [0.0], "normal_z": [1.0]}
    result = SimpleNamespace(labeller="t", labeller_sha256=None, spacing=pd.DataFrame({"set_id": [0]}),
                             sets=pd.DataFrame(unit),
                             joints=pd.DataFrame({**unit, "set_id": [0], "n_points": [10]}))
    cloud = PointCloud(np.zeros((200, 3)), source=tmp_path / "in.laz")
    with pytest.raises(ArasError, match="is a folder where an output file goes"):
        write_extraction(result, cloud, out, labelled_cloud=False, also=dense)
    assert dense["cloud.laz"].read_bytes() == b"minutes of reconstruction"
    assert dense["cloud.json"].exists() and not (out / "cloud.laz").exists()


def _ply_with_classes(path, xyz, classes):
    header = (f"ply\nformat ascii 1.0\nelement vertex {len(xyz)}\nproperty double x\n"
              "property double y\nproperty double z\nproperty float scalar_Classification\n"
              "end_header\n")
    path.write_text(header + "\n".join(f"{a:.3f} {b:.3f} {c:.3f} {k}"
                                       for (a, b, c), k in zip(xyz, classes, strict=True)) + "\n")
    return path


@pytest.mark.parametrize("kind", ["text", "ply"])
def test_a_classification_column_is_kept_beside_ours_in_labelled_laz(tmp_path, kind):
    """Only a LAS kept its classification: a PLY's scalar_Classification (CloudCompare's
    name) or a text column named Classification was dropped."""
    from aras.outputs import write_labelled_cloud

    xyz = _xyz()
    classes = np.random.default_rng(2).integers(0, 8, len(xyz))
    if kind == "text":
        path = _table(tmp_path / "cloud.csv", "X,Y,Z,Classification",
                      np.column_stack([xyz, classes]))
    else:
        path = _ply_with_classes(tmp_path / "cloud.ply", xyz, classes)
    cloud = read_cloud(path)
    assert (cloud.classification == classes).all()
    n = len(cloud)
    out = write_labelled_cloud(tmp_path / "labelled.laz", cloud, np.ones(n, np.uint8),
                               np.full(n, -1), np.full(n, -1))
    las = laspy.read(out)
    assert (np.asarray(las.input_classification) == classes).all()
    assert (np.asarray(las.classification) == 1).all()  # ours, in the LAS field
