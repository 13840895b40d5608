"""Attention drifts (thesis Sec. 3.1.2, "Labeling attention drifts").

For each run, the CC between every frame's fixation map and the run's mean map; frames with
CC < 0.3 form the candidate sub-sequences that the original annotators then labelled (`k`, `i`,
`u`, `e`). Here the candidates are compared with annotated sub-sequences frame by frame.

Detected runs of frames: consecutive frames below the threshold, gaps of at most ``merge_gap``
frames bridged, runs shorter than ``min_length`` frames dropped (a single-frame dip is noise).
"""

from __future__ import annotations

import numpy as np

from ..evaluation import metrics
from ..evaluation.protocol import DRIFT_CC_THRESHOLD


def cc_to_mean(maps: np.ndarray, mean_map: np.ndarray | None = None) -> np.ndarray:
    """(N,) CC of each map of a run (N, H, W) with the run's mean map (or the one given).

    Frames whose map is empty (no valid gaze) get NaN.
    """
    mean = maps.mean(axis=0) if mean_map is None else mean_map
    empty = ~maps.reshape(len(maps), -1).any(axis=1)
    out = np.full(len(maps), np.nan)
    if (~empty).any():
        out[~empty] = metrics.cc(maps[~empty], np.broadcast_to(mean, maps[~empty].shape))
    return out


def detect(cc: np.ndarray, *, threshold: float = DRIFT_CC_THRESHOLD, min_length: int = 3,
           merge_gap: int = 2) -> np.ndarray:
    """Boolean (N,) mask of frames inside detected drift sub-sequences (NaN CC is not a drift)."""
    below = np.nan_to_num(cc, nan=1.0) < threshold
    mask = below.copy()
    # bridge short gaps between drifts
    idx = np.flatnonzero(below)
    if idx.size > 1:
        for a, b in zip(idx[:-1], idx[1:], strict=True):
            if 1 < b - a <= merge_gap + 1:
                mask[a:b] = True
    # drop short runs
    for start, end in segments(mask):
        if end - start + 1 < min_length:
            mask[start:end + 1] = False
    return mask


def segments(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive (start, end) frame ranges where ``mask`` is True."""
    padded = np.concatenate([[False], np.asarray(mask, bool), [False]])
    change = np.flatnonzero(padded[1:] != padded[:-1])
    return [(int(a), int(b) - 1) for a, b in zip(change[::2], change[1::2], strict=True)]


#: Annotated types that are attention drifts (``u``, attentive but uninteresting, is not).
DRIFT_TYPES = ("k", "i", "e")


def agreement(detected: np.ndarray, annotated: np.ndarray) -> dict[str, float]:
    """Frame-level precision and recall of detected drifts against annotated ones, and the share
    of frames in each."""
    detected, annotated = np.asarray(detected, bool), np.asarray(annotated, bool)
    both = (detected & annotated).sum()
    return {
        "precision": float(both / detected.sum()) if detected.any() else float("nan"),
        "recall": float(both / annotated.sum()) if annotated.any() else float("nan"),
        "detected_share": float(detected.mean()) if detected.size else float("nan"),
        "annotated_share": float(annotated.mean()) if annotated.size else float("nan"),
    }
