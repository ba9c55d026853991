"""Split a tour into battery-sized sorties, each from take-off to landing at home.

Each sortie climbs vertically at home, flies a run of the tour, returns to home and lands,
using at most (1 - reserve) of a battery by the energy model. The split is greedy along the
tour (the tour is already the cheap order); every sortie's route then gets its clearance
enforced (via points) and is re-costed, and a sortie that the via points pushed over budget
gives up waypoints until it fits.

A ground station that takes fewer points than a sortie has (Litchi: 99) gets the sortie in
pieces (`route_pieces`), each a flight of its own from home and back, so no piece starts or ends
in mid-air where the pilot cannot fly it from.
"""

from __future__ import annotations

import numpy as np

from aras.missions.camera import PlanningError
from aras.missions.clearance import enforce_clearance, segment_clearance
from aras.missions.dem import Dem
from aras.missions.model import Route
from aras.missions.tour import TourProblem

FloatArray = np.ndarray


def _sortie_route(problem: TourProblem, idx: np.ndarray, dem: Dem, floor: float, cap: float,
                  sortie: int) -> Route:
    """Route of one sortie (ground, air, waypoints, air, ground) with via points inserted."""
    n = len(problem.waypoints)
    xyz, _ = problem.path(idx)
    role = ["takeoff", "via"] + ["photo"] * len(idx) + ["via", "land"]
    node = np.concatenate([[n, n], idx, [n, n]])
    target = float(np.median([ln.target_agl for ln in problem.lines]))
    xyz2, role2, src = enforce_clearance(dem, xyz, role, target_agl=min(target, cap),
                                         floor_agl=floor, cap_agl=cap)
    nodes = np.where(src >= 0, node[np.maximum(src, 0)], -1)
    speed = np.full(len(xyz2) - 1, problem.transit_speed)
    a, b = nodes[:-1], nodes[1:]
    both = (a >= 0) & (b >= 0)
    speed[both] = problem.leg_speed(a[both], b[both])
    heading = np.zeros(len(xyz2))
    pitch = np.full(len(xyz2), -90.0)
    wp = nodes >= 0
    wp &= nodes < n
    heads = _waypoint_headings(problem, idx)
    pitches = np.concatenate([ln.pitch for ln in problem.lines])
    heading[wp] = heads[_positions(idx, nodes[wp])]
    pitch[wp] = pitches[nodes[wp]]
    d = np.diff(xyz2[:, :2], axis=0)
    seg_az = np.degrees(np.arctan2(d[:, 0], d[:, 1])) % 360
    moving = np.hypot(d[:, 0], d[:, 1]) > 1e-6
    for i in np.flatnonzero(~wp):
        j = min(i, len(seg_az) - 1)
        heading[i] = seg_az[j] if moving[j] else (heading[i - 1] if i else 0.0)
    ev = problem.model.route(xyz2, speed)
    c = segment_clearance(dem, xyz2)
    horizontal = np.hypot(*(xyz2[1:, :2] - xyz2[:-1, :2]).T) > 1e-6
    stats = dict(ev, photos=int(len(idx)), points=int(len(xyz2)),
                 min_agl_m=float(c.min_agl[horizontal].min()) if horizontal.any() else 0.0,
                 max_agl_m=float(c.max_agl.max()))
    return Route(xyz2, role2, heading, pitch, speed, sortie, stats)


