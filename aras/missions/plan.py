"""The whole stage-2 planning run, DEM to mission files, as stage functions and one driver.

The CLI calls `plan_mission`; the Dagster assets call the stage functions one by one, and
both write the same files, so either gives the same mission.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from shapely.geometry import LineString, Polygon
from shapely.ops import unary_union

from aras.atomic import atomic_dir
from aras.errors import InputError
from aras.missions import plots
from aras.missions.benches import bench_lines
from aras.missions.camera import LEAST_FLOOR_M, ImagingPlan, PlanningError, imaging_plan
from aras.missions.clearance import near_photo_floor, photo_offsets
from aras.missions.dem import Dem, check_area, check_zero_fill, read_area, read_dem
from aras.missions.energy import EnergyModel, PowerModel
from aras.missions.exports import (
    LITCHI_MAX_WAYPOINTS,
    sortie_file_globs,
    wpml_skip_reason,
    write_all,
)
from aras.missions.faces import FaceParams, face_coverage, face_forward_overlap, face_lines
from aras.missions.grid import area_grid
from aras.missions.model import FlightLine, Route
from aras.missions.profiles import Drone, get_drone
from aras.missions.sorties import route_pieces, split_sorties
from aras.missions.tour import TourProblem, TourResult, solve

MODES = ("area", "benches", "faces", "benches+faces")
HARD_CAP_M = 120.0  # above the closest ground, return-to-home legs included


@dataclass
class MissionSettings:
    """Everything a user tunes; defaults follow the dissertation (80/80 overlap)."""

    gsd: float = 0.01
    drone: str = "mavic-pro"
    mode: str = "benches"
    forward_overlap: float = 0.8
    side_overlap: float = 0.8
    height_cap: float = 120.0
    agl_floor: float | None = None  # default: half the flying height, at least 5 m
    wind_e: float = 0.0
    wind_n: float = 0.0
    solver: str = "fast-tsp"
    compare: bool = True  # also run the GA and the parallel grid, for the report
    ga_iterations: int = 10_000
    seed: int = 0
    reserve: float = 0.2
    transit_speed: float | None = None
    climb_rate: float = 2.0
    descent_rate: float = 2.0
    home: tuple[float, float] | None = None
    vertical_datum: str | None = None
    firmware: str = "px4"
    grid_angle: float | None = None

    def validate(self) -> None:
        """Refuse settings the planner cannot fly, one line each, before any work (the CLI and
        the Dagster stages both build their settings here)."""
        self._check_height_cap()
        if self.home is not None and not np.isfinite(np.asarray(self.home, float)).all():
            # a NaN home reached dem.sample, which raised an IndexError
            raise PlanningError(f"the take-off point (--home, home) must be two finite "
                                f"numbers E,N in the DEM's CRS, not {self.home[0]},{self.home[1]}")
        if self.mode not in MODES:
            raise PlanningError(f"mode must be one of {', '.join(MODES)}, not {self.mode!r}")
        if not 0 <= self.reserve < 1:
            raise PlanningError(f"battery reserve must be a fraction in [0, 1) ({self.reserve})")
        if self.agl_floor is not None and not 0 < self.agl_floor <= self.height_cap:
            raise PlanningError(f"the height floor above ground must be over 0 m and at most the "
                                f"height cap ({self.height_cap:g} m), not {self.agl_floor}")
        if self.ga_iterations < 1:
            raise PlanningError(f"the genetic solver needs at least 1 iteration, not "
                                f"{self.ga_iterations}")
        if self.seed < 0:  # numpy's generator refused it, as a traceback, mid-plan
            raise PlanningError(f"the genetic solver's seed must be 0 or more, not {self.seed}")
        for name, value in (("climb rate", self.climb_rate), ("descent rate", self.descent_rate),
                            ("transit speed", self.transit_speed)):
            if value is not None and not value > 0:  # NaN too
                raise PlanningError(f"the {name} must be over 0 m/s, not {value}")
        drone = get_drone(self.drone)
        wind = float(np.hypot(self.wind_e, self.wind_n))
        if not np.isfinite(wind):
            raise PlanningError(f"wind must be a number in m/s, not {self.wind_e},{self.wind_n}")
        if wind > drone.max_wind_mps:
            raise PlanningError(f"wind {wind:.1f} m/s is over the {drone.name}'s rated wind "
                                f"resistance ({drone.max_wind_mps:.0f} m/s): do not fly")

    def _check_height_cap(self) -> None:
        """A cap of NaN passed every comparison and switched the 120 m cap off; one of 0 or
        under asked for a GSD no height reaches."""
        if not (math.isfinite(self.height_cap) and 0 < self.height_cap <= HARD_CAP_M):
            raise PlanningError(f"the height cap (--height-cap, height_cap) must be over 0 and "
                                f"at most {HARD_CAP_M:g} m above ground (the hard cap), not "
                                f"{self.height_cap}")

# Files of an earlier mission in the same --out that this one does not write are removed: a
# pilot must never find another site's sortie_02.plan beside this one's sortie_01. Only the
# names `exports.write_all` gives: "sortie_*" also took the user's own files, the DEM
# `sortie_area_dem.tif` among them.
STALE_OUTPUTS = sortie_file_globs()


@dataclass
class Site:
    dem: Dem
    area: Polygon
    mask: np.ndarray


def load_site(dem_path: str | Path, area_path: str | Path | None = None,
              vertical_datum: str | None = None) -> Site:
    """Read and validate the DEM and area: every bad input stops here, before any output."""
    dem = read_dem(dem_path, vertical_datum)
    area = read_area(area_path, dem) if area_path else dem.valid_area()
    mask = check_area(dem, area, area_path or dem_path)
    return Site(dem, area, mask)


def floor_for(plan: ImagingPlan, settings: MissionSettings) -> float:
    return settings.agl_floor if settings.agl_floor is not None else max(LEAST_FLOOR_M, plan.height_m / 2)


def check_floor(plan: ImagingPlan, settings: MissionSettings) -> None:
    """A height floor over the imaging height would lift every photo to it: another GSD than
    asked for. Checked where the floor is given: with the lines, or with the sorties."""
    if settings.agl_floor is not None and settings.agl_floor > plan.height_m:
        raise PlanningError(f"the height floor above ground ({settings.agl_floor:g} m) is over "
                            f"the {plan.height_m:.1f} m that GSD {settings.gsd * 100:.2f} cm/px "
                            "needs; lower the floor or ask for a coarser GSD")


def build_lines(site: Site, settings: MissionSettings) -> tuple[ImagingPlan, list[FlightLine]]:
    """Imaging geometry for the GSD and the photo lines of the chosen mode."""
    settings.validate()
    drone = get_drone(settings.drone)
    plan = imaging_plan(drone.camera, settings.gsd, settings.forward_overlap,
                        settings.side_overlap, height_cap_m=settings.height_cap,
                        max_speed_mps=drone.max_speed_mps)
    check_floor(plan, settings)
    lines: list[FlightLine] = []
    if settings.mode == "area":
        lines = area_grid(site.dem, site.area, plan, settings.grid_angle)
    if settings.mode in ("benches", "benches+faces"):
        lines += bench_lines(site.dem, site.mask, plan)
    if settings.mode in ("faces", "benches+faces"):
        lines += face_lines(site.dem, site.mask, plan)
    if not lines:
        raise PlanningError(f"{site.dem.path}: no {settings.mode} lines found in the area "
                            f"(mode {settings.mode}); try --mode area")
    for line in lines:  # a photo at the area's edge takes its height from the cells around it
        bad = ~np.isfinite(line.xyz).all(axis=1)
        if bad.any():
            x, y = line.xyz[bad][0, :2]
            raise InputError(site.dem.path, f"no ground height at E {x:.1f}, N {y:.1f} at the "
                                            "area's edge: nodata cells border the area there; "
                                            "fill them or shrink the area by a cell")
    return plan, lines


def default_home(site: Site) -> np.ndarray:
    """Take-off point: the flat valid cell in the area nearest the area's centroid."""
    xs, ys = site.dem.cell_centres()
    ok = site.mask & (site.dem.slope_deg() < 10)
    if not ok.any():
        ok = site.mask
    rr, cc = np.nonzero(ok)
    c = site.area.centroid
    k = int(np.argmin((xs[cc] - c.x) ** 2 + (ys[rr] - c.y) ** 2))
    return np.array([xs[cc[k]], ys[rr[k]], site.dem.z[rr[k], cc[k]]])


