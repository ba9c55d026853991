"""A fourth readers review's reproductions: PLY colours stored as floats of 0..255 or NaN, a
PCD's classification, text tables as spreadsheets and Excel write them, 32-bit float
coordinates at UTM magnitudes, a LAS under another name or cut mid-record, and a headerless
table of seven columns. Each failed on the code before, except where a test says it guards."""

from __future__ import annotations

import warnings

import laspy
import numpy as np
import pytest

from aras.errors import InputError
from aras.io import read_cloud
from aras.lasout import write_las
from aras.outputs import write_labelled_cloud

UTM = np.array([700000.0, 4350000.0, 1500.0])


def _xyz(n=500, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0, 50, (n, 3)) + UTM


def _rgb8(n=500, seed=1):
    return np.random.default_rng(seed).integers(0, 256, (n, 3))


def _ply(path, columns):
    """A binary PLY of `columns`: (PLY type, name, numpy type, values) each."""
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(columns[0][3])}\n"
            + "".join(f"property {kind} {name}\n" for kind, name, _, _ in columns)
            + "end_header\n")
    records = np.empty(len(columns[0][3]), [(name, dtype) for _, name, dtype, _ in columns])
    for _, name, _, values in columns:
        records[name] = values
    path.write_bytes(head.encode() + records.tobytes())
    return path


def _vertices(xyz, kind="double", dtype="<f8"):
    return [(kind, axis, dtype, xyz[:, i]) for i, axis in enumerate("xyz")]


def _colours(rgb, kind="float", dtype="<f4"):
    return [(kind, name, dtype, rgb[:, i]) for i, name in enumerate(("red", "green", "blue"))]


def _read_quietly(path):
    """The cloud, and every warning reading it gave."""
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        cloud = read_cloud(path)
    return cloud, [str(w.message) for w in said], [w.category for w in said]


def test_ply_float_colours_of_0_to_255_are_read_by_their_values(tmp_path):
    """Float colours were taken as 0..1 whatever their values: 0..255 came out pure white."""
    xyz, rgb = _xyz(), _rgb8()
    path = _ply(tmp_path / "photo.ply", _vertices(xyz) + _colours(rgb.astype(np.float32)))
    cloud = read_cloud(path)
    assert (cloud.rgb == rgb * 257).all()


def test_a_nan_colour_is_no_colour_with_a_warning_not_numpys(tmp_path):
    """A NaN colour printed numpy's "invalid value encountered in cast" and became 0."""
    xyz, colour = _xyz(), _rgb8() / 255.0
    colour[5] = np.nan
    path = _ply(tmp_path / "nan.ply", _vertices(xyz) + _colours(colour.astype(np.float32)))
    cloud, said, kinds = _read_quietly(path)
    assert RuntimeWarning not in kinds
    assert any("nan.ply: 1 of 500 points have a NaN or infinite colour: they are read as "
               "black (0, 0, 0)" in s for s in said), said
    assert (cloud.rgb[5] == 0).all()
    keep = np.arange(500) != 5
    assert np.abs(cloud.rgb[keep] / 65535.0 - colour[keep]).max() < 1e-4


def _pcd(path, xyz, field, kind, values):
    """A binary PCD of doubles with one more field: `field` of PCD type `kind` ("U1")."""
    dtype = {"U1": "u1", "U4": "<u4"}[kind]
    records = np.zeros(len(xyz), [("x", "<f8"), ("y", "<f8"), ("z", "<f8"), (field, dtype)])
    records["x"], records["y"], records["z"], records[field] = *xyz.T, values
    header = (f"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z {field}\nSIZE 8 8 8 {kind[1]}\n"
              f"TYPE F F F U\nCOUNT 1 1 1 1\nWIDTH {len(xyz)}\nHEIGHT 1\n"
              f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(xyz)}\nDATA binary\n")
    path.write_bytes(header.encode() + records.tobytes())
    return path


@pytest.mark.parametrize(("field", "kind"), [("classification", "U1"), ("label", "U4")])
def test_a_pcds_classification_is_kept_beside_ours_in_labelled_laz(tmp_path, field, kind):
    """A PCD's classification (or PCL's `label`) was dropped; other readers keep it."""
    xyz = _xyz()
    classes = np.random.default_rng(2).integers(0, 8, len(xyz))
    cloud = read_cloud(_pcd(tmp_path / "cloud.pcd", xyz, field, kind, classes))
    assert (cloud.classification == classes).all()
    n = len(cloud)
    out = write_labelled_cloud(tmp_path / "labelled.laz", cloud, np.ones(n, np.uint8),
                               np.full(n, -1), np.full(n, -1))
    assert (np.asarray(laspy.read(out).input_classification) == classes).all()


