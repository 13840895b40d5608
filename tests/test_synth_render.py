"""The synthetic world's drawing against the drawing it replaced.

The previous path (one box and one quad at a time through OpenCV's polygon fills and
perspective warps, the commit before the batched drawing) is kept below as a reference,
verbatim but for its names. Since generator 1.4 the boxes are drawn by one compiled pass
(:mod:`dreyeve.synth.raster`) whose pixel coverage differs from OpenCV's at polygon edges, so
the two must agree closely rather than byte for byte: the same visible objects with the same
bounds, labels and depths on all but a few pixels in a thousand, images within a small mean
difference, by day and at night, roof and glasses views (with the car's interior).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dreyeve.synth import render as R
from dreyeve.synth import rig
from dreyeve.synth.motion import simulate_motion
from dreyeve.synth.raster import BOX_FACES as _FACES
from dreyeve.synth.render import (
    _SUN,
    NEAR,
    SKY,
    TEX_PX_PER_M,
    Camera,
    Rays,
    _boxes_in_view,
    _mean_color,
    _merge,
    _render_ground,
    _render_sky,
    look_of,
    textures,
)
from dreyeve.synth.world import World, build_world

# ------------------------------------------------------------ the previous drawing (reference)

def _ref_render_view(world: World, cam: Camera, t: float, *, labels: bool = True, headlights: bool = True,
                extra_quads: list | None = None, visible: list | None = None):
    """Render the world at time ``t`` (s) from ``cam``.

    Returns (rgb float32 (H, W, 3) linear 0..~1, labels uint8 (H, W) or None, depth float32 (H, W) m).
    ``extra_quads``: quads drawn last, in the given order (the car interior), each a dict with
    ``corners`` (4, 3) world (top-left, top-right, bottom-right, bottom-left), ``tex``, ``color``,
    ``size`` (w, h) metres and optional ``cls``. ``visible``: if a list, receives one tuple
    ``(oid, cls, x0, y0, x1, y1, distance_m)`` per drawn box of an object class (classes >= 5
    except vegetation and terrain), boxes in image pixels.
    """
    h, w = cam.size
    tex = textures()
    look = look_of(world)
    rays_all, norms_all, az_all = Rays.get(cam.K, cam.size)
    dz_all = (rays_all @ cam.R.astype(np.float32)[:, 2]).reshape(h, w)
    ground_all = dz_all < -1e-3
    rows_ground = np.where(ground_all.any(1))[0]
    rows_sky = np.where((~ground_all).any(1))[0]
    img = np.empty((h, w, 3), np.float32)
    depth = np.full((h, w), 1e4, np.float32)
    lab = np.full((h, w), SKY, np.uint8) if labels else None
    fog_col = np.array(look.sky_horizon, np.float32) * (0.9 if not look.night else 1.0) / max(look.ambient, 0.3)

    if rows_ground.size:
        _render_ground(img, depth, lab, world, cam, look, tex, rays_all, az_all, dz_all, ground_all,
                       rows_ground, fog_col, headlights)
    if rows_sky.size:
        _render_sky(img, cam, look, tex, norms_all, az_all, dz_all, ground_all, rows_sky)

    boxes = _merge(world.boxes, world.agent_boxes(t))
    _ref_draw_boxes(img, lab, depth, cam, boxes, world, t, look, visible)
    if extra_quads:
        for q in extra_quads:
            pc = (q["corners"] - cam.C) @ cam.R.T
            _ref_draw_quad(img, lab, depth, cam, pc, tex[q["tex"]], np.array(q["color"], np.float32),
                       q.get("cls", 255), (q["size"][0], q["size"][1]), emissive=False)
    img *= np.array(look.tint, np.float32) * np.float32(look.ambient)
    return img, lab, depth


def _ref_draw_silhouette(img, lab, depth, cam, boxes, i: int, uv: np.ndarray, z: float, dist: float,
                     tex, world, t: float, look, visible) -> None:
    """Box ``i`` as one flat convex silhouette of its 8 projected corners ``uv`` (8, 2) px, in
    its texture's mean colour (lit at night for lights and signs), at camera depth ``z``."""
    h, w = cam.size
    name = boxes["tex"][i]
    cls = int(boxes["cls"][i])
    if name == "light":
        name = f"light_{world.light_state(int(boxes['oid'][i]), t)}"
    col = _mean_color(tex[name]) * boxes["color"][i] * 0.85
    if look.night and (name.startswith("light") or name.startswith("sign")):
        col = col * 4.0
    hull = cv2.convexHull(np.round(uv * 16).astype(np.int32))
    cv2.fillConvexPoly(img, hull, (float(col[0]), float(col[1]), float(col[2])), lineType=cv2.LINE_8, shift=4)
    if lab is not None:
        cv2.fillConvexPoly(lab, hull, cls, lineType=cv2.LINE_8, shift=4)
    cv2.fillConvexPoly(depth, hull, z, lineType=cv2.LINE_8, shift=4)
    if visible is not None and cls >= 5 and cls not in (8, 9):
        lo, hi = np.clip(uv.min(0), 0, (w - 1, h - 1)), np.clip(uv.max(0), 0, (w - 1, h - 1))
        if hi[0] > lo[0] and hi[1] > lo[1]:
            visible.append((int(boxes["oid"][i]), cls, float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]), dist))


