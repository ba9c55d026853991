"""The `aras` command line: a thin layer over the library, one module per subcommand."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import sys
from collections.abc import Iterator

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


def _warning_line(message, category, filename, lineno, line=None) -> str:  # noqa: ANN001
    """A warning as one line a user reads, not Python's file:line and source line."""
    return f"aras: warning: {message}\n"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    import warnings

    python_format, warnings.formatwarning = warnings.formatwarning, _warning_line
    try:
        return _run(args)
    finally:  # a caller in the same process (a test, a notebook) keeps its own format
        warnings.formatwarning = python_format


def _run(args: argparse.Namespace) -> int:
    """The command, and what a user reads where it fails: one line and an exit status."""
    try:
        with _stopped_by_signals():
            return int(args.func(args) or 0)
    except ArasError as exc:
        print(f"aras {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # what read our output left (`aras extract ... | head -1`): what
        _quiet_stdout()  # was written stays; say nothing, as Unix tools dying of SIGPIPE do
        return 141
    except OSError as exc:  # the machine's, not the input's: a full disk, a file held open
        print(f"aras {args.command}: error: {_os_error_text(exc)}; no partial output was "
              "kept", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        print(f"aras: interrupted; {_what_was_left(exc)}", file=sys.stderr)
        _exit_now_if_colmap_was_interrupted(130)
        return 130
    except Stopped as exc:
        print(f"aras: stopped by {exc.name}; {_what_was_left(exc)}", file=sys.stderr)
        _exit_now_if_colmap_was_interrupted(exc.code)
        return exc.code


def _what_was_left(exc: BaseException) -> str:
    """What the command said it left (the interrupt's notes, `add_note`), or that nothing
    partial was kept: a backfill stopped between two tables of a survey left them mixed,
    and this line said "no partial output was kept"."""
    return "; ".join(getattr(exc, "__notes__", None) or ["no partial output was kept"])


def _quiet_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's last flush into the closed pipe
    raises nothing more."""
    import os

    with contextlib.suppress(OSError, ValueError):
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


class Stopped(BaseException):
    """SIGTERM or SIGHUP (`kill`, `timeout`, a closed terminal, a scheduler cancelling the
    job), raised where the work is, so that every clean-up runs as for Ctrl-C: by default
    those signals end the process at once and left the hidden output folders behind."""

    def __init__(self, signum: int) -> None:
        import signal

        super().__init__(signum)
        self.name = signal.Signals(signum).name
        self.code = 128 + signum


@contextlib.contextmanager
def _stopped_by_signals() -> Iterator[None]:
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield  # signals reach only the main thread; a caller's thread keeps its own
        return

    def stop(signum: int, _frame: object) -> None:
        raise Stopped(signum)

    wanted = [sig for sig in (getattr(signal, "SIGTERM", None), getattr(signal, "SIGHUP", None))
              if sig is not None]
    before = {sig: signal.signal(sig, stop) for sig in wanted
              if signal.getsignal(sig) in (signal.SIG_DFL, None)}
    try:
        yield
    finally:
        for sig, handler in before.items():
            signal.signal(sig, handler)


def _os_error_text(exc: OSError) -> str:
    """`[Errno 28] No space left on device: 'out/labelled.laz'` as `out/labelled.laz: no space
    left on device`."""
    path = exc.filename2 or exc.filename
    reason = (exc.strerror or str(exc)).rstrip(".")
    reason = reason[:1].lower() + reason[1:]
    return f"{path}: {reason}" if path else reason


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
