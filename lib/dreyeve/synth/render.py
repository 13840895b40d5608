"""Rasteriser of the synthetic world: ground by per-pixel ray casting, boxes by textured quads.

Cameras follow the OpenCV convention: camera x right, y down, z forward; ``R`` maps world to
camera coordinates, ``C`` is the centre in world metres, ``K`` the 3x3 intrinsics in pixels of
the image being rendered. Images are RGB uint8 (H, W, 3); label maps uint8 Cityscapes train ids
(255 where nothing was drawn, which does not happen in practice); depth float32 metres along z.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from .world import MATERIALS, SKY, World

TEX_PX_PER_M = 16.0
NEAR = 0.15


@dataclass
class Camera:
    """Pinhole camera: K (3, 3) px, R (3, 3) world->camera, C (3,) world position (m), size (H, W) px."""

    K: np.ndarray
    R: np.ndarray
    C: np.ndarray
    size: tuple[int, int]

    def project(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points (N, 3) -> pixels (N, 2) and depth z (N,) (NaN pixels where z <= NEAR)."""
        pc = (np.asarray(pts, float) - self.C) @ self.R.T
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = (pc[:, :2] / z[:, None]) * np.diag(self.K)[:2] + self.K[:2, 2]
        uv[z <= NEAR] = np.nan
        return uv, z


def intrinsics(size: tuple[int, int], hfov_deg: float) -> np.ndarray:
    """K of a centred pinhole with square pixels and the given horizontal field of view, for an
    image of ``size`` (height, width) px."""
    height, width = size
    f = (width / 2) / np.tan(np.deg2rad(hfov_deg) / 2)
    return np.array([[f, 0, width / 2 - 0.5], [0, f, height / 2 - 0.5], [0, 0, 1.0]])