def _ref_draw_boxes(img, lab, depth, cam, boxes, world, t, look, visible=None):
    culled = _boxes_in_view(cam, boxes, world)
    if culled is None:
        return
    idx, dist, zc, radius = culled
    tex = textures()
    f = cam.K[0, 0]
    h, w = cam.size
    yaw = boxes["yaw"][idx]
    c, s_ = np.cos(yaw), np.sin(yaw)
    fwd = np.stack([s_, c, np.zeros_like(c)], -1)
    right = np.stack([c, -s_, np.zeros_like(c)], -1)
    L, W, H = boxes["L"][idx, None], boxes["W"][idx, None], boxes["H"][idx, None]
    base = np.stack([boxes["x"][idx], boxes["y"][idx], boxes["z0"][idx]], -1)
    up = np.zeros_like(base)
    up[:, 2] = H[:, 0]
    fl = base + fwd * L / 2 - right * W / 2
    fr = base + fwd * L / 2 + right * W / 2
    bl = base - fwd * L / 2 - right * W / 2
    br = base - fwd * L / 2 + right * W / 2
    corners = np.stack([fl + up, fr + up, fr, fl, bl + up, br + up, br, bl], 1)  # (m, 8, 3)
    pc = (corners - cam.C) @ cam.R.T
    zup = np.zeros_like(fwd)
    zup[:, 2] = 1.0
    normals = np.stack([fwd, -fwd, -right, right, zup], 1)  # (m, 5, 3)
    facing = np.einsum("mfk,mfk->mf", normals, corners[:, _FACES[:, 0]] - cam.C) < 0
    shade = 0.75 + 0.25 * (normals @ _SUN)
    shade[:, 4] = 1.05
    dims = np.stack([np.concatenate([W, H], 1), np.concatenate([W, H], 1), np.concatenate([L, H], 1),
                     np.concatenate([L, H], 1), np.concatenate([W, L], 1)], 1)
    proj_r = radius[idx] * f / np.maximum(dist[idx], 1e-3)
    in_front = (pc[:, :, 2] > NEAR).all(1)
    uv_all = pc[:, :, :2] / np.maximum(pc[:, :, 2:3], NEAR) * (cam.K[0, 0], cam.K[1, 1]) + (cam.K[0, 2], cam.K[1, 2])
    face_uv = uv_all[:, _FACES]  # (m, 5, 4, 2)
    face_lo = face_uv.min(2)
    face_hi = face_uv.max(2)
    for j, i in enumerate(idx):
        name = boxes["tex"][i]
        if proj_r[j] < 6.0 and in_front[j]:
            # Small box: one flat silhouette instead of textured faces.
            _ref_draw_silhouette(img, lab, depth, cam, boxes, i, uv_all[j], float(zc[i]), float(dist[i]),
                             tex, world, t, look, visible)
            if look.night and int(boxes["cls"][i]) in (13, 14, 15) and proj_r[j] > 1.5:
                for fi in np.where(facing[j])[0]:
                    if fi < 2:
                        _ref_draw_lamps(img, cam, pc[j, _FACES[fi]], front=(fi == 0))
            continue
        cls = int(boxes["cls"][i])
        if name == "light":
            name = f"light_{world.light_state(int(boxes['oid'][i]), t)}"
        texture = tex[name]
        color = boxes["color"][i].astype(np.float32)
        emit = look.night and (name.startswith("light") or name.startswith("sign"))
        if visible is not None and cls >= 5 and cls not in (8, 9):
            uvb = pc[j, :, :2] / np.maximum(pc[j, :, 2:3], NEAR) * (cam.K[0, 0], cam.K[1, 1]) + (cam.K[0, 2], cam.K[1, 2])
            lo, hi = np.clip(uvb.min(0), 0, (w - 1, h - 1)), np.clip(uvb.max(0), 0, (w - 1, h - 1))
            if hi[0] > lo[0] and hi[1] > lo[1]:
                visible.append((int(boxes["oid"][i]), cls, float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]), float(dist[i])))
        front = in_front[j]
        for fi in np.where(facing[j])[0]:
            if front:
                _ref_draw_quad(img, lab, depth, cam, pc[j, _FACES[fi]], texture, color * shade[j, fi], cls, dims[j, fi],
                           emissive=emit, flat=(fi == 4), uv=face_uv[j, fi], lo=face_lo[j, fi], hi=face_hi[j, fi])
            else:
                _ref_draw_quad(img, lab, depth, cam, pc[j, _FACES[fi]], texture, color * shade[j, fi], cls, dims[j, fi],
                           emissive=emit, flat=(fi == 4))
            if look.night and cls in (13, 14, 15) and fi < 2:
                _ref_draw_lamps(img, cam, pc[j, _FACES[fi]], front=(fi == 0))


