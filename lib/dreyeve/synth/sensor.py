"""The synthetic cameras' sensor noise, one compiled pass.

``add_noise`` adds Gaussian sensor noise rounded to integers (``round(N(0, sigma))``, as OpenCV's
``randn`` into an integer image gives) to the FIRST channel of an RGB image, clipped to 0..255.
That is the distribution of the generator up to version 1.3, which called ``cv2.randn`` on the
(H, W, 3) image with a scalar sigma: OpenCV reads a scalar as (sigma, 0, 0, 0), so only the
first channel got noise. Noise on all three channels would be a different world: on the
registration test world (runs 2 and 38, 40 frames) it raised the Highway's 95th-percentile
registration error from about 9 px to 15.6 px (the grey image SIFT sees gets 2.2x the noise),
so it is left for its own decision.

Each value is drawn by inverse transform from 16 uniform bits of a SplitMix64 stream (Steele,
Lea and Flood, 2014: a 64-bit counter through a fixed bit mixer) seeded per frame from the
run's numpy generator; four values per 64-bit output. The distribution is exact to 1/65536 in
probability (tails beyond 4.3 sigma, 2e-5 of the draws, are cut). For a 480 x 270 frame it takes
about 0.15 ms, against 1.2 ms for ``cv2.randn`` on the three channels and the sum.
"""

from __future__ import annotations

from functools import lru_cache
from math import erf, sqrt

import numba
import numpy as np

_NOISE_BITS = 16


@lru_cache(maxsize=4)
def noise_table(sigma: float) -> np.ndarray:
    """(2**16,) int16: the inverse CDF of ``round(N(0, sigma))`` at the centres of 2**16 equal
    probability bins (bin u holds value k when CDF(k - 0.5) <= (u + 0.5) / 2**16 < CDF(k + 0.5))."""
    n = 1 << _NOISE_BITS
    p = (np.arange(n) + 0.5) / n
    k_max = int(np.ceil(8 * sigma)) + 1
    ks = np.arange(-k_max, k_max + 1)
    upper = np.array([0.5 * (1 + erf((k + 0.5) / (sigma * sqrt(2)))) for k in ks])  # CDF(k + 0.5)
    return ks[np.searchsorted(upper, p, side="right")].astype(np.int16)


def add_noise(rgb: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """``rgb`` (H, W, 3) uint8 with ``round(N(0, sigma))`` added to its first channel, clipped to
    0..255, as a new array; one 64-bit seed is drawn from ``rng``."""
    out = np.array(rgb, np.uint8, order="C", copy=True)
    seed = np.uint64(rng.integers(0, 2**63, dtype=np.int64))
    _noise_first_channel(out.reshape(-1, out.shape[-1]), noise_table(float(sigma)), seed)
    return out


@numba.njit(cache=True, nogil=True)
def _noise_first_channel(pixels, table, seed):
    """In place on ``pixels`` (n, c) uint8: column 0 plus a draw of ``table`` each, clipped."""
    state = seed
    word = np.uint64(0)
    mask = np.uint64(0xFFFF)
    for i in range(pixels.shape[0]):
        if i % 4 == 0:  # SplitMix64: next 64 bits
            state += np.uint64(0x9E3779B97F4A7C15)
            z = state
            z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
            z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
            word = z ^ (z >> np.uint64(31))
        v = np.int32(pixels[i, 0]) + np.int32(table[word & mask])
        word >>= np.uint64(16)
        pixels[i, 0] = min(max(v, 0), 255)
