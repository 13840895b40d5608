"""Resolution maps (``svisresmap`` and the experiment's multi-fovea paste) and the kept
resolution of thesis Sec. 3.4.3.

A resolution map is a (height, width) uint8 image: 255 where the frame keeps full resolution,
``255 * h / (h + e)`` at ``e`` pixels from a fovea, with ``h`` the half-resolution eccentricity
in pixels (``halfres / (maparc / width)``; 9.57 px for the experiment's 960 columns).

**One copy per fixation.** The experiment built one frame-sized base map centred on pixel
``(height/2 - 1, width/2 - 1)`` (0-based; MATLAB's ``meshgrid(1-cols/2:cols/2, ...)``), pasted
one copy per fixation into a zero canvas twice the frame's size so that the copy's centre falls
on the fixation, took the pixel-wise max and cropped the frame back. A copy therefore spans
``height/2 - 1`` rows above its fixation and ``height/2`` below (columns alike), and pixels
outside every copy are 0. The canvas holds centres from 0 to ``width`` (x) and ``height`` (y)
inclusive, one pixel past the frame, which is where ``top_fixations``' MATLAB offset puts the
fovea of a maximum in the last column or row; fixations beyond that are rejected (the original
discarded such a copy with a warning). Odd frame sizes, which the original could not process,
use a copy symmetric about its fixation.
"""

from __future__ import annotations

from collections.abc import Iterable
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import ArrayLike

from .constants import (
    FULL,
    HALFRES_DEG,
    KEPT_MEAN,
    KEPT_ROUNDED,
    KEPT_STATISTICS,
    MAPARC_DEG,
    ROUNDING_MATLAB,
    ROUNDINGS,
)
from .validate import check_choice, check_fixations, check_shape


def half_resolution_px(width: int, *, halfres: float = HALFRES_DEG,
                       maparc: float = MAPARC_DEG) -> float:
    """Half-resolution eccentricity ``h`` in pixels: ``halfres / (maparc / width)``
    (degrees, degrees over ``width`` columns), evaluated as ``svisresmap.m`` does."""
    if not (np.isfinite(halfres) and halfres > 0):
        raise ValueError(f"halfres must be a positive number of degrees, got {halfres!r}")
    if not (np.isfinite(maparc) and maparc > 0):
        raise ValueError(f"maparc must be a positive number of degrees, got {maparc!r}")
    pixarc = maparc / width
    return halfres / pixarc


def to_uint8(values: np.ndarray, rounding: str) -> np.ndarray:
    """Non-negative reals in [0, 255] to uint8: MATLAB's rounding (halves up) or truncation."""
    if rounding == ROUNDING_MATLAB:
        low = np.floor(values)
        values = np.where(values - low >= 0.5, low + 1, low)
    return np.floor(values).astype(np.uint8)


def _copy_extent(n: int) -> tuple[int, int]:
    """Offsets (before, after) that a base-map copy spans around its centre along an axis of
    ``n`` pixels: (n/2 - 1, n/2) for even n, ((n-1)/2, (n-1)/2) for odd n."""
    return n - n // 2 - 1, n // 2


@lru_cache(maxsize=16)
def _base_map(shape: tuple[int, int], halfres: float, maparc: float,
              rounding: str) -> np.ndarray:
    h_px = half_resolution_px(shape[1], halfres=halfres, maparc=maparc)
    (ba, aa), (bb, ab) = _copy_extent(shape[0]), _copy_extent(shape[1])
    y = np.arange(-ba, aa + 1, dtype=np.float64)
    x = np.arange(-bb, ab + 1, dtype=np.float64)
    ecc = np.sqrt(x[None, :] ** 2 + y[:, None] ** 2)
    base = to_uint8((h_px / (h_px + ecc)) * FULL, rounding)
    base.setflags(write=False)
    return base


def base_map(shape: tuple[int, int], *, halfres: float = HALFRES_DEG,
             maparc: float = MAPARC_DEG, rounding: str = ROUNDING_MATLAB) -> np.ndarray:
    """The frame-sized (height, width) uint8 single-fovea map, centred on pixel
    ``(height - height//2 - 1, width - width//2 - 1)`` (read-only, cached)."""
    shape = check_shape(shape)
    check_choice(rounding, ROUNDINGS, "rounding")
    return _base_map(shape, float(halfres), float(maparc), rounding)


