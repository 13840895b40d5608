"""Array helpers of the sources: one-hot, per-pixel normalisation, resizing of probabilities and
labels, scores read as probabilities.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np
from scipy import special

from ... import data
from .interface import _N_CLASSES, _PROBABILITY_SUM_TOLERANCE, SCORE_MODES, RunLike

#: Row k: the one-hot probabilities of train id k.
_ONE_HOT_ROWS = np.eye(_N_CLASSES, dtype=np.float32)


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


def one_hot_resized(labels: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H, W) train ids -> (19, h, w) float32: :func:`resize_probabilities` of their
    :func:`one_hot`, to float32 rounding: when shrinking, each pixel's share of every class in
    its footprint, counted from the labels without making the (19, H, W) one-hot maps."""
    labels = np.asarray(labels)
    if labels.size and int(labels.max()) >= _N_CLASSES:
        raise ValueError(f"labels hold {int(labels.max())}, not a train id (0..18)")
    size = _check_size(size)
    if size[0] <= labels.shape[0] and size[1] <= labels.shape[1] and size != labels.shape:
        return _one_hot_shrunk(labels, size)
    return resize_probabilities(_ONE_HOT_ROWS[labels].transpose(2, 0, 1), size)


def area_weights(n_in: int, n_out: int) -> tuple[np.ndarray, np.ndarray]:
    """The area-averaging weights of shrinking ``n_in`` pixels to ``n_out`` (``n_out <= n_in``),
    as OpenCV's ``INTER_AREA`` computes them: output pixel k covers the input interval
    [k s, (k + 1) s), s = n_in / n_out, each input pixel weighted by its overlap over the
    cell's width (overlaps under 0.001 px dropped).

    Returns:
        (n_in, 2) int64 the output pixels each input pixel falls in (the second equal to the
        first where it falls in one) and (n_in, 2) float64 its weights there (0 for none).
    """
    if not 0 < n_out <= n_in:
        raise ValueError(f"area weights shrink: got {n_in} -> {n_out} pixels")
    scale = n_in / n_out
    targets = np.zeros((n_in, 2), np.int64)
    weights = np.zeros((n_in, 2), np.float64)
    used = np.zeros(n_in, np.int64)
    for out in range(n_out):
        start = out * scale
        end = start + scale
        width = min(scale, n_in - start)
        first = math.ceil(start)
        last = min(math.floor(end), n_in - 1)
        first = min(first, last)
        pieces = []
        if first - start > 1e-3:
            pieces.append((first - 1, (first - start) / width))
        pieces.extend((pixel, 1.0 / width) for pixel in range(first, last))
        if end - last > 1e-3:
            pieces.append((last, min(min(end - last, 1.0), width) / width))
        for pixel, weight in pieces:
            slot = used[pixel]
            targets[pixel, slot], weights[pixel, slot] = out, weight
            if slot == 0:
                targets[pixel, 1] = out
            used[pixel] += 1
    return targets, weights


def _one_hot_shrunk(labels: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(19, h, w) float32: the area-averaged one-hot maps of (H, W) ``labels`` at ``size`` (no
    larger than the labels), renormalised, counted from the labels: each pixel falls in at most
    two output rows and two output columns (:func:`area_weights`), and adds the products of its
    weights there to its class."""
    height, width = labels.shape
    out_height, out_width = size
    row_targets, row_weights = area_weights(height, out_height)
    column_targets, column_weights = area_weights(width, out_width)
    labels = labels.astype(np.int64)
    index_parts, weight_parts = [], []
    for row_slot in (0, 1):
        rows = np.flatnonzero(row_weights[:, row_slot])
        for column_slot in (0, 1):
            columns = np.flatnonzero(column_weights[:, column_slot])
            cell = (row_targets[rows, row_slot, None] * out_width
                    + column_targets[columns, column_slot])
            index_parts.append((cell * _N_CLASSES + labels[np.ix_(rows, columns)]).reshape(-1))
            weight_parts.append((row_weights[rows, row_slot, None]
                                 * column_weights[columns, column_slot]).reshape(-1))
    sums = np.bincount(np.concatenate(index_parts), weights=np.concatenate(weight_parts),
                       minlength=out_height * out_width * _N_CLASSES)
    shares = sums.astype(np.float32).reshape(out_height, out_width, _N_CLASSES)
    return normalise_probabilities(np.clip(shares, 0.0, None).transpose(2, 0, 1))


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
        if size[0] <= channels_last.shape[0] and size[1] <= channels_last.shape[1]:
            probabilities = _shrink_channels(channels_last, size).transpose(2, 0, 1)
        else:
            probabilities = data.resize(channels_last, size).transpose(2, 0, 1)
    return normalise_probabilities(np.clip(probabilities, 0.0, None))


def _shrink_channels(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H, W, C) float32, any C, area-averaged to ``size`` (height, width), neither larger than
    the image's: :func:`dreyeve.data.resize`'s area averaging, separated into a pass over the
    rows and one over the columns (the area weights of a pixel are the product of its row's and
    its column's), each a one-channel OpenCV resize; equal to the two-dimensional resize up to
    float32 rounding, without splitting the channels into fours."""
    height, width, channels = image.shape
    out_height, out_width = size
    rows = cv2.resize(image.reshape(height, width * channels), (width * channels, out_height),
                      interpolation=cv2.INTER_AREA)
    by_column = np.ascontiguousarray(rows.reshape(out_height, width, channels)
                                     .transpose(0, 2, 1)).reshape(out_height * channels, width)
    columns = cv2.resize(by_column, (out_width, out_height * channels),
                         interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(columns.reshape(out_height, channels, out_width)
                                .transpose(0, 2, 1))


def resize_labels(labels: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H, W) labels resized to ``size`` (height, width) by nearest neighbour."""
    if labels.shape == tuple(size):
        return labels
    return cv2.resize(labels, (int(size[1]), int(size[0])), interpolation=cv2.INTER_NEAREST)


def sample_labels(labels: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H, W) labels shrunk to ``size`` (height, width) by nearest neighbour taken at the
    centres of the output pixels (OpenCV's ``INTER_NEAREST_EXACT``; :func:`resize_labels`'
    ``INTER_NEAREST`` takes each output pixel's top-left source pixel)."""
    if labels.shape == tuple(size):
        return labels
    return cv2.resize(labels, (int(size[1]), int(size[0])),
                      interpolation=cv2.INTER_NEAREST_EXACT)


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
