"""Rasteriser of the synthetic world: ground by per-pixel ray casting, boxes by textured quads
(gathered into one drawing list per view and drawn by one compiled pass, :mod:`.raster`).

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

from . import raster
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
    _draw_boxes(img, lab, depth, cam, boxes, world, t, look, visible, extra_quads)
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


# The boxes' corners and faces: raster.BOX_FACES.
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


def _draw_boxes(img, lab, depth, cam, boxes, world, t, look, visible=None, extra_quads=None):
    """Draw the boxes in view, farthest first (painter's order), then ``extra_quads`` in their
    order: everything is gathered into one drawing list (:class:`raster.Primitives`) and drawn
    by one compiled call (:func:`raster.draw`)."""
    parts = []
    culled = _boxes_in_view(cam, boxes, world)
    if culled is not None:
        parts.append(_box_primitives(cam, boxes, world, t, look, culled, visible))
    if extra_quads:
        table = _texture_table()
        pcs = np.stack([(q["corners"] - cam.C) @ cam.R.T for q in extra_quads])
        parts.append(_quad_primitives(
            cam, pcs, np.array([table.ids[q["tex"]] for q in extra_quads]),
            np.array([q["color"] for q in extra_quads], np.float32), np.array([q.get("cls", 255) for q in extra_quads]),
            np.array([q["size"] for q in extra_quads], float), np.zeros(len(extra_quads), bool)))
    if parts:
        raster.draw(img, lab, depth, raster.Primitives.concat(parts), _atlas())


_FLAT_MAX_PX = 150  # faces whose pixel rectangle holds at most this many pixels are drawn flat
_LAMP_COLOR = np.array(((6.0, 6.0, 5.0), (5.0, 0.3, 0.2)))  # head lamps (front face), tail lamps (back)


def _box_primitives(cam, boxes, world, t, look, culled, visible):
    """The drawing list (:class:`raster.Primitives`) of the boxes in view (``culled``, from
    :func:`_boxes_in_view`), from one compiled call (:func:`raster.box_primitives`); appends the
    visible objects' boxes to ``visible`` if it is a list."""
    idx, dist, zc, radius = culled
    h, w = cam.size
    table = _texture_table()
    names = boxes["tex"]
    oid = boxes["oid"]
    # Texture of each box in view (traffic lights by their state at t); lights and signs glow
    # at night (x4), and vehicles carry lamps.
    tid = np.zeros(len(names), np.int64)
    tid[idx] = [table.ids[names[i] if names[i] != "light" else f"light_{world.light_state(int(oid[i]), t)}"]
                for i in idx.tolist()]
    cls_all = boxes["cls"]
    gain_mult = np.ones(len(names))
    lamps = np.zeros(len(names), bool)
    if look.night:
        gain_mult[idx] = np.where(table.glows[tid[idx]], 4.0, 1.0)
        lamps[idx] = np.isin(cls_all[idx], (13, 14, 15))
    m = idx.size
    prim = raster.Primitives.empty(9 * m)
    bounds = np.empty((m, 4))
    n = raster.box_primitives(
        idx, boxes["x"], boxes["y"], boxes["z0"], boxes["L"], boxes["W"], boxes["H"], boxes["yaw"],
        np.ascontiguousarray(boxes["color"], float), tid, gain_mult, lamps, zc, dist, radius, cls_all,
        cam.K, cam.R, cam.C, h, w, NEAR, _FLAT_MAX_PX, TEX_PX_PER_M, _SUN, _LAMP_COLOR, table.means,
        table.heights, table.widths, prim.kind, prim.verts, prim.nverts, prim.cls, prim.z, prim.color, prim.tex,
        prim.inv, bounds)
    # Boxes of object classes (>= 5 but vegetation and terrain) enter ``visible`` with their
    # corners' pixel bounds clipped to the image, and their distance.
    if visible is not None:
        cls_v = cls_all[idx]
        shown = np.flatnonzero((cls_v >= 5) & (cls_v != 8) & (cls_v != 9) & (bounds[:, 2] > bounds[:, 0])
                               & (bounds[:, 3] > bounds[:, 1]))
        for j, b in zip(shown.tolist(), bounds[shown].tolist(), strict=True):
            i = int(idx[j])
            visible.append((int(oid[i]), int(cls_all[i]), b[0], b[1], b[2], b[3], float(dist[i])))
    return raster.Primitives(*(a[:n] for a in (prim.kind, prim.verts, prim.nverts, prim.cls, prim.z, prim.color,
                                               prim.tex, prim.inv)))


def _texture_maps(K, quads, dims_m, tex_h, tex_w) -> np.ndarray:
    """(q, 3, 3) image -> texture maps (homographies up to scale) of quads (q, 4, 3) camera
    coordinates (top-left, top-right, bottom-right, bottom-left) of sizes ``dims_m`` (q, 2) m, for
    textures of (tex_h, tex_w) (q,) px: small textures (cars, signs, people; a side of at most
    64 px) span the whole face, the others repeat every TEX_PX_PER_M pixels per metre."""
    dims_m = np.asarray(dims_m, float).reshape(-1, 2)
    whole = (tex_h <= 64) | (tex_w <= 64)
    u_px = np.where(whole, tex_w - 1, np.minimum(tex_w - 1, np.maximum(2.0, dims_m[:, 0] * TEX_PX_PER_M)))
    v_px = np.where(whole, tex_h - 1, np.minimum(tex_h - 1, np.maximum(2.0, dims_m[:, 1] * TEX_PX_PER_M)))
    origin = quads[:, 0]
    B = np.empty((len(quads), 3, 3))
    B[..., 0] = (quads[:, 1] - origin) / u_px[:, None]
    B[..., 1] = (quads[:, 3] - origin) / v_px[:, None]
    B[..., 2] = origin
    M = K @ B  # texture pixel -> image pixel
    # The adjugate is the inverse up to scale, which the division by the third row cancels;
    # its columns are the cross products of M's rows.
    r0, r1, r2 = M[:, 0], M[:, 1], M[:, 2]
    adj = np.empty_like(M)
    for col, (a, b) in enumerate(((r1, r2), (r2, r0), (r0, r1))):
        adj[:, 0, col] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
        adj[:, 1, col] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
        adj[:, 2, col] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return adj


def _quad_primitives(cam, pc, tex_id, gain, cls, dims_m, flat):
    """Planar quads (camera coordinates (q, 4, 3): top-left, top-right, bottom-right,
    bottom-left) as a drawing list (:class:`raster.Primitives`), in their order, without the
    quads wholly off screen or behind the camera (:func:`raster.quads_to_polygons`, which clips
    quads reaching behind the near plane there). ``tex_id`` (q,) the
    textures, ``gain`` (q, 3) float32 the colour gains, ``cls`` (q,) the classes, ``dims_m``
    (q, 2) the sizes (m), ``flat`` (q,) bool: drawn flat (texture mean times gain), as is any
    quad whose pixel rectangle holds at most _FLAT_MAX_PX pixels."""
    h, w = cam.size
    table = _texture_table()
    n = len(pc)
    verts = np.empty((n, raster.MAX_VERTICES, 2))
    nverts = np.zeros(n, np.int64)
    flat_all = np.zeros(n, bool)
    keep = raster.quads_to_polygons(np.ascontiguousarray(pc, float), cam.K, h, w, NEAR, _FLAT_MAX_PX,
                                    np.asarray(flat, bool), verts, nverts, flat_all)
    kept = np.flatnonzero(keep)
    t_ = np.asarray(tex_id)[kept]
    g = np.asarray(gain, np.float32)[kept]
    is_flat = flat_all[kept]
    prim = raster.Primitives.empty(kept.size)
    prim.kind[:] = np.where(is_flat, raster.POLYGON_FLAT, raster.POLYGON_TEXTURED)
    prim.verts[:] = verts[kept]
    prim.nverts[:] = nverts[kept]
    prim.cls[:] = np.asarray(cls)[kept]
    prim.z[:] = pc[kept, :, 2].mean(1)
    prim.color[:] = np.where(is_flat[:, None], table.means[t_] * g, g)
    prim.tex[:] = t_
    prim.inv[:] = _texture_maps(cam.K, pc[kept], np.asarray(dims_m)[kept], table.heights[t_], table.widths[t_])
    return prim


_MEANS: dict = {}


@dataclass(frozen=True)
class _TextureTable:
    """The textures' integer ids by name, with each one's :func:`_mean_color` (n, 3) float32,
    height and width (n,) px, so that a view gathers them for all its boxes at once."""

    ids: dict
    means: np.ndarray
    heights: np.ndarray
    widths: np.ndarray
    glows: np.ndarray  # (n,) bool: lights and signs, emissive at night


@lru_cache(maxsize=1)
def _texture_table() -> _TextureTable:
    tex = textures()
    names = list(tex)
    return _TextureTable({name: i for i, name in enumerate(names)},
                         np.stack([_mean_color(tex[name]) for name in names]),
                         np.array([tex[name].shape[0] for name in names], dtype=np.int64),
                         np.array([tex[name].shape[1] for name in names], dtype=np.int64),
                         np.array([name.startswith(("light", "sign")) for name in names]))


@lru_cache(maxsize=1)
def _atlas() -> raster.Atlas:
    """Every texture packed for :func:`raster.draw`, indexed as in :func:`_texture_table`."""
    return raster.pack_atlas(list(textures().values()))


def _mean_color(texture: np.ndarray) -> np.ndarray:
    key = id(texture)
    if key not in _MEANS:
        _MEANS[key] = np.broadcast_to(texture.reshape(-1, texture.shape[-1] if texture.ndim == 3 else 1).mean(0), (3,))
    return _MEANS[key]


def to_uint8(img: np.ndarray, gain: float = 1.0, gamma: float = 1 / 2.2) -> np.ndarray:
    """Linear float RGB -> uint8 RGB with a gamma tone curve."""
    if gain == 1.0:  # img * 1 is img
        x = np.clip(img, 0, 1.0, dtype=np.float32)
    else:
        x = img * np.float32(gain)
        np.clip(x, 0, 1.0, out=x, dtype=np.float32)
    x = cv2.pow(x, gamma)
    return cv2.convertScaleAbs(x, alpha=255.0)
