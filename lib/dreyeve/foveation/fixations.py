"""Fixations from an attention map as the experiment took them (thesis Sec. 3.4.3): its
``TOP_FIXATIONS`` (25) highest-valued pixels.

The original (``get_relative_fixations_from_attention_map.m``) sorted the map with MATLAB's
stable descending ``sort`` over its column-major index, so equal values come in order of
increasing column, then row. It turned the 1-based (row, col) subscripts into fractions of the
frame and back into 1-based canvas offsets, which puts each fovea one pixel right of and below
its maximum (0-based centre ``(col + 1, row + 1)``): the default ``offset="matlab"`` keeps that,
``offset="none"`` returns the maxima themselves.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .constants import (
    OFFSET_MATLAB,
    OFFSETS,
    TIE_ORDERS,
    TIES_COLUMN_MAJOR,
    TOP_FIXATIONS,
)
from .validate import check_choice


def top_fixations(saliency_map: ArrayLike, k: int = TOP_FIXATIONS, *,
                  offset: str = OFFSET_MATLAB,
                  tie_order: str = TIES_COLUMN_MAJOR) -> np.ndarray:
    """The ``k`` highest-valued pixels of a map as fovea centres, highest first.

    Args:
        saliency_map: (height, width) real-valued map, finite.
        k: how many pixels, 1 <= k <= height * width.
        offset: ``"matlab"``: each centre one pixel right of and below its maximum, as the
            experiment foveated (a maximum in the last column or row gives x = width or
            y = height, which :func:`~dreyeve.foveation.foveate` accepts); ``"none"``: the
            maxima.
        tie_order: equal values in increasing column-major index (``"column-major"``, MATLAB's
            stable sort) or row-major index (``"row-major"``).
    Returns:
        (k, 2) int64 0-based (x, y) pixel coordinates, in decreasing value.
    """
    m = np.asarray(saliency_map)
    if m.dtype == bool or not (np.issubdtype(m.dtype, np.integer)
                               or np.issubdtype(m.dtype, np.floating)):
        raise TypeError(f"saliency_map must be a real numeric array, got dtype {m.dtype}")
    if m.ndim != 2 or m.size == 0:
        raise ValueError(f"saliency_map must be a non-empty (height, width) array, got {m.shape}")
    if np.issubdtype(m.dtype, np.floating) and not np.isfinite(m).all():
        raise ValueError("saliency_map must be finite (no NaN or inf)")
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 1 <= k <= m.size:
        raise ValueError(f"k must be an int in [1, {m.size}], got {k!r}")
    check_choice(offset, OFFSETS, "offset")
    check_choice(tie_order, TIE_ORDERS, "tie_order")
    h, w = m.shape
    flat = (m.T if tie_order == TIES_COLUMN_MAJOR else m).ravel()
    # The k-th largest value splits the candidates: all larger ones plus the first equal ones
    # in index order, which is what a stable descending sort would put first.
    kth = np.partition(flat, flat.size - k)[flat.size - k]
    above = np.flatnonzero(flat > kth)
    equal = np.flatnonzero(flat == kth)[:k - above.size]
    cand = np.sort(np.concatenate([above, equal]))
    vals = flat[cand]
    order = cand[np.argsort(_descending_key(vals), kind="stable")]
    if tie_order == TIES_COLUMN_MAJOR:
        cols, rows = np.divmod(order, h)
    else:
        rows, cols = np.divmod(order, w)
    xy = np.stack([cols, rows], axis=1).astype(np.int64)
    return xy + 1 if offset == OFFSET_MATLAB else xy


def _descending_key(vals: np.ndarray) -> np.ndarray:
    """A key whose ascending order is ``vals``' descending order, exact for any real dtype."""
    if vals.dtype.kind == "f":
        return -vals
    if vals.dtype.kind == "u":
        return np.iinfo(vals.dtype).max - vals
    return ~vals