def _cells_around(dem: Dem, x: float, y: float) -> np.ndarray:
    """The cells a bilinear height at (x, y) is made of, as a mask: a home outside the area
    is checked for an undeclared 0 fill as the area's own cells are."""
    row, col = dem.rowcol(np.array([x]), np.array([y]))
    rows, cols = dem.z.shape
    mask = np.zeros(dem.z.shape, bool)
    r0, c0 = int(np.floor(row[0])), int(np.floor(col[0]))
    mask[max(r0, 0):min(r0 + 2, rows), max(c0, 0):min(c0 + 2, cols)] = True
    return mask


def energy_model(drone: Drone, settings: MissionSettings, power: PowerModel | None = None
                 ) -> EnergyModel:
    return EnergyModel.for_drone(drone, (settings.wind_e, settings.wind_n), power,
                                 settings.climb_rate, settings.descent_rate)


def build_problem(site: Site, plan: ImagingPlan, lines: list[FlightLine],
                  settings: MissionSettings, power: PowerModel | None = None) -> TourProblem:
    drone = get_drone(settings.drone)
    if settings.home is not None:  # anywhere on the DEM: a pilot launches off the pit, not in it
        hx, hy = settings.home
        ground = float(site.dem.sample(np.array([hx]), np.array([hy]))[0])
        if not np.isfinite(ground):
            raise InputError(site.dem.path, f"home E {hx:.1f}, N {hy:.1f} has no ground height: "
                                            "it lies off the DEM or on its nodata cells")
        check_zero_fill(site.dem, site.mask | _cells_around(site.dem, hx, hy), site.dem.path)
        home = np.array([hx, hy, ground])
    else:
        home = default_home(site)
    transit = settings.transit_speed or min(10.0, drone.max_speed_mps)
    return TourProblem(lines, home, min(plan.height_m, settings.height_cap),
                       energy_model(drone, settings, power), transit)


