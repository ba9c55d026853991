"""Errors a user can act on: each names the file and what is wrong with it."""

from __future__ import annotations

from pathlib import Path


class ArasError(Exception):
    """Base of every error ARAS reports to a user."""


class InputError(ArasError):
    """An input file is missing, unreadable or not what a step needs."""

    def __init__(self, path: str | Path | None, reason: str):
        self.path = None if path is None else Path(path)
        self.reason = reason
        where = f"{self.path}: " if self.path is not None else ""
        super().__init__(f"{where}{reason}")

    def __reduce__(self):  # a process pool pickles it: keep path and reason
        return type(self), (self.path, self.reason)


class ParameterError(ArasError):
    """A setting is outside the range the step can work with."""


def check_range(name: str, value: float, low: float, high: float = float("inf"),
                low_open: bool = False) -> None:
    """A setting must be a finite number in [low, high], or (low, high] with `low_open`;
    otherwise a ParameterError naming it (a NaN fails every comparison, so it is refused)."""
    import math

    inside = value > low or (not low_open and value == low)
    if not (inside and value <= high and math.isfinite(value)):
        span = f"{'(' if low_open else '['}{_number(low)}, {_number(high)}]"
        raise ParameterError(f"{name} must be in {span}, not {value}")


def _number(value: float) -> str:
    """An integer bound in full (a seed's 4294967295, not 4.29497e+09), others as %g."""
    return str(value) if isinstance(value, int) else f"{value:g}"


class NoResultError(ArasError):
    """The input was readable but holds nothing the step can measure."""


def first_line(exc: BaseException) -> str:
    """A library's error as one line: some (libE57's) append a multi-line debug report, and
    rasterio's "See previous exception for details" means its cause says what went wrong."""
    cause = exc
    while "previous exception" in str(cause) and (cause.__cause__ or cause.__context__):
        cause = cause.__cause__ or cause.__context__
    for error in (cause, exc):  # a cause with no message of its own: the outer one
        lines = [ln.strip() for ln in str(error).splitlines() if ln.strip()]
        if lines:
            return lines[0]
    return type(exc).__name__
