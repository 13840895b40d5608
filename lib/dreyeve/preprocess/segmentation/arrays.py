"""Array helpers of the sources: one-hot, per-pixel normalisation, resizing of probabilities and
labels, scores read as probabilities.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from scipy import special

from ... import data
from .interface import _N_CLASSES, _PROBABILITY_SUM_TOLERANCE, SCORE_MODES, RunLike


def run_number(run: RunLike) -> int:
    """The number of a :class:`dreyeve.data.Run`, or ``run`` itself when it is an int."""
    return run.number if isinstance(run, data.Run) else int(run)


def _frame_list(frames: Sequence[int]) -> list[int]:
    out = [int(f) for f in np.asarray(frames, dtype=np.int64).reshape(-1)]
    bad = [f for f in out if f < 0]
    if bad:
        raise ValueError(f"frames must be 0-based garmin indices, got {bad}")
    return out


def _check_size(size: tuple[int, int]) -> tuple[int, int]:
    height, width = int(size[0]), int(size[1])
    if height <= 0 or width <= 0:
        raise ValueError(f"size must be a positive (height, width), got {size}")
    return height, width


def one_hot(labels: np.ndarray) -> np.ndarray:
    """(H, W) train ids -> (19, H, W) float32 one-hot probabilities."""
    labels = np.asarray(labels)
    if labels.size and int(labels.max()) >= _N_CLASSES:
        raise ValueError(f"labels hold {int(labels.max())}, not a train id (0..18)")
    return (np.arange(_N_CLASSES)[:, None, None] == labels[None]).astype(np.float32)


def normalise_probabilities(probabilities: np.ndarray) -> np.ndarray:
    """Divide each pixel's values by their sum over the class axis (axis -3); float32."""
    probabilities = np.asarray(probabilities, dtype=np.float32)
    total = probabilities.sum(axis=-3, keepdims=True)
    if not (total > 0).all():
        raise ValueError("a pixel's class probabilities sum to 0")
    return probabilities / total


def resize_probabilities(probabilities: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(19, h, w) probabilities -> (19, H, W) float32 at ``size`` (height, width).

    Each class map is resized by :func:`dreyeve.data.resize` (bilinear when enlarging, area
    averaging when shrinking); each pixel is then renormalised to sum 1.
    """
    size = _check_size(size)
    probabilities = np.asarray(probabilities, dtype=np.float32)
    if probabilities.shape[1:] != size:
        channels_last = np.ascontiguousarray(probabilities.transpose(1, 2, 0))
        probabilities = data.resize(channels_last, size).transpose(2, 0, 1)
    return normalise_probabilities(np.clip(probabilities, 0.0, None))


def resize_labels(labels: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H, W) labels resized to ``size`` (height, width) by nearest neighbour."""
    if labels.shape == tuple(size):
        return labels
    return cv2.resize(labels, (int(size[1]), int(size[0])), interpolation=cv2.INTER_NEAREST)


def scores_to_probabilities(scores: np.ndarray, mode: str = "auto", where: str = "") -> np.ndarray:
    """(19, H, W) class scores -> (19, H, W) float32 probabilities.

    ``mode``: ``"auto"`` (probabilities when all values are in [0, 1] and each pixel sums to 1
    within 0.02, logits otherwise), ``"probabilities"`` (renormalised) or ``"logits"``
    (softmax over the classes). ``where`` names the scores' origin in errors.
    """
    if mode not in SCORE_MODES:
        raise ValueError(f"scores mode {mode!r} is not one of {', '.join(SCORE_MODES)}")
    scores = np.asarray(scores, dtype=np.float32)
    prefix = f"{where}: " if where else ""
    if not np.isfinite(scores).all():
        raise ValueError(f"{prefix}scores hold NaN or infinite values")
    if mode == "auto":
        sums = scores.sum(axis=0)
        looks_like_probabilities = (scores.min() >= 0.0 and scores.max() <= 1.0 and
                                    np.abs(sums - 1.0).max() <= _PROBABILITY_SUM_TOLERANCE)
        mode = "probabilities" if looks_like_probabilities else "logits"
    if mode == "logits":
        return special.softmax(scores, axis=0).astype(np.float32)
    if scores.min() < 0.0:
        raise ValueError(f"{prefix}scores read as probabilities hold negative values")
    try:
        return normalise_probabilities(scores)
    except ValueError:
        raise ValueError(f"{prefix}a pixel's probabilities sum to 0") from None
