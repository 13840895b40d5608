"""A straightforward reference of the SVIS foveation the DR(eye)VE experiment ran, written from
the steps of ``shared/reference/svis-foveation.md`` independently of the fast path in
``dreyeve.foveation`` (only the toolbox's constants are shared).

It follows the toolbox literally where the fast path takes short cuts: the resolution map is
built on a zero canvas twice the frame's size per fixation; each colour channel is processed in
the toolbox's own memory layout (the MEX file hands MATLAB's column-major buffer to the C++
code, so the C++ "x" runs down the image's rows: here every plane is transposed before and after);
the expand runs the C++ scan loops pixel by pixel on Python lists; the blending regions are found
by the toolbox's block search and blended rectangle by rectangle. Slow (seconds per 540x960 frame)
and meant for tests and the benchmark only.

The 1.0.5 expand is the later source's commented-out lines taken literally; run on the
transposed planes this reference gave the compiled 1.0.5 MEX file's output bit for bit (540x960
frames, scattered and clustered fixations; docs/decisions.md, 2026-12-23).
"""

from __future__ import annotations

import math

import numpy as np

from dreyeve.foveation.constants import (
    BLENDING_BLOCKS,
    CRITERION,
    EXPAND_1_0_5,
    EXPAND_SYMMETRIC,
    REGION_BLOCK_PX,
    ROUNDING_MATLAB,
    SIGMA_0,
)

# --- resolution map ---------------------------------------------------------------------------