# The GA runs over single waypoints with (n + 1)^2 leg tables and their temporaries: 1,000
# waypoints took 126 s for 10,000 iterations (BENCHMARKS.md section 6); an area mission of
# 4,895 needed 9.6 GB for the tables alone, and ran out of memory after all the other work.
GA_COMPARE_MAX_WAYPOINTS = 1000  # above this the comparison leaves the GA out
GA_MAX_WAYPOINTS = 2500  # above this the GA is refused as the chosen solver


def ga_skipped(problem: TourProblem, settings: MissionSettings) -> str | None:
    """Why the comparison leaves the reference GA out, or None where it runs."""
    n = len(problem.waypoints)
    if not settings.compare or settings.solver == "ga" or n <= GA_COMPARE_MAX_WAYPOINTS:
        return None
    return (f"{n} waypoints, over the {GA_COMPARE_MAX_WAYPOINTS} the genetic solver's "
            "waypoint-by-waypoint tables allow in a comparison")


def optimise(problem: TourProblem, settings: MissionSettings) -> dict[str, TourResult]:
    """The chosen solver's tour, plus the others when `compare` (GA reference, given order;
    the GA only up to GA_COMPARE_MAX_WAYPOINTS)."""
    n = len(problem.waypoints)
    if settings.solver == "ga" and n > GA_MAX_WAYPOINTS:
        raise PlanningError(f"the genetic solver orders single waypoints over (n + 1)^2 tables "
                            f"and cannot take this mission's {n} (at most {GA_MAX_WAYPOINTS}); "
                            "use --solver fast-tsp, which orders whole lines")
    kw = {"ga": {"iterations": settings.ga_iterations, "seed": settings.seed}}
    names = [settings.solver]
    if settings.compare:
        names += [s for s in ("fast-tsp", "ga", "parallel") if s != settings.solver
                  and not (s == "ga" and ga_skipped(problem, settings))]
    return {n: solve(problem, n, **kw.get(n, {})) for n in names}


