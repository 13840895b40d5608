"""The toolbox's low-pass pyramid, its two odd-expand upsamplings and the blending tables, in
vectorised integer NumPy/OpenCV. Level 0 is the (height, width, C) frame; every level above it
is a (C, h, w) uint8 stack of planes, one per colour channel, all processed alike.

**Reduce.** Level l+1 pixel (i, j) is ``(sum_ab k_a k_b P[2i+a, 2j+b] + 8) >> 4`` with
k = (1, 2, 1), indices clamped at the right and bottom edges; a level of n pixels has
``n // 2``. The exact sum is separable: rows first on the needed rows, then columns on the
even/odd columns that ``cv2.mixChannels`` separates.

**Expand.** Both variants place source pixel j at destination 2j + 1 and fill the interior
``1 .. 2n - 2`` of each axis; the toolbox then copies the edge rows and columns from their inner
neighbours, i.e. replicates the interior outwards. Inside, with S the source and (p, q) over
``0 .. n-2``:

* the later source: D[2p+1, 2q+1] = S[p, q]; the pixels between are rounded means of their two
  or four source neighbours.
* the 1.0.5 build (the lines the later source keeps commented out): D[2p+2, 2q+2] is the rounded
  mean of the four source pixels around it; D[2p+2, 2q+1] the rounded mean of its two vertical
  source neighbours and its two horizontal even/even neighbours; D[2p+1, 2q+2] likewise
  transposed; D[2p+1, 2q+1] the rounded mean of four pixels already written: its left, upper and
  lower neighbours and its lower-right diagonal D[2p+2, 2q+2]. The C++ line reads "the pixel
  above, left, right and below-right" in its own buffer, whose fast axis is the MATLAB image's
  rows (the MEX hands over the column-major data as a width = rows image): seen in the image,
  "left" and "right" of the C++ are "above" and "below", and "above" is "left". The result
  therefore depends on the orientation (a transposed frame does not give the transposed
  result). Where a neighbour lies on row or column 0 it is the source pixel the toolbox copied
  there first (``D[i, 0] = S[i // 2, 0]``, ``D[0, j] = S[0, j // 2]``); each value depends only
  on values written before it, so this closed form equals the scan loops. Checked bit for bit
  against the compiled 1.0.5 MEX file of the original experiment (``docs/decisions.md``,
  2026-12-23). ``"symmetric"``: the right neighbour D[2p+1, 2q+2] in place of the diagonal, this
  project's earlier reading, orientation-free and no build's output.

``cv2.merge`` writes the phases as alternate columns straight into the destination's rows.

**Blending tables.** Level l's mask value for resolution p is 0 below the level's critical
frequency band, 255 above it, and the truncated ``255 (0.5 - t1) / (t0 - t1)`` inside, evaluated
with the C++ ``BlendingFunction``'s operations in double precision.
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np

from .constants import CRITERION, EXPAND_1_0_5, EXPAND_SOURCE, FULL, SIGMA_0
from .validate import check_image, check_levels


def pyramid_shapes(shape: tuple[int, int], levels: int) -> list[tuple[int, int]]:
    """(height, width) of each of ``levels`` pyramid levels: ``floor(n / 2)`` per step."""
    h, w = shape
    return [(h >> n, w >> n) for n in range(levels)]


def sigma(level: int) -> float:
    """Gaussian scale of ``level``'s pass band, in the toolbox's frequency units."""
    return SIGMA_0 / (1 << level)


def critical_frequency(level: int) -> float:
    """Critical frequency of ``level`` at the toolbox's criterion 0.5."""
    return sigma(level) * math.sqrt(2.0) * math.sqrt(-math.log(CRITERION))


def _blend_value(level: int, p: int) -> int:
    w = p * critical_frequency(0) / FULL
    if w < critical_frequency(level + 1):
        return 0
    if w >= critical_frequency(level):
        return FULL
    s0 = sigma(level) * math.sqrt(2.0)
    s1 = sigma(level + 1) * math.sqrt(2.0)
    t0 = math.exp(-(w / s0) * (w / s0))
    t1 = math.exp(-(w / s1) * (w / s1))
    r = (CRITERION - t1) / (t0 - t1)
    return FULL if r > 1.0 else int(r * FULL)


