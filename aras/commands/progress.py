"""A terminal progress bar (tqdm) fed by the library's progress callbacks."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager

from tqdm import tqdm

CLOUD_UNITS = {"features": "pt", "planes": "seg"}  # aras.pipeline's stages
PHOTO_UNITS = {"reading photos": "img", "features": "img", "matched pairs": "pair",
               "registered images": "img", "depth maps": "pair",
               "fused depth maps": "map"}  # aras.photogrammetry's stages


class ProgressBar:
    """One bar per stage, with its unit, done of total and time left (the total is taken
    from every call, so a stage may revise it)."""

    def __init__(self, units: Mapping[str, str] = CLOUD_UNITS) -> None:
        self.units = units
        self.stage: str | None = None
        self.bar: tqdm | None = None

    def __call__(self, stage: str, done: int, total: int) -> None:
        if stage != self.stage:
            self.close()
            self.stage = stage
            self.bar = tqdm(total=total, desc=stage, unit=self.units.get(stage, "it"),
                            leave=False, dynamic_ncols=True)
        if self.bar is not None:
            self.bar.total = total
            self.bar.update(done - self.bar.n)  # through update, so tqdm's rate is right

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


@contextmanager
def progress_bar(quiet: bool, units: Mapping[str, str] = CLOUD_UNITS) -> Iterator[ProgressBar | None]:
    """The bar for one command (None when quiet), closed however the command ends."""
    bar = None if quiet else ProgressBar(units)
    try:
        yield bar
    finally:
        if bar is not None:
            bar.close()


def quiet_colmap() -> None:
    """COLMAP's per-image INFO lines would bury the bars (`aras ingest --colmap-log` keeps
    them)."""
    import pycolmap

    pycolmap.logging.minloglevel = 2
