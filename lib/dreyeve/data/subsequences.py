"""Frames inside annotated sub-sequences: the one rule every count and mask of the project uses.

A frame counts once however many sub-sequences cover it; ranges are 0-based inclusive garmin
frames (as :meth:`dreyeve.data.Dataset.subsequences` returns them) clipped to the run's frames.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pandas as pd

from .layout import SUBSEQUENCE_TYPES


def subsequence_mask(subsequences: pd.DataFrame, n_frames: int,
                     types: Iterable[str] = SUBSEQUENCE_TYPES) -> np.ndarray:
    """(n_frames,) bool: frames of one run inside a sub-sequence of one of ``types``.

    Args:
        subsequences: rows ``start, end, type`` of ONE run (e.g. ``Run.subsequences()``).
        n_frames: garmin frames of the run; ranges beyond it are clipped.
    """
    mask = np.zeros(int(n_frames), dtype=bool)
    rows = subsequences[subsequences["type"].isin(list(types))]
    for start, end in zip(rows["start"].to_numpy(), rows["end"].to_numpy(), strict=True):
        mask[max(int(start), 0):min(int(end), n_frames - 1) + 1] = True
    return mask


def annotated_frame_counts(subsequences: pd.DataFrame, n_frames: dict[int, int]) -> pd.DataFrame:
    """Per run, the frames inside sub-sequences of each type and of any type.

    Args:
        subsequences: ``Dataset.subsequences()`` (rows of runs not in ``n_frames`` are ignored).
        n_frames: run -> number of garmin frames, for the runs to count.
    Returns:
        DataFrame indexed by run: one column per type (``k, i, u, e``), ``annotated`` (frames in
        any sub-sequence, counted once) and ``frames`` (all frames of the run).
    """
    rows = []
    for run, n in n_frames.items():
        own = subsequences[subsequences["run"] == run]
        row = {"run": run}
        for kind in SUBSEQUENCE_TYPES:
            row[kind] = int(subsequence_mask(own, n, (kind,)).sum())
        row["annotated"] = int(subsequence_mask(own, n).sum())
        row["frames"] = int(n)
        rows.append(row)
    columns = ["run", *SUBSEQUENCE_TYPES, "annotated", "frames"]
    return pd.DataFrame(rows, columns=columns).set_index("run")
