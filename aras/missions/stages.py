"""File-backed planning stages for orchestrators: each reads the previous stage's JSON in a
site's work folder and writes its own, so stages can be re-run one at a time (Dagster assets).

Work folder: lines.json (settings, imaging plan, lines), tour.json (tours), routes.json
(sorties), and the mission files in mission/.
"""

from __future__ import annotations

import json
from dataclasses import asdict, fields, replace
from pathlib import Path

import numpy as np

from aras.atomic import atomic_dir, atomic_path
from aras.errors import InputError
from aras.missions import plots
from aras.missions.camera import ImagingPlan
from aras.missions.energy import PowerModel, fit_power_model
from aras.missions.model import FlightLine, Route
from aras.missions.plan import (
    STALE_OUTPUTS,
    MissionSettings,
    build_lines,
    build_problem,
    build_report,
    check_floor,
    floor_for,
    load_site,
    optimise,
    parallel_grid_baseline,
    write_outputs,
)
from aras.missions.profiles import get_drone
from aras.missions.sorties import split_sorties
from aras.missions.tour import TourResult


def _stamp(path: Path, what: str = "DEM") -> list:
    """Which file this is: path, size and modification time."""
    try:
        st = Path(path).stat()
    except FileNotFoundError:
        raise InputError(path, f"no such {what} file") from None
    return [str(Path(path).resolve()), st.st_size, st.st_mtime_ns]


def _inputs(dem: Path, area: Path | None) -> dict:
    """The stamps of the files a stage plans over: the DEM and the area."""
    return {"dem": _stamp(dem), "area": _stamp(area, "area") if area is not None else None}


def _write_json(path: Path, doc: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(doc))


# each stage's file and the stage (the Dagster asset) that writes it
_MADE_BY = {"lines.json": "waypoints (mission_waypoints)", "tour.json": "tour (mission_tour)",
            "routes.json": "sorties (mission_sorties)"}


def _write_stage(work: Path, name: str, doc: dict, inputs: dict) -> None:
    """A stage's output, stamped with the DEM and area it was made from (`_inputs`): the DEM
    is replaced after each blast, and old photo lines over new ground fly into the muck pile;
    lines of an old area fly where the new one says not to."""
    _write_json(work / name, {**doc, **inputs})


def _read_stage(work: Path, name: str, inputs: dict) -> dict:
    """An earlier stage's output, made from this very DEM and area, or a clear error saying
    which stage to run (again)."""
    path = work / name
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(path, f"not made yet: run the {_MADE_BY[name]} stage first") from None
    except ValueError as exc:
        raise InputError(path, f"unreadable ({exc}): run the {_MADE_BY[name]} stage again") \
            from exc
    for key, what in (("dem", "DEM"), ("area", "area")):
        if key not in doc:
            why = f"it does not say which {what} it was made from (made by an older ARAS) by"
        elif doc[key] != inputs[key]:
            now, then = inputs[key], doc[key]
            why = (f"the {what} {now[0]} changed since" if now and then else
                   f"the {what} given ({now[0] if now else 'none'}) is not the one of")
        else:
            continue
        raise InputError(path, f"{why} the {_MADE_BY[name]} stage; re-run it and the stages "
                               "after it")
    return doc


def _settings(doc: dict, **overrides) -> MissionSettings:
    names = {f.name for f in fields(MissionSettings)}
    merged = {k: v for k, v in {**doc, **overrides}.items() if k in names}
    if merged.get("home") is not None:
        merged["home"] = tuple(merged["home"])
    settings = MissionSettings(**merged)
    settings.validate()  # an override (a wind over the drone's rating) is checked as the CLI's
    return settings


def stage_dem(dem: Path, area: Path | None, vertical_datum: str | None,
              work: Path | None = None) -> dict:
    """Validate DEM and area; return what the DEM is, with a hillshade PNG. The datum asked
    for here is kept in `work` for the later stages (`stage_waypoints`), so it is said once."""
    stamp = _stamp(dem)
    site = load_site(dem, area, vertical_datum)
    d = site.dem
    if work is not None:  # the datum is the DEM's alone: an area changed later keeps it
        _write_json(work / "dem.json", {"vertical_datum": vertical_datum, "dem": stamp})
    return {"crs": d.crs.name, "vertical_datum": d.vertical_datum, "pixel_m": d.pixel,
            "shape": list(d.z.shape), "area_m2": float(site.area.area),
            "height_range_m": [float(np.nanmin(d.z[site.mask])), float(np.nanmax(d.z[site.mask]))],
            "map_png": plots.map_png(d, [], site.area)}