def _rows(xyz, sep=",", quote="", end=""):
    return "".join(sep.join(f"{quote}{v:.3f}{quote}" for v in p) + end + "\n" for p in xyz)


@pytest.mark.parametrize(("name", "text", "encoding"), [
    ("trailing.csv", "x,y,z,\n" + _rows(_xyz(), end=","), "utf-8"),  # a spreadsheet's comma
    ("quoted.csv", '"x","y","z"\n' + _rows(_xyz(), quote='"'), "utf-8"),  # text cells
    ("quoted_nohdr.csv", _rows(_xyz(), quote='"'), "utf-8"),
    ("unicode.txt", "X\tY\tZ\r\n" + _rows(_xyz(), sep="\t").replace("\n", "\r\n"),
     "utf-16"),  # Excel's "Unicode Text": UTF-16 with a BOM
])
def test_text_tables_as_spreadsheets_write_them_are_read(tmp_path, name, text, encoding):
    """Rows ending in a delimiter, quoted numbers and UTF-16 each failed as "not a table of
    numbers" (UTF-16 with "could not convert string '\\x00'")."""
    path = tmp_path / name
    path.write_bytes(text.encode(encoding))
    cloud = read_cloud(path)
    assert len(cloud) == 500 and np.abs(cloud.xyz - _xyz()).max() < 1e-3


@pytest.mark.parametrize(("text", "cause"), [
    (_rows(_xyz(300)) + "700001.5,4350002.5\n",
     r"line 301 has 2 columns, the rows above it 3 \(it is the last: is the file cut short\?\)"),
    ("x,y,z\n" + _rows(_xyz(300)[:4]) + "1.0,abc,2.0\n" + _rows(_xyz(300)),
     r"line 6, column 2: 'abc' is not a number"),
    ("x,y,z\n" + _rows(_xyz(300)[:9]) + "1.0,,2.0\n" + _rows(_xyz(300)),
     r"line 11, column 2: is empty"),
])
def test_a_row_that_breaks_the_table_is_named_by_its_line(tmp_path, text, cause):
    """numpy's message counted rows its own way and advised `usecols`, a numpy argument."""
    path = tmp_path / "pickup.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=f"pickup.csv: not a table of numbers x y z "
                                         rf"\[r g b\]: {cause}") as err:
        read_cloud(path)
    assert "usecols" not in str(err.value)


def test_float32_ply_coordinates_at_utm_magnitudes_are_warned_of(tmp_path):
    """A float32 PLY at UTM northings sits on a 0.5 m grid: joints from it are meaningless,
    and nothing said so."""
    xyz = _xyz()
    path = _ply(tmp_path / "float.ply", _vertices(xyz, "float", "<f4"))
    with pytest.warns(UserWarning, match=r"float.ply: its coordinates are stored as 32-bit "
                                         r"floats, which at their magnitude \(4,350,0\d\d\) "
                                         r"resolve only 500 mm"):
        cloud = read_cloud(path)
    assert len(cloud) == 500
    local = _ply(tmp_path / "local.ply", _vertices(xyz - UTM, "float", "<f4"))
    _, said, _ = _read_quietly(local)  # guards: float32 near the origin is fine
    assert not [s for s in said if "32-bit" in s], said


def test_float32_pcd_coordinates_at_utm_magnitudes_are_warned_of(tmp_path):
    import open3d as o3d

    path = tmp_path / "pcl.pcd"  # PCL's points are floats
    o3d.t.io.write_point_cloud(str(path), o3d.t.geometry.PointCloud(
        o3d.core.Tensor(_xyz().astype(np.float32))))
    with pytest.warns(UserWarning, match=r"pcl.pcd: .*32-bit floats.*resolve only 500 mm"):
        read_cloud(path)


