"""A terminal progress bar (tqdm) fed by the library's progress callbacks."""

from __future__ import annotations

from tqdm import tqdm


class ProgressBar:
    """One bar per stage: points done of the analysis cloud, with time left."""

    def __init__(self, n_points: int) -> None:
        self.n_points = n_points
        self.stage: str | None = None
        self.bar: tqdm | None = None

    def __call__(self, stage: str, done: int, total: int) -> None:
        if stage != self.stage:
            self.close()
            self.stage = stage
            self.bar = tqdm(total=total, desc=stage, unit="pt" if stage == "features" else "seg",
                            leave=False, dynamic_ncols=True)
        if self.bar is not None:
            self.bar.n = done
            self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
