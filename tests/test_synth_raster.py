"""The compiled drawing pass of the synthetic world (:mod:`dreyeve.synth.raster`).

Coverage against OpenCV's ``fillConvexPoly`` and against the geometry itself, textures
against ``cv2.warpPerspective``, the front-to-back pass against plain painter's order, and the
near-plane clipping against a Sutherland-Hodgman reference.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dreyeve.synth import raster

H, W = 90, 160


def _canvas():
    return np.zeros((H, W, 3), np.float32), np.zeros((H, W), np.uint8), np.zeros((H, W), np.float32)


def _polygon(pts, cls=1, z=1.0, color=(1.0, 1.0, 1.0)) -> raster.Primitives:
    p = raster.Primitives.empty(1)
    p.verts[0, :len(pts)] = pts
    p.nverts[0] = len(pts)
    p.cls[0] = cls
    p.z[0] = z
    p.color[0] = color
    return p


def _atlas(seed=0):
    return raster.pack_atlas([np.random.default_rng(seed).random((24, 40, 3)).astype(np.float32)])


def _random_convex(rng, r_max=30.0):
    centre = rng.uniform([5, 5], [W - 5, H - 5])
    angles = np.sort(rng.uniform(0, 2 * np.pi, rng.integers(3, 9)))
    r = rng.uniform(0.3, r_max)
    return centre + r * np.stack([np.cos(angles), np.sin(angles) * rng.uniform(0.3, 1.0)], 1)


def _inside(pts: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixel centres strictly inside the convex hull of ``pts``."""
    hull = cv2.convexHull(pts.astype(np.float32))[:, 0].astype(float)
    yy, xx = np.mgrid[:H, :W]
    ok = np.ones((H, W), bool)
    sign = np.sign(cv2.contourArea(hull.astype(np.float32), oriented=True)) or 1.0
    for a, b in zip(hull, np.roll(hull, -1, 0), strict=True):
        cross = (b[0] - a[0]) * (yy - a[1]) - (b[1] - a[1]) * (xx - a[0])
        ok &= sign * cross < -1e-9
    return ok


def _distance_to_hull(pts: np.ndarray) -> np.ndarray:
    """(H, W) distance (px) of each pixel centre from the convex hull of ``pts`` (0 inside)."""
    hull = cv2.convexHull(pts.astype(np.float32))
    yy, xx = np.mgrid[:H, :W]
    d = np.array([cv2.pointPolygonTest(hull, (float(x), float(y)), True) for x, y in zip(xx.ravel(), yy.ravel(),
                                                                                         strict=True)])
    return np.maximum(-d, 0).reshape(H, W)


def test_polygon_coverage_holds_the_inside_stays_within_a_pixel_and_matches_opencv():
    rng = np.random.default_rng(1)
    ious = []
    for _ in range(60):
        pts = _random_convex(rng)
        img, lab, depth = _canvas()
        raster.draw(img, lab, depth, _polygon(pts), _atlas())
        drawn = lab == 1
        assert drawn.any()  # at least one pixel, however small the polygon
        assert not (_inside(pts) & ~drawn).any()  # every centre inside is covered
        assert _distance_to_hull(pts)[drawn].max() <= 1.0  # nothing farther than a pixel away
        ref = np.zeros((H, W), np.uint8)
        cv2.fillConvexPoly(ref, cv2.convexHull(np.round(pts * 16).astype(np.int32)), 1, cv2.LINE_8, 4)
        if ref.sum() > 200:
            ious.append((drawn & (ref == 1)).sum() / (drawn | (ref == 1)).sum())
    assert len(ious) > 10 and np.mean(ious) > 0.95, np.mean(ious)


def test_degenerate_polygons_draw_a_pixel():
    for pts in (np.array([[20.2, 30.4]] * 3), np.array([[10.0, 10.0], [30.0, 10.0], [20.0, 10.0]])):
        img, lab, depth = _canvas()
        raster.draw(img, lab, depth, _polygon(pts), _atlas())
        assert lab.sum() >= 1


