"""Missions benchmark: bench tour vs a parallel grid, and GA vs fast-tsp at 80/300/1000 waypoints.

Run: .venv/bin/python bench/bench_missions.py [--ga-iterations 10000]
Prints a markdown table; all on the synthetic open pit (aras.missions.synthetic_dem).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from aras.missions.model import FlightLine
from aras.missions.plan import (
    MissionSettings,
    build_lines,
    build_problem,
    load_site,
    parallel_grid_baseline,
)
from aras.missions.synthetic_dem import PitSpec, make_pit, write_pit
from aras.missions.tour import TourProblem, solve


def truncate(lines: list[FlightLine], n: int) -> list[FlightLine]:
    """The first n waypoints of the bench lines, as whole lines plus a cut last one."""
    out, left = [], n
    for ln in lines:
        if left <= 0:
            break
        k = min(left, len(ln))
        out.append(FlightLine(ln.xyz[:k], ln.kind, ln.speed, None, ln.pitch[:k], ln.target_agl))
        left -= k
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ga-iterations", type=int, default=10_000)
    ap.add_argument("--gsd", type=float, default=0.0127)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        dem = write_pit(make_pit(PitSpec(n_benches=8)), Path(d) / "pit.tif")
        settings = MissionSettings(gsd=args.gsd, mode="benches")
        site = load_site(dem)
        plan, lines = build_lines(site, settings)
        prob = build_problem(site, plan, lines, settings)
        tour = solve(prob, "fast-tsp")
        base = parallel_grid_baseline(site, plan, lines, prob)
        print(f"GSD {args.gsd * 100:.2f} cm/px, {plan.height_m:.1f} m AGL, Mavic Pro, 80/80\n")
        print("| plan | waypoints | energy (kJ) | time (min) | distance (m) |")
        print("|---|---|---|---|---|")
        print(f"| bench tour (fast-tsp) | {len(prob.waypoints)} | {tour.energy_j / 1e3:.1f} | "
              f"{tour.time_s / 60:.1f} | {tour.distance_m:.0f} |")
        print(f"| parallel grid, same benches | {base['waypoints']} | {base['energy_j'] / 1e3:.1f}"
              f" | {base['time_s'] / 60:.1f} | {base['distance_m']:.0f} |")
        print(f"\nsaved: energy {100 * (1 - tour.energy_j / base['energy_j']):.0f}%, time "
              f"{100 * (1 - tour.time_s / base['time_s']):.0f}%\n")
        # bench lines shuffled in order and direction, so neither solver starts from the answer
        rng = np.random.default_rng(0)
        print(f"| waypoints | lines | fast-tsp energy (kJ) | fast-tsp solve (s) | GA energy (kJ)"
              f" | GA solve (s, {args.ga_iterations} it) | GA / fast-tsp |")
        print("|---|---|---|---|---|---|---|")
        for n in (80, 300, 1000):
            sub = truncate(lines, n)
            sub = [sub[i] if rng.random() < 0.5 else sub[i].reversed()
                   for i in rng.permutation(len(sub))]
            p = TourProblem(sub, prob.home_ground, prob.takeoff_agl, prob.model,
                            prob.transit_speed)
            a = solve(p, "fast-tsp")
            g = solve(p, "ga", iterations=args.ga_iterations, seed=0)
            print(f"| {len(p.waypoints)} | {len(sub)} | {a.energy_j / 1e3:.1f} | "
                  f"{a.solve_time_s:.2f} | {g.energy_j / 1e3:.1f} | {g.solve_time_s:.1f} | "
                  f"{g.energy_j / a.energy_j:.2f} |")


if __name__ == "__main__":
    main()
