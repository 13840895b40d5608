"""Static baselines of the DR(eye)VE evaluation (thesis Sec. 3.2.3, Tabs. 3.6 and 3.8).

* :func:`centre_gaussian`: "a centered Gaussian, stretched to the aspect ratio of the image"
  (baseline BG). The thesis gives no parameters; ours is an axis-aligned Gaussian centred on the
  image centre ``((W - 1) / 2, (H - 1) / 2)`` with standard deviations proportional to the image
  sides, ``sigma_x = sigma_frac * W`` and ``sigma_y = sigma_frac * H`` (so it has the image's
  aspect ratio and the same shape at every resolution). ``sigma_frac = 0.25`` by default: at
  1920x1080 that is 480 x 270 px, a broad prior (the MIT benchmark's centre baseline is of this
  kind); it is a parameter so the evaluation can report the value it used.
* :func:`mean_map`: the mean of the training runs' fixation maps (baseline BM, and the bias map
  ``B`` of the information gain), accumulated in float64 one map at a time so that all 37
  training runs never need to be in memory.

Both return float32 ``(H, W)`` maps normalised to sum 1 (``normalise="sum"``, a distribution,
as the maps are treated in the evaluation) or to maximum 1 (``normalise="max"``). All metrics
of :mod:`dreyeve.metrics` renormalise their inputs, so the choice does not change any score.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["centre_gaussian", "mean_map"]

Normalise = Literal["sum", "max"]


def _normalise(m: np.ndarray, normalise: Normalise) -> np.ndarray:
    if normalise == "sum":
        total = m.sum(dtype=np.float64)
    elif normalise == "max":
        total = m.max()
    else:
        raise ValueError(f"normalise must be 'sum' or 'max', got {normalise!r}")
    if not total > 0:
        raise ValueError("cannot normalise a map whose sum or maximum is not positive")
    return (m / total).astype(np.float32)


def centre_gaussian(
    height: int,
    width: int,
    *,
    sigma_frac: float = 0.25,
    normalise: Normalise = "sum",
) -> np.ndarray:
    """Centred Gaussian stretched to the image's aspect ratio.

    ``G(x, y) = exp(-(x - cx)^2 / (2 sx^2) - (y - cy)^2 / (2 sy^2))`` with ``cx = (W - 1) / 2``,
    ``cy = (H - 1) / 2`` (pixel centres), ``sx = sigma_frac * W``, ``sy = sigma_frac * H``.

    Args:
        height: H, pixels.
        width: W, pixels.
        sigma_frac: standard deviation as a fraction of the corresponding image side.
        normalise: ``"sum"`` (sum 1) or ``"max"`` (maximum 1).
    Returns:
        float32 array of shape ``(H, W)``.
    """
    if height < 1 or width < 1 or not sigma_frac > 0:
        raise ValueError("height and width must be >= 1 and sigma_frac > 0")
    y = (np.arange(height) - (height - 1) / 2) / (sigma_frac * height)
    x = (np.arange(width) - (width - 1) / 2) / (sigma_frac * width)
    g = np.exp(-0.5 * y[:, None] ** 2) * np.exp(-0.5 * x[None, :] ** 2)  # separable, float64
    return _normalise(g, normalise)


def mean_map(
    maps: Iterable[ArrayLike],
    *,
    normalise: Normalise = "sum",
    per_map: Literal["sum", "none"] = "none",
) -> np.ndarray:
    """Mean of a stream of fixation maps (the training-set mean map).

    Args:
        maps: iterable of ``(H, W)`` maps (e.g. a generator reading the 37 training runs frame
            by frame), or of ``(n, H, W)`` stacks, or a single ``(N, H, W)`` array; any real
            dtype (8-bit ground truth included). Consumed once.
        normalise: normalisation of the result, ``"sum"`` or ``"max"``.
        per_map: ``"none"`` averages the maps as given (the 8-bit stored maps all have maximum
            255, so this is the mean of max-normalised maps); ``"sum"`` first turns each map into
            a distribution, so every frame carries the same weight.
    Returns:
        float32 array of shape ``(H, W)``.
    Raises:
        ValueError: if ``maps`` is empty or shapes differ.
    """
    if per_map not in ("sum", "none"):
        raise ValueError(f"per_map must be 'sum' or 'none', got {per_map!r}")
    if isinstance(maps, np.ndarray) and maps.ndim == 3:
        maps = [maps]
    total: np.ndarray | None = None
    count = 0
    for m in maps:
        a = np.asarray(m)
        stack = a[None] if a.ndim == 2 else a
        if stack.ndim != 3:
            raise ValueError(f"maps must be (H, W) or (n, H, W), got {a.shape}")
        if total is None:
            total = np.zeros(stack.shape[1:], dtype=np.float64)
        elif stack.shape[1:] != total.shape:
            raise ValueError(f"map of shape {stack.shape[1:]} in a stream of {total.shape}")
        for frame in stack:
            f = frame.astype(np.float64)
            if per_map == "sum":
                s = f.sum()
                if s > 0:
                    f /= s
            total += f
            count += 1
    if total is None or count == 0:
        raise ValueError("mean_map needs at least one map")
    return _normalise(total / count, normalise)
