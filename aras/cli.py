"""The `aras` command line: a thin layer over the library, one module per subcommand."""

from __future__ import annotations

import argparse
import importlib
import sys

from aras.errors import ArasError

# Each module in aras/commands/ exposes `register(subparsers)`; add a line to add a command.
COMMAND_MODULES = [
    "aras.commands.synth",
    "aras.commands.extract",
    "aras.commands.train",
    "aras.commands.mission",
    "aras.commands.characterise",
    "aras.commands.survey",
    "aras.commands.ingest",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="aras",
        description=(
            "ARAS: joint maps from drone surveys of rock slopes (orientation, sets, spacing), "
            "and terrain-aware survey missions."
        ),
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ArasError as exc:
        print(f"aras {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("aras: interrupted; no partial output was kept", file=sys.stderr)
        _exit_now_if_colmap_was_interrupted(130)
        return 130


def _exit_now_if_colmap_was_interrupted(code: int) -> None:
    """After a pycolmap step was interrupted, COLMAP's own threads are left behind, and
    finalising the interpreter under them aborts the process (SIGABRT, a C++ stack on the
    terminal, exit -6): end it at once. The outputs were cleaned up as the interrupt unwound
    (or are, by a process of their own, where COLMAP was still writing them)."""
    sfm = sys.modules.get("aras.photogrammetry.sfm")
    if sfm is not None and sfm.NATIVE_WORK_LEFT:
        import os

        sys.stdout.flush(), sys.stderr.flush()
        os._exit(code)


if __name__ == "__main__":
    sys.exit(main())