def paste_max(out: np.ndarray, base: np.ndarray, fixations: np.ndarray) -> np.ndarray:
    """Pixel-wise max of ``out`` (height, width) uint8 and one copy of ``base`` (same shape) per
    (x, y) centre of ``fixations`` (checked int64 (N, 2)), in place; returns ``out``."""
    h, w = out.shape
    (ba, _), (bb, _) = _copy_extent(h), _copy_extent(w)
    for x, y in np.unique(fixations, axis=0).tolist():
        r0, r1 = max(0, y - ba), min(h, y - ba + h)
        c0, c1 = max(0, x - bb), min(w, x - bb + w)
        if r0 >= r1 or c0 >= c1:
            continue
        view = out[r0:r1, c0:c1]
        top = cv2.max(view, base[r0 - y + ba:r1 - y + ba, c0 - x + bb:c1 - x + bb], dst=view)
        if not np.shares_memory(top, view):  # OpenCV allocated instead of writing in place
            view[...] = top
    return out


def resolution_map(shape: tuple[int, int], fixations: ArrayLike, *,
                   halfres: float = HALFRES_DEG, maparc: float = MAPARC_DEG,
                   rounding: str = ROUNDING_MATLAB) -> np.ndarray:
    """The experiment's multi-fovea resolution map, (height, width) uint8.

    Args:
        shape: (height, width) of the frame in pixels.
        fixations: (N, 2) 0-based (x, y) fovea centres in pixels (see :func:`~dreyeve.foveation.validate.check_fixations`);
            N = 0 gives an all-zero map.
        halfres: eccentricity (degrees) where resolution halves; 2.3 in the experiment.
        maparc: degrees spanned by the frame's columns; 230.8 in the experiment.
        rounding: ``"matlab"`` (``svisresmap.m``, the experiment) or ``"truncate"`` (the C++
            ``CreateResmap``) for the base map's conversion to uint8.
    Returns:
        The pixel-wise max over one base-map copy per fixation, 0 outside every copy.
    """
    shape = check_shape(shape)
    fix = check_fixations(fixations, shape)
    base = base_map(shape, halfres=halfres, maparc=maparc, rounding=rounding)
    return paste_max(np.zeros(shape, np.uint8), base, fix)


def _check_resmap(resolution_map: ArrayLike, name: str = "resolution_map") -> np.ndarray:
    r = np.asarray(resolution_map)
    if r.dtype != np.uint8:
        raise TypeError(f"{name} must be uint8, got {r.dtype}")
    if r.ndim != 2 or r.size == 0:
        raise ValueError(f"{name} must be a non-empty (height, width) array, got {r.shape}")
    return r


def kept_resolution(resolution_map: ArrayLike, *, statistic: str = KEPT_MEAN) -> float:
    """How much of a frame's resolution foveation keeps, in [0, 1].

    Args:
        resolution_map: (height, width) uint8 map of the frame.
        statistic: ``"mean"``: the mean of R / 255 over the pixels (thesis Sec. 3.4.3);
            ``"rounded"``: the mean of the original code's per-pixel uint8(R / 255), i.e. the
            share of pixels with R >= 128 (the original summed these per frame instead of
            averaging them).
    """
    r = _check_resmap(resolution_map)
    check_choice(statistic, KEPT_STATISTICS, "statistic")
    if statistic == KEPT_ROUNDED:
        return float(np.count_nonzero(r >= (FULL + 1) // 2)) / r.size
    return float(r.mean(dtype=np.float64)) / FULL


def clip_kept_resolution(per_frame: Iterable[float]) -> float:
    """A clip's kept resolution: the mean of its frames' :func:`kept_resolution` values.

    (The original summed its 1001 frames and divided by 1000.)
    """
    v = np.asarray(list(per_frame), dtype=np.float64)
    if v.ndim != 1 or v.size == 0:
        raise ValueError("per_frame must be a non-empty sequence of per-frame values")
    if not np.isfinite(v).all() or (v < 0).any() or (v > 1).any():
        raise ValueError("per_frame values must be finite and in [0, 1]")
    return float(v.mean())
