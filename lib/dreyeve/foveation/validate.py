"""Argument checks of the foveation room: each raises TypeError or ValueError naming the
argument."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def check_choice(value: str, allowed: tuple[str, ...], name: str) -> str:
    """``value`` if it is one of ``allowed``, else a ValueError naming ``name``."""
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
    return value


def check_shape(shape: ArrayLike, name: str = "shape") -> tuple[int, int]:
    """``shape`` as a (height, width) tuple of positive ints, else a ValueError naming it."""
    try:
        h, w = (int(v) for v in shape)
        ok = all(float(v) == int(v) for v in shape)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be (height, width), got {shape!r}") from None
    if not ok or h < 1 or w < 1:
        raise ValueError(f"{name} must be (height, width) of positive ints, got {shape!r}")
    return h, w


def check_fixations(fixations: ArrayLike, shape: tuple[int, int],
                    name: str = "fixations") -> np.ndarray:
    """(N, 2) int64 0-based (x, y) fovea centres for a frame of ``shape`` = (height, width).

    Real-valued coordinates are rounded to the nearest pixel, halves away from zero (the
    original's int32 cast). Centres must satisfy ``0 <= x <= width`` and ``0 <= y <= height``
    (the frame plus the one-pixel margin of the original's canvas); others raise ValueError.
    """
    f = np.asarray(fixations)
    if f.dtype == bool or not (np.issubdtype(f.dtype, np.integer)
                               or np.issubdtype(f.dtype, np.floating)):
        raise TypeError(f"{name} must be a real numeric (N, 2) array, got dtype {f.dtype}")
    if f.ndim != 2 or f.shape[1] != 2:
        raise ValueError(f"{name} must have shape (N, 2) of (x, y), got {f.shape}")
    if np.issubdtype(f.dtype, np.floating):
        if not np.isfinite(f).all():
            raise ValueError(f"{name} must be finite")
        f = np.where(f >= 0, np.floor(f + 0.5), np.ceil(f - 0.5))
    h, w = shape
    bad = (f[:, 0] < 0) | (f[:, 0] > w) | (f[:, 1] < 0) | (f[:, 1] > h)
    if bad.any():
        raise ValueError(
            f"{name}: {int(bad.sum())} (x, y) centre(s) outside 0 <= x <= {w}, 0 <= y <= {h} "
            f"for a frame of (height, width) = {shape}, first {f[bad][0].tolist()}")
    return f.astype(np.int64)


def check_image(image: ArrayLike, name: str = "image") -> np.ndarray:
    """``image`` as a (height, width, 3) uint8 array, else TypeError/ValueError naming it."""
    if not isinstance(image, np.ndarray):
        raise TypeError(f"{name} must be a numpy array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise TypeError(f"{name} must be uint8 RGB, got dtype {image.dtype}")
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"{name} must have shape (height, width, 3), got {image.shape}")
    return image


def check_levels(levels: int, shape: tuple[int, int]) -> int:
    """``levels`` if it is an int >= 2 whose top level of a ``shape`` frame is at least 2x2."""
    if isinstance(levels, bool) or not isinstance(levels, int | np.integer) or levels < 2:
        raise ValueError(f"levels must be an int >= 2, got {levels!r}")
    top = (shape[0] >> (levels - 1), shape[1] >> (levels - 1))
    if min(top) < 2:
        raise ValueError(
            f"levels={levels} is too many for a frame of (height, width) = {shape}: the top "
            f"level would be {top}, the toolbox needs at least 2x2")
    return int(levels)
