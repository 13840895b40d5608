"""dreyeve.foveation: the fast path against the straightforward reference of
``foveation_reference.py``, the toolbox's steps one by one, the fixation conventions and the
argument checks."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest
from foveation_reference import (
    base_map_ref,
    blending_table_ref,
    expand_ref,
    foveate_ref,
    reduce_ref,
    resolution_map_ref,
)

from dreyeve.foveation import (
    blending_table,
    clip_kept_resolution,
    foveate,
    foveate_map,
    half_resolution_px,
    kept_resolution,
    pyramid_shapes,
    resolution_map,
    top_fixations,
)
from dreyeve.foveation.codec import block_support
from dreyeve.foveation.pyramid import expand, pyramid, reduce_planes, support_threshold

BUILDS = [pytest.param(5, "1.0.5", id="1.0.5-5-levels"), pytest.param(8, "source", id="source-8"),
          pytest.param(5, "symmetric", id="symmetric-5")]


def _texture(shape, seed=0, sigma=1.0):
    """A (H, W, 3) uint8 smooth-noise image with a horizontal gradient."""
    rng = np.random.default_rng(seed)
    noise = rng.integers(0, 256, (*shape, 3), dtype=np.uint8)
    img = cv2.GaussianBlur(noise, (0, 0), sigma).astype(np.float64)
    img = 0.7 * img + 0.3 * np.linspace(0, 255, shape[1])[None, :, None]
    return np.clip(img, 0, 255).astype(np.uint8)


def _fixations(kind, shape, seed=0):
    rng = np.random.default_rng(seed)
    h, w = shape
    if kind == "scattered":
        return np.c_[rng.integers(0, w + 1, 25), rng.integers(0, h + 1, 25)]
    return np.c_[rng.integers(w // 2 - 12, w // 2 + 12, 25), rng.integers(h // 2 - 6, h // 2 + 6, 25)]


def _agree(a, b, levels=3, share=0.999):
    return np.mean(np.abs(a.astype(np.int64) - b) <= levels) >= share


# --- fast path against the reference ---------------------------------------------------------


@pytest.mark.parametrize("levels, variant", BUILDS)
@pytest.mark.parametrize("kind", ["scattered", "clustered"])
@pytest.mark.parametrize("blending", ["blocks", "dense"])
def test_fast_path_agrees_with_reference(levels, variant, kind, blending):
    shape = (256, 384)
    img = _texture(shape, seed=levels)
    fix = _fixations(kind, shape, seed=levels)
    fast = foveate(img, fix, levels=levels, expand=variant, blending=blending)
    ref = foveate_ref(img, fix, levels=levels, expand=variant, blending=blending)
    assert fast.shape == img.shape and fast.dtype == np.uint8
    assert _agree(fast, ref)
    assert np.array_equal(fast, ref)  # both are integer pipelines: they agree bit for bit


@pytest.mark.parametrize("levels, variant", [(5, "1.0.5"), (5, "source"), (8, "1.0.5")])
def test_integer_pipeline_matches_reference_bit_for_bit_on_odd_sizes(levels, variant):
    shape = (263, 291)
    img = _texture(shape, seed=3)
    fix = _fixations("scattered", shape, seed=4)
    fast = foveate(img, fix, levels=levels, expand=variant)
    assert np.array_equal(fast, foveate_ref(img, fix, levels=levels, expand=variant))


def test_block_restricted_blending_skips_the_toolboxs_pixels():
    shape = (160, 288)
    fix = np.array([[245, 43], [184, 49], [147, 6]])
    r = resolution_map(shape, fix)
    skipped = []
    for n in range(4):
        s = 1 << n
        support = r[::s, ::s][:shape[0] >> n, :shape[1] >> n] >= support_threshold(n)
        inside = block_support(r, n)
        assert not (inside & ~support).any()
        skipped.append(int((support & ~inside).sum()))
    assert sum(skipped) > 0, skipped  # this set has mask pixels outside the blended blocks
    img = _texture(shape, seed=5, sigma=0.6)
    blocks = foveate(img, fix, blending="blocks")
    dense = foveate(img, fix, blending="dense")
    assert not np.array_equal(blocks, dense)
    assert np.abs(blocks.astype(int) - dense).max() <= 3
    assert np.array_equal(blocks, foveate_ref(img, fix, blending="blocks"))
    assert np.array_equal(dense, foveate_ref(img, fix, blending="dense"))


@pytest.mark.parametrize("share", [0.0, 2.0], ids=["whole-boxes", "pixel-by-pixel"])
def test_both_blend_paths_agree_with_reference(monkeypatch, share):
    from dreyeve.foveation import codec

    monkeypatch.setattr(codec, "_DENSE_BLEND_SHARE", share)
    shape = (160, 288)
    img = _texture(shape, seed=12)
    for fix in (np.array([[245, 43], [184, 49], [147, 6]]), _fixations("scattered", shape, 13),
                _fixations("clustered", shape, 14)):
        for blending in ("blocks", "dense"):
            assert np.array_equal(foveate(img, fix, blending=blending),
                                  foveate_ref(img, fix, blending=blending))
    r = resolution_map(shape, np.array([[245, 43], [184, 49], [147, 6]]))
    assert sum(int((~block_support(r, n) & (r[::1 << n, ::1 << n][:shape[0] >> n,
               :shape[1] >> n] >= support_threshold(n))).sum()) for n in range(4)) > 0


# --- resolution map ---------------------------------------------------------------------------


def test_resolution_map_values_at_known_distances():
    # 64 columns over 64 degrees, halfres 8 degrees: h = 8 px exactly
    kw = dict(halfres=8.0, maparc=64.0)
    assert half_resolution_px(64, **kw) == 8.0
    x, y = 20, 30
    mat = resolution_map((64, 64), [[x, y]], **kw)
    trunc = resolution_map((64, 64), [[x, y]], rounding="truncate", **kw)
    assert mat[y, x] == 255 and trunc[y, x] == 255  # e = 0
    assert mat[y, x + 8] == 128 and mat[y - 8, x] == 128  # e = h: 127.5, MATLAB rounds up
    assert trunc[y, x + 8] == 127 and trunc[y + 8, x] == 127  # the C++ truncates
    assert mat[y + 3, x + 4] == round(255 * 8 / 13)  # e = 5: 156.9
    # the experiment's parameters: 960 columns over 230.8 deg, halfres 2.3 deg
    h = half_resolution_px(960)
    assert h == pytest.approx(9.5667, abs=1e-4)
    m = resolution_map((540, 960), [[400, 200]])
    for e in (0, 1, 10, 100):
        assert m[200, 400 + e] == int(np.floor(255 * h / (h + e) + 0.5))


def test_resolution_map_matches_the_canvas_construction():
    for shape in [(540, 960), (97, 130), (33, 47)]:
        for seed in range(3):
            fix = _fixations("scattered", shape, seed)
            for rounding in ("matlab", "truncate"):
                fast = resolution_map(shape, fix, rounding=rounding)
                assert np.array_equal(fast, resolution_map_ref(shape, fix, 2.3, 230.8, rounding))


def test_pasted_max_of_two_fixations():
    shape = (64, 96)
    a, b = [10, 12], [70, 50]
    both = resolution_map(shape, [a, b])
    assert np.array_equal(both, np.maximum(resolution_map(shape, [a]),
                                           resolution_map(shape, [b])))
    assert both[12, 10] == 255 and both[50, 70] == 255
    # a copy spans height/2 - 1 rows above its centre and height/2 below (columns alike):
    # outside every copy the map is 0
    corner = resolution_map(shape, [[0, 0]])
    assert corner[0, 48] > 0 and corner[0, 49] == 0
    assert corner[32, 0] > 0 and corner[33, 0] == 0
    far = resolution_map(shape, [[95, 63]])
    assert far[63, 95 - 47] > 0 and far[63, 95 - 48] == 0
    assert far[63 - 31, 95] > 0 and far[63 - 32, 95] == 0
    # the one-pixel margin of the original canvas: a centre at x = width is accepted
    edge = resolution_map(shape, [[96, 20]])
    assert edge[20, 95] == int(np.floor(255 * half_resolution_px(96) /
                                        (half_resolution_px(96) + 1) + 0.5))
    assert np.array_equal(base_map_ref(shape, 2.3, 230.8, "matlab"),
                          resolution_map(shape, [[47, 31]]))


def test_kept_resolution_statistics():
    half = np.zeros((4, 6), np.uint8)
    half[:2] = 128
    half[2:] = 127
    assert kept_resolution(half) == pytest.approx((128 + 127) / 2 / 255)
    assert kept_resolution(half, statistic="rounded") == 0.5
    assert kept_resolution(np.full((3, 3), 255, np.uint8)) == 1.0
    assert kept_resolution(np.zeros((3, 3), np.uint8), statistic="rounded") == 0.0
    r = resolution_map((540, 960), _fixations("clustered", (540, 960)))
    mean, rounded = kept_resolution(r), kept_resolution(r, statistic="rounded")
    assert 0 < rounded < mean < 0.2
    assert clip_kept_resolution([0.2, 0.4, 0.6]) == pytest.approx(0.4)
    with pytest.raises(ValueError, match="per_frame"):
        clip_kept_resolution([])
    with pytest.raises(TypeError, match="resolution_map"):
        kept_resolution(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="statistic"):
        kept_resolution(half, statistic="median")


# --- pyramid, expand, blending tables ---------------------------------------------------------


def test_blending_table_end_points_and_band():
    for level in range(8):
        t = blending_table(level)
        assert t.shape == (256,) and t.dtype == np.uint8
        assert t[0] == 0 and t[255] == 255
        assert np.all(np.diff(t.astype(int)) >= 0)
        p = np.arange(256)
        # 0 below CF_{l+1} (p / 255 < 2^-(l+1)), 255 from CF_l (p / 255 >= 2^-l) up
        assert np.all(t[p < 255 / 2 ** (level + 1)] == 0)
        assert np.all(t[p >= 255 / 2 ** level] == 255)
        assert np.array_equal(t, blending_table_ref(level))
    assert support_threshold(0) == 128 and support_threshold(3) == 16


def test_pyramid_sizes_halve_by_floor():
    assert pyramid_shapes((540, 960), 8) == [(540, 960), (270, 480), (135, 240), (67, 120),
                                             (33, 60), (16, 30), (8, 15), (4, 7)]
    img = _texture((263, 291), seed=1)
    levels = pyramid(img, 5)
    assert [lv.shape for lv in levels] == [(263, 291, 3), (131, 145, 3), (65, 72, 3),
                                           (32, 36, 3), (16, 18, 3)]
    for n in range(1, 5):
        for c in range(3):
            assert np.array_equal(levels[n][..., c], reduce_ref(levels[n - 1][..., c]))


def test_reduce_rounds_and_clamps():
    a = np.array([[0, 0, 255, 0, 7]], np.uint8).repeat(3, axis=0)
    out = reduce_planes(a[None])[0]
    # three equal rows weigh 1 + 2 + 1 = 4; output column 0 reads columns 0..2:
    # (0 + 2*0 + 255) * 4 = 1020 -> (1020 + 8) >> 4 = 64 (63.75 rounded)
    # output column 1 reads columns 2..4 (odd width, no clamp): (255 + 0 + 7) * 4 = 1048 -> 66
    assert out.shape == (1, 2) and out.tolist() == [[64, 66]]
    # even sizes: row and column 2 clamp to the last, which then weighs 2 + 1 = 3:
    # 10 * 1 + 20 * 3 + 30 * 3 + 250 * 9 = 2410 -> (2410 + 8) >> 4 = 151
    b = np.array([[10, 20], [30, 250]], np.uint8)
    assert reduce_planes(b[None])[0].tolist() == [[151]]


@pytest.mark.parametrize("variant", ["1.0.5", "source", "symmetric"])
@pytest.mark.parametrize("dest", [(12, 16), (13, 17), (12, 17)])
def test_expand_matches_the_scan_loops(variant, dest):
    rng = np.random.default_rng(7)
    src = rng.integers(0, 256, (dest[0] // 2, dest[1] // 2), dtype=np.uint8)
    fast = expand(src[None], dest, variant)[0]
    # the reference runs the C++ loops on the column-major (transposed) buffer, as the MEX file
    # hands it over; only the 1.0.5 build's loops give another image on the row-major buffer
    assert np.array_equal(fast, expand_ref(src.T.copy(), dest[1], dest[0], variant).T)
    row_major = expand_ref(src, dest[0], dest[1], variant)
    assert np.array_equal(fast, row_major) == (variant != "1.0.5")
    flat = expand(np.full((1, *src.shape), 77, np.uint8), dest, variant)
    assert np.all(flat == 77)


#: The compiled SVIS 1.0.5 MEX file's ``SVIS::ExpandOdd`` (the original experiment's
#: ``svismex.mexa64``, run once through stub MATLAB libraries, docs/decisions.md 2026-12-23) on a
#: (4, 5) source into an (8, 11) destination, both in the C++'s own buffer layout (x fast).
MEX_EXPAND_SOURCE = [[147, 124, 145, 133, 110], [111, 134, 117, 107, 75],
                     [134, 148, 144, 162, 138], [173, 101, 59, 124, 182]]
MEX_EXPAND_RESULT = [[139, 139, 131, 130, 136, 135, 134, 122, 115, 115, 115],
                     [139, 139, 131, 130, 136, 135, 134, 122, 115, 115, 115],
                     [125, 125, 129, 129, 130, 130, 126, 118, 106, 106, 106],
                     [124, 124, 127, 130, 129, 128, 121, 116, 102, 102, 102],
                     [128, 128, 132, 138, 136, 133, 133, 131, 121, 121, 121],
                     [135, 135, 138, 131, 135, 133, 140, 142, 143, 143, 143],
                     [155, 155, 139, 125, 113, 110, 122, 140, 152, 152, 152],
                     [155, 155, 139, 125, 113, 110, 122, 140, 152, 152, 152]]


def test_the_1_0_5_expand_is_the_compiled_builds():
    """The C++ buffer is the MATLAB image's transpose (width = the image's rows): our image is
    the source's transpose, and so is the result."""
    source = np.array(MEX_EXPAND_SOURCE, np.uint8)
    result = np.array(MEX_EXPAND_RESULT, np.uint8)
    assert np.array_equal(expand_ref(source, 8, 11, "1.0.5"), result)
    ours = expand(source.T.copy()[None], (11, 8), "1.0.5")[0]
    assert np.array_equal(ours, result.T)
    assert not np.array_equal(expand(source.T.copy()[None], (11, 8), "symmetric")[0], result.T)


