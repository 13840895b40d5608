"""Sec. 4.3.3's metrics (l.1282-1288) and Table 4.4's translation error, as small pure functions
on numpy arrays.

Rotations are ``(N, 3, 3)``; silhouettes ``(H, W)`` or ``(N, H, W)`` bool; angles in radians.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import logm


def geodesic(r_true: np.ndarray, r_pred: np.ndarray) -> np.ndarray:
    """Eq. 4.15 through the equivalent ``arccos((tr(R_true^T R_pred) - 1) / 2)`` (clipped).

    Returns:
        ``(N,)`` angles, radians, in [0, pi].
    """
    rel = np.einsum("...ji,...jk->...ik", np.asarray(r_true, float), np.asarray(r_pred, float))
    trace = np.trace(rel, axis1=-2, axis2=-1)
    return np.arccos(np.clip((trace - 1) / 2, -1.0, 1.0))


def geodesic_log(r_true: np.ndarray, r_pred: np.ndarray) -> float:
    """Eq. 4.15 literally, ``||log(R_true^T R_pred)||_F / sqrt(2)``, for one pair.

    Returns:
        the angle, radians.
    """
    rel = np.asarray(r_true, float).T @ np.asarray(r_pred, float)
    return float(np.linalg.norm(np.real(logm(rel)), "fro") / np.sqrt(2))


def accuracy_at(errors: np.ndarray, threshold: float = np.pi / 6) -> np.ndarray:
    """Per example, whether the rotation error is below ``threshold`` (Acc_pi/6 is its mean).

    Returns:
        ``(N,)`` float 0/1.
    """
    return (np.asarray(errors) < threshold).astype(float)


def iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Intersection over union of two silhouettes (1 where both are empty).

    Returns:
        ``(N,)`` (or a scalar for ``(H, W)`` inputs).
    """
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    inter = (a & b).sum(axis=(-2, -1))
    union = (a | b).sum(axis=(-2, -1))
    return np.where(union > 0, inter / np.maximum(union, 1), 1.0)


def translation_error(t_true: np.ndarray, t_pred: np.ndarray) -> np.ndarray:
    """``||t_pred - t_true||_2`` (scene units; Table 4.4's dT, the reference's choice).

    Returns:
        ``(N,)``.
    """
    return np.linalg.norm(np.asarray(t_pred, float) - np.asarray(t_true, float), axis=-1)