def car_rotation(course_rad: float, yaw=0.0, pitch=0.0, roll=0.0) -> np.ndarray:
    """World->camera rotation for a camera looking along ``course`` turned by yaw (right +),
    pitch (up +) and roll, all radians."""
    c = course_rad + yaw
    fwd = np.array([np.sin(c), np.cos(c), 0.0])
    right = np.array([np.cos(c), -np.sin(c), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    R0 = np.stack([right, -up, fwd])
    cp, sp = np.cos(pitch), np.sin(pitch)
    Rp = np.array([[1, 0, 0], [0, cp, sp], [0, -sp, cp]])  # pitch up: rotate about camera x
    cr, sr = np.cos(roll), np.sin(roll)
    Rr = np.array([[cr, sr, 0], [-sr, cr, 0], [0, 0, 1]])
    return Rr @ Rp @ R0


# ----------------------------------------------------------------------------------- textures


def _value_noise(rng, size, octaves, base, persistence=0.55):
    h, w = size
    out = np.zeros(size, np.float32)
    amp, total = 1.0, 0.0
    cells = base
    for _ in range(octaves):
        grid = rng.random((cells + 1, cells + 1)).astype(np.float32)
        grid[-1, :] = grid[0, :]
        grid[:, -1] = grid[:, 0]
        layer = cv2.resize(grid, (w + w // cells, h + h // cells), interpolation=cv2.INTER_CUBIC)[:h, :w]
        out += amp * layer
        total += amp
        amp *= persistence
        cells *= 2
        if cells > min(h, w) // 2:
            break
    out /= total
    out -= out.mean()
    out /= out.std() + 1e-6
    return out


def _mirror_tile(a: np.ndarray) -> np.ndarray:
    """Seamlessly periodic texture from a patch, by mirroring it in both axes."""
    top = np.concatenate([a, a[:, ::-1]], 1)
    return np.ascontiguousarray(np.concatenate([top, top[::-1]], 0))


@lru_cache(maxsize=1)
def textures() -> dict:
    """Procedural textures (float32 RGB in 0..1 unless noted), made once from a fixed seed."""
    rng = np.random.default_rng(12345)
    tex = {}
    tex["fine"] = _mirror_tile(_value_noise(rng, (256, 256), 6, 8))  # 512 px, period 20.48 m
    tex["coarse"] = _mirror_tile(_value_noise(rng, (128, 128), 5, 4))  # 256 px, period 128 m
    sky = np.clip(0.5 + 0.25 * _value_noise(rng, (256, 512), 5, 4), 0, 1)
    tex["sky"] = np.ascontiguousarray(np.concatenate([sky, sky[:, ::-1]], 1))
    for k in range(4):  # facades with windows
        h, w = 640, 480
        base = 0.8 + 0.12 * _value_noise(rng, (h, w), 6, 16)[..., None] * np.ones(3, np.float32)
        win = np.zeros((h, w), np.float32)
        fh, fw = int(rng.integers(40, 56)), int(rng.integers(36, 60))
        for r0 in range(16, h - 20, fh):
            for c0 in range(8, w - 20, fw):
                lit = rng.random()
                win[r0:r0 + int(fh * 0.55), c0:c0 + int(fw * 0.55)] = 1.0 if lit < 0.9 else 2.0
        noise = 0.1 * _value_noise(rng, (h, w), 4, 8)
        facade = base.copy()
        glass = np.stack([0.25 + noise, 0.3 + noise, 0.38 + noise], -1)
        facade[win == 1.0] = glass[win == 1.0]
        facade[win == 2.0] = 0.6 * glass[win == 2.0] + 0.4
        tex[f"facade{k}"] = np.clip(facade, 0, 1).astype(np.float32)
        tex[f"facade{k}_emit"] = (win > 0).astype(np.float32) * (rng.random((h, w)) < 2).astype(np.float32)
    g = _value_noise(rng, (256, 256), 6, 8)
    tex["foliage"] = np.clip(0.75 + 0.3 * g, 0.2, 1.3)[..., None] * np.ones(3, np.float32)
    b = _value_noise(rng, (128, 64), 4, 8)
    tex["bark"] = np.clip(0.8 + 0.25 * b, 0, 1.3)[..., None] * np.ones(3, np.float32)
    m = _value_noise(rng, (64, 64), 3, 4)
    tex["pole"] = np.clip(0.9 + 0.1 * m, 0, 1)[..., None] * np.ones(3, np.float32)
    rail = np.ones((32, 192, 3), np.float32) * 0.9
    rail[10:22] = 1.05
    rail[:, ::32] = 0.5
    tex["rail"] = rail
    car = np.ones((48, 128, 3), np.float32)
    car[4:22, 10:118] = 0.18  # windows
    car[38:48, 12:34] = 0.08
    car[38:48, 94:116] = 0.08  # wheels
    car += 0.05 * _value_noise(rng, (48, 128), 3, 4)[..., None]
    tex["car"] = car
    truck = np.ones((96, 256, 3), np.float32) * 0.95
    truck[20:40, 20:200] = 0.55
    truck[:, ::24] *= 0.8
    truck[84:96, 20:50] = 0.08
    truck[84:96, 200:230] = 0.08
    truck += 0.05 * _value_noise(rng, (96, 256), 3, 4)[..., None]
    tex["truck"] = truck
    person = np.ones((64, 16, 3), np.float32)
    person[0:10] = (0.85, 0.65, 0.5)
    person[34:64] = (0.25, 0.25, 0.35)
    tex["person"] = person
    for k, (bg, fg) in enumerate((((1, 1, 1), (0.8, 0.1, 0.1)), ((0.1, 0.3, 0.75), (1, 1, 1)), ((1, 0.85, 0.1), (0.1, 0.1, 0.1)))):
        sign = np.ones((32, 32, 3), np.float32) * np.array(fg, np.float32)
        cv2.circle(sign, (16, 16), 11, bg, -1)
        cv2.rectangle(sign, (10, 13), (22, 19), (0.05, 0.05, 0.05), -1)
        tex[f"sign{k}"] = sign
    big = np.ones((40, 64, 3), np.float32) * np.array((0.1, 0.45, 0.2), np.float32)
    for r in (8, 18, 28):
        big[r:r + 4, 6:int(rng.integers(30, 58))] = 1.0
    tex["sign_big"] = big
    for state in ("red", "green"):
        lt = np.ones((48, 16, 3), np.float32) * 0.12
        for i, col in enumerate(((1, 0.1, 0.05), (1, 0.7, 0.05), (0.1, 1, 0.3))):
            on = (state == "red" and i == 0) or (state == "green" and i == 2)
            cv2.circle(lt, (8, 8 + 16 * i), 5, col if on else tuple(0.25 * c for c in col), -1)
        tex[f"light_{state}"] = lt
    p = _value_noise(rng, (128, 128), 4, 8)
    tex["interior"] = np.clip(0.9 + 0.15 * p, 0, 1.2)[..., None] * np.ones(3, np.float32)
    return tex


# ------------------------------------------------------------------------------------ lighting


@dataclass(frozen=True)
class Look:
    """Photometric settings of a view: gains, sky colours, fog and lights."""

    ambient: float
    tint: tuple[float, float, float]
    sky_top: tuple[float, float, float]
    sky_horizon: tuple[float, float, float]
    fog_m: float  # visibility scale (m)
    cloud: float  # cloud texture contrast
    night: bool
    rain: bool


def look_of(world: World) -> Look:
    tod, weather = world.time_of_day, world.weather
    amb = {"Morning": 1.0, "Evening": 0.72, "Night": 0.09}[tod]
    tint = {"Morning": (1.0, 1.0, 1.0), "Evening": (1.08, 0.95, 0.8), "Night": (0.85, 0.9, 1.1)}[tod]
    if weather == "Sunny":
        top, hor, fog, cloud = (0.35, 0.55, 0.9), (0.75, 0.85, 0.95), 1200.0, 0.25
    elif weather == "Cloudy":
        top, hor, fog, cloud, amb = (0.6, 0.63, 0.66), (0.8, 0.8, 0.8), 700.0, 0.5, amb * 0.85
    else:
        top, hor, fog, cloud, amb = (0.45, 0.47, 0.5), (0.62, 0.63, 0.65), 250.0, 0.35, amb * 0.7
    if tod == "Evening":
        hor = (min(1, hor[0] * 1.2), hor[1] * 0.85, hor[2] * 0.6)
    if tod == "Night":
        top, hor = (0.01, 0.015, 0.04), (0.05, 0.05, 0.08)
    return Look(amb, tint, top, hor, fog, cloud, tod == "Night", weather == "Rainy")


# ----------------------------------------------------------------------------------- rendering


class Rays:
    """Per-pixel quantities of an image size / K, cached: camera-frame rays (H*W, 3) with z = 1,
    their norms, and the horizontal angle of each pixel column (radians)."""

    _cache: dict = {}

    @classmethod
    def get(cls, K: np.ndarray, size: tuple[int, int]):
        key = (tuple(np.round(K.ravel(), 6)), size)
        if key not in cls._cache:
            h, w = size
            u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
            d = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
            d = d.reshape(-1, 3).astype(np.float32)
            norm = np.linalg.norm(d, axis=1).astype(np.float32)
            az = np.arctan2(d[:, 0], d[:, 2]).reshape(h, w).astype(np.float32)
            cls._cache[key] = (d, norm, az)
        return cls._cache[key]

    @classmethod
    def pool_az(cls, K: np.ndarray, size: tuple[int, int]) -> np.ndarray:
        """(H, W) float32 ``exp(-(az / 0.45)^2)``: the angular falloff of the headlights' pool
        over the pixel columns' horizontal angle ``az``, cached with the rays."""
        key = ("pool", tuple(np.round(K.ravel(), 6)), size)
        if key not in cls._cache:
            cls._cache[key] = np.exp(-(cls.get(K, size)[2] / 0.45) ** 2)
        return cls._cache[key]


def _luts():
    mat_color = np.zeros((1, 256, 3), np.float32)
    mat_class = np.full(256, 255, np.uint8)
    mat_fine = np.zeros(256, np.float32)
    mat_coarse = np.zeros(256, np.float32)
    for i, m in enumerate(MATERIALS):
        mat_color[0, i] = m[2]
        mat_class[i] = m[1]
        mat_fine[i] = m[3]
        mat_coarse[i] = m[4] * 0.6
    return mat_color, mat_class, mat_fine, mat_coarse


_MAT_COLOR, _MAT_CLASS, _MAT_FINE, _MAT_COARSE = _luts()
_MAT_COLOR_PLANES = [np.ascontiguousarray(_MAT_COLOR[0, :, c]) for c in range(3)]


def _mod_1024(x: np.ndarray) -> None:
    """``x = np.mod(x, 1024)`` in place on float32, as ``x - floor(x / 1024) * 1024``: the same
    bits (x / 1024, its floor and the product are exact; the difference is rounded once, as
    numpy's mod rounds ``fmod(x, 1024) + 1024`` for negative x, and is +0 where mod gives +0),
    several times faster than numpy's scalar loop. The one inexact step, x / 1024 underflowing
    to -0 for -2^-140 < x < 0, leaves such x negative: those get mod's ``x + 1024``."""
    k = x * np.float32(1 / 1024)
    np.floor(k, out=k)
    k *= np.float32(1024)
    x -= k
    np.add(x, np.float32(1024), out=x, where=x < 0)


def _render_ground(img, depth, lab, world: World, cam: Camera, look, tex, rays_all, az_all,
                   dz_all, ground_all, rows_ground, fog_col, headlights: bool) -> None:
    """Draw the ground plane (rows below the horizon) into ``img``, ``depth`` (which holds 1e4
    on entry) and ``lab`` (SKY on entry): the world's material raster, fine and coarse
    textures, fog and, at night, the headlights' pool.

    Every value is the same float32 operation, in the same order, as the per-pixel formulas
    in the comments (the previous, broadcast form, kept verbatim in tests/test_synth_ground.py);
    what changed is where they happen: in place on one buffer per quantity, the colour one
    channel plane at a time (a broadcast over a trailing axis of 3 runs numpy's inner loop
    three elements at a time), and the headlights' angular term once per image size."""
    h, w = cam.size
    Rf = cam.R.astype(np.float32)
    C = cam.C.astype(np.float32)
    r0 = int(rows_ground[0])  # ground occupies rows r0..h-1 (rows below the horizon)
    sl = slice(r0 * w, h * w)
    rays_c = rays_all[sl]
    hh = h - r0
    dz = dz_all[r0:]
    ground = ground_all[r0:]
    everywhere = bool(ground.all())  # a camera without roll: whole rows of ground
    tg = -C[2] / np.minimum(dz, np.float32(-1e-3))  # z-depth of the ground hit (rays have z = 1)
    gx = (rays_c @ Rf[:, 0]).reshape(hh, w)
    gx *= tg
    gx += C[0]  # gx = C[0] + tg * ray.Rx
    gy = (rays_c @ Rf[:, 1]).reshape(hh, w)
    gy *= tg
    gy += C[1]
    dep = depth[r0:]  # where(ground, tg, 1e4)
    if everywhere:
        dep[...] = tg
    else:
        np.copyto(dep, tg, where=ground)
    res = world.raster_res
    rh_, rw_ = world.raster.shape
    mx = gx - np.float32(world.raster_origin[0])
    mx *= np.float32(1 / res)
    np.clip(mx, -10, rw_ + 10, out=mx)
    my = np.float32(world.raster_origin[1]) - gy
    my *= np.float32(1 / res)
    np.clip(my, -10, rh_ + 10, out=my)
    mat = cv2.remap(world.raster, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                    borderValue=int(world.default_material))
    # Texture coordinates relative to a texture period near the camera, so that they stay
    # within OpenCV's 16-bit remap range; BORDER_WRAP does the modulo.
    ox = np.float32(np.floor(cam.C[0] / 20.48) * 20.48)
    oy = np.float32(np.floor(cam.C[1] / 20.48) * 20.48)
    lx, ly = gx, gy  # clip(where(ground, g - o, 0), -1200, 1200)
    lx -= ox
    ly -= oy
    if not everywhere:
        off = ~ground
        np.copyto(lx, 0, where=off)
        np.copyto(ly, 0, where=off)
    np.clip(lx, -1200, 1200, out=lx)
    np.clip(ly, -1200, 1200, out=ly)
    fine = cv2.remap(tex["fine"], lx * np.float32(25.0), ly * np.float32(25.0), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_WRAP)
    cox = np.float32(np.floor(cam.C[0] / 128.0) * 128.0) - ox
    coy = np.float32(np.floor(cam.C[1] / 128.0) * 128.0) - oy
    cu = lx - cox
    cu *= np.float32(2.0)
    cv = ly - coy
    cv *= np.float32(2.0)
    coarse = cv2.remap(tex["coarse"], cu, cv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    # Fade the fine texture where a pixel covers more than its detail (footprint > ~5 cm).
    fine_w = dep * np.float32(20.0 / cam.K[0, 0])  # clip(1.5 - dep * 20 / f, 0, 1)
    np.subtract(1.5, fine_w, out=fine_w)
    np.clip(fine_w, 0.0, 1.0, out=fine_w)
    # lum = clip(1 + LUT_fine(mat) * fine * fine_w + LUT_coarse(mat) * coarse, 0.2, 2)
    lum = cv2.LUT(mat, _MAT_FINE)
    lum *= fine
    lum *= fine_w
    lum += 1.0
    part = cv2.LUT(mat, _MAT_COARSE)
    part *= coarse
    lum += part
    np.clip(lum, 0.2, 2.0, out=lum)
    fog_keep = np.exp(dep * np.float32(-1.0 / look.fog_m))
    if look.night and headlights:
        # pool = 0.5 * exp(-dep / 18) * exp(-(az / 0.45)^2) / max(ambient, 0.05); lum *= 1 + pool
        pool = -dep
        pool /= 18.0
        pool = np.exp(pool)
        pool *= 0.5
        pool *= Rays.pool_az(cam.K, cam.size)[r0:]
        pool /= max(look.ambient, 0.05)
        pool += 1.0
        lum *= pool
    # colour = LUT_colour(mat) * (lum * fog_keep) + fog_col * (1 - fog_keep), plane by plane
    lum *= fog_keep
    np.subtract(1, fog_keep, out=fog_keep)
    planes = []
    for c in range(3):
        p = cv2.LUT(mat, _MAT_COLOR_PLANES[c])
        p *= lum
        np.multiply(fog_keep, fog_col[c], out=part)
        p += part
        planes.append(p)
    cv2.merge(planes, dst=img[r0:])
    if lab is not None:
        if everywhere:
            lab[r0:] = cv2.LUT(mat, _MAT_CLASS)
        else:
            np.copyto(lab[r0:], cv2.LUT(mat, _MAT_CLASS), where=ground)


def _render_sky(img, cam: Camera, look, tex, norms_all, az_all, dz_all, ground_all,
                rows_sky) -> None:
    """Draw the sky (rows above the horizon, where no ground is) into ``img``: the gradient
    from the horizon's colour to the zenith's, with clouds. (Same float32 operations in the
    same order as the formulas in the comments; the colour one channel plane at a time.)"""
    h, w = cam.size
    r1 = int(rows_sky[-1]) + 1  # sky occupies rows 0..r1-1
    norms, az_pix = norms_all[: r1 * w], az_all[:r1]
    dz = dz_all[:r1]
    el = dz / norms.reshape(r1, w)
    np.clip(el, -1, 1, out=el)
    el = np.arcsin(el)
    course = float(np.arctan2(cam.R[2, 0], cam.R[2, 1]))
    g = el / 0.6  # clip(el / 0.6, 0, 1)
    np.clip(g, 0, 1, out=g)
    su = az_pix + course  # mod((az + course) * 4096 / 2pi, 1024)
    su *= (4096 / (2 * np.pi))
    _mod_1024(su)
    sv = el * 400  # clip(el * 400, 0, 255)
    np.clip(sv, 0, 255, out=sv)
    cloud = cv2.remap(tex["sky"], su, sv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    cloud *= look.cloud * 1.6  # cloud = (1 - 0.8 c) + 1.6 c * texture
    cloud += (1 - look.cloud * 0.8)
    scale = (0.9 if not look.night else 2.0) / max(look.ambient, 0.3)
    top = np.array(look.sky_top, np.float32) * scale
    hor = np.array(look.sky_horizon, np.float32) * scale
    step = top - hor
    planes = []
    for c in range(3):  # (hor + (top - hor) * g) * cloud
        p = g * step[c]
        p += hor[c]
        p *= cloud
        planes.append(p)
    sky = ~ground_all[:r1]
    if sky.all():
        cv2.merge(planes, dst=img[:r1])
    else:
        cv2.copyTo(cv2.merge(planes), sky.view(np.uint8), img[:r1])


def render_view(world: World, cam: Camera, t: float, *, labels: bool = True, headlights: bool = True,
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
    _draw_boxes(img, lab, depth, cam, boxes, world, t, look, visible)
    if extra_quads:
        quad = _QuadDrawer(img, lab, depth, cam)
        for q in extra_quads:
            pc = (q["corners"] - cam.C) @ cam.R.T
            quad.draw(pc, tex[q["tex"]], np.array(q["color"], np.float32), q.get("cls", 255),
                      (q["size"][0], q["size"][1]), emissive=False)
    _tint(img, look)
    return img, lab, depth


def _tint(img: np.ndarray, look: Look) -> None:
    """``img *= tint * ambient`` in place (float32 (H, W, 3)), on rows of W * 3 values: the
    same products, but a broadcast over a trailing axis of 3 would run numpy's inner loop three
    elements at a time."""
    h, w = img.shape[:2]
    rows = img.reshape(h, w * 3)
    rows *= np.tile(np.array(look.tint, np.float32) * np.float32(look.ambient), w)


def _merge(a: dict, b: dict) -> dict:
    out = {}
    for k in a:
        if k == "tex":
            out[k] = list(a[k]) + list(b[k])
        elif len(b[k]) == 0:
            out[k] = a[k]
        else:
            out[k] = np.concatenate([a[k], b[k]])
    return out


# Box corners: 0..3 front face (top-left, top-right, bottom-right, bottom-left seen from the front),
# 4..7 the same at the back. Faces as corner lists (top-left, top-right, bottom-right, bottom-left
# as seen from outside), with their dimensions (which box sizes span u and v).
_FACES = np.array(((0, 1, 2, 3), (5, 4, 7, 6), (4, 0, 3, 7), (1, 5, 6, 2), (4, 5, 1, 0)))
_SUN = np.array([0.4, -0.5, 0.77])


def _boxes_in_view(cam, boxes, world):
    """The boxes worth drawing from ``cam`` (in front, near enough, larger than 1.5 px, inside
    the view cone), farthest first: (indices, distances m, camera z of the centres m, bounding
    radii m), or None when there are none."""
    n = len(boxes["x"])
    if n == 0:
        return None
    rel = np.stack([boxes["x"] - cam.C[0], boxes["y"] - cam.C[1], boxes["z0"] + boxes["H"] / 2 - cam.C[2]], -1)
    pcen = rel @ cam.R.T
    dist = np.linalg.norm(rel, axis=1)
    radius = 0.5 * np.sqrt(boxes["L"] ** 2 + boxes["W"] ** 2 + boxes["H"] ** 2)
    f = cam.K[0, 0]
    h, w = cam.size
    zc = pcen[:, 2]
    far = 220.0 if world.landscape == "Downtown" else 450.0
    keep = (zc > -radius) & (dist < far) & (radius * f / np.maximum(dist, 1) > 1.5)
    keep &= (radius > 2.0) | (dist < 150.0)
    zpos = np.maximum(zc, 0)
    keep &= np.abs(pcen[:, 0]) < (w / 2) / f * zpos + radius * 1.5
    keep &= np.abs(pcen[:, 1]) < (h / 2) / cam.K[1, 1] * zpos + radius * 1.5
    idx = np.where(keep)[0]
    if idx.size == 0:
        return None
    return idx[np.argsort(-dist[idx], kind="stable")], dist, zc, radius


def _draw_silhouette(img, lab, depth, hull, col, cls: int, z: float) -> None:
    """A box as one flat convex silhouette ``hull`` (the convex hull of its 8 projected corners,
    1/16 px) in the colour ``col`` (3 floats) and class ``cls``, at camera depth ``z``."""
    cv2.fillConvexPoly(img, hull, col, lineType=cv2.LINE_8, shift=4)
    if lab is not None:
        cv2.fillConvexPoly(lab, hull, cls, lineType=cv2.LINE_8, shift=4)
    cv2.fillConvexPoly(depth, hull, z, lineType=cv2.LINE_8, shift=4)


def _note_visible(visible, oid, cls, lo, hi, dist) -> None:
    if hi[0] > lo[0] and hi[1] > lo[1]:
        visible.append((oid, cls, lo[0], lo[1], hi[0], hi[1], dist))


def _draw_boxes(img, lab, depth, cam, boxes, world, t, look, visible=None):
    """Draw the boxes in view, farthest first (painter's order). Everything that does not
    depend on what was drawn before (corners, faces, shading, pixel bounds, lamp positions) is
    computed once for all boxes with numpy; the loop only issues the drawing calls, in the
    order and with the values of one box at a time."""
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
    small_a = (proj_r < 6.0) & in_front  # drawn as one flat silhouette
    big = np.flatnonzero(~small_a)  # drawn face by face
    sm = np.flatnonzero(small_a)
    face_pc = pc[:, _FACES]  # (m, 5, 4, 3)
    cls_all = boxes["cls"][idx].tolist()
    lamps = {}
    if look.night:
        veh = [j for j, c_j in enumerate(cls_all) if c_j in (13, 14, 15)]
        if veh:
            lamps = dict(zip(veh, _lamp_table(cam, face_pc[veh])))
    names = boxes["tex"]
    idx_l = idx.tolist()
    oid_all = boxes["oid"][idx].tolist()
    # Resolved texture names (traffic lights by their state at t), textures and emission.
    rnames = []
    for j, i in enumerate(idx_l):
        name = names[i]
        if name == "light":
            name = f"light_{world.light_state(int(oid_all[j]), t)}"
        rnames.append(name)
    textures_ = [tex[name] for name in rnames]
    emit_l = [look.night and (name.startswith("light") or name.startswith("sign")) for name in rnames]
    emit_gain = np.where(emit_l, 4.0, 1.0)
    table = _texture_table()
    tid = np.array([table.ids[name] for name in rnames], dtype=np.intp)
    means = table.means[tid]  # (m, 3) float32, _mean_color of each box's texture

    # Boxes drawn face by face (the first axis runs over ``big``). Each face's pixel rectangle
    # (x0, y0, x1, y1), its corners relative to it in 1/16 px and its mean depth, the gain
    # (float32 colour times float64 shade, x4 when emissive), the flat colour (texture mean
    # times gain) and the texture's perspective map into the rectangle, as _QuadDrawer.draw
    # computes them one face at a time (valid for faces in front of the camera).
    # (Rectangles clamped to -1..w / h before the integer cast: a face clamped there is empty
    # either way.)
    face_uv = uv_all[big][:, _FACES]  # (b, 5, 4, 2)
    face_lo = face_uv.min(2)
    face_hi = face_uv.max(2)
    rect = np.concatenate([np.clip(np.trunc(face_lo), 0, (w, h)), np.clip(np.trunc(face_hi) + 2, -1, (w, h))], -1)
    with np.errstate(invalid="ignore", over="ignore"):
        rect_i = rect.astype(np.int64)
        face_pts = np.round((face_uv - rect_i[:, :, None, :2]) * 16).astype(np.int32, order="C")
    bpc = face_pc[big]
    fz = bpc[..., 2]
    face_zmean = (((fz[..., 0] + fz[..., 1]) + fz[..., 2]) + fz[..., 3]) * 0.25
    colors32 = boxes["color"][idx[big]].astype(np.float32)
    face_gain = colors32[:, None, :] * shade[big][:, :, None]  # (b, 5, 3)
    gain = face_gain * emit_gain[big][:, None, None]
    flat_col = means[big][:, None, :] * gain
    bdims = dims[big]
    th = table.heights[tid[big]][:, None]
    tw = table.widths[tid[big]][:, None]
    whole = (th <= 64) | (tw <= 64)  # small textures (cars, signs, people) span the whole face
    u_px = np.where(whole, tw - 1, np.minimum(tw - 1, np.maximum(2.0, bdims[..., 0] * TEX_PX_PER_M)))
    v_px = np.where(whole, th - 1, np.minimum(th - 1, np.maximum(2.0, bdims[..., 1] * TEX_PX_PER_M)))
    B = np.empty(bpc.shape[:2] + (3, 3))
    origin = bpc[:, :, 0]
    B[..., 0] = (bpc[:, :, 1] - origin) / u_px[..., None]
    B[..., 1] = (bpc[:, :, 3] - origin) / v_px[..., None]
    B[..., 2] = origin
    warp = cam.K @ B  # (b, 5, 3, 3)
    warp[..., 0, :] -= rect_i[..., 0, None] * warp[..., 2, :]
    warp[..., 1, :] -= rect_i[..., 1, None] * warp[..., 2, :]
    # The faces fill_known draws (facing, of a box in front, rectangle not empty), in drawing
    # order (box by box, faces in order), with the values it takes as Python numbers: only
    # these are converted.
    front_big = in_front[big]
    drawn = facing[big] & front_big[:, None] & (rect_i[..., 2] - rect_i[..., 0] >= 1) & (
        rect_i[..., 3] - rect_i[..., 1] >= 1)
    n_drawn = drawn.sum(1).tolist()
    rect_d = rect_i[drawn].tolist()
    top_d = (np.nonzero(drawn)[1] == 4).tolist()
    pts_d = face_pts[drawn]
    zmean_d = face_zmean[drawn].tolist()
    flat_d = flat_col[drawn].tolist()
    gain_d = gain[drawn].tolist()
    warp_d = warp[drawn]

    # Small boxes' silhouettes (the first axis runs over ``sm``): corners in 1/16 px and the flat
    # colour (texture mean times the box colour times 0.85, x4 when emissive).
    sil_pts = np.round(uv_all[sm] * 16).astype(np.int32)
    sil_col = ((means[sm] * boxes["color"][idx[sm]] * 0.85) * emit_gain[sm][:, None]).tolist()
    sil_z = zc[idx[sm]].tolist()

    # Boxes of object classes (>= 5 but vegetation and terrain) enter ``visible`` with their
    # corners' pixel bounds clipped to the image, and their distance.
    box_bounds = {}
    if visible is not None:
        cls_a = boxes["cls"][idx]
        obj = np.flatnonzero((cls_a >= 5) & (cls_a != 8) & (cls_a != 9))
        lo_ = np.clip(uv_all[obj].min(1), 0, (w - 1, h - 1)).tolist()
        hi_ = np.clip(uv_all[obj].max(1), 0, (w - 1, h - 1)).tolist()
        box_bounds = dict(zip(obj.tolist(), zip(lo_, hi_, dist[idx[obj]].tolist())))
    small = small_a.tolist()
    lit_small = (proj_r > 1.5).tolist()
    in_front_l = in_front.tolist()
    facing_big = facing[big].tolist()
    drawn_l = drawn.tolist()
    quad = _QuadDrawer(img, lab, depth, cam)
    kb = ks = q = 0  # positions in ``big``, ``sm`` and the drawn faces
    for j in range(len(idx_l)):
        cls = int(cls_all[j])
        if small[j]:
            # Small box: one flat silhouette instead of textured faces.
            _draw_silhouette(img, lab, depth, cv2.convexHull(sil_pts[ks]), sil_col[ks], cls, sil_z[ks])
            ks += 1
            if visible is not None and cls >= 5 and cls not in (8, 9):
                _note_visible(visible, int(oid_all[j]), cls, *box_bounds[j])
            if look.night and cls in (13, 14, 15) and lit_small[j]:
                for fi in (0, 1):
                    if facing[j, fi]:
                        _draw_lamp_pair(img, lamps[j][fi], front=(fi == 0))
            continue
        k = kb
        kb += 1
        texture = textures_[j]
        if visible is not None and cls >= 5 and cls not in (8, 9):
            _note_visible(visible, int(oid_all[j]), cls, *box_bounds[j])
        front = in_front_l[j]
        lamps_j = look.night and cls in (13, 14, 15)
        if front and not lamps_j:  # the faces drawn, nothing between them
            q0, q = q, q + n_drawn[k]
            for i in range(q0, q):
                x0, y0, x1, y1 = rect_d[i]
                quad.fill_known(texture, cls, top_d[i], x0, y0, x1, y1, pts_d[i], zmean_d[i], flat_d[i],
                                gain_d[i], warp_d[i])
            continue
        for fi in [fi for fi in range(5) if facing_big[k][fi]]:
            if front:
                if drawn_l[k][fi]:
                    x0, y0, x1, y1 = rect_d[q]
                    quad.fill_known(texture, cls, top_d[q], x0, y0, x1, y1, pts_d[q], zmean_d[q], flat_d[q],
                                    gain_d[q], warp_d[q])
                    q += 1
            else:
                quad.draw(face_pc[j, fi], texture, face_gain[k, fi], cls, bdims[k, fi], emissive=emit_l[j],
                          flat=(fi == 4))
            if lamps_j and fi < 2:
                _draw_lamp_pair(img, lamps[j][fi], front=(fi == 0))


def _lamp_table(cam, face_pc: np.ndarray) -> list:
    """Head (white, front face) or tail (red, back face) lamps near the lower corners of a
    vehicle face: for faces 0 and 1 of every box (``face_pc`` (m, 5, 4, 3) camera coords), per
    box, per face, a list of (u, v, r) (pixel centre and radius, ints) of the lamps in front of
    the camera and near the image."""
    a, c_, d = face_pc[:, :2, 0], face_pc[:, :2, 2], face_pc[:, :2, 3]
    out = []
    for p in (d + (c_ - d) * 0.15 + (a - d) * 0.3, d + (c_ - d) * 0.85 + (a - d) * 0.3):  # (m, 2, 3)
        pz = p[..., 2]
        ok = pz > NEAR
        with np.errstate(divide="ignore", invalid="ignore"):
            u = cam.K[0, 0] * p[..., 0] / pz + cam.K[0, 2]
            v = cam.K[1, 1] * p[..., 1] / pz + cam.K[1, 2]
            rr = cam.K[0, 0] * 0.12 / pz
        ok &= (-5 < u) & (u < cam.size[1] + 5) & (-5 < v) & (v < cam.size[0] + 5)
        out.append((ok.tolist(), u.tolist(), v.tolist(), rr.tolist()))
    table = []
    for j in range(face_pc.shape[0]):
        per_face = []
        for fi in range(2):
            lamps = []
            for ok, u, v, rr in out:
                if ok[j][fi]:
                    lamps.append((int(round(u[j][fi])), int(round(v[j][fi])), max(1, int(round(rr[j][fi])))))
            per_face.append(lamps)
        table.append(per_face)
    return table


def _draw_lamp_pair(img, lamps, front) -> None:
    """Draw one face's lamps (from :func:`_lamp_table`): white at the front, red at the back."""
    col = (6.0, 6.0, 5.0) if front else (5.0, 0.3, 0.2)
    for u, v, r in lamps:
        cv2.circle(img, (u, v), r, col, -1)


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


_MEANS: dict = {}


@dataclass(frozen=True)
class _TextureTable:
    """The textures' integer ids by name, with each one's :func:`_mean_color` (n, 3) float32,
    height and width (n,) px, so that a view gathers them for all its boxes at once."""

    ids: dict
    means: np.ndarray
    heights: np.ndarray
    widths: np.ndarray


@lru_cache(maxsize=1)
def _texture_table() -> _TextureTable:
    tex = textures()
    names = list(tex)
    return _TextureTable({name: i for i, name in enumerate(names)},
                         np.stack([_mean_color(tex[name]) for name in names]),
                         np.array([tex[name].shape[0] for name in names], dtype=np.int64),
                         np.array([tex[name].shape[1] for name in names], dtype=np.int64))


def _mean_color(texture: np.ndarray) -> np.ndarray:
    key = id(texture)
    if key not in _MEANS:
        _MEANS[key] = np.broadcast_to(texture.reshape(-1, texture.shape[-1] if texture.ndim == 3 else 1).mean(0), (3,))
    return _MEANS[key]


class _QuadDrawer:
    """Draws planar quads into one view's img / lab / depth (see :func:`_draw_quad`), holding
    what stays the same from quad to quad: the camera's constants and a mask buffer."""

    def __init__(self, img, lab, depth, cam):
        self.img, self.lab, self.depth = img, lab, depth
        self.K = cam.K
        self.h, self.w = cam.size
        self._mask = np.empty((self.h, self.w), np.uint8)

    def draw(self, pc, texture, color, cls, dims_m, emissive=False, flat=False, uv=None, lo=None, hi=None):
        K = self.K
        if uv is None:
            z = pc[:, 2]
            if max(z[0], z[1], z[2], z[3]) < NEAR:
                return
            poly = _clip_near(pc) if min(z[0], z[1], z[2], z[3]) < NEAR else pc
            if len(poly) < 3:
                return
            uv = poly[:, :2] / poly[:, 2:3] * (K[0, 0], K[1, 1]) + (K[0, 2], K[1, 2])
            lo = uv.min(0)
            hi = uv.max(0)
        h, w = self.h, self.w
        lo0, lo1 = lo.tolist()
        hi0, hi1 = hi.tolist()
        x0 = max(int(lo0), 0)
        y0 = max(int(lo1), 0)
        x1 = min(int(hi0) + 2, w)
        y1 = min(int(hi1) + 2, h)
        if x1 - x0 < 1 or y1 - y0 < 1:
            return
        pts = np.round((uv - (x0, y0)) * 16).astype(np.int32)
        z0, z1, z2, z3 = pc[:, 2].tolist()
        self.fill(pc, texture, color, cls, dims_m, emissive, flat, x0, y0, x1, y1, pts,
                  (z0 + z1 + z2 + z3) * 0.25)

    def fill(self, pc, texture, color, cls, dims_m, emissive, flat, x0, y0, x1, y1, pts, zmean):
        """Draw a quad whose pixel rectangle (x0..x1, y0..y1, not empty), corners relative to
        it (``pts``, 1/16 px) and mean depth are known."""
        K = self.K
        rw, rh = x1 - x0, y1 - y0
        gain = color * (4.0 if emissive else 1.0)
        if self.lab is not None:
            cv2.fillConvexPoly(self.lab[y0:y1, x0:x1], pts, int(cls), lineType=cv2.LINE_8, shift=4)
        cv2.fillConvexPoly(self.depth[y0:y1, x0:x1], pts, zmean, lineType=cv2.LINE_8, shift=4)
        if flat or rw * rh <= 150:
            c0, c1, c2 = (_mean_color(texture) * gain).tolist()
            cv2.fillConvexPoly(self.img[y0:y1, x0:x1], pts, (c0, c1, c2), lineType=cv2.LINE_8, shift=4)
            return
        mask = self._mask[:rh, :rw]
        mask.fill(0)
        cv2.fillConvexPoly(mask, pts, 255, lineType=cv2.LINE_8, shift=4)
        wm, hm = dims_m
        th, tw = texture.shape[:2]
        if th <= 64 or tw <= 64:
            u_px, v_px = tw - 1, th - 1  # small textures (cars, signs, people) span the whole face
        else:
            u_px = min(tw - 1, max(2.0, wm * TEX_PX_PER_M))
            v_px = min(th - 1, max(2.0, hm * TEX_PX_PER_M))
        origin = pc[0]
        B = np.empty((3, 3))
        B[:, 0] = (pc[1] - origin) / u_px
        B[:, 1] = (pc[3] - origin) / v_px
        B[:, 2] = origin
        M = K @ B
        M[0] -= x0 * M[2]
        M[1] -= y0 * M[2]
        patch = cv2.warpPerspective(texture, M, (rw, rh), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        if patch.ndim == 2:
            patch = cv2.merge([patch, patch, patch])
        g0, g1, g2 = gain.tolist()
        patch = cv2.multiply(patch, (g0, g1, g2, 0.0))
        cv2.copyTo(patch, mask, self.img[y0:y1, x0:x1])


    def fill_known(self, texture, cls, flat, x0, y0, x1, y1, pts, zmean, flat_col, gain, M):
        """:meth:`fill` with the flat colour, the gain (lists of 3 floats) and the perspective
        map ``M`` (3, 3) of the texture into the rectangle already computed."""
        rw, rh = x1 - x0, y1 - y0
        if self.lab is not None:
            cv2.fillConvexPoly(self.lab[y0:y1, x0:x1], pts, cls, lineType=cv2.LINE_8, shift=4)
        cv2.fillConvexPoly(self.depth[y0:y1, x0:x1], pts, zmean, lineType=cv2.LINE_8, shift=4)
        if flat or rw * rh <= 150:
            cv2.fillConvexPoly(self.img[y0:y1, x0:x1], pts, flat_col, lineType=cv2.LINE_8, shift=4)
            return
        mask = self._mask[:rh, :rw]
        mask.fill(0)
        cv2.fillConvexPoly(mask, pts, 255, lineType=cv2.LINE_8, shift=4)
        patch = cv2.warpPerspective(texture, M, (rw, rh), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        if patch.ndim == 2:
            patch = cv2.merge([patch, patch, patch])
        patch = cv2.multiply(patch, (gain[0], gain[1], gain[2], 0.0))
        cv2.copyTo(patch, mask, self.img[y0:y1, x0:x1])


def _draw_quad(img, lab, depth, cam, pc, texture, color, cls, dims_m, emissive=False, flat=False,
               uv=None, lo=None, hi=None):
    """Texture-map one planar quad (camera-frame corners (4, 3): top-left, top-right,
    bottom-right, bottom-left) into img / lab / depth, painter's order (no depth test).
    Small or ``flat`` quads get the texture's mean colour instead of the texture. ``uv``, ``lo``,
    ``hi``: the corners' pixels and their bounds, when the caller has them (all z >= NEAR)."""
    _QuadDrawer(img, lab, depth, cam).draw(pc, texture, color, cls, dims_m, emissive=emissive, flat=flat,
                                           uv=uv, lo=lo, hi=hi)


def to_uint8(img: np.ndarray, gain: float = 1.0, gamma: float = 1 / 2.2) -> np.ndarray:
    """Linear float RGB -> uint8 RGB with a gamma tone curve."""
    if gain == 1.0:  # img * 1 is img
        x = np.clip(img, 0, 1.0, dtype=np.float32)
    else:
        x = img * np.float32(gain)
        np.clip(x, 0, 1.0, out=x, dtype=np.float32)
    x = cv2.pow(x, gamma)
    return cv2.convertScaleAbs(x, alpha=255.0)
