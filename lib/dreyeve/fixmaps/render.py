"""Fixation maps from gaze points: thesis Eq. 3.1, vectorised.

    F_t(x, y) = max_{i in -k/2..k/2} N((x, y) | H_{t+i}^t p_{t+i}, Sigma)

normalised to maximum 1, values below 1e-4 set to 0 (shared reference, section 3).

**Sigma.** The thesis states a spatial variance sigma_s^2 = 200 px (sigma ~ 14.1 px); the original
code evaluated the Gaussians on a 1/5-scale grid with variance 40, i.e. sigma = sqrt(40) ~ 6.32 px
at 1/5 scale, which is 31.6 px at full 1080p resolution: the released maps were made with the
latter, and so is the default here (:data:`dreyeve.data.SIGMA_FULL_RES_PX`). Sigma is given in full-resolution
(1920x1080) roof-camera pixels and scaled to the working resolution per axis, so the Gaussian is
isotropic in the camera's pixels even when the working size does not keep the aspect ratio.

**Why scatter-max.** A Gaussian of the window is below the 1e-4 cut beyond
``r = sigma * sqrt(2 ln 1e4)`` (4.3 sigma), so every point only touches a (2r+1)^2 patch. All
patches of all points of all frames of a batch are computed at once as outer products of 1-D
Gaussians and reduced into the maps with one ``torch.scatter_reduce(..., "amax")``: exact up to
the 1e-4 cut (which the definition applies anyway), and no per-point Python loop.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from ..data import GARMIN_SIZE, MAP_CUTOFF, SIGMA_FULL_RES_PX


def sigma_at(size: tuple[int, int], sigma_full: float = SIGMA_FULL_RES_PX,
             full_res: tuple[int, int] = GARMIN_SIZE) -> tuple[float, float]:
    """(sigma_y, sigma_x) in working pixels for a working ``size`` = (height, width)."""
    return sigma_full * size[0] / full_res[0], sigma_full * size[1] / full_res[1]


def render_maps(points: list[np.ndarray], size: tuple[int, int], *,
                sigma: tuple[float, float], cutoff: float = MAP_CUTOFF,
                normalise: bool = True, max_patch_elements: int = 16_000_000) -> np.ndarray:
    """Max-of-Gaussians maps for a batch of frames.

    Args:
        points: per frame, an (P_i, 2) array of (x, y) points in working pixels (pixel centres
            at integer coordinates); P_i may be 0 (the map is then all zero).
        size: (height, width) of the maps.
        sigma: (sigma_y, sigma_x) in working pixels.
        normalise: divide each map by its maximum and zero values below ``cutoff``.
        max_patch_elements: frames are rendered in groups whose patches hold at most this many
            values (bounds the memory: 4 bytes each, a few temporaries).
    Returns:
        float32 array (N, height, width).
    """
    reach = math.sqrt(2 * math.log(1 / cutoff)) + 0.05
    patch = (2 * math.ceil(reach * sigma[0]) + 1) * (2 * math.ceil(reach * sigma[1]) + 1)
    per_group = max(1, max_patch_elements // patch)
    maps = np.zeros((len(points), *size), np.float32)
    first, load = 0, 0
    for i, p in enumerate(points):
        if i > first and load + len(p) > per_group:
            _render_group(points[first:i], maps[first:i], sigma, reach)
            first, load = i, 0
        load += len(p)
    _render_group(points[first:], maps[first:], sigma, reach)
    if normalise:
        # A map whose points all lie outside the image peaks below 1: its relative cut reaches
        # further out than the patches did, so render it again with a wide enough reach.
        peaks = np.array([_peak(p, size, sigma) for p in points])
        for i in np.flatnonzero((peaks > 0) & (peaks < 0.99)):
            wide = math.sqrt(2 * math.log(1 / (cutoff * peaks[i]))) + 0.05
            maps[i] = 0
            _render_group([points[i]], maps[i:i + 1], sigma, wide)
        view = torch.from_numpy(maps)
        peak = view.amax(dim=(1, 2), keepdim=True)
        view.div_(torch.where(peak > 0, peak, torch.ones_like(peak)))
        view.masked_fill_(view < cutoff, 0.0)
    return maps


def _peak(points: np.ndarray, size: tuple[int, int], sigma: tuple[float, float]) -> float:
    """Largest Gaussian value any point gives inside the image (1 for a point inside)."""
    p = np.asarray(points, np.float64).reshape(-1, 2)
    if len(p) == 0:
        return 0.0
    dx = np.clip(p[:, 0], 0, size[1] - 1) - p[:, 0]
    dy = np.clip(p[:, 1], 0, size[0] - 1) - p[:, 1]
    return float(np.exp(-0.5 * ((dx / sigma[1]) ** 2 + (dy / sigma[0]) ** 2)).max())


def _render_group(points: list[np.ndarray], out: np.ndarray, sigma: tuple[float, float],
                  reach: float) -> None:
    """Scatter-max of truncated Gaussians (``reach`` in sigmas) of a group of frames into
    ``out`` (n, H, W), which must be zero and contiguous."""
    n, height, width = out.shape
    counts = [len(p) for p in points]
    if sum(counts) == 0:
        return
    target = torch.from_numpy(out).view(-1)
    pts = torch.from_numpy(np.concatenate([np.asarray(p, np.float64).reshape(-1, 2)
                                           for p in points]))
    frame_of = torch.repeat_interleave(torch.arange(n), torch.tensor(counts))
    sy, sx = sigma
    ry, rx = int(math.ceil(reach * sy)), int(math.ceil(reach * sx))
    # Patches are centred on the integer pixel nearest each point.
    cx = torch.round(pts[:, 0]).long()
    cy = torch.round(pts[:, 1]).long()
    xs = cx[:, None] + torch.arange(-rx, rx + 1)[None, :]  # (P, 2rx+1)
    ys = cy[:, None] + torch.arange(-ry, ry + 1)[None, :]  # (P, 2ry+1)
    gx = torch.exp(-0.5 * ((xs - pts[:, :1]) / sx) ** 2).float()
    gy = torch.exp(-0.5 * ((ys - pts[:, 1:]) / sy) ** 2).float()
    gx *= (xs >= 0) & (xs < width)  # off-image columns and rows contribute nothing
    gy *= (ys >= 0) & (ys < height)
    values = gy[:, :, None] * gx[:, None, :]  # (P, 2ry+1, 2rx+1)
    flat = ((frame_of * (height * width))[:, None, None]
            + (ys.clamp(0, height - 1) * width)[:, :, None]
            + xs.clamp(0, width - 1)[:, None, :])
    target.scatter_reduce_(0, flat.reshape(-1), values.reshape(-1), reduce="amax")


def render_maps_reference(points: list[np.ndarray], size: tuple[int, int], *,
                          sigma: tuple[float, float], cutoff: float = MAP_CUTOFF) -> np.ndarray:
    """Straightforward Eq. 3.1 (a Gaussian per point over the whole grid, then the max), for
    tests and benchmarks. Same inputs and output as :func:`render_maps`."""
    height, width = size
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float64)
    maps = np.zeros((len(points), height, width), np.float32)
    for i, frame_points in enumerate(points):
        for x, y in np.asarray(frame_points, np.float64).reshape(-1, 2):
            g = np.exp(-0.5 * (((xx - x) / sigma[1]) ** 2 + ((yy - y) / sigma[0]) ** 2))
            np.maximum(maps[i], g, out=maps[i])
        peak = maps[i].max()
        if peak > 0:
            maps[i] /= peak
            maps[i][maps[i] < cutoff] = 0
    return maps