def _ref_draw_lamps(img, cam, quad_c, front):
    """Head (white) or tail (red) lamps near the lower corners of a vehicle face (camera coords)."""
    a, b, c_, d = quad_c
    col = (6.0, 6.0, 5.0) if front else (5.0, 0.3, 0.2)
    for p in (d + (c_ - d) * 0.15 + (a - d) * 0.3, d + (c_ - d) * 0.85 + (a - d) * 0.3):
        if p[2] > NEAR:
            u = cam.K[0, 0] * p[0] / p[2] + cam.K[0, 2]
            v = cam.K[1, 1] * p[1] / p[2] + cam.K[1, 2]
            if -5 < u < cam.size[1] + 5 and -5 < v < cam.size[0] + 5:
                r = max(1, int(round(cam.K[0, 0] * 0.12 / p[2])))
                cv2.circle(img, (int(round(u)), int(round(v))), r, col, -1)


def _clip_near(pc: np.ndarray) -> np.ndarray:
    """Clip a polygon (N, 3) camera coords against z >= NEAR (Sutherland-Hodgman)."""
    out = []
    n = len(pc)
    for i in range(n):
        a, b = pc[i], pc[(i + 1) % n]
        ina, inb = a[2] >= NEAR, b[2] >= NEAR
        if ina:
            out.append(a)
        if ina != inb:
            t = (NEAR - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out)


