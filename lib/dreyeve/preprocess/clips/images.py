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
    values sum to exactly 255 per pixel (largest-remainder rounding)."""
    scaled = np.clip(np.asarray(probabilities, np.float64), 0.0, None)
    total = scaled.sum(axis=-1, keepdims=True)
    scaled = scaled * (255.0 / np.where(total > 0, total, 1.0))
    floor = np.floor(scaled)
    short = (255 - floor.sum(axis=-1)).astype(np.int64)  # 0 .. C-1 units still to give
    order = np.argsort(floor - scaled, axis=-1, kind="stable")  # largest remainder first
    rank = np.empty_like(order)
    np.put_along_axis(rank, order, np.arange(scaled.shape[-1]), axis=-1)
    return (floor + (rank < short[..., None])).astype(np.uint8)