def parallel_grid_baseline(site: Site, plan: ImagingPlan, lines: list[FlightLine],
                           problem: TourProblem) -> dict[str, float] | None:
    """A pilot's parallel grid over the lines' footprint, every piece of it where it falls
    apart (a grid over the largest piece alone covered 47 % of a 4-bench pit's footprint
    and flattered the tour's saving), same energy model."""
    if not lines:
        return None
    cover = unary_union([LineString(ln.xyz[:, :2]).buffer(plan.footprint_across_m / 2)
                         for ln in lines if len(ln) > 1]).intersection(site.area)
    cover = unary_union([g for g in getattr(cover, "geoms", [cover])
                         if g.geom_type in ("Polygon", "MultiPolygon")])
    if cover.is_empty:
        return None
    grid = area_grid(site.dem, cover, plan)
    base = TourProblem(grid, problem.home_ground, problem.takeoff_agl, problem.model,
                       problem.transit_speed)
    r = solve(base, "parallel")
    return {"waypoints": int(len(base.waypoints)), "lines": len(grid), "energy_j": r.energy_j,
            "time_s": r.time_s, "distance_m": r.distance_m}


def report_checks(site: Site, routes: list[Route], problem: TourProblem, plan: ImagingPlan,
                  floor: float, cap: float) -> dict[str, float]:
    """What a reviewer checks: photo heights against target, every photo where it was planned
    (a face photo lifted with its gimbal kept misses the face), clearance along every
    segment, the share of the faces in some photo's view."""
    nadir_err = []
    for r in routes:
        ph = r.photo & (r.pitch <= -89.9)
        agl = r.xyz[ph, 2] - site.dem.sample(r.xyz[ph, 0], r.xyz[ph, 1])
        nadir_err.append(np.abs(agl - plan.height_m))
    err = np.concatenate(nadir_err) if nadir_err else np.zeros(0)
    moved = photo_offsets(routes, problem.lines)  # every photo, nadir and face
    face_overlap = face_forward_overlap(problem.lines, plan)
    faces_seen = face_coverage(site.dem, site.mask,
                               np.concatenate([r.xyz[r.photo] for r in routes]),
                               np.concatenate([r.heading[r.photo] for r in routes]),
                               np.concatenate([r.pitch[r.photo] for r in routes]), plan)
    return {
        "photo_agl_max_error_m": float(err.max()) if err.size else 0.0,
        "photo_position_max_error_m": float(moved.max()) if moved.size else 0.0,
        "photos_off_plan": int((moved > 0.01).sum()),
        "segment_min_agl_m": float(min(r.stats["min_agl_m"] for r in routes)),
        "segment_max_agl_m": float(max(r.stats["max_agl_m"] for r in routes)),
        "agl_floor_m": floor, "near_face_photo_floor_m": near_photo_floor(floor),
        "height_cap_m": cap,
        "face_forward_overlap_min": face_overlap, "forward_overlap": plan.forward_overlap,
        "face_coverage": faces_seen, "face_min_dip_deg": FaceParams().min_dip_deg,
    }


def plan_mission(dem_path: str | Path, out_dir: str | Path, settings: MissionSettings,
                 area_path: str | Path | None = None, power: PowerModel | None = None,
                 power_log: str | Path | None = None) -> dict:
    """Run every stage and write exports, figures and report.json / report.md into out_dir.

    Inputs are validated and the mission fully computed before anything is written; the files
    are then written in a temporary folder and moved in, so a failure leaves no partial output.
    The inputs (the DEM, the area and the `power_log` the power model came from) are never
    replaced or removed, whatever their names.
    """
    settings.validate()
    site = load_site(dem_path, area_path, settings.vertical_datum)
    drone = get_drone(settings.drone)
    plan, lines = build_lines(site, settings)
    problem = build_problem(site, plan, lines, settings, power)
    tours = optimise(problem, settings)
    chosen = tours[settings.solver]
    floor = floor_for(plan, settings)
    routes = split_sorties(problem, chosen.order, site.dem, drone.battery_j,
                           reserve=settings.reserve, floor_agl=floor, cap_agl=settings.height_cap)
    baseline = (parallel_grid_baseline(site, plan, lines, problem)
                if settings.compare and settings.mode != "area" else None)
    report = build_report(site, settings, drone, plan, lines, problem, tours, routes, baseline,
                          floor)
    out = Path(out_dir)
    with atomic_dir(out, keep=(dem_path, area_path, power_log), replaces=STALE_OUTPUTS) as tmp:
        write_outputs(tmp, site, drone, routes, report, settings, floor)
    report["out_dir"] = str(out)
    return report


