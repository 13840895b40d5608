"""The synthetic cameras' tone curve and sensor noise against the code they replaced, byte for byte.

The previous :func:`to_uint8` (the gain multiplied in even when it is 1) and ``_add_noise``
(the sum in a new int16 array) are kept below verbatim but for their names; the new ones skip
the product by 1 and sum in place, and must give the same bytes (the noise from the same
OpenCV generator state).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dreyeve.synth import writer
from dreyeve.synth.render import to_uint8


def _ref_to_uint8(img: np.ndarray, gain: float = 1.0, gamma: float = 1 / 2.2) -> np.ndarray:
    x = np.clip(img * np.float32(gain), 0, 1.0, dtype=np.float32)
    x = cv2.pow(x, gamma)
    return cv2.convertScaleAbs(x, alpha=255.0)


def _ref_add_noise(rgb: np.ndarray, sigma: float) -> np.ndarray:
    noise = np.empty(rgb.shape, np.int16)
    cv2.randn(noise, 0, sigma)
    return np.clip(rgb.astype(np.int16) + noise, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("shape", [(270, 480, 3), (45, 80, 3)])
def test_tone_curve_and_noise_equal_the_previous_byte_for_byte(shape):
    rng = np.random.default_rng(7)
    img = (rng.random(shape, np.float32) * 1.6 - 0.2).astype(np.float32)  # beyond 0..1 both ways
    for gain in (1.0, 2.2, 0.7):
        for gamma in (1 / 2.2, 1 / 1.9):
            assert to_uint8(img, gain, gamma).tobytes() == _ref_to_uint8(img, gain, gamma).tobytes()
    rgb = _ref_to_uint8(img)
    rgb[:4] = 0
    rgb[4:8] = 255  # noise clipped at both ends
    for sigma in (1.5, 3.0, 40.0):
        cv2.setRNGSeed(11)
        new = writer._add_noise(rgb, sigma)
        cv2.setRNGSeed(11)
        old = _ref_add_noise(rgb, sigma)
        assert new.dtype == old.dtype and new.tobytes() == old.tobytes()