def _mex_frame(shape, seed):
    """(H, W, 3) uint8: 3/4 uniform noise plus 1/4 a horizontal ramp, integers only."""
    rng = np.random.default_rng(seed)
    noise = rng.integers(0, 256, (*shape, 3), dtype=np.uint16)
    ramp = (np.arange(shape[1], dtype=np.uint16) * 255 // max(shape[1] - 1, 1))[None, :, None]
    return ((3 * noise + ramp) // 4).astype(np.uint8)


def _mex_fixations(kind, shape, seed):
    rng = np.random.default_rng(seed)
    h, w = shape
    if kind == "scattered":
        return np.c_[rng.integers(0, w + 1, 25), rng.integers(0, h + 1, 25)]
    return np.c_[rng.integers(w // 2 - 40, w // 2 + 40, 25),
                 rng.integers(h // 2 - 20, h // 2 + 20, 25)]


#: sha256 (first 32 hex digits) of the compiled 1.0.5 MEX file's codec output (each channel
#: through ``sviscodec``/``svissetresmap``/``svisencode(c, rows / 2, cols / 2)`` as the
#: original's ``filter_given_resmap.m`` calls them, with our resolution map) on
#: ``_mex_frame(shape, seed)`` with 25 fixations of ``_mex_fixations``.
MEX_CODEC_SHA256 = {
    ((540, 960), 3, "scattered"): "f858bd694a3a472da82fed1a1becbf44",
    ((540, 960), 3, "clustered"): "1861fb1d128b3fc93fe3edb29af0a418",
    ((67, 101), 4, "scattered"): "213e6b709a8d27a154f27b2b7a62f212",
    ((67, 101), 4, "clustered"): "1a3dd0951d84fc6cec15acff0a1e46e1",
}


@pytest.mark.parametrize(("shape", "seed", "kind"), list(MEX_CODEC_SHA256))
def test_the_default_foveation_is_the_compiled_builds_output(shape, seed, kind):
    import hashlib

    out = foveate(_mex_frame(shape, seed), _mex_fixations(kind, shape, seed))
    assert hashlib.sha256(out.tobytes()).hexdigest()[:32] == MEX_CODEC_SHA256[(shape, seed, kind)]


def test_the_expands_differ():
    rng = np.random.default_rng(8)
    src = rng.integers(0, 256, (1, 8, 8), dtype=np.uint8)
    old, new = expand(src, (16, 16), "1.0.5"), expand(src, (16, 16), "source")
    assert not np.array_equal(old, new)
    assert not np.array_equal(old, expand(src, (16, 16), "symmetric"))
    # the build's result depends on the orientation: the transposed source is not expanded
    # into the transposed result (the symmetric reading and the later source's are)
    assert not np.array_equal(expand(src.transpose(0, 2, 1).copy(), (16, 16), "1.0.5"),
                              old.transpose(0, 2, 1))
    for variant in ("symmetric", "source"):
        assert np.array_equal(expand(src.transpose(0, 2, 1).copy(), (16, 16), variant),
                              expand(src, (16, 16), variant).transpose(0, 2, 1))
    assert np.array_equal(new[0, 1:15:2, 1:15:2], src[0, :7, :7])  # source pixel j at 2j + 1


# --- the effect of foveation ------------------------------------------------------------------


def _band_energy(img, sigma):
    """Per-pixel energy of the grey image's difference of Gaussians (sigma, 2 sigma)."""
    g = img.astype(np.float64).mean(axis=2)
    return (cv2.GaussianBlur(g, (0, 0), sigma) - cv2.GaussianBlur(g, (0, 0), 2 * sigma)) ** 2


def test_fovea_keeps_the_centre_and_blurs_with_eccentricity():
    shape = (270, 480)
    rng = np.random.default_rng(9)  # broadband texture: noise at three scales
    tex = sum(cv2.GaussianBlur(rng.normal(0, 1, (*shape, 3)), (0, 0), s) * s for s in (0.5, 2, 6))
    img = np.clip(128 + 40 * tex / tex.std(), 0, 255).astype(np.uint8)
    fix = np.array([[240, 135], [60, 40]])
    out = foveate(img, fix)
    for x, y in fix:
        assert np.array_equal(out[y, x], img[y, x])
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]]
    ecc = np.minimum(np.hypot(xx - 240, yy - 135), np.hypot(xx - 60, yy - 40))
    rings = [(ecc >= a) & (ecc < b) for a, b in [(0, 3), (6, 12), (20, 40), (60, 90), (120, 200)]]

    def kept(sigma):
        e_in, e_out = _band_energy(img, sigma), _band_energy(out, sigma)
        return [e_out[r].mean() / e_in[r].mean() for r in rings]

    coarse, fine = kept(3.0), kept(0.7)
    assert all(a > b for a, b in zip(coarse, coarse[1:], strict=False)), coarse
    assert fine[0] > 0.5 and fine[2] < 0.01 and fine[-1] < 0.001, fine
    err = np.abs(out.astype(np.int64) - img).mean(axis=2)
    err = [err[r].mean() for r in rings]
    assert all(a < b for a, b in zip(err, err[1:], strict=False)), err
    empty = foveate(img, np.empty((0, 2)))  # no fixation: the top level everywhere
    fine_empty = _band_energy(empty, 0.7).mean()
    assert fine_empty < 0.001 * _band_energy(img, 0.7).mean()
    assert fine_empty < _band_energy(out, 0.7).mean()


def test_deterministic_and_input_untouched():
    img = _texture((160, 288), seed=10)
    copy = img.copy()
    fix = _fixations("scattered", (160, 288))
    a, b = foveate(img, fix), foveate(img, fix)
    assert np.array_equal(a, b) and np.array_equal(img, copy)
    assert np.array_equal(a, foveate_map(img, resolution_map((160, 288), fix)))
    view = np.asfortranarray(img)  # any memory layout
    assert np.array_equal(foveate(view, fix), a)


@pytest.mark.slow
def test_figure_of_one_frame():
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dreyeve.foveation.plots import foveation_panels

    img = _texture((64, 96))
    fig = foveation_panels(img, [[40, 30]], attention=np.ones((64, 96)), levels=4)
    assert len(fig.axes) == 4
    plt.close(fig)


# --- fixations from a map ---------------------------------------------------------------------


def test_top_fixations_order_and_conventions():
    m = np.array([[0, 5, 3, 0],
                  [5, 0, 9, 3],
                  [0, 3, 0, 5]], np.uint8)
    # 9 first; the three 5s in column-major order: (r1, c0), (r0, c1), (r2, c3); then the 3s
    got = top_fixations(m, 6, offset="none")
    assert got.tolist() == [[2, 1], [0, 1], [1, 0], [3, 2], [1, 2], [2, 0]]
    rows = top_fixations(m, 4, offset="none", tie_order="row-major")
    assert rows.tolist() == [[2, 1], [1, 0], [0, 1], [3, 2]]
    assert np.array_equal(top_fixations(m, 6), got + 1)  # MATLAB: right of and below


@pytest.mark.parametrize("dtype", [np.uint8, np.int16, np.float32, np.float64])
def test_top_fixations_equal_a_stable_descending_sort(dtype):
    rng = np.random.default_rng(11)
    m = (rng.integers(-3, 4, (23, 31)) if dtype != np.uint8 else
         rng.integers(0, 4, (23, 31))).astype(dtype)
    for k in (1, 25, 200, m.size):
        order = np.argsort(-m.T.ravel().astype(np.float64), kind="stable")[:k]  # MATLAB sort
        cols, rows = np.divmod(order, m.shape[0])
        assert np.array_equal(top_fixations(m, k, offset="none"), np.c_[cols, rows])


def test_top_fixations_feed_foveate_with_the_matlab_offset():
    m = np.zeros((64, 96), np.float32)
    m[20, 30] = 1.0
    m[63, 95] = 0.5  # a maximum in the last row and column: centre (96, 64), off the frame
    fix = top_fixations(m, 2)
    assert fix.tolist() == [[31, 21], [96, 64]]
    r = resolution_map((64, 96), fix, halfres=2.3, maparc=23.0)
    assert r[21, 31] == 255 and r[20, 30] < 255
    foveate(_texture((64, 96)), fix)  # accepted


# --- argument checks --------------------------------------------------------------------------


def test_inputs_are_validated_with_clear_errors():
    img = _texture((64, 96))
    ok = np.array([[10, 10]])
    with pytest.raises(TypeError, match="image"):
        foveate(img.astype(np.float32), ok)
    with pytest.raises(TypeError, match="image"):
        foveate(img.tolist(), ok)
    with pytest.raises(ValueError, match="image"):
        foveate(img[..., 0], ok)
    with pytest.raises(ValueError, match="image"):
        foveate(np.zeros((64, 96, 4), np.uint8), ok)
    with pytest.raises(ValueError, match="fixations"):
        foveate(img, np.array([10, 10]))
    with pytest.raises(ValueError, match="fixations"):
        foveate(img, np.zeros((2, 3)))
    with pytest.raises(TypeError, match="fixations"):
        foveate(img, np.array([[True, False]]))
    with pytest.raises(ValueError, match="fixations"):
        foveate(img, [[np.nan, 3.0]])
    for bad in ([97, 10], [10, 65], [-1, 10]):  # rejected, not clipped
        with pytest.raises(ValueError, match="outside"):
            foveate(img, [bad])
    with pytest.raises(ValueError, match="levels"):
        foveate(img, ok, levels=8)  # top level 0x0
    with pytest.raises(ValueError, match="levels"):
        foveate(img, ok, levels=1)
    with pytest.raises(ValueError, match="expand"):
        foveate(img, ok, expand="even")
    with pytest.raises(ValueError, match="blending"):
        foveate(img, ok, blending="sparse")
    with pytest.raises(ValueError, match="rounding"):
        foveate(img, ok, rounding="floor")
    with pytest.raises(ValueError, match="halfres"):
        foveate(img, ok, halfres=0)
    with pytest.raises(TypeError, match="resolution_map"):
        foveate_map(img, np.zeros((64, 96)))
    with pytest.raises(ValueError, match="resolution_map"):
        foveate_map(img, np.zeros((64, 95), np.uint8))
    with pytest.raises(ValueError, match="shape"):
        resolution_map((0, 5), ok)
    with pytest.raises(ValueError, match="k"):
        top_fixations(np.zeros((4, 4)), 0)
    with pytest.raises(ValueError, match="saliency_map"):
        top_fixations(np.full((4, 4), np.nan))
    with pytest.raises(ValueError, match="saliency_map"):
        top_fixations(np.zeros(16))
    with pytest.raises(ValueError, match="offset"):
        top_fixations(np.zeros((4, 4)), 2, offset="plus-one")
    # real coordinates round to the nearest pixel, halves away from zero
    assert np.array_equal(resolution_map((64, 96), [[10.5, 3.49]]),
                          resolution_map((64, 96), [[11, 3]]))


def test_variant_change_counts_the_moved_pixels():
    from dreyeve.foveation import variant_change

    img = _texture((64, 96), seed=3, sigma=0.5)
    fix = _fixations("scattered", (64, 96), seed=3)
    same = variant_change(img, fix, expand="1.0.5", against="1.0.5")
    assert same == {"changed": 0.0, "over_3": 0.0, "left_over_3": 0.0, "max": 0.0,
                    "mean_abs": 0.0}
    moved = variant_change(img, fix)  # the build against the earlier symmetric reading
    d = np.abs(foveate(img, fix).astype(int) - foveate(img, fix, expand="symmetric"))
    assert moved["changed"] == np.mean(d > 0) > 0
    assert moved["max"] == d.max() and moved["over_3"] == np.mean(d > 3)


@pytest.mark.skipif(not os.environ.get("DREYEVE_SVIS_MEX"),
                    reason="DREYEVE_SVIS_MEX names no copy of the original's svismex.mexa64")
def test_foveate_is_the_mex_files_output_bit_for_bit():
    """Against the compiled 1.0.5 MEX file itself (``tests/svis_mex.py``): its ExpandOdd on
    random buffers of many sizes, and the whole codec on noise frames and on frames with flat
    regions and hard edges, even and odd sizes, scattered and clustered fixations."""
    from svis_mex import SvisMex

    mex = SvisMex(os.environ["DREYEVE_SVIS_MEX"])
    rng = np.random.default_rng(12)
    for _ in range(40):
        h, w = (int(v) for v in rng.integers(4, 40, 2))
        src = rng.integers(0, 256, (h // 2, w // 2), dtype=np.uint8)
        assert np.array_equal(expand(src.T.copy()[None], (w, h), "1.0.5")[0].T,
                              mex.expand_odd(src, (h, w)))
    for shape, seed in (((540, 960), 3), ((67, 101), 4), ((270, 480), 5)):
        frames = [_mex_frame(shape, seed)]
        blocks = np.kron(rng.integers(0, 256, (shape[0] // 9 + 1, shape[1] // 13 + 1, 3)),
                         np.ones((9, 13, 1)))[:shape[0], :shape[1]].astype(np.uint8)
        frames.append(blocks)  # flat patches with hard edges
        for img in frames:
            for kind in ("scattered", "clustered"):
                fix = _mex_fixations(kind, shape, seed)
                ours = foveate(img, fix)
                assert np.array_equal(ours, mex.foveate_map(img, resolution_map(shape, fix)))
