"""Defects a review of the mission planner reproduced (twentieth session): each test fails on
the code before."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree
from shapely.geometry import LineString
from shapely.ops import unary_union

from aras.cli import main
from aras.missions.benches import bench_lines
from aras.missions.camera import PlanningError, imaging_plan
from aras.missions.clearance import leg_name
from aras.missions.dem import check_area, read_dem
from aras.missions.plan import (
    MissionSettings,
    build_lines,
    build_problem,
    load_site,
    parallel_grid_baseline,
)
from aras.missions.profiles import get_drone
from aras.missions.synthetic_dem import PitSpec, SyntheticPit, make_pit, write_pit


@pytest.mark.parametrize("cap", ["nan", "inf", "0", "-5", "121"])
def test_a_height_cap_that_is_not_a_height_is_refused_in_one_line(cap, pit_tif, tmp_path,
                                                                  capsys):
    """--height-cap nan switched the 120 m cap off (every comparison with NaN is False):
    segments reached 165.8 m above ground and report.json held NaN; 0 or -5 gave "the
    coarsest reachable is -0.16 cm/px"."""
    out = tmp_path / "out"
    rc = main(["mission", str(pit_tif), "--height-cap", cap, "--out", str(out),
               "--no-compare"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert "--height-cap" in err and "cm/px" not in err, err
    assert not out.exists()
    with pytest.raises(PlanningError, match="height cap"):  # the Dagster stages' settings
        MissionSettings(height_cap=float(cap)).validate()


def _tilted_pit(grade: float):
    """The default pit with its whole surface dipping `grade` towards the West."""
    pit = make_pit(PitSpec())
    xs = pit.transform.c + (np.arange(pit.z.shape[1]) + 0.5) * pit.transform.a
    return SyntheticPit(z=pit.z + grade * (xs[None, :] - xs.mean()), transform=pit.transform,
                        crs=pit.crs, spec=pit.spec, height=pit.height)


@pytest.mark.parametrize("grade", [0.01, 0.02])
def test_benches_dipping_a_few_percent_are_followed_whole(grade, tmp_path):
    """Bench floors not level within +-1.5 m were cut where they left it: at 1 % across the
    420 m pit 83.9 % of the bench floor lay within 10 m of a photo, at 2 % 74 %, unsaid."""
    dem = read_dem(write_pit(_tilted_pit(grade), tmp_path / "tilted.tif"))
    mask = check_area(dem, dem.valid_area())
    plan = imaging_plan(get_drone("mavic-pro").camera, 0.01)
    lines = bench_lines(dem, mask, plan)
    assert len(lines) == 5  # the pit's five benches between faces, none twice
    xs, ys = np.meshgrid(*dem.cell_centres())
    spec = PitSpec()
    rho = np.hypot((xs - spec.centre_e) / spec.ellipticity, ys - spec.centre_n)
    floor = (dem.slope_deg() < 10) & mask & (rho > 40) & (rho < 35 + 6 * 17.6 - 14 - 3)
    near, _ = cKDTree(np.concatenate([ln.xyz[:, :2] for ln in lines])).query(
        np.column_stack([xs[floor], ys[floor]]))
    assert (near < 10).mean() > 0.995


@pytest.mark.parametrize("drone, flies", [("mavic-pro", "litchi"),
                                          ("mavic-3-enterprise", "sorties")])
def test_the_cli_states_the_flights_of_the_export_the_drone_flies(drone, flies, pit_tif,
                                                                  tmp_path, capsys):
    """A Mavic Pro flies only the Litchi CSV (no .kmz; the .plan / .waypoints are for PX4 /
    ArduPilot), yet the CLI said "1 sortie(s), 120.0 kJ" where its Litchi flights are 6, on
    2 batteries, 172.7 kJ (report.md said so)."""
    out = tmp_path / "out"
    assert main(["mission", str(pit_tif), "--drone", drone, "--out", str(out),
                 "--no-compare"]) == 0
    head = capsys.readouterr().out.splitlines()[0]
    rep = json.loads((out / "report.json").read_text())
    if flies == "litchi":
        lit = rep["litchi"]
        assert lit["flights"] > len(rep["sorties"])  # a real test: the figures differ
        want = (f"{lit['flights']} Litchi flights on {lit['batteries_needed']} batteries, "
                f"{lit['energy_j'] / 1000:.1f} kJ, {lit['time_s'] / 60:.1f} min")
    else:
        n = rep["batteries_needed"]
        want = (f"{n} sortie{'s' if n > 1 else ''} on {n} batter{'ies' if n > 1 else 'y'}, "
                f"{rep['total_energy_j'] / 1000:.1f} kJ, {rep['total_time_s'] / 60:.1f} min")
    assert head.endswith(want), head


@pytest.mark.parametrize("home", ["nan,nan", "450100,nan", "inf,4400000"])
def test_a_take_off_point_that_is_not_a_position_is_refused_in_one_line(home, pit_tif,
                                                                        tmp_path, capsys):
    """--home nan,nan or 450100,nan ended in an IndexError traceback from dem.sample."""
    out = tmp_path / "out"
    rc = main(["mission", str(pit_tif), "--home", home, "--out", str(out), "--no-compare"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "--home" in err, err
    assert not out.exists()


@pytest.fixture(scope="module")
def deep_bench_pit(tmp_path_factory):
    """Two 40 m benches: at 0.5 cm the bench photos fly 15 m up, mid-bench, over no face."""
    spec = PitSpec(bench_height=40.0, n_benches=2, bench_width=30.0)
    return write_pit(make_pit(spec), tmp_path_factory.mktemp("deep") / "deep.tif")


def test_a_mode_that_photographs_no_face_says_so_and_what_to_fly(deep_bench_pit, tmp_path,
                                                                 capsys):
    """Bench mode photographed none of a 40 m bench pit's faces at --gsd 0.005 (0 % of the
    face cells in any image), without a word."""
    out = tmp_path / "benches"
    assert main(["mission", str(deep_bench_pit), "--gsd", "0.005", "--mode", "benches",
                 "--out", str(out), "--no-compare"]) == 0
    said = capsys.readouterr().out
    rep = json.loads((out / "report.json").read_text())
    assert rep["checks"]["face_coverage"] < 0.05
    hint = "LOW; fly --mode benches+faces"
    assert hint in said and hint in (out / "report.md").read_text(), said
    out = tmp_path / "both"
    assert main(["mission", str(deep_bench_pit), "--gsd", "0.01", "--mode", "benches+faces",
                 "--out", str(out), "--no-compare"]) == 0
    said = capsys.readouterr().out
    assert json.loads((out / "report.json").read_text())["checks"]["face_coverage"] > 0.9
    assert "in some photo's view (mode benches+faces)" in said and "LOW" not in said, said


def test_the_pilots_grid_covers_every_piece_of_the_lines_footprint(tmp_path):
    """Where the benches' footprint fell apart (a 4-bench pit with 40 m benches: three
    pieces), the baseline grid covered its largest piece only (47 % of it), yet the CLI and
    report.md call it a grid over the footprint."""
    tif = write_pit(make_pit(PitSpec(bench_width=40.0, n_benches=4)), tmp_path / "wide.tif")
    site = load_site(tif)
    settings = MissionSettings(gsd=0.01, mode="benches", compare=False)
    plan, lines = build_lines(site, settings)
    cover = unary_union([LineString(ln.xyz[:, :2]).buffer(plan.footprint_across_m / 2)
                         for ln in lines]).intersection(site.area)
    assert cover.geom_type == "MultiPolygon" and len(cover.geoms) > 1
    base = parallel_grid_baseline(site, plan, lines, build_problem(site, plan, lines, settings))
    # a grid's photo stands for a x b of ground: the grid's photos tile the whole footprint
    tiled = base["waypoints"] * plan.spacing_across_m * plan.spacing_along_m
    assert tiled > 0.9 * cover.area


def test_nodata_under_the_take_off_transit_names_the_dem_and_the_leg(pit, tmp_path, capsys):
    """A nodata hole between home and the area stopped the plan with "segment 1 leaves the
    DEM or crosses nodata near ...": neither the DEM file nor the leg (the take-off transit)."""
    dem = write_pit(pit, tmp_path / "holed.tif", nodata_holes=[(450_000.0, 4_400_000.0, 30.0)])
    area = tmp_path / "east.geojson"
    ring = [[450_060, 4_399_960], [450_140, 4_399_960], [450_140, 4_400_040],
            [450_060, 4_400_040], [450_060, 4_399_960]]
    area.write_text(json.dumps({"type": "Polygon", "coordinates": [ring], "crs": {
        "type": "name", "properties": {"name": "EPSG:32611"}}}))
    out = tmp_path / "out"
    rc = main(["mission", str(dem), "--area", str(area), "--home", "449860,4400000",
               "--out", str(out), "--no-compare"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert str(dem) in err and "take-off transit" in err and "nodata" in err, err
    assert not out.exists()


@pytest.mark.parametrize("seg, leg", [(0, "take-off transit"), (1, "take-off transit"),
                                      (2, "between two photos"), (3, "between photo lines"),
                                      (5, "return to home")])
def test_each_leg_of_a_sortie_is_named_as_a_pilot_names_it(seg, leg):
    role = ["takeoff", "via", "photo", "photo", "via", "photo", "via", "land"]
    assert leg in leg_name(role, seg)


@pytest.mark.parametrize("hole_x, leg, home_advised", [(5.0, "take-off transit", True),
                                                        (25.0, "between two photos", False)])
def test_nodata_advice_names_the_take_off_point_only_for_legs_from_or_to_home(
        hole_x, leg, home_advised):
    """Nodata under a leg between photos was answered "or take off elsewhere (--home)",
    which cannot help there."""
    from types import SimpleNamespace

    from aras.errors import InputError
    from aras.missions.clearance import _sample

    def ground(x, y):  # noqa: ANN001, ANN202 - a DEM with a nodata band across hole_x
        return np.where(np.abs(np.asarray(x) - hole_x) < 1.0, np.nan, 0.0)

    dem = SimpleNamespace(pixel=1.0, sample=ground, path=Path("site_dem.tif"))
    xyz = np.array([[0.0, 0, 30], [20, 0, 30], [30, 0, 30], [40, 0, 30]])
    with pytest.raises(InputError) as err:
        _sample(dem, xyz, role=["takeoff", "photo", "photo", "land"])
    said = str(err.value)
    assert "site_dem.tif" in said and leg in said
    assert ("--home" in said) == home_advised, said
