"""Rotations and projection in torch (Eqs. 4.11 and 4.13).

* Euler ZYX (the thesis's name, l.1216; the original code's ``'XYZ'`` notation): ``R = R_z(c)
  R_y(b) R_x(a)`` with counter-clockwise elementary rotations, angles ``(a, b, c)`` about x, y
  and z. Any angles give an orthonormal R with determinant 1: the predicted [R t] is always a
  valid roto-translation.
* A pose is the camera-to-world ``[R t]`` of :mod:`vehicles.scenes.camera` (Blender axes).
  Eq. 4.13: world points to pixels by ``K diag(1, -1, -1) [R t]^-1``, then the division by depth.
"""

from __future__ import annotations

import numpy as np
import torch

from ..scenes.camera import BLENDER_TO_IMAGE

#: Depths below this (scene units) are clamped before the division (points behind the camera).
MIN_DEPTH = 1e-3


def euler_zyx(angles: torch.Tensor) -> torch.Tensor:
    """``(..., 3)`` angles ``(a, b, c)`` (radians, about x, y, z) -> ``(..., 3, 3)``
    ``R_z(c) R_y(b) R_x(a)``."""
    a, b, c = angles.unbind(-1)
    ca, sa, cb, sb, cc, sc = a.cos(), a.sin(), b.cos(), b.sin(), c.cos(), c.sin()
    row0 = torch.stack([cc * cb, cc * sb * sa - sc * ca, cc * sb * ca + sc * sa], -1)
    row1 = torch.stack([sc * cb, sc * sb * sa + cc * ca, sc * sb * ca - cc * sa], -1)
    row2 = torch.stack([-sb, cb * sa, cb * ca], -1)
    return torch.stack([row0, row1, row2], -2)


def angles_zyx(rotation: np.ndarray) -> np.ndarray:
    """Inverse of :func:`euler_zyx`: ``(..., 3, 3)`` -> ``(..., 3)`` angles ``(a, b, c)``, b in
    [-pi/2, pi/2]."""
    r = np.asarray(rotation, dtype=np.float64)
    b = -np.arcsin(np.clip(r[..., 2, 0], -1.0, 1.0))
    a = np.arctan2(r[..., 2, 1], r[..., 2, 2])
    c = np.arctan2(r[..., 1, 0], r[..., 0, 0])
    return np.stack([a, b, c], -1)


def pose_matrix(angles: torch.Tensor, translation: torch.Tensor) -> torch.Tensor:
    """``(..., 3)`` angles and ``(..., 3)`` translations -> ``(..., 3, 4)`` [R t]."""
    return torch.cat([euler_zyx(angles), translation.unsqueeze(-1)], -1)


def project(points: torch.Tensor, pose: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """Eq. 4.13: pixel coordinates ``(B, N, 2)`` of world points ``(N, 3)`` or ``(B, N, 3)`` seen
    by cameras ``(B, 3, 4)`` (or 4x4) [R t] with calibration ``K`` ``(3, 3)``."""
    rot, t = pose[..., :3, :3], pose[..., :3, 3]
    rel = points - t.unsqueeze(-2)                      # (B, N, 3)
    cam = rel @ rot                                     # R^T (X - t), row vectors
    flip = cam.new_tensor(np.diag(BLENDER_TO_IMAGE))
    cam = cam * flip
    pix = cam @ K.to(cam).T
    z = pix[..., 2:].clamp_min(MIN_DEPTH)
    return pix[..., :2] / z