@lru_cache(maxsize=32)
def _table(level: int) -> np.ndarray:
    t = np.array([_blend_value(level, p) for p in range(FULL + 1)], np.uint8)
    t.setflags(write=False)
    return t


def blending_table(level: int) -> np.ndarray:
    """(256,) uint8 mask value of pyramid ``level`` (0 = full resolution) for each resolution
    value 0..255 (read-only, cached)."""
    if isinstance(level, bool) or not isinstance(level, int | np.integer) or level < 0:
        raise ValueError(f"level must be a non-negative int, got {level!r}")
    return _table(int(level))


def support_threshold(level: int) -> int:
    """Smallest resolution value whose ``level`` mask is non-zero (256 if none)."""
    nz = np.flatnonzero(blending_table(level))
    return int(nz[0]) if nz.size else FULL + 1


def _horizontal(evens: np.ndarray, odds: np.ndarray, last: np.ndarray) -> np.ndarray:
    """Finish a reduce: (C, h, w) even and odd column sums of the rows and the (C, h) column
    after the last odd one to (C, h, w) uint8."""
    s = np.left_shift(odds, 1)
    s += evens
    s[:, :, :-1] += evens[:, :, 1:]
    s[:, :, -1] += last
    s += 8
    return _shift_u8(s, 4)


def _rows(level: np.ndarray, axis: int) -> np.ndarray:
    """Row sums ``P[2i] + 2 P[2i+1] + P[2i+2]`` (clamped) along ``axis`` (0 or 1), uint16."""
    n = level.shape[axis]
    h = n // 2

    def rows(start, stop):
        return level[start:stop:2] if axis == 0 else level[:, start:stop:2]

    out = np.left_shift(rows(1, 2 * h), 1, dtype=np.uint16)
    out += rows(0, 2 * h)
    if axis == 0:
        out[:h - 1] += rows(2, 2 * h - 1)
        out[h - 1] += level[min(2 * h, n - 1)]
    else:
        out[:, :h - 1] += rows(2, 2 * h - 1)
        out[:, h - 1] += level[:, min(2 * h, n - 1)]
    return out


def reduce_frame(frame: np.ndarray) -> np.ndarray:
    """One pyramid step of an (H, W, C) uint8 frame: (C, H // 2, W // 2) uint8 planes."""
    rows = _rows(frame, 0)  # (h, W, C)
    h, width, c = rows.shape
    w = width // 2
    evens, odds = np.empty((c, h, w), np.uint16), np.empty((c, h, w), np.uint16)
    cv2.mixChannels([rows[:, :2 * w].reshape(h, w, 2 * c)], [*evens, *odds],
                    [v for k in range(2 * c) for v in (k, k)])
    last = rows[:, min(2 * w, width - 1)].T
    return _horizontal(evens, odds, last)


def reduce_planes(planes: np.ndarray) -> np.ndarray:
    """One pyramid step of (C, H, W) uint8 planes: (C, H // 2, W // 2) uint8."""
    rows = _rows(planes, 1)  # (C, h, W)
    c, h, width = rows.shape
    w = width // 2
    pairs = rows.reshape(c * h, width)[:, :2 * w].reshape(c * h, w, 2)
    evens, odds = (np.empty((c * h, w), np.uint16) for _ in range(2))
    cv2.mixChannels([pairs], [evens, odds], [0, 0, 1, 1])
    last = rows[:, :, min(2 * w, width - 1)]
    return _horizontal(evens.reshape(c, h, w), odds.reshape(c, h, w), last)


def build(frame: np.ndarray, levels: int) -> list[np.ndarray]:
    """The ``levels``-level pyramid of an (H, W, C) uint8 frame: the frame itself, then
    (C, H >> l, W >> l) uint8 planes for l >= 1."""
    pyr = [frame]
    if levels > 1:
        pyr.append(reduce_frame(frame))
    while len(pyr) < levels:
        pyr.append(reduce_planes(pyr[-1]))
    return pyr


