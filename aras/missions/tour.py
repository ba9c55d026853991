"""Tour optimisation: the order (and direction) in which to fly the flight lines.

Two solvers over one problem and one evaluator, so their tours compare like for like:
- default, `solve_lines`: fast-tsp (a maintained local-search TSP solver) over the two ends of
  every flight line plus home. Each line's two ends are tied by a forced edge, so a tour flies
  each line whole, in the direction it enters. Because the nodes are line ends, the turn cost of
  leaving one line and entering the next depends only on the pair of ends: pairwise, as a TSP
  needs. Costs are made symmetric (mean of both directions); the tour is then evaluated with
  the true asymmetric model both ways round and the cheaper direction kept.
- reference, `solve_ga`: the dissertation's genetic algorithm over individual waypoints (path
  representation; flip, swap and slide mutations; groups of four keep their best), with the
  fitness sum of leg energies plus the turn penalty, as in ch. 3.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import fast_tsp
import numpy as np

from aras.missions.energy import EnergyModel, segment_velocities
from aras.missions.model import FlightLine

FloatArray = np.ndarray


@dataclass
class TourProblem:
    """Lines to fly from a home point (ground), at photo speeds, with transits between them."""

    lines: list[FlightLine]
    home_ground: FloatArray  # (3,) take-off point on the ground
    takeoff_agl: float  # climb vertically this far before the first transit
    model: EnergyModel
    transit_speed: float
    waypoints: FloatArray = field(init=False)
    line_id: np.ndarray = field(init=False)
    pos: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.home_ground = np.asarray(self.home_ground, float)
        self.waypoints = np.concatenate([ln.xyz for ln in self.lines])
        self.line_id = np.concatenate([np.full(len(ln), i) for i, ln in enumerate(self.lines)])
        self.pos = np.concatenate([np.arange(len(ln)) for ln in self.lines])
        self.speeds = np.array([ln.speed for ln in self.lines])

    @property
    def home_air(self) -> FloatArray:
        return self.home_ground + np.array([0.0, 0.0, self.takeoff_agl])

    def leg_speed(self, a: np.ndarray, b: np.ndarray) -> FloatArray:
        """Photo speed between neighbours on one line, transit speed otherwise."""
        a = np.asarray(a)
        b = np.asarray(b)
        n = len(self.waypoints)
        ok = (a < n) & (b < n)
        ac = np.where(ok, a, 0)
        bc = np.where(ok, b, 0)
        same = ok & (self.line_id[ac] == self.line_id[bc]) & (
            np.abs(self.pos[ac] - self.pos[bc]) == 1)
        return np.where(same, self.speeds[self.line_id[ac]], self.transit_speed)

    def path(self, order: np.ndarray) -> tuple[FloatArray, FloatArray]:
        """Full polyline (ground, air, waypoints..., air, ground) and its segment speeds."""
        order = np.asarray(order)
        n = len(self.waypoints)
        xyz = np.concatenate([self.home_ground[None], self.home_air[None],
                              self.waypoints[order], self.home_air[None], self.home_ground[None]])
        idx = np.concatenate([[n, n], order, [n, n]])
        speed = self.leg_speed(idx[:-1], idx[1:])
        return xyz, speed

    def evaluate(self, order: np.ndarray) -> dict[str, float]:
        """Energy, time and distance of a tour under the true (asymmetric) model."""
        xyz, speed = self.path(order)
        return self.model.route(xyz, speed)


@dataclass
class TourResult:
    """A waypoint order with its cost and how it was found."""

    order: np.ndarray
    solver: str
    solve_time_s: float
    energy_j: float
    time_s: float
    distance_m: float
    history: list[float] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"order": [int(i) for i in self.order], "solver": self.solver,
                "solve_time_s": self.solve_time_s, "energy_j": self.energy_j,
                "time_s": self.time_s, "distance_m": self.distance_m,
                "history": self.history}

    @classmethod
    def from_dict(cls, d: dict) -> TourResult:
        return cls(np.asarray(d["order"], int), d["solver"], d["solve_time_s"], d["energy_j"],
                   d["time_s"], d["distance_m"], list(d.get("history", [])))


def _result(problem: TourProblem, order: np.ndarray, solver: str, t0: float,
            history: list[float] | None = None) -> TourResult:
    ev = problem.evaluate(order)
    return TourResult(np.asarray(order, int), solver, time.perf_counter() - t0, ev["energy_j"],
                      ev["time_s"], ev["distance_m"], history or [])


def line_order_to_waypoints(problem: TourProblem, lines: list[int], flipped: list[bool]
                            ) -> np.ndarray:
    """Waypoint indices of lines flown in this order and direction."""
    starts = np.concatenate([[0], np.cumsum([len(ln) for ln in problem.lines])])
    parts = []
    for k, f in zip(lines, flipped, strict=True):
        idx = np.arange(starts[k], starts[k + 1])
        parts.append(idx[::-1] if f else idx)
    return np.concatenate(parts) if parts else np.empty(0, int)


def solve_parallel(problem: TourProblem) -> TourResult:
    """The lines in the order and direction given (a pilot's boustrophedon grid)."""
    t0 = time.perf_counter()
    order = line_order_to_waypoints(problem, list(range(len(problem.lines))),
                                    [False] * len(problem.lines))
    return _result(problem, order, "parallel", t0)


def _end_nodes(problem: TourProblem) -> tuple[FloatArray, FloatArray]:
    """Positions and exit velocities of home (node 0) and each line's first / last waypoint."""
    pos = [problem.home_air]
    exit_v = [np.zeros(3)]
    for ln in problem.lines:
        if len(ln) == 1:
            pos += [ln.xyz[0], ln.xyz[0]]
            exit_v += [np.zeros(3), np.zeros(3)]
            continue
        vel = segment_velocities(ln.xyz, np.full(len(ln) - 1, ln.speed), problem.model)
        pos += [ln.xyz[0], ln.xyz[-1]]
        exit_v += [-vel[0], vel[-1]]  # leaving through the first end means flying it reversed
    return np.array(pos), np.array(exit_v)


def transit_costs(problem: TourProblem) -> FloatArray:
    """Energy (J) of leaving through end a and entering through end b, turns included."""
    pos, exit_v = _end_nodes(problem)
    n = len(pos)
    a, b = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    p0, p1 = pos[a], pos[b]
    e, t = problem.model.legs(p0, p1, problem.transit_speed)
    d = p1 - p0
    vt = np.where(t[..., None] > 0, d / np.where(t > 0, t, 1)[..., None], 0.0)
    e1, _ = problem.model.turns(exit_v[a], vt)
    e2, _ = problem.model.turns(vt, -exit_v[b])
    cost = e + e1 + e2
    np.fill_diagonal(cost, 0.0)
    return cost


def solve_lines(problem: TourProblem, time_limit_s: float | None = None) -> TourResult:
    """Default solver: fast-tsp over line ends (forced line edges), best direction kept."""
    t0 = time.perf_counter()
    m = len(problem.lines)
    if m == 0:
        return _result(problem, np.empty(0, int), "fast-tsp", t0)
    cost = transit_costs(problem)
    sym = 0.5 * (cost + cost.T)
    n = len(sym)
    # fast-tsp takes uint16 costs. Forced edges cost 0, all others M + e with M > (m+1) max e,
    # so a tour that flies any line in pieces costs more than any tour that does not.
    cap = np.percentile(sym[~np.eye(n, dtype=bool)], 99) if n > 2 else sym.max()
    e = np.minimum(sym, cap)
    units = 65000.0 / ((m + 2) * max(cap, 1e-9))
    e_int = np.rint(e * units).astype(np.int64)
    big = int(e_int.max()) * (m + 1) + 1
    big = min(big, 65535 - int(e_int.max()))
    mat = e_int + big
    np.fill_diagonal(mat, 0)
    for k in range(m):
        mat[1 + 2 * k, 2 + 2 * k] = mat[2 + 2 * k, 1 + 2 * k] = 0
    budget = time_limit_s if time_limit_s is not None else float(np.clip(n / 100, 0.5, 5.0))
    tour = fast_tsp.find_tour(mat.tolist(), duration_seconds=budget, stop_when_converged=True)
    tour = np.asarray(tour)
    tour = np.roll(tour, -int(np.flatnonzero(tour == 0)[0]))[1:]
    lines, flipped = [], []
    for i in range(0, len(tour), 2):
        u, v = tour[i], tour[i + 1]
        k = (u - 1) // 2
        if (v - 1) // 2 != k:
            raise RuntimeError("fast-tsp split a flight line; raise the forced-edge weight")
        lines.append(int(k))
        flipped.append(bool(u == 2 + 2 * k))
    fwd = line_order_to_waypoints(problem, lines, flipped)
    back = line_order_to_waypoints(problem, lines[::-1], [not f for f in flipped[::-1]])
    best = min((fwd, back), key=lambda o: problem.evaluate(o)["energy_j"])
    return _result(problem, best, "fast-tsp", t0)


def _ga_tables(problem: TourProblem) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Leg energy, leg time and node positions with home as the last node."""
    n = len(problem.waypoints)
    pts = np.concatenate([problem.waypoints, problem.home_air[None]])
    a, b = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    e, t = problem.model.legs(pts[a], pts[b], problem.leg_speed(a, b))
    return e, t, pts


def _ga_fitness(routes: np.ndarray, e: FloatArray, t: FloatArray, pts: FloatArray,
                model: EnergyModel) -> FloatArray:
    """Sum of leg energies plus the turn penalty at every waypoint, for a population."""
    home = len(pts) - 1
    full = np.pad(routes, ((0, 0), (1, 1)), constant_values=home)
    a, b = full[:, :-1], full[:, 1:]
    legs = e[a, b].sum(axis=1)
    d = pts[b] - pts[a]
    tt = t[a, b]
    v = np.where(tt[..., None] > 0, d / np.where(tt > 0, tt, 1)[..., None], 0.0)
    zero = np.zeros((len(routes), 1, 3))
    turns, _ = model.turns(np.concatenate([zero, v], axis=1), np.concatenate([v, zero], axis=1))
    return legs + turns.sum(axis=1)


def solve_ga(problem: TourProblem, iterations: int = 10_000, population: int = 100,
             seed: int = 0, record_every: int = 500) -> TourResult:
    """The dissertation's GA (after Kirk's tsp_ga): random path-representation population;
    each generation, groups of four keep their fittest and add its flip, swap and slide."""
    t0 = time.perf_counter()
    n = len(problem.waypoints)
    if n < 4:
        return _result(problem, np.arange(n), "ga", t0)
    population = max(4, population - population % 4)
    rng = np.random.default_rng(seed)
    e, t, pts = _ga_tables(problem)
    pop = np.argsort(rng.random((population, n)), axis=1)
    k = np.arange(n)[None, :]
    best_route, best_fit = pop[0].copy(), np.inf
    history: list[float] = []
    fit = _ga_fitness(pop, e, t, pts, problem.model)
    for it in range(iterations):
        i = int(np.argmin(fit))
        if fit[i] < best_fit:
            best_fit, best_route = float(fit[i]), pop[i].copy()
        if record_every and it % record_every == 0:
            history.append(best_fit)
        groups = rng.permutation(population).reshape(-1, 4)
        keep = groups[np.arange(len(groups)), np.argmin(fit[groups], axis=1)]
        parents = pop[keep]
        ij = np.sort(rng.integers(0, n, size=(len(groups), 2)), axis=1)
        lo, hi = ij[:, :1], ij[:, 1:]
        inside = (k >= lo) & (k <= hi)
        flip = np.where(inside, lo + hi - k, k)
        swap = np.where(k == lo, hi, np.where(k == hi, lo, k))
        slide = np.where((k >= lo) & (k < hi), k + 1, np.where(k == hi, lo, k))
        children = np.concatenate([np.take_along_axis(parents, idx, axis=1)
                                   for idx in (flip, swap, slide)])
        fit = np.concatenate([fit[keep], _ga_fitness(children, e, t, pts, problem.model)])
        pop = np.concatenate([parents, children])
    i = int(np.argmin(fit))
    if fit[i] < best_fit:
        best_fit, best_route = float(fit[i]), pop[i].copy()
    history.append(best_fit)
    return _result(problem, best_route, "ga", t0, history)


SOLVERS = {"fast-tsp": solve_lines, "ga": solve_ga, "parallel": solve_parallel}


def solve(problem: TourProblem, solver: str = "fast-tsp", **kwargs) -> TourResult:
    """Dispatch by name; kwargs go to the solver (iterations, seed for the GA)."""
    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; choose one of {', '.join(SOLVERS)}")
    return SOLVERS[solver](problem, **kwargs)
