"""Foveation of an RGB frame: the SVIS codec (encode: pyramid and masks; decode: expand and
blend from the top level down) as the DR(eye)VE experiment ran it, each colour channel with the
same resolution map.

Decoding starts from the top pyramid level; at each level l below it the level above is
expanded and blended with pyramid level l as ``(m * P_l + (255 - m) * U) // 255`` in integers,
``m`` the level's blending-table value of the resolution map at the full-resolution pixel
``(2^l i, 2^l j)``. Only pixels with ``m > 0`` change, so each level is blended inside the
bounding box of its non-zero mask only: the whole box at once where the mask covers much of it,
pixel by pixel (gathered by flat index) where it is sparse.

**Blending region.** The toolbox blends only inside runs of non-zero mask blocks: each level's
mask is cropped to the bounding box of its non-zero pixels, cut into (32 << l)-pixel blocks from
the box's top-left corner, and each run of non-zero blocks is blended over its rectangle with the
corners rounded down to multiples of 2^l. As the blocks' sides are multiples of 2^l this is the
union of the non-zero blocks moved to the rounded corner, ending at the rounded end of the box; a
few pixels near block edges are therefore not blended (``blending="blocks"``, the default, what
the participants saw; the region code is the later public source's, the 1.0.5 build's being
unpublished). ``blending="dense"`` blends every pixel, a simplification that differs only at
those few pixels.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike

from .constants import (
    BLENDING_BLOCKS,
    BLENDINGS,
    EXPAND_1_0_5,
    EXPAND_SYMMETRIC,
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

#: Share of a level's box above which the box is blended whole rather than pixel by pixel.
_DENSE_BLEND_SHARE = 0.25


def _floor_to(v: int, level: int) -> int:
    return (v >> level) << level


def _ceil_div(v: int, d: int) -> int:
    return -(-v // d)


class _LevelBlend:
    """Where and how strongly pyramid level l blends into the expanded level above.

    The level's mask is non-zero where the resolution map reaches the level's threshold; its
    full-resolution bounding box gives the box of level pixels ``rows`` x ``cols`` to look at.
    In block-restricted mode a pixel blends only inside the toolbox's block rectangles (module
    docstring). The result is either the whole box with its uint16 masks (``dense``) or the flat
    indices of the blending pixels with theirs.
    """

    def __init__(self, resmap: np.ndarray, row_max: np.ndarray, col_max: np.ndarray,
                 level: int, shape: tuple[int, int], blending: str):
        self.level, self.shape = level, shape
        self.threshold = support_threshold(level)
        rows = np.flatnonzero(row_max >= self.threshold)
        cols = np.flatnonzero(col_max >= self.threshold)
        self.empty = rows.size == 0
        if self.empty:
            return
        self.r0, self.r1 = int(rows[0]), int(rows[-1]) + 1  # full-resolution bounding box
        self.c0, self.c1 = int(cols[0]), int(cols[-1]) + 1
        s = 1 << level
        self.rows = slice(_ceil_div(self.r0, s), min(shape[0], _ceil_div(self.r1, s)))
        self.cols = slice(_ceil_div(self.c0, s), min(shape[1], _ceil_div(self.c1, s)))
        values = np.ascontiguousarray(resmap[self.rows.start * s:self.rows.stop * s:s,
                                             self.cols.start * s:self.cols.stop * s:s])
        on = values >= self.threshold
        blocks = self._blocks(resmap) if blending == BLENDING_BLOCKS else None
        table = blending_table(level)
        self.dense = np.count_nonzero(on) >= _DENSE_BLEND_SHARE * on.size
        if self.dense:
            self.mask = table[values].astype(np.uint16)
            if blocks is not None:
                self.mask[~self._grid(blocks)] = 0
            return
        idx = np.flatnonzero(on)
        ii, jj = np.divmod(idx, values.shape[1])
        ii += self.rows.start
        jj += self.cols.start
        values = values.ravel()[idx]
        if blocks is not None:
            keep = self._in_blocks(blocks, ii << level, jj << level)
            ii, jj, values = ii[keep], jj[keep], values[keep]
        self.index = ii * shape[1] + jj
        self.mask = table[values].astype(np.uint16)

    def _blocks(self, resmap: np.ndarray) -> np.ndarray:
        """Whether each (32 << l)-pixel block of the bounding box holds a non-zero mask pixel."""
        side = REGION_BLOCK_PX << self.level
        box = resmap[self.r0:self.r1, self.c0:self.c1]
        for axis in (0, 1):
            n = box.shape[axis]
            full = n // side
            lead = np.moveaxis(box, axis, 0)
            parts = [lead[:full * side].reshape(full, side, -1).max(axis=1)] if full else []
            if n > full * side:
                parts.append(lead[full * side:].max(axis=0, keepdims=True))
            box = np.moveaxis(np.concatenate(parts, axis=0), 0, axis)
        return box >= self.threshold

    def _block_index(self, v: np.ndarray, lo: int, hi: int, count: int
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Block row (or column) of full-resolution coordinates ``v`` in the rectangles moved
        to the rounded corner, and whether ``v`` lies inside the rounded box at all."""
        n = self.level
        start = _floor_to(lo, n)
        inside = (v >= start) & (v < _floor_to(hi, n))
        return np.minimum((v - start) // (REGION_BLOCK_PX << n), count - 1), inside

    def _in_blocks(self, blocks: np.ndarray, y: np.ndarray, x: np.ndarray) -> np.ndarray:
        bi, in_r = self._block_index(y, self.r0, self.r1, blocks.shape[0])
        bj, in_c = self._block_index(x, self.c0, self.c1, blocks.shape[1])
        return in_r & in_c & blocks[np.maximum(bi, 0), np.maximum(bj, 0)]

    def _grid(self, blocks: np.ndarray) -> np.ndarray:
        """The block test over the whole box: (rows, cols) bool."""
        n = self.level
        y = np.arange(self.rows.start, self.rows.stop) << n
        x = np.arange(self.cols.start, self.cols.stop) << n
        bi, in_r = self._block_index(y, self.r0, self.r1, blocks.shape[0])
        bj, in_c = self._block_index(x, self.c0, self.c1, blocks.shape[1])
        # bi and bj are non-decreasing: repeat each block row and column over its pixels
        grid = np.repeat(blocks, np.bincount(np.maximum(bi, 0), minlength=blocks.shape[0]),
                         axis=0)
        grid = np.repeat(grid, np.bincount(np.maximum(bj, 0), minlength=blocks.shape[1]),
                         axis=1)
        grid &= in_r[:, None]
        grid &= in_c
        return grid

    def support(self) -> np.ndarray:
        """(h, w) bool: the level's pixels that blend."""
        out = np.zeros(self.shape, bool)
        if self.empty:
            return out
        if self.dense:
            out[self.rows, self.cols] = self.mask > 0
        else:
            out.ravel()[self.index[self.mask > 0]] = True
        return out

    def apply(self, src: np.ndarray, out: np.ndarray) -> None:
        """Blend the level's (C, h, w) pyramid planes ``src`` (for level 0 the (h, w, C) frame)
        into the (C, h, w) expanded planes ``out``, in place."""
        if self.empty:
            return
        c = out.shape[0]
        if self.dense:
            s = src[self.rows, self.cols].transpose(2, 0, 1) if self.level == 0 else \
                src[:, self.rows, self.cols]
            u = out[:, self.rows, self.cols]
            p = s * self.mask
            p += u * (FULL - self.mask)
            u[...] = _div255(p)
            return
        s = np.take(src.reshape(-1, c), self.index, axis=0).T if self.level == 0 else \
            np.take(src.reshape(c, -1), self.index, axis=1)
        flat = out.reshape(c, -1)
        p = s * self.mask
        p += np.take(flat, self.index, axis=1) * (FULL - self.mask)
        p = _div255(p)
        for k in range(c):
            flat[k][self.index] = p[k]


def _div255(p: np.ndarray) -> np.ndarray:
    """floor(p / 255) for uint16 p <= 255 * 255, in place."""
    q = p >> 8
    p += q
    p += 1
    p >>= 8
    return p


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
    return _LevelBlend(r, r.max(axis=1), r.max(axis=0), level, shape,
                       BLENDING_BLOCKS).support()


def decode(image: np.ndarray, resmap: np.ndarray, *, levels: int, expand_variant: str,
           blending: str) -> np.ndarray:
    """Foveate a (height, width, C) uint8 frame with a (height, width) uint8 resolution map;
    returns the (height, width, C) uint8 result."""
    pyr = build(image, levels)
    row_max, col_max = resmap.max(axis=1), resmap.max(axis=0)
    out = pyr[-1]
    for n in range(levels - 2, -1, -1):
        shape = (image.shape[0] >> n, image.shape[1] >> n)
        out = expand(out, shape, expand_variant)
        _LevelBlend(resmap, row_max, col_max, n, shape, blending).apply(pyr[n], out)
    return cv2.merge(list(out))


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
    return decode(np.ascontiguousarray(image), r, levels=int(levels), expand_variant=expand,
                  blending=blending)


def foveate(image: np.ndarray, fixations: ArrayLike, *, levels: int = LEVELS_1_0_5,
            expand: str = EXPAND_1_0_5, halfres: float = HALFRES_DEG,
            maparc: float = MAPARC_DEG, rounding: str = ROUNDING_MATLAB,
            blending: str = BLENDING_BLOCKS) -> np.ndarray:
    """Foveate an RGB frame at a set of fixations, as the DR(eye)VE perceptual experiment did.

    The defaults reproduce the compiled SVIS 1.0.5 build the experiment ran: 5 levels, its odd
    expand on MATLAB's column-major buffers, halfres 2.3 deg over a 230.8 deg map, MATLAB
    rounding (``svisresmap.m``, used by both builds), block-restricted blending; with the
    resolution map of :func:`~dreyeve.foveation.resolution_map` the output equals the compiled
    MEX file's bit for bit (tests/test_foveation.py).

    Args:
        image: (height, width, 3) uint8 RGB; the top pyramid level must be at least 2x2.
        fixations: (N, 2) 0-based (x, y) fovea centres in pixels, ``0 <= x <= width``,
            ``0 <= y <= height`` (others raise ValueError; real values are rounded).
        levels: pyramid levels, level 0 the frame: 5 (the 1.0.5 build) or 8 (the later source).
        expand: upsampling, ``"1.0.5"`` (the experiment's build, bit for bit) or ``"source"``
            (the later public source); ``"symmetric"``: this project's earlier reading of the
            1.0.5 build, no build's output (kept for comparison).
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


#: Grey levels beyond which :func:`variant_change` counts a pixel as moved visibly.
VISIBLE_CHANGE = 3
#: Columns at the left border :func:`variant_change` also reports on.
BORDER_COLUMNS = 8


def variant_change(image: np.ndarray, fixations: ArrayLike, *, expand: str = EXPAND_1_0_5,
                   against: str = EXPAND_SYMMETRIC, **options) -> dict[str, float]:
    """How far foveation with ``expand`` moves a frame's pixels from foveation with ``against``
    (same fixations and other ``options`` of :func:`foveate`).

    Returns:
        ``changed``: share of the pixel values (all channels) that differ; ``over_3``: share
        differing by more than :data:`VISIBLE_CHANGE` grey levels; ``left_over_3``: that share
        in the first :data:`BORDER_COLUMNS` columns; ``max`` and ``mean_abs``: the largest and
        mean absolute difference (grey levels).
    """
    a = foveate(image, fixations, expand=expand, **options).astype(np.int16)
    b = foveate(image, fixations, expand=against, **options).astype(np.int16)
    d = np.abs(a - b)
    return {"changed": float(np.mean(d > 0)), "over_3": float(np.mean(d > VISIBLE_CHANGE)),
            "left_over_3": float(np.mean(d[:, :BORDER_COLUMNS] > VISIBLE_CHANGE)),
            "max": float(d.max()), "mean_abs": float(d.mean())}
