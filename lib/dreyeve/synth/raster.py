"""One compiled pass drawing a view's convex polygons and lamp disks, in painter's order.

The boxes of a view (about 130 after culling: silhouettes, flat and textured faces) used to be
drawn with several OpenCV calls each (a polygon fill per image plane, a mask, a perspective warp,
a multiply and a masked copy), so that a view cost about a thousand small calls. Here the whole
list is drawn by one numba function: each primitive is scan-converted once and writes its class,
its depth and its colour (flat, or its texture sampled through the perspective map) in the same
pass over its pixels.

Coverage rule: pixel centres sit at integer coordinates. A polygon covers the rows whose centre
is within half a pixel of its vertical extent and, on each row, the pixels whose centre is
within half a pixel of the polygon's span on the row's centre line (the span taken at the
nearest vertex height for the first and last rows). So every polygon draws at least one pixel,
and adjacent faces leave no gap: close to OpenCV's ``fillConvexPoly`` with ``LINE_8``, which adds
the outline's pixels (``tests/test_synth_raster.py`` measures the agreement).

Textures are sampled bilinearly with texel centres at integer coordinates and mirrored borders
(``cv2.BORDER_REFLECT``: ``fedcba|abcdefgh|hgfedcb``), as ``cv2.warpPerspective`` samples them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

POLYGON_FLAT = 0
POLYGON_TEXTURED = 1
DISK = 2
MAX_VERTICES = 8


@dataclass(frozen=True)
class Atlas:
    """Textures packed into one float32 buffer: texture ``i`` is the (heights[i], widths[i], 3)
    block starting at ``offsets[i]`` (a one-channel texture is repeated into three)."""

    data: np.ndarray  # (n,) float32
    offsets: np.ndarray  # (k,) int64
    heights: np.ndarray  # (k,) int64
    widths: np.ndarray  # (k,) int64


def pack_atlas(textures: list[np.ndarray]) -> Atlas:
    """The :class:`Atlas` of ``textures`` (each (h, w) or (h, w, 3) float32), in that order."""
    blocks, offsets, heights, widths = [], [], [], []
    at = 0
    for tex in textures:
        rgb = np.repeat(tex[..., None], 3, axis=2) if tex.ndim == 2 else tex
        blocks.append(np.ascontiguousarray(rgb, np.float32).ravel())
        offsets.append(at)
        heights.append(rgb.shape[0])
        widths.append(rgb.shape[1])
        at += blocks[-1].size
    return Atlas(np.concatenate(blocks), np.array(offsets, np.int64), np.array(heights, np.int64),
                 np.array(widths, np.int64))


@dataclass
class Primitives:
    """A drawing list, in drawing order (``n`` primitives).

    kind (n,) int8: POLYGON_FLAT, POLYGON_TEXTURED or DISK. verts (n, MAX_VERTICES, 2) float64
    image pixels (x, y) and nverts (n,) int64: the points whose convex hull is the polygon (a
    disk: its centre in verts[:, 0] and its radius in px in verts[:, 1, 0]). cls (n,) uint8: the
    class written into the label map (not used by disks). z (n,) float32: the depth written,
    metres (not used by disks). color (n, 3) float32: the flat colour, or the gain the texture is
    multiplied by. tex (n,) int64: the texture's index in the atlas. inv (n, 3, 3) float64: the
    image -> texture map of a textured polygon, a homography up to scale (texture pixel = first
    two rows over the third, applied to (x, y, 1)).
    """

    kind: np.ndarray
    verts: np.ndarray
    nverts: np.ndarray
    cls: np.ndarray
    z: np.ndarray
    color: np.ndarray
    tex: np.ndarray
    inv: np.ndarray

    @classmethod
    def empty(cls, n: int = 0) -> Primitives:
        return cls(np.zeros(n, np.int8), np.zeros((n, MAX_VERTICES, 2)), np.zeros(n, np.int64),
                   np.zeros(n, np.uint8), np.zeros(n, np.float32), np.zeros((n, 3), np.float32),
                   np.zeros(n, np.int64), np.zeros((n, 3, 3)))

    @classmethod
    def concat(cls, parts: list[Primitives], order: np.ndarray | None = None) -> Primitives:
        """The parts one after the other, then taken in ``order`` (indices) if given."""
        fields = {}
        for name in ("kind", "verts", "nverts", "cls", "z", "color", "tex", "inv"):
            a = np.concatenate([getattr(p, name) for p in parts])
            fields[name] = np.ascontiguousarray(a if order is None else a[order])
        return cls(**fields)

    def __len__(self) -> int:
        return len(self.kind)


def draw(img: np.ndarray, lab: np.ndarray | None, depth: np.ndarray, prims: Primitives,
         atlas: Atlas) -> None:
    """Draw ``prims`` in order into ``img`` (H, W, 3) float32, ``lab`` (H, W) uint8 or None and
    ``depth`` (H, W) float32, all C-contiguous, in place. Disks write the image only."""
    if len(prims) == 0:
        return
    has_lab = lab is not None
    _draw(img, lab if has_lab else np.zeros((1, 1), np.uint8), has_lab, depth, prims.kind, prims.verts,
          prims.nverts, prims.cls, prims.z, prims.color, prims.tex, prims.inv, atlas.data, atlas.offsets,
          atlas.heights, atlas.widths)


@numba.njit(cache=True, nogil=True)
def _hull(pts, n, sorted_pts, out):
    """Convex hull (Andrew's monotone chain) of ``pts[:n]`` (n, 2) into ``out``; returns its
    number of vertices (collinear points dropped; 1 or 2 for degenerate input).
    ``sorted_pts`` is scratch space of at least n rows."""
    for i in range(n):  # insertion sort by x, then y
        x, y = pts[i, 0], pts[i, 1]
        j = i
        while j > 0 and (sorted_pts[j - 1, 0] > x or (sorted_pts[j - 1, 0] == x and sorted_pts[j - 1, 1] > y)):
            sorted_pts[j, 0] = sorted_pts[j - 1, 0]
            sorted_pts[j, 1] = sorted_pts[j - 1, 1]
            j -= 1
        sorted_pts[j, 0] = x
        sorted_pts[j, 1] = y
    k = 0
    for ii in range(n):
        px, py = sorted_pts[ii, 0], sorted_pts[ii, 1]
        while k >= 2 and ((out[k - 1, 0] - out[k - 2, 0]) * (py - out[k - 2, 1])
                          - (out[k - 1, 1] - out[k - 2, 1]) * (px - out[k - 2, 0])) <= 0:
            k -= 1
        out[k, 0] = px
        out[k, 1] = py
        k += 1
    lower = k + 1
    for ii in range(n - 2, -1, -1):
        px, py = sorted_pts[ii, 0], sorted_pts[ii, 1]
        while k >= lower and ((out[k - 1, 0] - out[k - 2, 0]) * (py - out[k - 2, 1])
                              - (out[k - 1, 1] - out[k - 2, 1]) * (px - out[k - 2, 0])) <= 0:
            k -= 1
        out[k, 0] = px
        out[k, 1] = py
        k += 1
    return max(k - 1, 1)


@numba.njit(cache=True, nogil=True)
def _reflect(i, n):
    """``cv2.BORDER_REFLECT`` index into 0..n-1."""
    if n == 1:
        return 0
    period = 2 * n
    i = i % period
    if i < 0:
        i += period
    return i if i < n else period - 1 - i


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _draw(img, lab, has_lab, depth, kind, verts, nverts, cls, z, color, tex, inv, atlas, offs, ths, tws):
    # Painter's order drawn front to back: a pixel keeps the first primitive (from the end of
    # the list) that covers it, which is the one painter's order would leave on top, so each
    # pixel is shaded once. Disks write the image only, so the image and the label / depth
    # maps each keep their own record of the pixels already decided.
    h, w = depth.shape
    img_done = np.zeros((h, w), np.uint8)
    geo_done = np.zeros((h, w), np.uint8)
    hull = np.empty((2 * MAX_VERTICES + 2, 2))
    scratch = np.empty((MAX_VERTICES, 2))
    one = np.float32(1.0)
    for p in range(kind.shape[0] - 1, -1, -1):
        c0, c1, c2 = color[p, 0], color[p, 1], color[p, 2]
        if kind[p] == DISK:
            cx, cy, r = verts[p, 0, 0], verts[p, 0, 1], verts[p, 1, 0]
            r2 = r * r
            y_lo = max(int(np.ceil(cy - r)), 0)
            y_hi = min(int(np.floor(cy + r)), h - 1)
            for y in range(y_lo, y_hi + 1):
                dy = y - cy
                half = np.sqrt(max(r2 - dy * dy, 0.0))
                for x in range(max(int(np.ceil(cx - half)), 0), min(int(np.floor(cx + half)), w - 1) + 1):
                    if img_done[y, x] == 0:
                        img_done[y, x] = 1
                        img[y, x, 0] = c0
                        img[y, x, 1] = c1
                        img[y, x, 2] = c2
            continue
        m = _hull(verts[p], nverts[p], scratch, hull)
        y_min = hull[0, 1]
        y_max = hull[0, 1]
        for i in range(1, m):
            y_min = min(y_min, hull[i, 1])
            y_max = max(y_max, hull[i, 1])
        y_lo = max(int(np.floor(y_min + 0.5)), 0)
        y_hi = min(int(np.floor(y_max + 0.5)), h - 1)
        if y_lo > y_hi:
            continue
        textured = kind[p] == POLYGON_TEXTURED
        zv = z[p]
        cv = cls[p]
        t = tex[p]
        off, th, tw = offs[t], ths[t], tws[t]
        row = tw * 3
        a00, a01, a02 = inv[p, 0, 0], inv[p, 0, 1], inv[p, 0, 2]
        a10, a11, a12 = inv[p, 1, 0], inv[p, 1, 1], inv[p, 1, 2]
        a20, a21, a22 = inv[p, 2, 0], inv[p, 2, 1], inv[p, 2, 2]
        for y in range(y_lo, y_hi + 1):
            # The polygon's x extent over the row's band [y - 0.5, y + 0.5]: its spans at the
            # band's edges (clamped to the polygon) and the vertices inside the band.
            b_lo = min(max(y - 0.5, y_min), y_max)
            b_hi = min(max(y + 0.5, y_min), y_max)
            x_l = 1e30
            x_r = -1e30
            for i in range(m):
                ax, ay = hull[i, 0], hull[i, 1]
                if b_lo <= ay <= b_hi:
                    x_l = min(x_l, ax)
                    x_r = max(x_r, ax)
                bx, by = hull[(i + 1) % m, 0], hull[(i + 1) % m, 1]
                if ay != by:
                    for yc in (b_lo, b_hi):
                        if (ay <= yc <= by) or (by <= yc <= ay):
                            xi = ax + (yc - ay) * (bx - ax) / (by - ay)
                            x_l = min(x_l, xi)
                            x_r = max(x_r, xi)
            if x_l > x_r:
                continue
            x_lo = max(int(np.floor(x_l + 0.5)), 0)
            x_hi = min(int(np.floor(x_r + 0.5)), w - 1)
            # Numerators and denominator of the texture map, stepped along the row.
            nu = a00 * x_lo + a01 * y + a02
            nv = a10 * x_lo + a11 * y + a12
            dn = a20 * x_lo + a21 * y + a22
            for x in range(x_lo, x_hi + 1):
                if geo_done[y, x] == 0:
                    geo_done[y, x] = 1
                    depth[y, x] = zv
                    if has_lab:
                        lab[y, x] = cv
                if img_done[y, x] != 0 or not textured:
                    if img_done[y, x] == 0:
                        img_done[y, x] = 1
                        img[y, x, 0] = c0
                        img[y, x, 1] = c1
                        img[y, x, 2] = c2
                    nu += a00
                    nv += a10
                    dn += a20
                    continue
                img_done[y, x] = 1
                inv_den = 1.0 / dn
                u = nu * inv_den
                v = nv * inv_den
                nu += a00
                nv += a10
                dn += a20
                if not (-1e6 < u < 1e6 and -1e6 < v < 1e6):
                    u = 0.0
                    v = 0.0
                iu = int(np.floor(u))
                iv = int(np.floor(v))
                fu = np.float32(u - iu)
                fv = np.float32(v - iv)
                if 0 <= iu and iu + 1 < tw:
                    iu0 = iu
                    iu1 = iu + 1
                else:
                    iu0 = _reflect(iu, tw)
                    iu1 = _reflect(iu + 1, tw)
                if 0 <= iv and iv + 1 < th:
                    r0 = off + iv * row
                    r1 = r0 + row
                else:
                    r0 = off + _reflect(iv, th) * row
                    r1 = off + _reflect(iv + 1, th) * row
                w00 = (one - fu) * (one - fv)
                w01 = fu * (one - fv)
                w10 = (one - fu) * fv
                w11 = fu * fv
                p00 = r0 + iu0 * 3
                p01 = r0 + iu1 * 3
                p10 = r1 + iu0 * 3
                p11 = r1 + iu1 * 3
                img[y, x, 0] = (atlas[p00] * w00 + atlas[p01] * w01 + atlas[p10] * w10 + atlas[p11] * w11) * c0
                img[y, x, 1] = (atlas[p00 + 1] * w00 + atlas[p01 + 1] * w01 + atlas[p10 + 1] * w10
                                + atlas[p11 + 1] * w11) * c1
                img[y, x, 2] = (atlas[p00 + 2] * w00 + atlas[p01 + 2] * w01 + atlas[p10 + 2] * w10
                                + atlas[p11 + 2] * w11) * c2


@numba.njit(cache=True, nogil=True)
def quads_to_polygons(pc, K, h, w, near, flat_max_px, flat, verts, nverts, is_flat):
    """Planar quads in camera coordinates ``pc`` (q, 4, 3) m as image polygons: each clipped
    at the plane z = ``near`` where it reaches behind it (Sutherland-Hodgman; kept vertices
    z >= near) and projected with the intrinsics ``K`` (3, 3) into ``verts`` (q, MAX_VERTICES,
    2) px and ``nverts`` (q,). Returns (q,) bool: the quads whose polygon has 3 vertices or
    more and a pixel rectangle (the bounds truncated, +2 on the far side, clamped to the
    (h, w) image) not empty; ``is_flat`` (q,) is set to ``flat`` or that rectangle holding at
    most ``flat_max_px`` pixels."""
    q = pc.shape[0]
    keep = np.zeros(q, np.bool_)
    poly = np.empty((MAX_VERTICES, 3))
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    for i in range(q):
        z_min = min(pc[i, 0, 2], pc[i, 1, 2], pc[i, 2, 2], pc[i, 3, 2])
        z_max = max(pc[i, 0, 2], pc[i, 1, 2], pc[i, 2, 2], pc[i, 3, 2])
        if z_max < near:
            continue
        n = 0
        if z_min > near:
            for k in range(4):
                poly[k, 0], poly[k, 1], poly[k, 2] = pc[i, k, 0], pc[i, k, 1], pc[i, k, 2]
            n = 4
        else:
            for k in range(4):
                a = pc[i, k]
                b = pc[i, (k + 1) % 4]
                ina = a[2] >= near
                inb = b[2] >= near
                if ina:
                    poly[n, 0], poly[n, 1], poly[n, 2] = a[0], a[1], a[2]
                    n += 1
                if ina != inb:
                    t = (near - a[2]) / (b[2] - a[2])
                    for c in range(3):
                        poly[n, c] = a[c] + t * (b[c] - a[c])
                    n += 1
        nverts[i] = n
        if n < 3:
            continue
        lo_x = lo_y = 1e300
        hi_x = hi_y = -1e300
        for k in range(n):
            u = poly[k, 0] / poly[k, 2] * fx + cx
            v = poly[k, 1] / poly[k, 2] * fy + cy
            verts[i, k, 0] = u
            verts[i, k, 1] = v
            lo_x = min(lo_x, u)
            lo_y = min(lo_y, v)
            hi_x = max(hi_x, u)
            hi_y = max(hi_y, v)
        x0 = max(np.trunc(lo_x), 0.0)
        y0 = max(np.trunc(lo_y), 0.0)
        x1 = min(np.trunc(hi_x) + 2, float(w))
        y1 = min(np.trunc(hi_y) + 2, float(h))
        if x1 - x0 >= 1 and y1 - y0 >= 1:
            keep[i] = True
            is_flat[i] = flat[i] or (x1 - x0) * (y1 - y0) <= flat_max_px
    return keep


# Box corners: 0..3 front face (top-left, top-right, bottom-right, bottom-left seen from the
# front), 4..7 the same at the back. Faces as corner lists (top-left, top-right, bottom-right,
# bottom-left as seen from outside): front, back, left, right, top.
BOX_FACES = np.array(((0, 1, 2, 3), (5, 4, 7, 6), (4, 0, 3, 7), (1, 5, 6, 2), (4, 5, 1, 0)))


@numba.njit(cache=True, nogil=True)
def box_primitives(order, x, y, z0, L, W, H, yaw, color, tid, gain_mult, lamps, zc, dist, radius, cls_in,
                   K, R, C, h, w, near, flat_max_px, tex_px_per_m, sun, lamp_gain, means, tex_h, tex_w,
                   kind, verts, nverts, cls, z, col, tex, inv, bounds):
    """The drawing list of boxes, in painter's order (``order``: box indices, farthest first).

    Per box (arrays indexed by box): base centre (x, y, z0) m, size L (along yaw), W, H m, yaw
    (rad, clockwise from north), colour (n, 3), texture ``tid``, ``gain_mult`` (4 where
    emissive, else 1), ``lamps`` (bool: a vehicle at night), camera z of its centre ``zc``,
    distance ``dist`` and bounding radius ``radius`` (m), class ``cls_in``. Camera: K (3, 3), R
    (3, 3) world to camera, C (3,) m, image (h, w) px. ``sun`` (3,) the light's direction,
    ``lamp_gain`` (2, 3) the head and tail lamps' colours. Textures: mean colours (k, 3),
    heights, widths (k,) px.

    A box projecting to less than 6 px (and wholly in front of the camera) is one flat
    silhouette: the hull of its 8 corners, texture mean x colour x 0.85 (x gain_mult), at depth
    zc. Otherwise each face turned to the camera is a quad (clipped at z = near), flat when it is
    the top face or covers at most ``flat_max_px`` pixels of its rectangle, else textured
    (textures of 64 px or less a side span the whole face, larger ones repeat every
    ``tex_px_per_m`` px per metre), colour x shade (sun-lit sides, 1.05 on top) x gain_mult. At
    night vehicles' lamps follow their front and back faces: disks at 15 % and 85 % along the
    lower edge, 30 % up, radius 0.12 m (white at the front, red at the back), for faces turned
    to the camera (for a silhouette, when its radius projects to more than 1.5 px).

    Writes the primitives into the output arrays (a :class:`Primitives`' fields, capacity at
    least 9 per box) and ``bounds`` (len(order), 4): each box's corners' pixel bounds (x0, y0,
    x1, y1) clipped to the image; returns the number of primitives.
    """
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    corners = np.empty((8, 3))
    pc = np.empty((8, 3))
    uv = np.empty((8, 2))
    quad = np.empty((1, 4, 3))
    qverts = np.empty((1, MAX_VERTICES, 2))
    qn = np.zeros(1, np.int64)
    qflat_in = np.zeros(1, np.bool_)
    qflat = np.zeros(1, np.bool_)
    normals = np.empty((5, 3))
    n_out = 0
    for j in range(order.shape[0]):
        i = order[j]
        c, s = np.cos(yaw[i]), np.sin(yaw[i])
        fwd0, fwd1 = s, c
        rg0, rg1 = c, -s
        hl, hw = L[i] / 2, W[i] / 2
        for k in range(8):
            sf = hl if (k < 4) else -hl  # front corners 0..3, back 4..7
            sr = -hw if (k == 0 or k == 3 or k == 4 or k == 7) else hw
            up = H[i] if (k % 4) < 2 else 0.0
            corners[k, 0] = x[i] + fwd0 * sf + rg0 * sr
            corners[k, 1] = y[i] + fwd1 * sf + rg1 * sr
            corners[k, 2] = z0[i] + up
        in_front = True
        for k in range(8):
            d0 = corners[k, 0] - C[0]
            d1 = corners[k, 1] - C[1]
            d2 = corners[k, 2] - C[2]
            for r in range(3):
                pc[k, r] = R[r, 0] * d0 + R[r, 1] * d1 + R[r, 2] * d2
            in_front = in_front and pc[k, 2] > near
            zk = max(pc[k, 2], near)
            uv[k, 0] = pc[k, 0] / zk * fx + cx
            uv[k, 1] = pc[k, 1] / zk * fy + cy
        lo_x = lo_y = 1e300
        hi_x = hi_y = -1e300
        for k in range(8):
            lo_x = min(lo_x, uv[k, 0])
            lo_y = min(lo_y, uv[k, 1])
            hi_x = max(hi_x, uv[k, 0])
            hi_y = max(hi_y, uv[k, 1])
        bounds[j, 0] = min(max(lo_x, 0.0), w - 1.0)
        bounds[j, 1] = min(max(lo_y, 0.0), h - 1.0)
        bounds[j, 2] = min(max(hi_x, 0.0), w - 1.0)
        bounds[j, 3] = min(max(hi_y, 0.0), h - 1.0)
        proj_r = radius[i] * fx / max(dist[i], 1e-3)
        small = proj_r < 6.0 and in_front
        # Outward normals: front, back, left, right, top; a face is turned to the camera when
        # its normal points away from the ray to its first corner.
        normals[0, 0], normals[0, 1], normals[0, 2] = fwd0, fwd1, 0.0
        normals[1, 0], normals[1, 1], normals[1, 2] = -fwd0, -fwd1, 0.0
        normals[2, 0], normals[2, 1], normals[2, 2] = -rg0, -rg1, 0.0
        normals[3, 0], normals[3, 1], normals[3, 2] = rg0, rg1, 0.0
        normals[4, 0], normals[4, 1], normals[4, 2] = 0.0, 0.0, 1.0
        t = tid[i]
        g = gain_mult[i]
        if small:
            p = n_out
            n_out += 1
            kind[p] = POLYGON_FLAT
            for k in range(8):
                verts[p, k, 0] = uv[k, 0]
                verts[p, k, 1] = uv[k, 1]
            nverts[p] = 8
            cls[p] = cls_in[i]
            z[p] = zc[i]
            for ch in range(3):
                col[p, ch] = means[t, ch] * color[i, ch] * 0.85 * g
            tex[p] = t
        for fi in range(5):
            a = corners[BOX_FACES[fi, 0]]
            facing = (normals[fi, 0] * (a[0] - C[0]) + normals[fi, 1] * (a[1] - C[1])
                      + normals[fi, 2] * (a[2] - C[2])) < 0
            if not facing:
                continue
            if not small:
                for k in range(4):
                    for r in range(3):
                        quad[0, k, r] = pc[BOX_FACES[fi, k], r]
                qflat_in[0] = fi == 4
                if quads_to_polygons(quad, K, h, w, near, flat_max_px, qflat_in, qverts, qn, qflat)[0]:
                    p = n_out
                    n_out += 1
                    kind[p] = POLYGON_FLAT if qflat[0] else POLYGON_TEXTURED
                    for k in range(qn[0]):
                        verts[p, k, 0] = qverts[0, k, 0]
                        verts[p, k, 1] = qverts[0, k, 1]
                    nverts[p] = qn[0]
                    cls[p] = cls_in[i]
                    z[p] = (((quad[0, 0, 2] + quad[0, 1, 2]) + quad[0, 2, 2]) + quad[0, 3, 2]) * 0.25
                    shade = 1.05 if fi == 4 else 0.75 + 0.25 * (normals[fi, 0] * sun[0] + normals[fi, 1] * sun[1]
                                                                + normals[fi, 2] * sun[2])
                    for ch in range(3):
                        gain = np.float64(np.float32(color[i, ch])) * shade * g
                        col[p, ch] = means[t, ch] * gain if qflat[0] else gain
                    tex[p] = t
                    if not qflat[0]:
                        # Texture pixel -> image pixel map M = K [e_u e_v origin]; its adjugate
                        # (the inverse up to scale) maps image pixels to texture pixels.
                        if fi < 2:
                            du, dv = W[i], H[i]
                        elif fi < 4:
                            du, dv = L[i], H[i]
                        else:
                            du, dv = W[i], L[i]
                        th, tw = tex_h[t], tex_w[t]
                        if th <= 64 or tw <= 64:
                            u_px, v_px = tw - 1.0, th - 1.0
                        else:
                            u_px = min(tw - 1.0, max(2.0, du * tex_px_per_m))
                            v_px = min(th - 1.0, max(2.0, dv * tex_px_per_m))
                        _texture_map(quad[0], u_px, v_px, K, inv[p])
            if lamps[i] and fi < 2 and (not small or proj_r > 1.5):
                a_, c_, d_ = pc[BOX_FACES[fi, 0]], pc[BOX_FACES[fi, 2]], pc[BOX_FACES[fi, 3]]
                for along in (0.15, 0.85):
                    pz = d_[2] + (c_[2] - d_[2]) * along + (a_[2] - d_[2]) * 0.3
                    if not pz > near:
                        continue
                    px = d_[0] + (c_[0] - d_[0]) * along + (a_[0] - d_[0]) * 0.3
                    py = d_[1] + (c_[1] - d_[1]) * along + (a_[1] - d_[1]) * 0.3
                    u = fx * px / pz + cx
                    v = fy * py / pz + cy
                    if not (-5 < u < w + 5 and -5 < v < h + 5):
                        continue
                    p = n_out
                    n_out += 1
                    kind[p] = DISK
                    verts[p, 0, 0] = np.rint(u)
                    verts[p, 0, 1] = np.rint(v)
                    verts[p, 1, 0] = max(1.0, np.rint(fx * 0.12 / pz))
                    for ch in range(3):
                        col[p, ch] = lamp_gain[fi, ch]
    return n_out


@numba.njit(cache=True, nogil=True)
def _texture_map(q, u_px, v_px, K, out):
    """Into ``out`` (3, 3): the image -> texture map (adjugate of K [e_u e_v origin]) of the quad
    ``q`` (4, 3) camera coordinates whose texture spans u_px x v_px texture pixels."""
    B = np.empty((3, 3))
    for r in range(3):
        B[r, 0] = (q[1, r] - q[0, r]) / u_px
        B[r, 1] = (q[3, r] - q[0, r]) / v_px
        B[r, 2] = q[0, r]
    M = np.zeros((3, 3))
    for r in range(3):
        for c in range(3):
            M[r, c] = (K[r, 0] * B[0, c] + K[r, 1] * B[1, c]) + K[r, 2] * B[2, c]
    for c in range(3):  # columns of the adjugate: cross products of M's rows
        a = (c + 1) % 3
        b = (c + 2) % 3
        out[0, c] = M[a, 1] * M[b, 2] - M[a, 2] * M[b, 1]
        out[1, c] = M[a, 2] * M[b, 0] - M[a, 0] * M[b, 2]
        out[2, c] = M[a, 0] * M[b, 1] - M[a, 1] * M[b, 0]