def stage_waypoints(dem: Path, area: Path | None, work: Path, settings: MissionSettings
                    ) -> dict:
    stamp = _inputs(dem, area)
    staged = work / "dem.json"
    if settings.vertical_datum is None and staged.exists():
        doc = json.loads(staged.read_text())
        if doc.get("dem") == stamp["dem"]:  # staged from this very DEM, not one replaced since
            settings = replace(settings, vertical_datum=doc["vertical_datum"])
    site = load_site(dem, area, settings.vertical_datum)
    plan, lines = build_lines(site, settings)
    _write_stage(work, "lines.json", {"settings": asdict(settings), "imaging": asdict(plan),
                                      "lines": [ln.to_dict() for ln in lines]}, stamp)
    return {"lines": len(lines), "waypoints": int(sum(len(ln) for ln in lines)),
            "height_m": plan.height_m, "spacing_along_m": plan.spacing_along_m,
            "spacing_across_m": plan.spacing_across_m, "speed_mps": plan.speed_mps}


def _power(power_log: Path | None) -> PowerModel | None:
    """The drone's power model fitted to its own telemetry (as `aras mission --power-log`),
    else the built-in one."""
    return fit_power_model(power_log) if power_log is not None else None


def _load_lines(work: Path, inputs: dict) -> tuple[dict, ImagingPlan, list[FlightLine]]:
    doc = _read_stage(work, "lines.json", inputs)
    return doc, ImagingPlan(**doc["imaging"]), [FlightLine.from_dict(d) for d in doc["lines"]]


def stage_tour(dem: Path, area: Path | None, work: Path, power_log: Path | None = None,
               **overrides) -> dict:
    stamp = _inputs(dem, area)
    doc, plan, lines = _load_lines(work, stamp)
    settings = _settings(doc["settings"], **overrides)
    site = load_site(dem, area, settings.vertical_datum)
    problem = build_problem(site, plan, lines, settings, _power(power_log))
    tours = optimise(problem, settings)
    baseline = (parallel_grid_baseline(site, plan, lines, problem)
                if settings.compare and settings.mode != "area" else None)
    _write_stage(work, "tour.json", {"settings": asdict(settings), "baseline": baseline,
                                     "tours": {k: t.to_dict() for k, t in tours.items()}}, stamp)
    return {"tours": {k: {"energy_kj": t.energy_j / 1000, "time_min": t.time_s / 60,
                          "solve_s": t.solve_time_s} for k, t in tours.items()},
            "baseline": baseline}


def stage_sorties(dem: Path, area: Path | None, work: Path, power_log: Path | None = None,
                  **overrides) -> dict:
    stamp = _inputs(dem, area)
    _, plan, lines = _load_lines(work, stamp)
    tdoc = _read_stage(work, "tour.json", stamp)
    settings = _settings(tdoc["settings"], **overrides)
    check_floor(plan, settings)  # the floor is first given here in the Dagster stages
    site = load_site(dem, area, settings.vertical_datum)
    problem = build_problem(site, plan, lines, settings, _power(power_log))
    tour = TourResult.from_dict(tdoc["tours"][settings.solver])
    floor = floor_for(plan, settings)
    routes = split_sorties(problem, tour.order, site.dem, get_drone(settings.drone).battery_j,
                           reserve=settings.reserve, floor_agl=floor, cap_agl=settings.height_cap)
    _write_stage(work, "routes.json", {"settings": asdict(settings),
                                       "routes": [r.to_dict() for r in routes]}, stamp)
    return {"sorties": [r.stats for r in routes],
            "map_png": plots.map_png(site.dem, routes, site.area),
            "profile_png": plots.profile_png(site.dem, routes, floor, settings.height_cap)}


def stage_exports(dem: Path, area: Path | None, work: Path, power_log: Path | None = None,
                  **overrides) -> dict:
    stamp = _inputs(dem, area)
    _, plan, lines = _load_lines(work, stamp)
    tdoc = _read_stage(work, "tour.json", stamp)
    rdoc = _read_stage(work, "routes.json", stamp)
    settings = _settings(rdoc["settings"], **overrides)
    site = load_site(dem, area, settings.vertical_datum)
    problem = build_problem(site, plan, lines, settings, _power(power_log))
    tours = {k: TourResult.from_dict(v) for k, v in tdoc["tours"].items()}
    routes = [Route.from_dict(r) for r in rdoc["routes"]]
    drone = get_drone(settings.drone)
    floor = floor_for(plan, settings)
    report = build_report(site, settings, drone, plan, lines, problem, tours, routes,
                          tdoc.get("baseline"), floor)
    out = work / "mission"
    with atomic_dir(out, replaces=STALE_OUTPUTS) as tmp:
        files = write_outputs(tmp, site, drone, routes, report, settings, floor)
    return {"out_dir": str(out), "files": files, "report": report,
            "map_png": (out / "map.png").read_bytes(),
            "profile_png": (out / "profile.png").read_bytes()}
