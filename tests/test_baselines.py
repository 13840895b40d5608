"""Tests of dreyeve.baselines: the centred Gaussian and the streaming mean map."""

from __future__ import annotations

import numpy as np
import pytest

from dreyeve.evaluation import baselines as B
from dreyeve.evaluation import metrics as M


@pytest.mark.parametrize("h, w", [(1080, 1920), (45, 80), (7, 5)])
def test_centre_gaussian_shape_norm_and_centre(h, w):
    g = B.centre_gaussian(h, w)
    assert g.shape == (h, w) and g.dtype == np.float32
    assert np.isfinite(g).all() and g.min() > 0  # the symmetry checks below take NaN for NaN
    assert g.sum(dtype=np.float64) == pytest.approx(1.0, rel=1e-5)
    # symmetric about the image centre and peaked there
    np.testing.assert_allclose(g, g[::-1, :], rtol=1e-6)
    np.testing.assert_allclose(g, g[:, ::-1], rtol=1e-6)
    iy, ix = np.unravel_index(np.argmax(g), g.shape)
    assert abs(iy - (h - 1) / 2) <= 0.5 and abs(ix - (w - 1) / 2) <= 0.5


def test_centre_gaussian_is_stretched_to_the_aspect_ratio():
    # with a narrow sigma (little truncation) the second moments are (s W)^2 and (s H)^2
    h, w, s = 300, 600, 0.08
    g = B.centre_gaussian(h, w, sigma_frac=s).astype(np.float64)
    y = np.arange(h) - (h - 1) / 2
    x = np.arange(w) - (w - 1) / 2
    var_y = (g.sum(axis=1) * y**2).sum()
    var_x = (g.sum(axis=0) * x**2).sum()
    assert np.sqrt(var_x) == pytest.approx(s * w, rel=1e-3)
    assert np.sqrt(var_y) == pytest.approx(s * h, rel=1e-3)
    # the value one sigma from the centre along x is exp(-1/2) of the peak (odd size: exact)
    g = B.centre_gaussian(101, 201, sigma_frac=0.1, normalise="max")
    assert g.max() == pytest.approx(1.0)
    assert g[50, 100 + 20] / g[50, 100] == pytest.approx(np.exp(-0.5 * (20 / 20.1) ** 2), rel=1e-5)


def test_centre_gaussian_arguments():
    with pytest.raises(ValueError):
        B.centre_gaussian(0, 10)
    with pytest.raises(ValueError):
        B.centre_gaussian(10, 10, sigma_frac=0)
    with pytest.raises(ValueError):
        B.centre_gaussian(10, 10, normalise="l2")
    with pytest.raises(TypeError):
        B.centre_gaussian(10, 10, 0.2)  # keyword-only


def test_mean_map_streams_and_normalises():
    rng = np.random.default_rng(0)
    maps = rng.integers(0, 256, size=(9, 12, 16)).astype(np.uint8)
    expected = maps.astype(np.float64).mean(axis=0)
    expected /= expected.sum()

    consumed = []

    def stream():  # a one-shot generator, as when reading runs from disk
        for m in maps:
            consumed.append(1)
            yield m

    got = B.mean_map(stream())
    assert len(consumed) == 9
    assert got.dtype == np.float32 and got.shape == (12, 16)
    np.testing.assert_allclose(got, expected, rtol=1e-6)
    # stacks, a single (N, H, W) array, and a mix give the same result
    np.testing.assert_allclose(B.mean_map(maps), expected, rtol=1e-6)
    np.testing.assert_allclose(
        B.mean_map([maps[:4], maps[4]] + list(maps[5:])), expected, rtol=1e-6
    )
    mx = B.mean_map(maps, normalise="max")
    assert mx.max() == pytest.approx(1.0)
    np.testing.assert_allclose(mx, expected / expected.max(), rtol=1e-6)


def test_mean_map_per_map_weights():
    a = np.zeros((2, 2))
    a[0, 0] = 10.0  # a large map
    b = np.zeros((2, 2))
    b[1, 1] = 1.0  # a small one
    np.testing.assert_allclose(B.mean_map([a, b]), [[10 / 11, 0], [0, 1 / 11]], rtol=1e-6)
    np.testing.assert_allclose(B.mean_map([a, b], per_map="sum"), [[0.5, 0], [0, 0.5]], rtol=1e-6)


def test_mean_map_errors():
    with pytest.raises(ValueError):
        B.mean_map([])
    with pytest.raises(ValueError):
        B.mean_map([np.ones((2, 2)), np.ones((2, 3))])
    with pytest.raises(ValueError):
        B.mean_map([np.zeros((2, 2))])  # nothing to normalise
    with pytest.raises(ValueError):
        B.mean_map([np.ones(4)])
    with_nan = np.ones((2, 2))
    with_nan[0, 1] = np.nan  # a NaN is refused, never averaged into a NaN map
    with pytest.raises(ValueError):
        B.mean_map([np.ones((2, 2)), with_nan])
    with pytest.raises(ValueError):
        B.mean_map([with_nan], normalise="max")


def test_baselines_in_the_metrics():
    # the mean map of a set of maps is its own IG baseline: IG(B, B) = 0, and it correlates
    # with the maps better than a mismatched Gaussian
    rng = np.random.default_rng(1)
    h, w = 40, 60
    yy, xx = np.mgrid[0:h, 0:w]
    maps = [
        np.exp(-((yy - 12 - rng.normal()) ** 2 + (xx - 45 - rng.normal()) ** 2) / 20)
        for _ in range(10)
    ]
    bm = B.mean_map(iter(maps))
    bg = B.centre_gaussian(h, w)
    assert M.ig(maps[0], bm, bm) == 0.0
    assert M.cc(maps[0], bm) > M.cc(maps[0], bg)