def _ref_draw_quad(img, lab, depth, cam, pc, texture, color, cls, dims_m, emissive=False, flat=False,
               uv=None, lo=None, hi=None):
    """Texture-map one planar quad (camera-frame corners (4, 3): top-left, top-right,
    bottom-right, bottom-left) into img / lab / depth, painter's order (no depth test).
    Small or ``flat`` quads get the texture's mean colour instead of the texture. ``uv``, ``lo``,
    ``hi``: the corners' pixels and their bounds, when the caller has them (all z >= NEAR)."""
    z = pc[:, 2]
    K = cam.K
    if uv is None:
        if max(z[0], z[1], z[2], z[3]) < NEAR:
            return
        poly = _clip_near(pc) if min(z[0], z[1], z[2], z[3]) < NEAR else pc
        if len(poly) < 3:
            return
        uv = poly[:, :2] / poly[:, 2:3] * (K[0, 0], K[1, 1]) + (K[0, 2], K[1, 2])
        lo = uv.min(0)
        hi = uv.max(0)
    h, w = cam.size
    x0 = max(int(lo[0]), 0)
    y0 = max(int(lo[1]), 0)
    x1 = min(int(hi[0]) + 2, w)
    y1 = min(int(hi[1]) + 2, h)
    rw, rh = x1 - x0, y1 - y0
    if rw < 1 or rh < 1:
        return
    pts = np.round((uv - (x0, y0)) * 16).astype(np.int32)
    zmean = float(z[0] + z[1] + z[2] + z[3]) * 0.25
    gain = color * (4.0 if emissive else 1.0)
    if lab is not None:
        cv2.fillConvexPoly(lab[y0:y1, x0:x1], pts, int(cls), lineType=cv2.LINE_8, shift=4)
    cv2.fillConvexPoly(depth[y0:y1, x0:x1], pts, zmean, lineType=cv2.LINE_8, shift=4)
    if flat or rw * rh <= 150:
        col = _mean_color(texture) * gain
        cv2.fillConvexPoly(img[y0:y1, x0:x1], pts, (float(col[0]), float(col[1]), float(col[2])),
                           lineType=cv2.LINE_8, shift=4)
        return
    mask = np.zeros((rh, rw), np.uint8)
    cv2.fillConvexPoly(mask, pts, 255, lineType=cv2.LINE_8, shift=4)
    wm, hm = dims_m
    th, tw = texture.shape[:2]
    if th <= 64 or tw <= 64:
        u_px, v_px = tw - 1, th - 1  # small textures (cars, signs, people) span the whole face
    else:
        u_px = min(tw - 1, max(2.0, wm * TEX_PX_PER_M))
        v_px = min(th - 1, max(2.0, hm * TEX_PX_PER_M))
    origin, U, V = pc[0], pc[1] - pc[0], pc[3] - pc[0]
    M = K @ np.stack([U / u_px, V / v_px, origin], axis=1)
    M[0] -= x0 * M[2]
    M[1] -= y0 * M[2]
    patch = cv2.warpPerspective(texture, M, (rw, rh), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    if patch.ndim == 2:
        patch = cv2.merge([patch, patch, patch])
    patch = cv2.multiply(patch, (float(gain[0]), float(gain[1]), float(gain[2]), 0.0))
    roi = img[y0:y1, x0:x1]
    cv2.copyTo(patch, mask, roi)



# ------------------------------------------------------------------------------------ tests


def _agreement(new, old) -> dict:
    """Shares of pixels where the new and the reference drawings agree."""
    out = {"image": float((np.abs(new[0] - old[0]).max(-1) < 0.02).mean()),
           "image_mean_abs": float(np.abs(new[0] - old[0]).mean()),
           "depth": float((np.abs(new[2] - old[2]) <= 1e-3 * np.abs(old[2])).mean())}
    if old[1] is not None:
        out["labels"] = float((new[1] == old[1]).mean())
    return out


@pytest.mark.parametrize("run", [2, 13])  # Highway morning cloudy; Downtown night rainy
def test_drawing_agrees_with_the_previous(run):
    n = 6
    motion = simulate_motion(run, n, 5)
    world = build_world(motion, 5)
    roof_size, etg_size = rig.sizes(0.25)
    drawn = 0
    for f in range(n):
        t = f / 25.0
        cam = rig.roof_camera(motion, t, roof_size)
        vis_new, vis_old = [], []
        new = R.render_view(world, cam, t, visible=vis_new)
        old = _ref_render_view(world, cam, t, visible=vis_old)
        agree = _agreement(new, old)
        # Measured: labels and depths differ on at most 0.1 % and 0.16 % of the pixels, images
        # by more than 0.02 on 0.14 %.
        assert agree["labels"] > 0.997 and agree["depth"] > 0.996 and agree["image"] > 0.995, (run, f, agree)
        assert agree["image_mean_abs"] < 0.002, (run, f, agree)
        assert [v[:2] for v in vis_new] == [v[:2] for v in vis_old]
        assert np.allclose([v[2:] for v in vis_new], [v[2:] for v in vis_old], rtol=0, atol=1e-9)
        drawn += len(vis_new)
        cam = rig.etg_camera(motion, t, 0.1 * f - 0.2, -0.05, 0.02, etg_size)
        quads = rig.interior_quads(motion, t)
        new = R.render_view(world, cam, t, labels=False, extra_quads=quads)
        old = _ref_render_view(world, cam, t, labels=False, extra_quads=quads)
        agree = _agreement(new, old)
        assert agree["depth"] > 0.994 and agree["image"] > 0.994 and agree["image_mean_abs"] < 0.002, (run, f, agree)
    assert drawn > 0  # objects were in view: the box paths ran