def test_textured_polygon_samples_like_warp_perspective():
    atlas = _atlas(3)
    texture = atlas.data.reshape(24, 40, 3)
    # Texture -> image homographies: one keeping inside the texture, one reaching past its
    # borders (mirrored, as BORDER_REFLECT does).
    for M in (np.array([[3.0, 0.2, 10], [0.1, 2.5, 8], [0.002, 0.001, 1]]),
              np.array([[1.2, 0.3, -15], [-0.2, 1.1, -10], [0.001, -0.002, 1]])):
        ref = cv2.warpPerspective(texture, M, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        p = _polygon(np.array([[0, 0], [W - 1, 0], [W - 1, H - 1], [0, H - 1]], float), color=(0.5, 1.0, 2.0))
        p.kind[0] = raster.POLYGON_TEXTURED
        p.inv[0] = np.linalg.inv(M) * 3.7  # any scale: a homography
        img, lab, depth = _canvas()
        raster.draw(img, lab, depth, p, atlas)
        # OpenCV interpolates with 1/32 px weights, this pass exactly.
        assert np.abs(img - ref * np.float32([0.5, 1.0, 2.0])).max() < 2e-3


def test_front_to_back_pass_equals_painters_order():
    rng = np.random.default_rng(5)
    atlas = _atlas(4)
    parts = []
    for k in range(40):
        p = _polygon(_random_convex(rng, 40.0), cls=k + 1, z=float(k), color=tuple(rng.random(3)))
        if k % 3 == 1:
            p.kind[0] = raster.POLYGON_TEXTURED
            p.inv[0] = np.linalg.inv(np.array([[2.0, 0.1, rng.uniform(0, 50)], [0.0, 2.0, rng.uniform(0, 30)],
                                               [0.0, 0.0, 1.0]]))
        if k % 7 == 3:  # a lamp disk: the image only
            p.kind[0] = raster.DISK
            p.verts[0, 1, 0] = rng.uniform(0.5, 6)
        parts.append(p)
    at_once = _canvas()
    raster.draw(*at_once, raster.Primitives.concat(parts), atlas)
    one_by_one = _canvas()
    for p in parts:
        raster.draw(*one_by_one, p, atlas)
    for a, b in zip(at_once, one_by_one, strict=True):
        assert a.tobytes() == b.tobytes()


def _clip_reference(pc, near):
    out = []
    for i in range(4):
        a, b = pc[i], pc[(i + 1) % 4]
        if a[2] >= near:
            out.append(a)
        if (a[2] >= near) != (b[2] >= near):
            out.append(a + (near - a[2]) / (b[2] - a[2]) * (b - a))
    return np.array(out).reshape(-1, 3)


def test_quads_are_clipped_at_the_near_plane_and_culled_off_screen():
    K = np.array([[100.0, 0, W / 2], [0, 100.0, H / 2], [0, 0, 1]])
    near = 0.15
    quads = np.array([
        [[-1, -1, 5], [1, -1, 5], [1, 1, 5], [-1, 1, 5]],  # in front
        [[-1, -1, -1], [1, -1, 2], [1, 1, 2], [-1, 1, -1]],  # crossing the near plane
        [[-1, -1, -2], [1, -1, -2], [1, 1, -2], [-1, 1, -2]],  # behind
        [[50, 50, 5], [52, 50, 5], [52, 52, 5], [50, 52, 5]],  # off screen
        [[0, 0, 50], [0.05, 0, 50], [0.05, 0.05, 50], [0, 0.05, 50]],  # tiny: flat
    ], float)
    n = len(quads)
    verts, nverts = np.zeros((n, raster.MAX_VERTICES, 2)), np.zeros(n, np.int64)
    flat = np.zeros(n, bool)
    keep = raster.quads_to_polygons(quads, K, H, W, near, 150, np.zeros(n, bool), verts, nverts, flat)
    assert keep.tolist() == [True, True, False, False, True]
    assert flat.tolist()[:2] == [False, False] and flat[4]
    ref = _clip_reference(quads[1], near)
    assert nverts[1] == len(ref) == 4
    expect = ref[:, :2] / ref[:, 2:3] * 100.0 + (W / 2, H / 2)
    assert np.allclose(verts[1, :4], expect)


def test_atlas_packs_textures_in_order():
    a = np.random.default_rng(0).random((3, 4, 3)).astype(np.float32)
    b = np.random.default_rng(1).random((5, 2)).astype(np.float32)  # one channel: repeated
    atlas = raster.pack_atlas([a, b])
    assert atlas.offsets.tolist() == [0, 36] and atlas.heights.tolist() == [3, 5] and atlas.widths.tolist() == [4, 2]
    assert np.array_equal(atlas.data[:36].reshape(3, 4, 3), a)
    assert np.array_equal(atlas.data[36:].reshape(5, 2, 3), np.repeat(b[..., None], 3, 2))


@pytest.mark.parametrize("empty", [True, False])
def test_draw_without_labels(empty):
    img, _, depth = _canvas()
    prims = raster.Primitives.empty(0) if empty else _polygon(np.array([[10, 10], [40, 10], [25, 40]], float), z=7.0)
    raster.draw(img, None, depth, prims, _atlas())
    assert (depth == 7.0).any() != empty