def litchi_flights(routes: list[Route], dem: Dem, problem: TourProblem, battery_j: float,
                   reserve: float) -> dict:
    """The flights the Litchi CSVs hold, costed: a sortie over Litchi's 99 waypoints flies as
    parts, each from home and back (`sorties.route_pieces`, as `exports.write_litchi` cuts
    them), whose transits the sorties' battery split never paid for (an 8-bench pit: 2
    batteries and 39 min planned, 12 Litchi flights and 54 min to fly). Consecutive flights
    share a battery while the reserve holds. A flight over the allowed share of a battery
    is named under `refused`, and no Litchi CSV is written (the other formats fly the
    sorties whole)."""
    budget = (1.0 - reserve) * battery_j
    flights, costs, refused = [], [], None
    for route in routes:
        for part, piece in enumerate(route_pieces(route, dem, LITCHI_MAX_WAYPOINTS), start=1):
            cost = problem.model.route(piece.xyz, piece.speed)
            if cost["energy_j"] > budget and refused is None:
                refused = (f"not written: sortie {route.sortie}'s Litchi flight {part} needs "
                           f"{cost['energy_j'] / battery_j:.0%} of a battery, over the "
                           f"{1 - reserve:.0%} allowed (its transits from home); take off "
                           "nearer the work")
            costs.append(cost)
            flights.append({"sortie": route.sortie, "part": part,
                            "energy_j": round(cost["energy_j"], 1),
                            "time_s": round(cost["time_s"], 1),
                            "battery_used": round(cost["energy_j"] / battery_j, 4)})
    batteries, charge = 0, 0.0
    for cost in costs:
        if batteries == 0 or charge + cost["energy_j"] > budget:
            batteries, charge = batteries + 1, 0.0
        charge += cost["energy_j"]
    return {"flights": len(flights), "batteries_needed": batteries,
            "energy_j": float(sum(c["energy_j"] for c in costs)),
            "time_s": float(sum(c["time_s"] for c in costs)), "per_flight": flights,
            "refused": refused}


def build_report(site: Site, settings: MissionSettings, drone: Drone, plan: ImagingPlan,
                 lines: list[FlightLine], problem: TourProblem, tours: dict[str, TourResult],
                 routes: list[Route], baseline: dict | None, floor: float) -> dict:
    chosen = tours[settings.solver]
    sorties = [{"sortie": r.sortie, **{k: (round(v, 3) if isinstance(v, float) else v)
                                       for k, v in r.stats.items()}} for r in routes]
    rep = {
        "settings": {k: v for k, v in asdict(settings).items()},
        "drone": drone.name, "camera": drone.camera.name,
        "energy_model": problem.model.power.source,
        "imaging": {k: round(v, 4) for k, v in asdict(plan).items()},
        "lines": {"count": len(lines), "waypoints": int(len(problem.waypoints)),
                  "by_kind": {k: sum(1 for ln in lines if ln.kind == k)
                              for k in sorted({ln.kind for ln in lines})}},
        "home": [round(float(v), 3) for v in problem.home_ground],
        "tours": {n: {k: v for k, v in t.to_dict().items() if k not in ("order", "history")}
                  for n, t in tours.items()},
        **({"tours_skipped": {"ga": skipped}}
           if (skipped := ga_skipped(problem, settings)) else {}),
        "solver": settings.solver,
        "sorties": sorties,
        "batteries_needed": len(routes),
        "total_energy_j": float(sum(r.stats["energy_j"] for r in routes)),
        "total_time_s": float(sum(r.stats["time_s"] for r in routes)),
        "litchi": litchi_flights(routes, site.dem, problem, drone.battery_j, settings.reserve),
        "checks": report_checks(site, routes, problem, plan, floor, settings.height_cap),
    }
    if baseline:
        rep["parallel_grid_baseline"] = baseline
        rep["saving_vs_parallel_grid"] = {
            "energy": 1 - chosen.energy_j / baseline["energy_j"],
            "time": 1 - chosen.time_s / baseline["time_s"]}
    return rep


