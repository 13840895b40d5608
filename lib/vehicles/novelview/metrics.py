"""Image metrics against the world's true render, and the Frechet distance.

Images are uint8 RGB ``(S, S, 3)`` or ``(N, S, S, 3)``, compared as floats in [0, 1].
scikit-image is not in the lock: SSIM is implemented here (Wang et al. 2004: Gaussian window
sigma 1.5 truncated at 11 x 11, K1 = 0.01, K2 = 0.03, data range 1, per channel, averaged).
The perceptual distance and the Frechet distance use the activations of
:class:`.nets.FeatureNet` trained from scratch on the world's renders: they are ours, not LPIPS
or FID, and never comparable with the thesis's FID values.
"""

from __future__ import annotations

import numpy as np
from scipy import linalg
from scipy.ndimage import gaussian_filter

SSIM_SIGMA, SSIM_K1, SSIM_K2 = 1.5, 0.01, 0.03


def _float(images: np.ndarray) -> np.ndarray:
    x = np.asarray(images)
    x = x.astype(np.float64) / 255.0 if x.dtype == np.uint8 else x.astype(np.float64)
    return x[None] if x.ndim == 3 else x


def l1(pred: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Mean absolute difference per image (RGB in [0, 1]).

    Returns:
        ``(N,)`` (``(1,)`` for single images).
    """
    return np.abs(_float(pred) - _float(true)).mean(axis=(1, 2, 3))


def ssim(pred: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Mean structural similarity per image (module docstring); 1 for identical images.

    Returns:
        ``(N,)``.
    """
    x, y = _float(pred), _float(true)
    out = np.empty(len(x))
    c1, c2 = SSIM_K1 ** 2, SSIM_K2 ** 2

    def blur(a: np.ndarray) -> np.ndarray:
        # sigma 1.5 truncated at radius 5: the 11 x 11 window; spatial axes only
        return gaussian_filter(a, sigma=(SSIM_SIGMA, SSIM_SIGMA, 0), truncate=3.5,
                               mode="reflect")

    for i in range(len(x)):
        a, b = x[i], y[i]
        mu_a, mu_b = blur(a), blur(b)
        va = blur(a * a) - mu_a ** 2
        vb = blur(b * b) - mu_b ** 2
        cov = blur(a * b) - mu_a * mu_b
        s = ((2 * mu_a * mu_b + c1) * (2 * cov + c2)) / ((mu_a ** 2 + mu_b ** 2 + c1)
                                                          * (va + vb + c2))
        out[i] = float(s.mean())
    return out


def frechet_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Frechet distance between Gaussians fitted to feature sets ``(N, D)`` and ``(M, D)``
    (Eq. 4.27: ``|m - m_w|^2 + Tr(C + C_w - 2 (C C_w)^(1/2))``).

    Returns:
        the distance (>= 0, up to rounding); NaN when a set has fewer than 2 rows.
    """
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if len(a) < 2 or len(b) < 2:
        return float("nan")
    ma, mb = a.mean(axis=0), b.mean(axis=0)
    ca, cb = np.atleast_2d(np.cov(a, rowvar=False)), np.atleast_2d(np.cov(b, rowvar=False))
    # Tr (C C_w)^(1/2) = Tr (C^(1/2) C_w C^(1/2))^(1/2): symmetric, stable when singular
    w, v = linalg.eigh(ca)
    root_a = (v * np.sqrt(np.clip(w, 0, None))) @ v.T
    inner = linalg.eigvalsh(root_a @ cb @ root_a)
    value = float(np.sum((ma - mb) ** 2) + np.trace(ca) + np.trace(cb)
                  - 2 * np.sum(np.sqrt(np.clip(inner, 0, None))))
    return max(value, 0.0)


def perceptual_distance(acts_a: list[np.ndarray], acts_b: list[np.ndarray]) -> np.ndarray:
    """Mean over layers of the mean squared difference of channel-normalised activations (the
    LPIPS recipe without its learned weights), on :class:`.nets.FeatureNet`'s blocks.

    Args:
        acts_a, acts_b: per layer ``(N, C_l, H_l, W_l)``.
    Returns:
        ``(N,)``; 0 for identical images.
    """
    total = np.zeros(len(acts_a[0]))
    for fa, fb in zip(acts_a, acts_b, strict=True):
        na = fa / (np.sqrt((fa ** 2).sum(axis=1, keepdims=True)) + 1e-10)
        nb = fb / (np.sqrt((fb ** 2).sum(axis=1, keepdims=True)) + 1e-10)
        total += ((na - nb) ** 2).sum(axis=1).mean(axis=(1, 2))
    return total / len(acts_a)
