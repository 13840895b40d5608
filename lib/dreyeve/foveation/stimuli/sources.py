"""The maps of each source of a clip (ground truth, prediction, central baseline) and the
fixations they give each frame (:func:`clip_fixations`; empty maps hold the fixations of a
neighbouring frame, as the package docstring's **Foveation** says)."""

from __future__ import annotations

import numpy as np

from ... import data
from ..constants import (
    TOP_FIXATIONS,
)
from ..fixations import top_fixations
from .settings import GROUND_TRUTH

# --------------------------------------------------------------------------------------------
# maps of each source


def release_map(run: data.Run, frame: int) -> np.ndarray:
    """The ground truth of a frame: the release's fixation map (uint8 (H, W))."""
    return run.saliency_frame(frame)


def ground_truth_predictor():
    """The release's fixation maps as a :class:`~dreyeve.evaluation.protocol.Predictor`."""
    from ...evaluation.protocol import FunctionPredictor

    return FunctionPredictor(GROUND_TRUTH, release_map, version="video_saliency.avi")


def predictor_id(predictor) -> dict[str, str]:
    """A predictor's name and version (what identifies its maps in a cache key)."""
    return {"name": str(predictor.name), "version": str(predictor.version)}


def empty_map(m: np.ndarray) -> bool:
    """Whether a map has no positive value (or any non-finite one): it gives no fixations."""
    return not (np.isfinite(m).all() and m.max() > 0)


def map_or_none(predictor, run: data.Run, frame: int, size: tuple[int, int]
                 ) -> np.ndarray | None:
    """The predictor's map of a frame resized to ``size``; None where it has none (raises
    LookupError, as a model that predicts only the protocol's samples does)."""
    try:
        m = predictor.predict(run, frame)
    except LookupError:
        return None
    return data.resize(np.asarray(m, dtype=np.float32), size)


def clip_fixations(run: data.Run, start: int, frames: int, predictor, *,
                   size: tuple[int, int], k: int = TOP_FIXATIONS,
                   map_step: int = 1) -> tuple[list[np.ndarray], int]:
    """The fixations of each frame of a clip from ``predictor``'s maps (module docstring).

    Args:
        run: the clip's run; ``start``, ``frames``: its first frame and length.
        predictor: anything with ``predict(run, frame) -> (h, w) map``.
        size: (height, width) the maps are resized to (the frames' size).
        k: fixations per map; ``map_step``: a map every ``map_step`` frames.
    Returns:
        ``frames`` (k, 2) int64 (x, y) arrays, and how many frames held another frame's
        fixations because their own map was empty.
    """
    sampled: dict[int, np.ndarray | None] = {}
    for i in range(0, frames, map_step):
        m = map_or_none(predictor, run, start + i, size)
        sampled[i] = None if m is None or empty_map(m) else top_fixations(m, k)
    valid = [i for i, fix in sampled.items() if fix is not None]
    if not valid:
        raise ValueError(f"{run}: {predictor.name} gives no map with a positive value in frames "
                         f"{start}..{start + frames - 1}")
    out: list[np.ndarray] = []
    held = 0
    current = sampled[valid[0]]
    for i in range(frames):
        own = sampled[i - i % map_step]
        if own is None:
            held += 1
        else:
            current = own
        out.append(current)
    return out, held