def flown(rep: dict) -> dict:
    """The flights the drone flies, as the CLI states them: a drone with no DJI WPML (Mavic
    Pro, Phantom 4 Pro) flies the Litchi CSVs, whose flights of at most 99 waypoints, each
    from home and back, can outnumber and outcost the sorties; another drone flies the
    sorties (.kmz, .plan, .waypoints)."""
    lit = rep.get("litchi")
    if lit and wpml_skip_reason(get_drone(rep["settings"]["drone"])) is not None:
        return {"what": "Litchi flight", "count": lit["flights"],
                "batteries": lit["batteries_needed"], "energy_j": lit["energy_j"],
                "time_s": lit["time_s"]}
    return {"what": "sortie", "count": len(rep["sorties"]), "batteries": rep["batteries_needed"],
            "energy_j": rep["total_energy_j"], "time_s": rep["total_time_s"]}


def report_markdown(rep: dict) -> str:
    """A human-readable summary of report.json."""
    im = rep["imaging"]
    lines = [f"# Mission report: {rep['drone']}", "",
             f"- GSD {im['gsd_m'] * 100:.2f} cm/px at {im['height_m']:.1f} m above ground; "
             f"footprint {im['footprint_across_m']:.1f} x {im['footprint_along_m']:.1f} m; "
             f"lines {im['spacing_across_m']:.1f} m apart, photos every "
             f"{im['spacing_along_m']:.1f} m; {im['speed_mps']:.1f} m/s",
             f"- energy model: {rep['energy_model']}",
             f"- {rep['lines']['count']} lines, {rep['lines']['waypoints']} photo waypoints "
             f"({rep['lines']['by_kind']})",
             f"- batteries needed: {rep['batteries_needed']}; total "
             f"{rep['total_energy_j'] / 1000:.1f} kJ, {rep['total_time_s'] / 60:.1f} min",
             *_litchi_line(rep), "",
             "## Tours", "", "| solver | energy (kJ) | time (min) | distance (m) | solve (s) |",
             "|---|---|---|---|---|"]
    for n, t in rep["tours"].items():
        lines.append(f"| {n} | {t['energy_j'] / 1000:.1f} | {t['time_s'] / 60:.1f} | "
                     f"{t['distance_m']:.0f} | {t['solve_time_s']:.2f} |")
    for n, why in rep.get("tours_skipped", {}).items():
        lines.append(f"| {n} | not run: {why} | | | |")
    if "parallel_grid_baseline" in rep:
        b = rep["parallel_grid_baseline"]
        s = rep["saving_vs_parallel_grid"]
        lines += ["", f"A pilot's area grid over the lines' footprint: {b['waypoints']} waypoints, "
                      f"{b['energy_j'] / 1000:.1f} kJ, {b['time_s'] / 60:.1f} min; the tour "
                      f"saves {s['energy'] * 100:.0f}% energy and {s['time'] * 100:.0f}% time."]
    lines += ["", "## Sorties", "", "| sortie | photos | energy (kJ) | time (min) | battery |",
              "|---|---|---|---|---|"]
    for s in rep["sorties"]:
        lines.append(f"| {s['sortie']} | {s['photos']} | {s['energy_j'] / 1000:.1f} | "
                     f"{s['time_s'] / 60:.1f} | {s['battery_used'] * 100:.0f}% |")
    c = rep["checks"]
    lines += ["", "## Checks", "",
              f"- nadir photo height error (max): {c['photo_agl_max_error_m']:.2f} m",
              f"- photos off their planned position: {c['photos_off_plan']} (max "
              f"{c['photo_position_max_error_m']:.2f} m)",
              f"- lowest point of any segment: {c['segment_min_agl_m']:.1f} m above ground "
              f"(floor {c['agl_floor_m']:.1f} m; {c['near_face_photo_floor_m']:.1f} m beside "
              "face photos taken under it)",
              f"- highest: {c['segment_max_agl_m']:.1f} m (cap {c['height_cap_m']:.0f} m)",
              *_face_overlap_line(c), *filter(None, [face_coverage_note(rep)]), "",
              "Altitudes: .plan / .waypoints frame 3 (relative to the planned home: take off "
              "there); WPML EGM96 / WGS84 ellipsoidal heights; Litchi above take-off.", ""]
    return "\n".join(lines)


