"""Foveation of an RGB frame: the SVIS codec (encode: pyramid and masks; decode: expand and
blend from the top level down) as the DR(eye)VE experiment ran it, each colour channel with the
same resolution map.

Decoding starts from the top pyramid level; at each level l below it the level above is
expanded and blended with pyramid level l as ``(m * P_l + (255 - m) * U) // 255`` in integers,
``m`` the level's blending-table value of the resolution map at the full-resolution pixel
``(2^l i, 2^l j)``. Only pixels with ``m > 0`` change, so the blend is done on the gathered
pixels of each level's support.

**Blending region.** The toolbox blends only inside runs of non-zero mask blocks: each level's
mask is cropped to the bounding box of its non-zero pixels, cut into (32 << l)-pixel blocks from
the box's top-left corner, and each run of non-zero blocks is blended over its rectangle with the
corners rounded down to multiples of 2^l. As the blocks' sides are multiples of 2^l this is the
union of the non-zero blocks moved to the rounded corner, ending at the rounded end of the box; a
few pixels near block edges are therefore not blended (``blending="blocks"``, the default, what
the participants saw). ``blending="dense"`` blends every pixel, a simplification.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike

from .constants import (
    BLENDING_BLOCKS,
    BLENDINGS,
    EXPAND_1_0_5,
    EXPAND_VARIANTS,
    FULL,
    HALFRES_DEG,
    LEVELS_1_0_5,
    MAPARC_DEG,
    REGION_BLOCK_PX,
    ROUNDING_MATLAB,
)
from .pyramid import blending_table, build, expand, support_threshold
from .resmap import resolution_map
from .validate import check_choice, check_image, check_levels


def _floor_to(v: int, level: int) -> int:
    return (v >> level) << level


class _Support:
    """Where one pyramid level blends: the full-resolution bounding box of the level's non-zero
    mask and, per (32 << l)-pixel block of it, whether the block holds a non-zero pixel."""

    def __init__(self, resmap: np.ndarray, row_max: np.ndarray, col_max: np.ndarray,
                 level: int):
        self.level = level
        self.threshold = support_threshold(level)
        rows = np.flatnonzero(row_max >= self.threshold)
        cols = np.flatnonzero(col_max >= self.threshold)
        self.empty = rows.size == 0
        if self.empty:
            return
        self.r0, self.r1 = int(rows[0]), int(rows[-1]) + 1
        self.c0, self.c1 = int(cols[0]), int(cols[-1]) + 1
        self.resmap = resmap

    def pixels(self, shape: tuple[int, int], blending: str) -> tuple[np.ndarray, np.ndarray]:
        """Flat indices into the level's (h, w) pixels that blend, and their uint16 masks."""
        n, s = self.level, 1 << self.level
        i0, j0 = -(-self.r0 // s), -(-self.c0 // s)
        i1, j1 = min(shape[0], -(-self.r1 // s)), min(shape[1], -(-self.c1 // s))
        box = self.resmap[i0 * s:i1 * s:s, j0 * s:j1 * s:s]
        ii, jj = np.divmod(np.flatnonzero(box >= self.threshold), box.shape[1])
        ii += i0
        jj += j0
        if blending == BLENDING_BLOCKS:
            keep = self._in_blocks(ii << n, jj << n)
            ii, jj = ii[keep], jj[keep]
        m = blending_table(n)[self.resmap[ii << n, jj << n]].astype(np.uint16)
        return ii * shape[1] + jj, m

    def _in_blocks(self, y: np.ndarray, x: np.ndarray) -> np.ndarray:
        n = self.level
        side = REGION_BLOCK_PX << n
        box = self.resmap[self.r0:self.r1, self.c0:self.c1]
        blocks = _block_max(box, side) >= self.threshold
        fr0, fc0 = _floor_to(self.r0, n), _floor_to(self.c0, n)
        keep = (y >= fr0) & (y < _floor_to(self.r1, n)) & (x >= fc0) & (x < _floor_to(self.c1, n))
        bi = np.minimum((y - fr0) // side, blocks.shape[0] - 1)
        bj = np.minimum((x - fc0) // side, blocks.shape[1] - 1)
        return keep & blocks[bi, bj]


def _block_max(a: np.ndarray, side: int) -> np.ndarray:
    """Max of each ``side`` x ``side`` block of a 2-D array, blocks from its top-left corner
    (the last row and column of blocks may be partial)."""
    out = []
    for arr in (a, None):
        arr = a if arr is not None else out.pop().T
        n = arr.shape[0]
        full = n // side
        parts = [arr[:full * side].reshape(full, side, -1).max(axis=1)] if full else []
        if n > full * side:
            parts.append(arr[full * side:].max(axis=0, keepdims=True))
        out.append(np.concatenate(parts, axis=0))
    return out.pop().T


def block_support(resolution_map: np.ndarray, level: int) -> np.ndarray:
    """Which pixels of pyramid ``level`` the toolbox's block-restricted blending reaches.

    Args:
        resolution_map: (height, width) uint8.
        level: pyramid level l >= 0 (0 = full resolution).
    Returns:
        (height >> l, width >> l) bool: True where the level's mask is non-zero at
        (2^l i, 2^l j) and the pixel lies in a blended block rectangle.
    """
    r = np.asarray(resolution_map)
    shape = (r.shape[0] >> level, r.shape[1] >> level)
    sup = _Support(r, r.max(axis=1), r.max(axis=0), level)
    out = np.zeros(shape, bool)
    if not sup.empty:
        out.ravel()[sup.pixels(shape, BLENDING_BLOCKS)[0]] = True
    return out


def decode(image: np.ndarray, resmap: np.ndarray, *, levels: int, expand_variant: str,
           blending: str) -> np.ndarray:
    """Foveate a (height, width, C) uint8 frame with a (height, width) uint8 resolution map;
    returns the (height, width, C) uint8 result."""
    pyr = build(image, levels)
    row_max, col_max = resmap.max(axis=1), resmap.max(axis=0)
    out = pyr[-1]
    for n in range(levels - 2, -1, -1):
        shape = (image.shape[0] >> n, image.shape[1] >> n)
        out = [expand(p, shape, expand_variant) for p in out]
        sup = _Support(resmap, row_max, col_max, n)
        if sup.empty:
            continue
        idx, m = sup.pixels(shape, blending)
        if not idx.size:
            continue
        src = image.reshape(-1, image.shape[2])[idx].T if n == 0 else \
            [p.ravel()[idx] for p in pyr[n]]
        for k, plane in enumerate(out):
            flat = plane.ravel()
            p = src[k] * m + flat[idx] * (FULL - m)
            flat[idx] = (p + 1 + (p >> 8)) >> 8  # exact floor(p / 255) for p <= 255 * 255
    return cv2.merge(out)


def foveate_map(image: np.ndarray, resolution_map: np.ndarray, *, levels: int = LEVELS_1_0_5,
                expand: str = EXPAND_1_0_5, blending: str = BLENDING_BLOCKS) -> np.ndarray:
    """Foveate an RGB frame with a given resolution map (the original's
    ``filter_given_resmap_rgb``).

    Args:
        image: (height, width, 3) uint8 RGB.
        resolution_map: (height, width) uint8, 255 = full resolution.
        levels, expand, blending: as :func:`foveate`.
    Returns:
        (height, width, 3) uint8.
    """
    image = check_image(image)
    r = np.asarray(resolution_map)
    if r.dtype != np.uint8:
        raise TypeError(f"resolution_map must be uint8, got {r.dtype}")
    if r.shape != image.shape[:2]:
        raise ValueError(f"resolution_map must have the image's (height, width) "
                         f"{image.shape[:2]}, got {r.shape}")
    check_levels(levels, image.shape[:2])
    check_choice(expand, EXPAND_VARIANTS, "expand")
    check_choice(blending, BLENDINGS, "blending")
    return decode(image, r, levels=int(levels), expand_variant=expand, blending=blending)


def foveate(image: np.ndarray, fixations: ArrayLike, *, levels: int = LEVELS_1_0_5,
            expand: str = EXPAND_1_0_5, halfres: float = HALFRES_DEG,
            maparc: float = MAPARC_DEG, rounding: str = ROUNDING_MATLAB,
            blending: str = BLENDING_BLOCKS) -> np.ndarray:
    """Foveate an RGB frame at a set of fixations, as the DR(eye)VE perceptual experiment did.

    The defaults reproduce the compiled SVIS 1.0.5 build the experiment ran: 5 levels, its odd
    expand, halfres 2.3 deg over a 230.8 deg map, MATLAB rounding, block-restricted blending.

    Args:
        image: (height, width, 3) uint8 RGB; the top pyramid level must be at least 2x2.
        fixations: (N, 2) 0-based (x, y) fovea centres in pixels, ``0 <= x <= width``,
            ``0 <= y <= height`` (others raise ValueError; real values are rounded).
        levels: pyramid levels, level 0 the frame: 5 (the 1.0.5 build) or 8 (the later source).
        expand: upsampling, ``"1.0.5"`` (the experiment's build) or ``"source"`` (the later
            public source).
        halfres: eccentricity (degrees) where resolution halves.
        maparc: degrees spanned by the frame's columns.
        rounding: ``"matlab"`` or ``"truncate"``, the resolution map's conversion to uint8.
        blending: ``"blocks"`` (the toolbox's block-restricted blending) or ``"dense"`` (every
            pixel).
    Returns:
        (height, width, 3) uint8 foveated frame.
    """
    image = check_image(image)
    r = resolution_map(image.shape[:2], fixations, halfres=halfres, maparc=maparc,
                       rounding=rounding)
    return foveate_map(image, r, levels=levels, expand=expand, blending=blending)