def pyramid(image: np.ndarray, levels: int) -> list[np.ndarray]:
    """The toolbox's low-pass pyramid of a (height, width, 3) uint8 frame: ``levels`` uint8
    arrays of (height >> l, width >> l, 3), level 0 the frame itself."""
    image = check_image(image)
    check_levels(levels, image.shape[:2])
    pyr = build(image, int(levels))
    return [pyr[0]] + [cv2.merge(list(p)) for p in pyr[1:]]


def _sum(*arrays: np.ndarray) -> np.ndarray:
    total = np.add(arrays[0], arrays[1], dtype=np.uint16)
    for a in arrays[2:]:
        total += a
    return total


def _shift_u8(total: np.ndarray, bits: int) -> np.ndarray:
    out = np.empty(total.shape, np.uint8)
    np.right_shift(total, bits, out=out, casting="unsafe")
    return out


def _interleave_into(rows: np.ndarray, a: np.ndarray, b: np.ndarray) -> None:
    """Write (C, n, m) uint8 ``a`` and ``b`` as alternate columns (a first) into the (C, n, 2m)
    uint8 view ``rows``."""
    for k in range(a.shape[0]):
        view = rows[k].reshape(a.shape[1], a.shape[2], 2)
        merged = cv2.merge([a[k], b[k]], dst=view)
        if not np.shares_memory(merged, view):  # OpenCV allocated instead of writing in place
            view[...] = merged


def expand(src: np.ndarray, shape: tuple[int, int], variant: str) -> np.ndarray:
    """Upsample (C, h, w) uint8 planes to (C, *shape) with ``shape`` = (2h or 2h + 1,
    2w or 2w + 1) by the toolbox's odd expand of the 1.0.5 build or of the later source (or
    this project's earlier "symmetric" reading of the 1.0.5 one); needs h, w >= 2."""
    c, h, w = src.shape
    hd, wd = shape
    s00 = src[:, :-1, :-1]
    vpair = np.add(src[:, :-1], src[:, 1:], dtype=np.uint16)  # S[p, q] + S[p+1, q]
    t = _sum(vpair[:, :, :-1], vpair[:, :, 1:])
    t += 2
    e8 = _shift_u8(t, 2)  # D[2p+2, 2q+2]
    if variant != EXPAND_SOURCE:
        t = vpair[:, :, :-1] + e8  # D[2p+2, 2q+1]: with D[2p+2, 2q] on its left
        t[:, :, 1:] += e8[:, :, :-1]
        t[:, :, 0] += src[:, 1:, 0]
        t += 2
        hz8 = _shift_u8(t, 2)
        t = _sum(s00, src[:, :-1, 1:], e8)  # D[2p+1, 2q+2]: with D[2p, 2q+2] above it
        t[:, 1:] += e8[:, :-1]
        t[:, 0] += src[:, 0, 1:]
        t += 2
        vt8 = _shift_u8(t, 2)
        # D[2p+1, 2q+1]: below (hz8) and below-right (e8; "symmetric": right, vt8), with
        # D[2p+1, 2q] left and D[2p, 2q+1] above
        t = _sum(hz8, e8 if variant == EXPAND_1_0_5 else vt8)
        t[:, :, 1:] += vt8[:, :, :-1]
        t[:, :, 0] += src[:, :-1, 0]
        t[:, 1:] += hz8[:, :-1]
        t[:, 0] += src[:, 0, :-1]
        t += 2
        od8 = _shift_u8(t, 2)
    else:
        od8 = s00
        t = vpair[:, :, :-1] + 1
        hz8 = _shift_u8(t, 1)
        t = _sum(s00, src[:, :-1, 1:])
        t += 1
        vt8 = _shift_u8(t, 1)
    dst = np.empty((c, hd, wd), np.uint8)
    r, q = 2 * h - 1, 2 * w - 1  # the interior is rows 1 .. r - 1, columns 1 .. q - 1
    _interleave_into(dst[:, 1:r:2, 1:q], od8, vt8)
    _interleave_into(dst[:, 2:r:2, 1:q], hz8, e8)
    dst[:, 1:r, 0] = dst[:, 1:r, 1]
    dst[:, 1:r, q:] = dst[:, 1:r, q - 1:q]
    dst[:, 0] = dst[:, 1]
    dst[:, r:] = dst[:, r - 1:r]
    return dst
