"""The foveation's speed (frames per second of each build) on frames of a run."""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
import pandas as pd

from ... import data
from ..constants import (
    EXPAND_1_0_5,
    EXPAND_SOURCE,
    FOVEATED_FRAME_SHAPE,
    LEVELS_1_0_5,
    LEVELS_SOURCE,
    TOP_FIXATIONS,
)
from ..fixations import top_fixations
from .sources import empty_map

# --------------------------------------------------------------------------------------------
# speed

#: The two builds of the toolbox, as foveation options.
BUILDS = {"1.0.5 (5 levels)": {"levels": LEVELS_1_0_5, "expand": EXPAND_1_0_5},
          "source (8 levels)": {"levels": LEVELS_SOURCE, "expand": EXPAND_SOURCE}}


def foveation_speed(frames: Sequence[np.ndarray], fixations: Sequence[np.ndarray], *,
                    repeats: int = 3, builds: dict[str, dict] | None = None) -> pd.DataFrame:
    """Frames per second of :func:`~dreyeve.foveation.foveate` (resolution map included) on
    the given frames and fixation sets, best of ``repeats`` passes, for each build.

    Returns:
        One row per build: ``build, frames, height, width, fixations, seconds_per_frame, fps``.
    """
    from ..codec import foveate

    if len(frames) != len(fixations) or not frames:
        raise ValueError("frames and fixations must be non-empty and of the same length")
    rows = []
    for name, options in (builds or BUILDS).items():
        best = float("inf")
        for _ in range(max(1, repeats)):
            t0 = time.perf_counter()
            for frame, fix in zip(frames, fixations, strict=True):
                foveate(frame, fix, **options)
            best = min(best, time.perf_counter() - t0)
        per_frame = best / len(frames)
        rows.append({"build": name, "frames": len(frames), "height": frames[0].shape[0],
                     "width": frames[0].shape[1], "fixations": int(np.mean(
                         [len(f) for f in fixations])), "seconds_per_frame": per_frame,
                     "fps": 1.0 / per_frame})
    return pd.DataFrame(rows)


def speed_frames(dataset: data.Dataset, run: int, n: int, *,
                 size: tuple[int, int] = FOVEATED_FRAME_SHAPE, k: int = TOP_FIXATIONS
                 ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """``n`` roof frames of ``run`` spread over it, resized to ``size``, with the top-``k``
    fixations of their ground truth: the input of :func:`foveation_speed`."""
    r = dataset.run(run)
    frames, fixations = [], []
    for f in np.linspace(0, r.n_frames - 1, n).astype(int):
        frames.append(r.garmin_frame(int(f), size))
        m = r.saliency_frame(int(f), size).astype(np.float32)
        fixations.append(top_fixations(m, k) if not empty_map(m) else
                         np.array([[size[1] // 2, size[0] // 2]]))
    return frames, fixations
