"""Image helpers of the caches: the one square resize and the probabilities' 8-bit quantisation.
"""

from __future__ import annotations

import numpy as np

from ... import data


def resize_image(image: np.ndarray, side: int) -> np.ndarray:
    """(H, W[, C]) image, any number of channels, resized to (side, side) by
    :func:`dreyeve.data.resize` (area averaging when shrinking, bilinear otherwise)."""
    return data.resize(image, (side, side))


def quantise_probabilities(probabilities: np.ndarray) -> np.ndarray:
    """(..., C) probabilities summing to 1 over the last axis -> uint8 in steps of 1/255 whose
    values sum to exactly 255 per pixel (largest-remainder rounding: the units still missing
    after rounding down go to the largest remainders, ties to the lower class)."""
    scaled = np.maximum(np.asarray(probabilities), 0).astype(np.float64)
    total = scaled.sum(axis=-1, keepdims=True)
    scaled *= 255.0 / np.where(total > 0, total, 1.0)
    floor = np.floor(scaled)
    short = (255 - floor.sum(axis=-1)).astype(np.int64)  # 0 .. C-1 units still to give
    order = np.argsort(floor - scaled, axis=-1, kind="stable")  # largest remainder first
    # the first `short` classes of each pixel's order get one unit: scattered to their places
    channels = scaled.shape[-1]
    order = order.reshape(-1, channels)
    order += np.arange(0, order.size, channels)[:, None]
    raised = np.empty(order.size, np.bool_)
    raised[order.reshape(-1)] = (np.arange(channels) < short.reshape(-1, 1)).reshape(-1)
    return floor.astype(np.uint8) + raised.reshape(scaled.shape)
