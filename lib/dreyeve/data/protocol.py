"""The evaluation protocol's frame-selection rule (thesis Secs. 3.2.3, 3.3.3): which runs and
frames of the release are evaluated, and at which resolution.

A fact of the release's protocol rather than of the harness, so that the model inputs
(:mod:`dreyeve.preprocess.clips`, whose test split is these frames) need not import the
evaluation; :mod:`dreyeve.evaluation.protocol` re-exports it as ``Protocol`` (the same object).
"""

from __future__ import annotations

from dataclasses import dataclass

from .reader import Dataset


@dataclass(frozen=True)
class Protocol:
    """Which frames are evaluated, and at which resolution.

    Attributes:
        runs: runs to evaluate; None = every test run present.
        first_frame: first evaluated frame (15: the first full 16-frame clip ends there).
        step: every ``step``-th frame from ``first_frame``.
        resolution: (height, width) both maps are resized to; None = the ground truth's own.
    """

    runs: tuple[int, ...] | None = None
    first_frame: int = 15
    step: int = 5
    resolution: tuple[int, int] | None = None

    def frames(self, n_frames: int) -> range:
        """Evaluated frame numbers of a run of ``n_frames`` garmin frames (15, 20, ...)."""
        return range(self.first_frame, n_frames, self.step)

    def select_runs(self, dataset: Dataset) -> list[int]:
        """Run numbers evaluated on ``dataset``: the chosen ones present, or every test run."""
        if self.runs is not None:
            return [r for r in self.runs if r in dataset.runs]
        return [r for r in dataset.runs if dataset.run(r).design.split == "test"]


__all__ = ["Protocol"]