def _positions(idx: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Where each node sits in idx (nodes are a subset of idx, idx has no repeats)."""
    where = np.empty(int(idx.max()) + 1, int)
    where[idx] = np.arange(len(idx))
    return where[nodes]


def _waypoint_headings(problem: TourProblem, idx: np.ndarray) -> FloatArray:
    """Camera heading at each tour waypoint: fixed for face passes, else direction of travel
    along its line (a line's last photo keeps the line's direction: the way to the next line
    would turn its footprint across the line and cut the side overlap)."""
    fixed = np.concatenate([ln.heading if ln.heading is not None else np.full(len(ln), np.nan)
                            for ln in problem.lines])[idx]
    line_of = problem.line_id[idx]
    pts = problem.waypoints[idx]
    d = np.diff(pts[:, :2], axis=0)
    az = np.degrees(np.arctan2(d[:, 0], d[:, 1])) % 360 if len(d) else np.zeros(0)
    travel = np.append(az, az[-1] if len(az) else 0.0)
    same_next = np.append(line_of[1:] == line_of[:-1], False)
    same_prev = np.insert(line_of[1:] == line_of[:-1], 0, False)
    leaving = ~same_next & same_prev  # the last photo of a line: the way it came in
    travel[leaving] = travel[np.flatnonzero(leaving) - 1]
    return np.where(np.isnan(fixed), travel, fixed)


def split_sorties(problem: TourProblem, order: np.ndarray, dem: Dem, battery_j: float, *,
                  reserve: float = 0.2, floor_agl: float, cap_agl: float = 120.0
                  ) -> list[Route]:
    """Greedy battery-sized runs of the tour; each ends with return-to-home and landing."""
    order = np.asarray(order, int)
    budget = (1.0 - reserve) * battery_j
    routes: list[Route] = []
    start = 0
    while start < len(order):
        hi = len(order)
        # largest run [start, end) whose estimate fits, by bisection on the end
        lo_end, hi_end = start + 1, hi
        if problem.evaluate(order[start:start + 1])["energy_j"] > budget:
            raise PlanningError("a single waypoint is out of one battery's reach from home "
                                f"(waypoint {int(order[start])}); move home closer")
        while lo_end < hi_end:
            mid = (lo_end + hi_end + 1) // 2
            if problem.evaluate(order[start:mid])["energy_j"] <= budget:
                lo_end = mid
            else:
                hi_end = mid - 1
        end = lo_end
        while True:
            route = _sortie_route(problem, order[start:end], dem, floor_agl, cap_agl,
                                  len(routes) + 1)
            if route.stats["energy_j"] <= budget or end == start + 1:
                break
            end -= max(1, (end - start) // 20)
        if route.stats["energy_j"] > budget:
            raise PlanningError("a single waypoint is out of one battery's reach from home")
        route.stats["battery_used"] = route.stats["energy_j"] / battery_j
        routes.append(route)
        start = end
    return routes


def line_legs(route: Route) -> np.ndarray:
    """Per segment: whether it joins two photos of one line. A sortie flies those at the
    line's photo speed and every other segment at the transit speed of its take-off climb
    (segment 0); where the two speeds are equal every photo counts as on no line."""
    photo = route.photo
    return photo[:-1] & photo[1:] & (np.abs(route.speed - route.speed[0]) > 1e-6)


def _next_start(route: Route, e: int) -> int | None:
    """Where the piece after one ending at point e starts: at e again when the cut is inside
    a photo line (the line is taken up where it stopped), else at the next photo; None when
    no photo is left (the piece's own return flies the rest)."""
    if line_legs(route)[e]:
        return e
    later = np.flatnonzero(route.photo[e + 1:])
    return int(e + 1 + later[0]) if later.size else None


def _transit(dem: Dem, a: FloatArray, b: FloatArray, band: tuple[float, float, float]
             ) -> FloatArray:
    """Via points that keep the straight flight a -> b within the height band above ground
    (target, floor, cap), as the sortie's own transits are kept; a and b stay as they are."""
    target, floor, cap = band
    xyz, _, _ = enforce_clearance(dem, np.array([a, b]), ["via", "via"], target_agl=target,
                                  floor_agl=floor, cap_agl=cap)
    return xyz[1:-1]


def _height_band(route: Route, dem: Dem) -> tuple[float, float, float]:
    """Target, floor and cap above ground for a piece's transits: the take-off height and the
    lowest and highest the sortie itself flies (so a transit is at least as clear as it)."""
    home = route.xyz[1]
    target = float(home[2] - dem.sample(home[:1], home[1:2])[0])
    floor = min(float(route.stats.get("min_agl_m", target / 2)), target) - 0.01
    cap = max(float(route.stats.get("max_agl_m", target)), target) + 0.01
    return target, floor, min(cap, 120.0)


def _piece(route: Route, dem: Dem, s: int, e: int, band: tuple[float, float, float]) -> Route:
    """Points s..e of a sortie as a flight of its own: take-off, up to the take-off height,
    a clear transit to point s, the points, a clear transit back, landing."""
    n = len(route)
    home_air = route.xyz[1]
    out = _transit(dem, home_air, route.xyz[s], band) if s > 1 else np.empty((0, 3))
    back = _transit(dem, route.xyz[e], home_air, band) if e < n - 2 else np.empty((0, 3))
    head = [0] + ([1] if s > 1 else [])
    tail = ([n - 2] if e < n - 2 else []) + [n - 1]
    xyz = np.concatenate([route.xyz[head], out, route.xyz[s:e + 1], back, route.xyz[tail]])
    kept = np.concatenate([head, np.full(len(out), -1), np.arange(s, e + 1),
                           np.full(len(back), -1), tail]).astype(int)
    role = [route.role[k] if k >= 0 else "via" for k in kept]
    transit = float(route.speed[0])
    a, b = kept[:-1], kept[1:]
    same = (a >= 0) & (b == a + 1)  # a leg of the sortie itself keeps its speed
    speed = np.where(same, route.speed[np.clip(a, 0, len(route.speed) - 1)], transit)
    d = np.diff(xyz[:, :2], axis=0)
    az = np.degrees(np.arctan2(d[:, 0], d[:, 1])) % 360
    heading = np.where(kept >= 0, route.heading[kept], np.append(az, az[-1]))
    pitch = np.where(kept >= 0, route.pitch[kept], -90.0)
    return Route(xyz, role, heading, pitch, speed, route.sortie,
                 {"piece_of_sortie": route.sortie, "points": int(len(xyz))})


def route_pieces(route: Route, dem: Dem, max_air: int) -> list[Route]:
    """The sortie in pieces of at most max_air airborne points, each a flight from home and
    back. A photo line cut between pieces is taken up again at the point where it stopped."""
    n = len(route)
    if n - 2 <= max_air:
        return [route]
    band = _height_band(route, dem)
    pieces: list[Route] = []
    s = 1
    while True:
        e = min(s + max_air - 1, n - 2)
        while True:
            piece = _piece(route, dem, s, e, band)
            extra = len(piece) - 2 - max_air
            if extra <= 0:
                break
            e -= extra
            if e <= s:
                raise PlanningError(f"sortie {route.sortie}: its transits alone need over "
                                    f"{max_air} waypoints; no piece of it fits")
        pieces.append(piece)
        nxt = _next_start(route, e) if e < n - 2 else None
        if nxt is None:
            return pieces
        s = nxt
