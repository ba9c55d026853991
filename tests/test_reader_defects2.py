"""A second readers-and-writers review's reproductions: a multi-scan E57 with one scan
uncoloured, LAZ with no LAZ backend installed, and the CRS records of the LAS written. Each
failed on the code before, except where a test says it guards what was found sound."""

from __future__ import annotations

import warnings

import laspy
import numpy as np
import pytest
from laspy._compression import laszipbackend, lazrsbackend
from pyproj import CRS

from aras.errors import ArasError, InputError
from aras.io import read_cloud
from aras.lasout import write_las
from aras.outputs import write_labelled_cloud

UTM = CRS.from_epsg(32633)


def _xyz(n=300, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0, 5, (n, 3)) + [700000.0, 4350000.0, 1500.0]


def _e57(path, scans):
    """An E57 of `scans`: (name, xyz, rgb or None) each."""
    import pye57

    e57 = pye57.E57(str(path), mode="w")
    for name, xyz, rgb in scans:
        data = {"cartesianX": xyz[:, 0], "cartesianY": xyz[:, 1], "cartesianZ": xyz[:, 2]}
        if rgb is not None:
            data |= {"colorRed": rgb[:, 0], "colorGreen": rgb[:, 1], "colorBlue": rgb[:, 2]}
        e57.write_scan_raw(data, name=name)
    e57.close()
    return path


def _labelled(path, cloud):
    n = len(cloud)
    return write_labelled_cloud(path, cloud, np.zeros(n, np.uint8), np.full(n, -1),
                                np.full(n, -1))


def test_one_uncoloured_scan_leaves_the_other_scans_their_colours(tmp_path):
    """One scan without colour fields left the whole project without colour, silently."""
    a, b, c = (_xyz(300, s) - [700000.0, 4350000.0, 1500.0] for s in (1, 2, 3))
    green = np.tile(np.array([[60, 180, 40]], np.uint8), (300, 1))
    path = _e57(tmp_path / "project.e57", [("north", a, green), ("bench 2", b, None),
                                          ("south", c, green)])
    with pytest.warns(UserWarning, match=r"project.e57: 1 of 3 scans have no colour "
                                         r"\('bench 2', scan 2 of 3\)"):
        cloud = read_cloud(path)
    assert len(cloud) == 900 and cloud.rgb is not None
    assert (cloud.rgb[:300] == [60 * 257, 180 * 257, 40 * 257]).all()
    assert (cloud.rgb[300:600] == 0).all()  # no colour: LAS's 0, 0, 0, not a made-up grey
    assert (cloud.rgb[600:] == cloud.rgb[:300]).all()
    back = laspy.read(_labelled(tmp_path / "labelled.laz", cloud))
    assert back.red[0] == 60 * 257 and back.red[300] == 0


def test_an_e57_with_no_colour_at_all_reads_without_it_and_without_a_warning(tmp_path):
    """In local coordinates: pye57 writes single precision, which at UTM magnitudes is warned
    of (tests/test_reader_defects4.py), and this test is about colour."""
    local = np.array([700000.0, 4350000.0, 1500.0])
    path = _e57(tmp_path / "plain.e57", [("a", _xyz(200, 4) - local, None),
                                         ("b", _xyz(200, 5) - local, None)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cloud = read_cloud(path)
    assert len(cloud) == 400 and cloud.rgb is None


def _without_laz_backend(monkeypatch):
    """As laspy finds things when neither lazrs nor laszip imports (its modules' own None)."""
    monkeypatch.setattr(lazrsbackend, "lazrs", None)
    monkeypatch.setattr(laszipbackend, "laszip", None)
    assert laspy.LazBackend.detect_available() == ()


def test_a_laz_without_a_laz_backend_blames_the_backend_not_the_file(tmp_path, monkeypatch):
    """Read as "not a readable LAZ point cloud (truncated or corrupt?)"; writing one raised
    laspy's own exception, a traceback at the end of an extraction."""
    write_las(tmp_path / "c.laz", _xyz())
    write_las(tmp_path / "c.las", _xyz())
    _without_laz_backend(monkeypatch)
    with pytest.raises(InputError) as err:
        read_cloud(tmp_path / "c.laz")
    said = str(err.value)
    assert said.startswith(f"{tmp_path / 'c.laz'}: is compressed (LAZ), but no LAZ backend")
    assert "pip install lazrs" in said and "corrupt" not in said and "truncated" not in said
    with pytest.raises(ArasError, match=r"d.laz: cannot write LAZ: no LAZ backend .* pip "
                                        r"install lazrs"):
        write_las(tmp_path / "d.laz", _xyz())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.las", "c.laz"]  # no leftover
    assert len(read_cloud(tmp_path / "c.las")) == 300  # LAS needs no backend
    write_las(tmp_path / "e.las", _xyz())


def test_a_cloud_without_a_crs_is_written_with_the_las_1_4_wkt_bit(tmp_path):
    """An XYZ or PLY cloud's labelled.laz was point format 7 without the global encoding's
    WKT bit: LAS 1.4 calls that a file error, and PDAL (QGIS) refuses the file."""
    np.savetxt(tmp_path / "c.xyz", _xyz(), fmt="%.3f")
    cloud = read_cloud(tmp_path / "c.xyz")
    header = laspy.read(_labelled(tmp_path / "labelled.laz", cloud)).header
    assert header.point_format.id == 7 and header.global_encoding.wkt
    assert header.parse_crs() is None  # no CRS was known: none is claimed


def test_a_wkt2_only_crs_comes_back_from_every_las_written(tmp_path):
    """Guards what the review found sound: a LAS 1.4 whose only CRS record is WKT2 keeps its
    CRS in the labelled cloud (the input's records) and in a cloud written afresh."""
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales, header.offsets = [0.001] * 3, [700000.0, 4350000.0, 1500.0]
    header.vlrs.append(laspy.vlrs.known.WktCoordinateSystemVlr(UTM.to_wkt("WKT2_2019")))
    header.global_encoding.wkt = True
    las = laspy.LasData(header)
    las.x, las.y, las.z = _xyz().T
    las.write(tmp_path / "wkt2.las")
    cloud = read_cloud(tmp_path / "wkt2.las")
    assert CRS.from_wkt(cloud.crs_wkt) == UTM
    for path in (_labelled(tmp_path / "labelled.laz", cloud),
                 write_las(tmp_path / "fresh.laz", cloud.xyz, crs_wkt=cloud.crs_wkt)):
        back = laspy.read(path).header
        assert back.global_encoding.wkt and back.parse_crs() == UTM, path.name