def base_map_ref(shape, halfres, maparc, rounding):
    """svisresmap(rows, cols, 'halfres', halfres, 'maparc', maparc) for a frame-sized map."""
    rows, cols = shape
    pixarc = maparc / cols
    h = halfres / pixarc
    # MATLAB: meshgrid(1-cols/2:cols/2, 1-rows/2:rows/2); odd sizes: symmetric offsets
    x = np.arange(cols) - (cols - cols // 2 - 1)
    y = np.arange(rows) - (rows - rows // 2 - 1)
    xx, yy = np.meshgrid(x, y)
    ecc = np.sqrt(xx.astype(float) ** 2 + yy.astype(float) ** 2)
    m = (h / (h + ecc)) * 255
    if rounding == ROUNDING_MATLAB:
        return np.floor(m + 0.5).astype(np.uint8)
    return m.astype(np.uint8)


def resolution_map_ref(shape, fixations, halfres, maparc, rounding):
    """One base-map copy per fixation pasted into a zero canvas of (2 rows, 2 cols) so that its
    centre lands on the fixation, pixel-wise max, cropped back to the frame."""
    rows, cols = shape
    base = base_map_ref(shape, halfres, maparc, rounding)
    crop_r, crop_c = rows - rows // 2 - 1, cols - cols // 2 - 1  # the base map's centre
    best = np.zeros((2 * rows, 2 * cols))
    for x, y in np.asarray(fixations, dtype=np.int64).reshape(-1, 2):
        canvas = np.zeros((2 * rows, 2 * cols))
        canvas[y:y + rows, x:x + cols] = base
        best = np.maximum(best, canvas)
    return best[crop_r:crop_r + rows, crop_c:crop_c + cols].astype(np.uint8)


# --- blending table ---------------------------------------------------------------------------


def blending_table_ref(level):
    def sig(k):
        return SIGMA_0 / 2 ** k

    def cf(k):
        return sig(k) * math.sqrt(2) * math.sqrt(-math.log(CRITERION))

    table = []
    for p in range(256):
        w = (p / 255) * cf(0)
        if w < cf(level + 1):
            table.append(0)
        elif w >= cf(level):
            table.append(255)
        else:
            t0 = math.exp(-(w / (sig(level) * math.sqrt(2))) ** 2)
            t1 = math.exp(-(w / (sig(level + 1) * math.sqrt(2))) ** 2)
            table.append(min(255, int(255 * (CRITERION - t1) / (t0 - t1))))
    return np.array(table, np.uint8)


# --- pyramid ----------------------------------------------------------------------------------


def reduce_ref(a):
    """(1,2,1)x(1,2,1)/16 over pixels 2j..2j+2, clamped at the far edges, (+8) >> 4."""
    n0, n1 = a.shape[0] // 2, a.shape[1] // 2
    k = (1, 2, 1)
    total = np.zeros((n0, n1), np.int64)
    for da in range(3):
        rows = np.minimum(2 * np.arange(n0) + da, a.shape[0] - 1)
        for db in range(3):
            cols = np.minimum(2 * np.arange(n1) + db, a.shape[1] - 1)
            total += k[da] * k[db] * a[np.ix_(rows, cols)].astype(np.int64)
    return ((total + 8) >> 4).astype(np.uint8)


def expand_ref(src, dest_h, dest_w, variant):
    """The C++ ExpandOdd on a row-major buffer (y rows, x columns), pixel by pixel: the later
    source's lines, or (``"1.0.5"``) the older lines it keeps commented out, literally (the
    odd/odd pixel from the pixels above, left, right and below-right), or this project's earlier
    ``"symmetric"`` reading (below in place of below-right). :func:`foveate_ref` calls it on
    the transposed planes, as the MEX file's column-major buffers make the C++ see them."""
    s = src.tolist()
    sh, sw = len(s), len(s[0])
    d = [[0] * dest_w for _ in range(dest_h)]

    def get(img, x, y):
        return img[min(y, len(img) - 1)][min(x, len(img[0]) - 1)]

    for y in range(dest_h):  # copy the edge pixels from the source
        d[y][0] = get(s, 0, y // 2)
        d[y][dest_w - 1] = get(s, (dest_w - 1) // 2, y // 2)
    for x in range(dest_w):
        d[0][x] = get(s, x // 2, 0)
        d[dest_h - 1][x] = get(s, x // 2, (dest_h - 1) // 2)
    for y in range(1, dest_h - 2, 2):
        s1, s2 = s[y // 2], s[y // 2 + 1]
        d0, d1, d2 = d[y - 1], d[y], d[y + 1]
        for x in range(1, dest_w - 2, 2):
            a, b = s1[x // 2], s1[(x + 1) // 2]
            c, e = s2[x // 2], s2[(x + 1) // 2]
            if variant == EXPAND_SYMMETRIC:  # the right neighbour, not the diagonal
                d2[x + 1] = (a + b + c + e + 2) // 4
                d1[x + 1] = (a + b + d0[x + 1] + d2[x + 1] + 2) // 4
                d2[x] = (a + c + d2[x - 1] + d2[x + 1] + 2) // 4
                d1[x] = (d0[x] + d1[x - 1] + d1[x + 1] + d2[x] + 2) // 4
            elif variant == EXPAND_1_0_5:
                d2[x + 1] = (a + b + c + e + 2) // 4
                d1[x + 1] = (a + b + d0[x + 1] + d2[x + 1] + 2) // 4
                d2[x] = (a + c + d2[x - 1] + d2[x + 1] + 2) // 4
                d1[x] = (d0[x] + d1[x - 1] + d1[x + 1] + d2[x + 1] + 2) // 4
            else:
                d1[x] = a
                d2[x + 1] = (a + b + c + e + 2) // 4
                d1[x + 1] = (a + b + 1) // 2
                d2[x] = (a + c + 1) // 2
    for y in range(dest_h):  # fix the edges
        d[y][0] = d[y][1]
        if dest_w & 1:
            d[y][dest_w - 2] = d[y][dest_w - 3]
        d[y][dest_w - 1] = d[y][dest_w - 2]
    for x in range(dest_w):
        if dest_h > 1:
            d[0][x] = d[1][x]
        if dest_h & 1:
            d[dest_h - 2][x] = d[dest_h - 3][x]
        d[dest_h - 1][x] = d[dest_h - 2][x]
    assert sh >= 2 and sw >= 2
    return np.array(d, np.uint8)


# --- blending regions -------------------------------------------------------------------------


def crop_box(mask):
    """(x, y, width, height) of the bounding box of the non-zero pixels of a (y, x) mask."""
    ys, xs = np.nonzero(mask)
    if ys.size == 0:
        return 0, 0, 0, 0
    return xs.min(), ys.min(), xs.max() + 1 - xs.min(), ys.max() + 1 - ys.min()


def find_regions(mask, side):
    """Runs of non-zero side x side blocks of a (y, x) mask, scanning block rows top to bottom
    and blocks left to right; a run ends at a zero block or at the end of the block row.
    Returns (x1, y1, x2, y2) rectangles clipped to the mask."""
    height, width = mask.shape
    regions = []
    for y in range(0, height, side):
        run = None
        for x in range(0, width, side):
            if mask[y:y + side, x:x + side].any():
                if run is None:
                    run = [x, y, 0, 0]
                run[2], run[3] = min(x + side, width), min(y + side, height)
            elif run is not None:
                regions.append(tuple(run))
                run = None
        if run is not None:
            regions.append(tuple(run))
    return regions


def blend_rect_ref(src, dest, mask, x1, y1, x2, y2, offset_x, offset_y, scale):
    """Blend level ``scale`` (its pixel (i, j) at full resolution (2^scale i, 2^scale j)) of
    ``src`` into ``dest`` over a full-resolution rectangle, mask read at full resolution."""
    inc = 1 << scale
    ys = [y for y in range(y1, y2, inc)
          if (y >> scale) < src.shape[0] and 0 <= y - offset_y < mask.shape[0]]
    xs = [x for x in range(x1, x2, inc)
          if (x >> scale) < src.shape[1] and 0 <= x - offset_x < mask.shape[1]]
    if not ys or not xs:
        return
    iy, ix = np.array(ys) >> scale, np.array(xs) >> scale
    m = mask[np.ix_(np.array(ys) - offset_y, np.array(xs) - offset_x)].astype(np.int64)
    p1 = src[np.ix_(iy, ix)].astype(np.int64) * m
    p2 = dest[np.ix_(iy, ix)].astype(np.int64) * (255 - m)
    dest[np.ix_(iy, ix)] = (p1 + p2) // 255


# --- the codec --------------------------------------------------------------------------------


def decode_channel_ref(plane, resmap, levels, variant, blending):
    """One channel in the C++ layout: ``plane`` and ``resmap`` are (y, x) with x the fast axis."""
    pyr = [plane]
    for _ in range(levels - 1):
        pyr.append(reduce_ref(pyr[-1]))
    fix_x, fix_y = plane.shape[1] // 2, plane.shape[0] // 2  # svisencode(c, rows/2, cols/2)
    masks = []
    for n in range(levels - 1):
        full_mask = blending_table_ref(n)[resmap]
        cx, cy, cw, ch = crop_box(full_mask)
        cropped = full_mask[cy:cy + ch, cx:cx + cw]
        center_x, center_y = resmap.shape[1] // 2 - cx, resmap.shape[0] // 2 - cy
        masks.append((cropped, fix_x - center_x, fix_y - center_y,
                      find_regions(cropped, REGION_BLOCK_PX << n)))
    dest = pyr[-1].copy()
    for n in range(levels - 1, 0, -1):
        low = pyr[n - 1]
        dest = expand_ref(dest, low.shape[0], low.shape[1], variant)
        mask, off_x, off_y, regions = masks[n - 1]
        scale = n - 1
        if blending == BLENDING_BLOCKS:
            for rx1, ry1, rx2, ry2 in regions:
                x1, y1, x2, y2 = (((off_x + rx1) >> scale) << scale,
                                  ((off_y + ry1) >> scale) << scale,
                                  ((off_x + rx2) >> scale) << scale,
                                  ((off_y + ry2) >> scale) << scale)
                x1, x2 = (min(max(v, 0), plane.shape[1]) for v in (x1, x2))
                y1, y2 = (min(max(v, 0), plane.shape[0]) for v in (y1, y2))
                blend_rect_ref(low, dest, mask, x1, y1, x2, y2, off_x, off_y, scale)
        else:
            blend_rect_ref(low, dest, mask, 0, 0, plane.shape[1], plane.shape[0],
                           off_x, off_y, scale)
    return dest


def foveate_ref(image, fixations, *, levels=5, expand=EXPAND_1_0_5, halfres=2.3,
                maparc=230.8, rounding=ROUNDING_MATLAB, blending=BLENDING_BLOCKS):
    """The reference foveation of an (H, W, 3) uint8 frame; same arguments as
    ``dreyeve.foveation.foveate``."""
    res = resolution_map_ref(image.shape[:2], fixations, halfres, maparc, rounding)
    out = np.empty_like(image)
    for c in range(image.shape[2]):
        out[:, :, c] = decode_channel_ref(np.ascontiguousarray(image[:, :, c].T), res.T,
                                          levels, expand, blending).T
    return out