FACE_COVERAGE_LOW = 0.9  # under this share of the face cells in view, the report says so


def face_coverage_note(rep: dict) -> str | None:
    """The share of the steep faces some photo sees, as report.md and the CLI state it, with
    what to do where it is low: bench photos look down on a face (at GSD / cos(dip) at
    best), and a 40 m bench pit at 0.5 cm had none of its faces in any photo."""
    c, mode = rep["checks"], rep["settings"]["mode"]
    seen = c.get("face_coverage")
    if seen is None:
        return None
    line = (f"- faces steeper than {c['face_min_dip_deg']:.0f} deg in some photo's view "
            f"(mode {mode}): {seen:.0%}")
    if seen >= FACE_COVERAGE_LOW:
        return line
    if "faces" not in mode:
        return line + ": LOW; fly --mode benches+faces to photograph the faces"
    return line + ": LOW; photograph the faces left out by hand"


FACE_OVERLAP_SLACK = 0.02  # face photos' overlap this far under the asked is said to be short


def _face_overlap_line(checks: dict) -> list[str]:
    """The face photos' least forward overlap on the face, and a warning where a bend left
    it short of the asked."""
    least = checks.get("face_forward_overlap_min")
    if least is None:
        return []
    line = (f"- face photos' forward overlap on the face (least): {least:.2f} "
            f"(asked {checks['forward_overlap']:.2f})")
    if least < checks["forward_overlap"] - FACE_OVERLAP_SLACK:
        line += (": SHORT where photos were left out (standing off a bend tighter than "
                 "their range, they bunch; over the haul ramp, they cannot be flown): "
                 "photograph those spots of the face by hand")
    return [line]


def _litchi_line(rep: dict) -> list[str]:
    """The Litchi CSVs' own count where they fly more flights than the sorties."""
    lit = rep.get("litchi")
    if not lit or lit["flights"] == len(rep["sorties"]):
        return []
    return [f"- as Litchi CSVs (at most {LITCHI_MAX_WAYPOINTS} waypoints a flight): "
            f"{lit['flights']} flights, "
            f"{lit['batteries_needed']} batteries, {lit['energy_j'] / 1000:.1f} kJ, "
            f"{lit['time_s'] / 60:.1f} min"]


def write_outputs(out: Path, site: Site, drone: Drone, routes: list[Route], report: dict,
                  settings: MissionSettings, floor: float) -> dict[str, list[str]]:
    """Exports, figures, routes.json and the report into `out`."""
    out.mkdir(parents=True, exist_ok=True)
    files = write_all(routes, site.dem, drone, out, settings.firmware,
                      litchi_refused=report.get("litchi", {}).get("refused"))
    if "litchi" not in files:  # not written (see files["skipped"]): no flights to cost
        report.pop("litchi", None)
    (out / "map.png").write_bytes(plots.map_png(site.dem, routes, site.area))
    (out / "profile.png").write_bytes(plots.profile_png(site.dem, routes, floor,
                                                        settings.height_cap))
    (out / "routes.json").write_text(json.dumps([r.to_dict() for r in routes]))
    files["figures"] = ["map.png", "profile.png"]
    report["files"] = files
    (out / "report.json").write_text(json.dumps(report, indent=2, default=_jsonable))
    (out / "report.md").write_text(report_markdown(report))
    return files


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, float) and math.isnan(v):
        return None
    return str(v)


__all__ = ["MissionSettings", "Site", "load_site", "build_lines", "build_problem", "optimise",
           "plan_mission", "flown"]