def _e57(path, xyz, translation=None):
    """A one-scan E57 as pye57 writes it: coordinates in single precision."""
    import pye57

    e57 = pye57.E57(str(path), mode="w")
    e57.write_scan_raw({"cartesianX": xyz[:, 0], "cartesianY": xyz[:, 1],
                        "cartesianZ": xyz[:, 2]}, name="scan", translation=translation)
    e57.close()
    return path


def test_a_single_precision_e57_at_utm_magnitudes_is_warned_of(tmp_path):
    """pye57 writes single-precision coordinates: a scan stored in UTM lost up to 0.25 m."""
    with pytest.warns(UserWarning, match=r"utm.e57: its coordinates are stored as 32-bit "
                                         r"floats.*resolve only 500 mm"):
        read_cloud(_e57(tmp_path / "utm.e57", _xyz()))


def test_a_single_precision_e57_posed_into_utm_is_not_warned_of(tmp_path):
    """Guards: a scan stored about the scanner and posed into UTM loses nothing (its pose is
    double precision), so no warning."""
    xyz = _xyz()
    path = _e57(tmp_path / "posed.e57", xyz - UTM, translation=UTM)
    cloud, said, _ = _read_quietly(path)
    assert not [s for s in said if "32-bit" in s], said
    assert np.abs(cloud.xyz - xyz).max() < 1e-3


def test_a_las_named_xyz_is_named_not_dumped(tmp_path):
    """Read as text, a LAS's bytes came out raw in the message."""
    las = write_las(tmp_path / "scan.las", _xyz())
    path = tmp_path / "scan.xyz"
    path.write_bytes(las.read_bytes())
    with pytest.raises(InputError) as err:
        read_cloud(path)
    said = str(err.value)
    assert said == (f"{path}: looks like a LAS/LAZ file with the wrong extension (it begins "
                    "as LAS/LAZ files do): rename it .las or .laz")
    junk = tmp_path / "junk.txt"
    junk.write_bytes(np.random.default_rng(0).bytes(5000))
    with pytest.raises(InputError) as err:
        read_cloud(junk)
    said = str(err.value)
    assert said.startswith(f"{junk}: holds binary data, not text") and "\\x" not in said
    assert all(c.isprintable() for c in said)


def test_a_las_cut_mid_record_says_both_counts(tmp_path):
    """laspy's "buffer size must be a multiple of element size" said neither count."""
    full = write_las(tmp_path / "full.las", _xyz(3000))
    header = laspy.read(full).header
    cut = header.offset_to_point_data + 1500 * header.point_format.size + 17
    path = tmp_path / "cut.las"
    path.write_bytes(full.read_bytes()[:cut])
    with pytest.raises(InputError, match="cut.las: is truncated: its header declares 3000 "
                                         "points, the file holds 1500$"):
        read_cloud(path)


def _headerless(path, columns):
    path.write_text("".join(" ".join(f"{v:g}" for v in row) + "\n" for row in columns))
    return path


def test_a_headerless_x_y_z_r_g_b_sf_table_keeps_its_colour(tmp_path):
    """CloudCompare's X Y Z R G B SF without a header lost its colour without a word."""
    xyz, rgb = _xyz(), _rgb8()
    sf = np.random.default_rng(3).uniform(-2, 2, len(xyz))
    path = _headerless(tmp_path / "cc.txt", np.column_stack([xyz - UTM, rgb, sf]))
    with pytest.warns(UserWarning, match=r"cc.txt: no header: columns 1-3 read as x, y, z and "
                                         r"4-6 as red, green, blue .*column\(s\) 7 ignored"):
        cloud = read_cloud(path)
    assert (cloud.rgb == rgb * 257).all()


def test_a_headerless_table_whose_colour_is_ambiguous_says_its_columns_were_ignored(tmp_path):
    """X Y Z I R G B with an intensity of 0..255: I R G or R G B? No guess, but a warning,
    where the columns were dropped silently."""
    xyz, rgb = _xyz(), _rgb8()
    intensity = np.arange(len(xyz)) % 200
    path = _headerless(tmp_path / "i.txt", np.column_stack([xyz - UTM, intensity, rgb]))
    with pytest.warns(UserWarning, match=r"i.txt: no header: columns 1-3 read as x, y, z and "
                                         r"columns 4-7 ignored \(more than one run of three "
                                         r"looks like colour: columns 4-6, 5-7\)"):
        cloud = read_cloud(path)
    assert cloud.rgb is None
