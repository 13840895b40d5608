"""The synthetic cameras' tone curve and sensor noise.

The tone curve must give the bytes of the code it replaced (kept below verbatim but for its
name: the gain multiplied in even when it is 1). The sensor noise (:mod:`dreyeve.synth.sensor`)
must have the distribution of the noise it replaced, ``cv2.randn`` into the (H, W, 3) int16
image with a scalar sigma: ``round(N(0, sigma))`` on the first channel, none on the others;
independent from value to value, clipped to 0..255, and the same bytes from the same
generator state.
"""

from __future__ import annotations

from math import erf, sqrt

import cv2
import numpy as np
import pytest

from dreyeve.synth import sensor
from dreyeve.synth.render import to_uint8


def _ref_to_uint8(img: np.ndarray, gain: float = 1.0, gamma: float = 1 / 2.2) -> np.ndarray:
    x = np.clip(img * np.float32(gain), 0, 1.0, dtype=np.float32)
    x = cv2.pow(x, gamma)
    return cv2.convertScaleAbs(x, alpha=255.0)


@pytest.mark.parametrize("shape", [(270, 480, 3), (45, 80, 3)])
def test_tone_curve_equals_the_previous_byte_for_byte(shape):
    rng = np.random.default_rng(7)
    img = (rng.random(shape, np.float32) * 1.6 - 0.2).astype(np.float32)  # beyond 0..1 both ways
    for gain in (1.0, 2.2, 0.7):
        for gamma in (1 / 2.2, 1 / 1.9):
            assert to_uint8(img, gain, gamma).tobytes() == _ref_to_uint8(img, gain, gamma).tobytes()


def _rounded_gaussian_pmf(sigma: float, ks: np.ndarray) -> np.ndarray:
    cdf = np.vectorize(lambda x: 0.5 * (1 + erf(x / (sigma * sqrt(2)))))
    return cdf(ks + 0.5) - cdf(ks - 0.5)


def _previous_noise(shape, sigma: float) -> np.ndarray:
    """The noise of generator 1.3: ``cv2.randn`` into an int16 image of ``shape``."""
    noise = np.empty(shape, np.int16)
    cv2.setRNGSeed(5)
    cv2.randn(noise, 0, sigma)
    return noise.astype(np.int64)


@pytest.mark.parametrize("sigma", [1.5, 3.0])
def test_noise_has_the_distribution_of_the_noise_it_replaced(sigma):
    grey = np.full((400, 500, 3), 128, np.uint8)
    noise = sensor.add_noise(grey, sigma, np.random.default_rng(3)).astype(np.int64) - 128
    previous = _previous_noise(grey.shape, sigma)
    n = noise.shape[0] * noise.shape[1]
    ks = np.arange(-6, 7)
    pmf = _rounded_gaussian_pmf(sigma, ks)
    tolerance = 5 * np.sqrt(n * pmf * (1 - pmf)) + 1
    for values in (noise[..., 0].ravel(), previous[..., 0].ravel()):  # ours, and OpenCV's
        assert abs(values.mean()) < 4 * sigma / sqrt(n)
        counts = np.array([(values == k).sum() for k in ks])
        assert np.all(np.abs(counts - n * pmf) < tolerance), (counts, np.round(n * pmf))
    assert not noise[..., 1:].any() and not previous[..., 1:].any()  # the other channels: none
    # Independent neighbours (a broken split of the 64-bit words would correlate them).
    seq = noise[..., 0].ravel().astype(float)
    for lag in (1, 2, 3, 4, 5, 12):
        assert abs(np.corrcoef(seq[:-lag], seq[lag:])[0, 1]) < 0.01, lag


def test_noise_table_is_the_inverse_cdf():
    table = sensor.noise_table(1.5)
    assert table.shape == (65536,) and table.dtype == np.int16
    assert np.all(np.diff(table) >= 0)  # monotone in the uniform draw
    assert np.array_equal(table, -table[::-1])  # symmetric
    share_zero = (table == 0).mean()
    assert share_zero == pytest.approx(_rounded_gaussian_pmf(1.5, np.array([0]))[0], abs=1 / 65536)


def test_noise_clips_and_repeats_from_the_same_generator_state():
    rgb = np.zeros((60, 80, 3), np.uint8)
    rgb[:30] = 255
    first = sensor.add_noise(rgb, 40.0, np.random.default_rng(11))
    assert first.dtype == np.uint8 and first.shape == rgb.shape
    red = first[..., 0]
    assert red[:30].min() < 255 and red[30:].max() > 0  # moved away from both ends
    assert (red[:30] == 255).mean() > 0.4 and (red[30:] == 0).mean() > 0.4  # clipped, not wrapped
    assert np.array_equal(first[..., 1:], rgb[..., 1:])
    again = sensor.add_noise(rgb, 40.0, np.random.default_rng(11))
    assert first.tobytes() == again.tobytes()
    other = sensor.add_noise(rgb, 40.0, np.random.default_rng(12))
    assert first.tobytes() != other.tobytes()
    # Successive frames from one generator get different noise.
    rng = np.random.default_rng(11)
    assert sensor.add_noise(rgb, 3.0, rng).tobytes() != sensor.add_noise(rgb, 3.0, rng).tobytes()
