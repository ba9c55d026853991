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


class NoResultError(ArasError):
    """The input was readable but holds nothing the step can measure."""


def first_line(exc: BaseException) -> str:
    """A library's error as one line: some (libE57's) append a multi-line debug report, and
    rasterio's "See previous exception for details" means its cause says what went wrong."""
    while "previous exception" in str(exc) and (exc.__cause__ or exc.__context__):
        exc = exc.__cause__ or exc.__context__
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    return lines[0] if lines else type(exc).__name__
