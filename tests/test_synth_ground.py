"""The synthetic world's ground and sky passes against the passes they replaced, byte for byte.

The previous passes (broadcast numpy expressions, one temporary per operation) are kept below as
a reference, verbatim but for their names; the new ones compute the same float32 operations in
the same order in place, plane by plane. Their images, depths and labels must be the same
bytes: roof views (whole rows of ground) and glasses views turned and rolled (a slanted
horizon, ground and sky sharing rows), day and night (the headlights' pool), dry and rainy,
the three landscapes, at the generator's scale. ``tests/test_synth_render.py`` does the same
for the boxes, ``benchmarks/bench_synth.py`` for every file of a generated sample.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dreyeve.synth import rig
from dreyeve.synth import render as R
from dreyeve.synth.motion import simulate_motion
from dreyeve.synth.render import (_MAT_CLASS, _MAT_COARSE, _MAT_COLOR, _MAT_FINE, SKY, Rays, look_of,
                                  textures)
from dreyeve.synth.world import build_world

# ------------------------------------------------------- the previous passes (reference)


def _ref_render_ground(img, depth, lab, world, cam, look, tex, rays_all, az_all,
                       dz_all, ground_all, rows_ground, fog_col, headlights: bool) -> None:
    h, w = cam.size
    Rf = cam.R.astype(np.float32)
    C = cam.C.astype(np.float32)
    r0 = int(rows_ground[0])  # ground occupies rows r0..h-1 (rows below the horizon)
    sl = slice(r0 * w, h * w)
    rays_c, az_pix = rays_all[sl], az_all[r0:]
    hh = h - r0
    dz = dz_all[r0:]
    ground = ground_all[r0:]
    tg = -C[2] / np.minimum(dz, np.float32(-1e-3))  # z-depth of the ground hit (rays have z = 1)
    gx = C[0] + tg * (rays_c @ Rf[:, 0]).reshape(hh, w)
    gy = C[1] + tg * (rays_c @ Rf[:, 1]).reshape(hh, w)
    dep = np.where(ground, tg, np.float32(1e4))
    res = world.raster_res
    rh_, rw_ = world.raster.shape
    mx = np.clip((gx - np.float32(world.raster_origin[0])) * np.float32(1 / res), -10, rw_ + 10)
    my = np.clip((np.float32(world.raster_origin[1]) - gy) * np.float32(1 / res), -10, rh_ + 10)
    mat = cv2.remap(world.raster, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                    borderValue=int(world.default_material))
    # Texture coordinates relative to a texture period near the camera, so that they stay
    # within OpenCV's 16-bit remap range; BORDER_WRAP does the modulo.
    ox = np.float32(np.floor(cam.C[0] / 20.48) * 20.48)
    oy = np.float32(np.floor(cam.C[1] / 20.48) * 20.48)
    lx = np.clip(np.where(ground, gx - ox, 0), -1200, 1200)
    ly = np.clip(np.where(ground, gy - oy, 0), -1200, 1200)
    fine = cv2.remap(tex["fine"], lx * np.float32(25.0), ly * np.float32(25.0), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_WRAP)
    cox = np.float32(np.floor(cam.C[0] / 128.0) * 128.0) - ox
    coy = np.float32(np.floor(cam.C[1] / 128.0) * 128.0) - oy
    coarse = cv2.remap(tex["coarse"], (lx - cox) * np.float32(2.0), (ly - coy) * np.float32(2.0), cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_WRAP)
    # Fade the fine texture where a pixel covers more than its detail (footprint > ~5 cm).
    fine_w = np.clip(1.5 - dep * np.float32(20.0 / cam.K[0, 0]), 0.0, 1.0)
    lum = 1.0 + cv2.LUT(mat, _MAT_FINE) * fine * fine_w + cv2.LUT(mat, _MAT_COARSE) * coarse
    np.clip(lum, 0.2, 2.0, out=lum)
    fog_keep = np.exp(dep * np.float32(-1.0 / look.fog_m))
    if look.night and headlights:
        pool = 0.5 * np.exp(-dep / 18.0) * np.exp(-(az_pix / 0.45) ** 2) / max(look.ambient, 0.05)
        lum *= 1.0 + pool.astype(np.float32)
    part = cv2.LUT(cv2.merge([mat, mat, mat]), _MAT_COLOR) * (lum * fog_keep)[..., None]
    part += fog_col * (1 - fog_keep)[..., None]
    img[r0:] = part
    depth[r0:] = dep
    if lab is not None:
        lab[r0:] = np.where(ground, cv2.LUT(mat, _MAT_CLASS), np.uint8(SKY))


def _ref_render_sky(img, cam, look, tex, norms_all, az_all, dz_all, ground_all,
                    rows_sky) -> None:
    h, w = cam.size
    r1 = int(rows_sky[-1]) + 1  # sky occupies rows 0..r1-1
    norms, az_pix = norms_all[: r1 * w], az_all[:r1]
    dz = dz_all[:r1]
    el = np.arcsin(np.clip(dz / norms.reshape(r1, w), -1, 1))
    course = float(np.arctan2(cam.R[2, 0], cam.R[2, 1]))
    g = np.clip(el / 0.6, 0, 1)
    su = np.mod((az_pix + course) * (4096 / (2 * np.pi)), 1024).astype(np.float32)
    sv = np.clip(el * 400, 0, 255).astype(np.float32)
    cl = cv2.remap(tex["sky"], su, sv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    cloud = (1 - look.cloud * 0.8) + look.cloud * 1.6 * cl
    scale = (0.9 if not look.night else 2.0) / max(look.ambient, 0.3)
    top = np.array(look.sky_top, np.float32) * scale
    hor = np.array(look.sky_horizon, np.float32) * scale
    sky_img = (hor + (top - hor) * g[..., None]) * cloud[..., None]
    sky = ~ground_all[:r1]
    np.copyto(img[:r1], sky_img, where=sky[..., None])


def _ref_tint(img, look) -> None:
    img *= np.array(look.tint, np.float32) * np.float32(look.ambient)


# ------------------------------------------------------------------------------------ tests


def _background(world, cam, *, labels: bool, headlights: bool, passes):
    """The ground, the sky and the tint of a view as :func:`render_view` draws them (no boxes),
    with ``passes`` = (ground, sky, tint)."""
    render_ground, render_sky, tint = passes
    h, w = cam.size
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
        render_ground(img, depth, lab, world, cam, look, textures(), rays_all, az_all, dz_all, ground_all,
                      rows_ground, fog_col, headlights)
    if rows_sky.size:
        render_sky(img, cam, look, textures(), norms_all, az_all, dz_all, ground_all, rows_sky)
    tint(img, look)
    return img, lab, depth, rows_ground, rows_sky


_NEW = (R._render_ground, R._render_sky, R._tint)
_REF = (_ref_render_ground, _ref_render_sky, _ref_tint)


def _same(a, b) -> bool:
    return a is None and b is None or (a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes())


# 1 Countryside evening sunny, 2 Highway morning cloudy, 13 Downtown night rainy, 41 Highway night
@pytest.mark.parametrize("run", [1, 2, 13, 41])
def test_ground_and_sky_equal_the_previous_byte_for_byte(run):
    n = 4
    motion = simulate_motion(run, n, 3)
    world = build_world(motion, 3)
    roof_size, etg_size = rig.sizes(0.25)
    rng = np.random.default_rng(run)
    shared_rows = whole_rows = 0
    for f in range(n):
        t = f / 25.0
        yaw, pitch, roll = rng.normal(0.0, 0.2, 3)
        views = [(rig.roof_camera(motion, t, roof_size), True, True),
                 (rig.etg_camera(motion, t, yaw, pitch, roll, etg_size), False, True),
                 (rig.etg_camera(motion, t, -yaw, 0.3, 0.25, etg_size), True, False)]
        for k, (cam, labels, headlights) in enumerate(views):
            new = _background(world, cam, labels=labels, headlights=headlights, passes=_NEW)
            old = _background(world, cam, labels=labels, headlights=headlights, passes=_REF)
            assert all(_same(a, b) for a, b in zip(new[:3], old[:3])), f"run {run} frame {f} view {k}"
            rows_ground, rows_sky = new[3], new[4]
            if rows_ground.size and rows_sky.size:
                if rows_ground[0] <= rows_sky[-1]:
                    shared_rows += 1
                else:
                    whole_rows += 1
    assert shared_rows and whole_rows  # both layouts of the horizon were drawn


def test_sky_azimuth_wrap_equals_numpy_mod():
    """The sky's texture column (:func:`_mod_1024`) against ``np.mod(x, 1024)``
    on float32: random values over the range the sky uses and beyond, multiples of 1024, their
    float32 neighbours, values just below zero and signed zeros."""
    rng = np.random.default_rng(0)
    x = np.concatenate([
        rng.uniform(-6000, 6000, 2_000_000), rng.uniform(-2, 2, 200_000),
        -np.logspace(-30, 3.5, 20_000), np.logspace(-30, 3.5, 20_000),
        np.arange(-8, 9) * 1024.0, [0.0, -0.0],
    ]).astype(np.float32)
    x = np.concatenate([x, np.nextafter(x, np.float32(np.inf)), np.nextafter(x, np.float32(-np.inf))])
    expect = np.mod(x, 1024)
    got = x.copy()
    R._mod_1024(got)
    assert got.dtype == expect.dtype == np.float32
    assert got.tobytes() == expect.tobytes()
