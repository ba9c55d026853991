"""`aras mission`: plan a terrain-aware stage-2 flight from a DEM and write every export."""

from __future__ import annotations

import argparse
from pathlib import Path

from aras.atomic import check_output_folder
from aras.errors import ArasError
from aras.missions.energy import fit_power_model
from aras.missions.plan import MODES, MissionSettings, face_coverage_note, flown, plan_mission
from aras.missions.profiles import DRONES
from aras.missions.synthetic_dem import PitSpec, make_pit, write_pit


def _pair(text: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected two numbers 'A,B', got {text!r}") from None
    return a, b


def _count(n: int, many: str, one: str) -> str:
    return f"{n} {one if n == 1 else many}"


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "mission", help="plan a terrain-aware survey flight from a DEM",
        description=("Plan a stage-2 flight over a DEM (GeoTIFF, projected CRS): photo lines at "
                     "constant height above ground (area grid, bench centrelines or face passes), "
                     "an energy-optimised tour, battery-sized sorties, and QGC .plan, "
                     ".waypoints, DJI WPML .kmz (drones that fly WPML), Litchi CSV, GeoJSON, KML, "
                     "map and profile PNGs and report.json / report.md in --out."))
    p.add_argument("dem", type=Path, nargs="?", help="DEM GeoTIFF (omit with --demo)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--area", type=Path,
                   help="area GeoJSON polygon, in lon/lat (RFC 7946) or in a projected CRS its "
                        "legacy \"crs\" member names (default: the DEM's valid area)")
    p.add_argument("--gsd", type=float, default=0.01, help="target GSD, m/px (default 0.01)")
    p.add_argument("--drone", choices=sorted(DRONES), default="mavic-pro",
                   help="the drone and camera (default mavic-pro)")
    p.add_argument("--mode", choices=MODES, default="benches",
                   help="what to photograph (default benches)")
    p.add_argument("--forward-overlap", type=float, default=0.8, help="fraction (0.8)")
    p.add_argument("--side-overlap", type=float, default=0.8, help="fraction (0.8)")
    p.add_argument("--height-cap", type=float, default=120.0,
                   help="max height above ground, m: over 0, at most 120 (the default, also the hard "
                        "limit)")
    p.add_argument("--agl-floor", type=float, help="min height above ground on any segment "
                                                   "(default half the flying height, >= 5 m)")
    p.add_argument("--wind", type=_pair, default=(0.0, 0.0), metavar="E,N",
                   help="wind velocity towards East,North in m/s (default 0,0)")
    p.add_argument("--solver", choices=("fast-tsp", "ga", "parallel"), default="fast-tsp",
                   help="how the photo lines are ordered: fast-tsp (default; lines and their "
                        "directions by energy), ga (the dissertation's genetic algorithm over "
                        "single waypoints), parallel (the lines in turn, as a pilot flies them)")
    p.add_argument("--no-compare", action="store_true",
                   help="skip the comparison in the report: the other solvers on the same lines, "
                        "and a pilot's area grid over the lines' footprint")
    p.add_argument("--ga-iterations", type=int, default=10_000,
                   help="generations of the genetic algorithm (10000, the dissertation's)")
    p.add_argument("--seed", type=int, default=0, help="seed of the genetic algorithm (0)")
    p.add_argument("--reserve", type=float, default=0.2, help="battery reserve fraction (0.2)")
    p.add_argument("--home", type=_pair, metavar="E,N", help="take-off point in the DEM CRS")
    p.add_argument("--vertical-datum", choices=("egm96", "ellipsoid"),
                   help="heights of the DEM, when its CRS does not say")
    p.add_argument("--firmware", choices=("px4", "ardupilot"), default="px4",
                   help="autopilot the QGC .plan is for (px4); ardupilot also turns the nose "
                        "to each face photo (MAV_CMD_CONDITION_YAW, which PX4 refuses; the "
                        ".waypoints always has it)")
    p.add_argument("--power-log", type=Path,
                   help="telemetry CSV to fit this drone's power model (Eq. 14 form)")
    p.add_argument("--demo", action="store_true",
                   help="write a synthetic open-pit DEM into --out and plan over it")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if not args.demo:
        return plan_and_print(args, args.dem)
    check_output_folder(args.out)
    demo_dem = args.out / "demo_pit.tif"
    had_out, had_dem = args.out.exists(), demo_dem.exists()
    try:
        return plan_and_print(args, write_pit(make_pit(PitSpec()), demo_dem))
    except BaseException:
        if not had_dem:  # a failed run leaves nothing, the demo DEM included
            demo_dem.unlink(missing_ok=True)
        if not had_out and args.out.is_dir() and not any(args.out.iterdir()):
            args.out.rmdir()
        raise


def plan_and_print(args: argparse.Namespace, dem: Path | None) -> int:
    if dem is None:
        raise ArasError("give a DEM file, or --demo")
    settings = MissionSettings(
        gsd=args.gsd, drone=args.drone, mode=args.mode, forward_overlap=args.forward_overlap,
        side_overlap=args.side_overlap, height_cap=args.height_cap, agl_floor=args.agl_floor,
        wind_e=args.wind[0], wind_n=args.wind[1], solver=args.solver,
        compare=not args.no_compare, ga_iterations=args.ga_iterations, seed=args.seed,
        reserve=args.reserve, home=args.home, vertical_datum=args.vertical_datum,
        firmware=args.firmware)
    power = fit_power_model(args.power_log) if args.power_log else None
    rep = plan_mission(dem, args.out, settings, area_path=args.area, power=power,
                       power_log=args.power_log)
    im, f = rep["imaging"], flown(rep)
    print(f"{rep['drone']}: {im['height_m']:.1f} m above ground for {im['gsd_m'] * 100:.2f} "
          f"cm/px, {rep['lines']['waypoints']} photo waypoints on {rep['lines']['count']} "
          f"lines; {_count(f['count'], f['what'] + 's', f['what'])} on "
          f"{_count(f['batteries'], 'batteries', 'battery')}, {f['energy_j'] / 1000:.1f} kJ, "
          f"{f['time_s'] / 60:.1f} min")
    if (faces := face_coverage_note(rep)) is not None:
        print(f"  {faces[2:]}")
    for name, t in rep["tours"].items():
        print(f"  {name:9s} {t['energy_j'] / 1000:9.1f} kJ {t['time_s'] / 60:7.1f} min "
              f"(solved in {t['solve_time_s']:.2f} s)")
    for name, why in rep.get("tours_skipped", {}).items():
        print(f"  {name:9s} not run: {why}")
    if "saving_vs_parallel_grid" in rep:
        s = rep["saving_vs_parallel_grid"]
        grid = rep["parallel_grid_baseline"]["waypoints"]
        print(f"  vs a pilot's area grid over the lines' footprint ({grid} waypoints): "
              f"{s['energy'] * 100:.0f}% less energy, {s['time'] * 100:.0f}% less time")
    files = rep["files"]
    written = [k for k, v in files.items() if k != "skipped" and v]
    print(f"wrote {args.out}: {', '.join(written)}")
    for note in files.get("skipped", []):
        print(f"  {note}")
    return 0
