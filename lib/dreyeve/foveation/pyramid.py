"""The toolbox's low-pass pyramid, its two odd-expand upsamplings and the blending tables, in
vectorised integer NumPy/OpenCV. Level 0 is the (height, width, C) frame; every level above it
is a list of C contiguous (h, w) uint8 planes, one per colour channel.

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
  transposed; D[2p+1, 2q+1] the rounded mean of the four pixels just computed around it. Where a
  neighbour lies on row or column 0 it is the source pixel the toolbox copied there first
  (``D[i, 0] = S[i // 2, 0]``, ``D[0, j] = S[0, j // 2]``). The toolbox wrote these in its scan
  order over MATLAB's column-major buffer, but each value depends only on values written before
  it in either order, so the result is the same for both orientations and has this closed form.

The four phases are interleaved with ``cv2.merge`` (columns) and a row stack, and the edges
replicated with ``cv2.copyMakeBorder``.

**Blending tables.** Level l's mask value for resolution p is 0 below the level's critical
frequency band, 255 above it, and the truncated ``255 (0.5 - t1) / (t0 - t1)`` inside, evaluated
with the C++ ``BlendingFunction``'s operations in double precision.
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np

from .constants import CRITERION, EXPAND_1_0_5, FULL, SIGMA_0
from .validate import check_image, check_levels


def pyramid_shapes(shape: tuple[int, int], levels: int) -> list[tuple[int, int]]:
    """(height, width) of each of ``levels`` pyramid levels: ``floor(n / 2)`` per step."""
    h, w = shape
    return [(h >> n, w >> n) for n in range(levels)]


def sigma(level: int) -> float:
    """Gaussian scale of ``level``'s pass band (cycles per pixel units of the toolbox)."""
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


def _column_pairs(x: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray]:
    """Even and odd columns of a (h, W) or (h, W, C) array as C planes each (h, W // 2), and the
    column that follows the last odd one (column W - 1 itself when W is even: the clamp)."""
    h, width = x.shape[:2]
    c = x.shape[2] if x.ndim == 3 else 1
    w = width // 2
    pairs = x[:, :2 * w].reshape(h, w, 2 * c)
    planes = [np.empty((h, w), x.dtype) for _ in range(2 * c)]
    cv2.mixChannels([pairs], planes, [v for k in range(2 * c) for v in (k, k)])
    last = x[:, min(2 * w, width - 1)].reshape(h, c)
    return planes[:c], planes[c:], last


def reduce(level: np.ndarray) -> list[np.ndarray]:
    """One pyramid step: a (H, W) plane or (H, W, C) frame to C (H // 2, W // 2) uint8 planes."""
    height = level.shape[0]
    h = height // 2
    rows = np.left_shift(level[1:2 * h:2], 1, dtype=np.uint16)
    rows += level[0:2 * h:2]
    rows[:h - 1] += level[2:2 * h - 1:2]
    rows[h - 1] += level[min(2 * h, height - 1)]
    evens, odds, last = _column_pairs(rows)
    out = []
    for k, (ev, od) in enumerate(zip(evens, odds, strict=True)):
        s = np.left_shift(od, 1)
        s += ev
        s[:, :-1] += ev[:, 1:]
        s[:, -1] += last[:, k]
        s += 8
        out.append(np.right_shift(s, 4).astype(np.uint8))
    return out


def build(image: np.ndarray, levels: int) -> list:
    """The ``levels``-level pyramid of a (H, W, C) uint8 frame: the frame, then lists of C
    planes."""
    pyr: list = [image]
    for _ in range(levels - 1):
        prev = pyr[-1]
        if isinstance(prev, np.ndarray):
            pyr.append(reduce(prev))
        else:
            pyr.append([reduce(p)[0] for p in prev])
    return pyr


def pyramid(image: np.ndarray, levels: int) -> list[np.ndarray]:
    """The toolbox's low-pass pyramid of a (height, width, 3) uint8 frame: ``levels`` uint8
    arrays of (height >> l, width >> l, 3), level 0 the frame itself."""
    image = check_image(image)
    check_levels(levels, image.shape[:2])
    pyr = build(image, int(levels))
    return [pyr[0]] + [cv2.merge(p) for p in pyr[1:]]


def _sum(*arrays: np.ndarray) -> np.ndarray:
    total = np.add(arrays[0], arrays[1], dtype=np.uint16)
    for a in arrays[2:]:
        total += a
    return total


def _shift_u8(total: np.ndarray, bits: int) -> np.ndarray:
    out = np.empty(total.shape, np.uint8)
    np.right_shift(total, bits, out=out, casting="unsafe")
    return out


def expand(src: np.ndarray, shape: tuple[int, int], variant: str) -> np.ndarray:
    """Upsample an (h, w) uint8 plane to ``shape`` = (2h or 2h + 1, 2w or 2w + 1) by the
    toolbox's odd expand of the 1.0.5 build or of the later source; needs h, w >= 2."""
    h, w = src.shape
    hd, wd = shape
    s00 = src[:-1, :-1]
    vpair = np.add(src[:-1], src[1:], dtype=np.uint16)  # S[p, q] + S[p+1, q]
    hpair = np.add(s00, src[:-1, 1:], dtype=np.uint16)  # S[p, q] + S[p, q+1]
    e = _sum(vpair[:, :-1], vpair[:, 1:])
    e += 2
    e >>= 2  # D[2p+2, 2q+2]
    if variant == EXPAND_1_0_5:
        hz = vpair[:, :-1] + e  # D[2p+2, 2q+1]: with D[2p+2, 2q] on its left
        hz[:, 1:] += e[:, :-1]
        hz[:, 0] += src[1:, 0]
        hz += 2
        hz >>= 2
        vt = hpair + e  # D[2p+1, 2q+2]: with D[2p, 2q+2] above it
        vt[1:] += e[:-1]
        vt[0] += src[0, 1:]
        vt += 2
        vt >>= 2
        od = hz + vt  # D[2p+1, 2q+1]: with D[2p+1, 2q] left and D[2p, 2q+1] above
        od[:, 1:] += vt[:, :-1]
        od[:, 0] += src[:-1, 0]
        od[1:] += hz[:-1]
        od[0] += src[0, :-1]
        od += 2
        od8, hz8, vt8 = _shift_u8(od, 2), _shift_u8(hz, 2), _shift_u8(vt, 2)
    else:
        od8 = np.ascontiguousarray(s00)
        hz8 = _shift_u8(vpair[:, :-1] + 1, 1)
        vt8 = _shift_u8(hpair + 1, 1)
    e8 = e.astype(np.uint8)
    odd_rows = cv2.merge([od8, vt8]).reshape(h - 1, 2 * w - 2)
    even_rows = cv2.merge([hz8, e8]).reshape(h - 1, 2 * w - 2)
    interior = np.stack([odd_rows, even_rows], axis=1).reshape(2 * h - 2, 2 * w - 2)
    return cv2.copyMakeBorder(interior, 1, hd - 2 * h + 1, 1, wd - 2 * w + 1,
                              cv2.BORDER_REPLICATE)
