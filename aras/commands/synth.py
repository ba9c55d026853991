"""`aras synth`: a generated jointed rock slope with exact ground truth."""

from __future__ import annotations

import argparse
from pathlib import Path

from aras.synthetic.io import write_scene
from aras.synthetic.slope import generate_slope, random_spec

HELP = "generate a synthetic jointed rock slope (LAS/LAZ with class, joint id, set id + truth JSON)"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("synth", help=HELP, description=HELP + ".")
    p.add_argument("--out", type=Path, required=True, help="output folder: cloud.laz, truth.json")
    p.add_argument("--seed", type=int, default=0, help="random seed (the scene is a function of it)")
    p.add_argument("--sets", type=int, default=None,
                   help="number of joint sets, 1 to 6 (default: 3 to 5, drawn from the seed)")
    p.add_argument("--density", type=float, default=600.0, help="points per square metre")
    p.add_argument("--width", type=float, default=24.0, help="face width along strike, m")
    p.add_argument("--benches", type=int, default=None, help="number of benches")
    p.add_argument("--noise", type=float, default=None, help="noise sigma, m")
    p.add_argument("--joint-roughness", type=float, default=0.003, help="joint roughness amplitude, m")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    overrides = {"density_pts_m2": args.density, "width_m": args.width,
                 "joint_roughness_m": args.joint_roughness}
    if args.benches is not None:
        overrides["n_benches"] = args.benches
    if args.noise is not None:
        overrides["noise_m"] = args.noise
    _check(args)
    scene = generate_slope(random_spec(args.seed, args.sets, **overrides))
    paths = write_scene(scene, args.out)
    print(f"{len(scene.xyz):,} points, {len(scene.truth['sets'])} sets, "
          f"{len(scene.truth['joints'])} exposed joints -> {paths['cloud']}")
    return 0


def _check(args: argparse.Namespace) -> None:
    """Refuse values no slope can be generated from, before any work."""
    import math

    from aras.atomic import check_output_folder
    from aras.errors import ParameterError

    check_output_folder(args.out)
    if args.sets is not None and not 1 <= args.sets <= 6:
        raise ParameterError(f"--sets must be between 1 and 6, got {args.sets}")
    if args.benches is not None and not 1 <= args.benches <= 10:
        raise ParameterError(f"--benches must be between 1 and 10, got {args.benches}")
    for flag, value, low in (("--density", args.density, 10.0), ("--width", args.width, 2.0)):
        if not (math.isfinite(value) and value >= low):
            raise ParameterError(f"{flag} must be at least {low:g}, got {value}")
    for flag, value in (("--noise", args.noise), ("--joint-roughness", args.joint_roughness)):
        if value is not None and not (math.isfinite(value) and 0 <= value <= 1):
            raise ParameterError(f"{flag} must be between 0 and 1 m, got {value}")
