"""Fixation maps from gaze points: thesis Eq. 3.1, vectorised.

    F_t(x, y) = max_{i in -k/2..k/2} N((x, y) | H_{t+i}^t p_{t+i}, Sigma)

normalised to maximum 1, values below 1e-4 set to 0 (dreyeve-dataset-and-protocol.md, section 3).

**Sigma.** The thesis states a spatial variance sigma_s^2 = 200 px (sigma ~ 14.1 px); the original
code evaluated the Gaussians on a 1/5-scale grid with variance 40, i.e. sigma = sqrt(40) ~ 6.32 px
at 1/5 scale, which is 31.6 px at full 1080p resolution: the released maps were made with the
latter, and so is the default here (:data:`dreyeve.data.SIGMA_FULL_RES_PX`). Sigma is given in full-resolution
(1920x1080) roof-camera pixels and scaled to the working resolution per axis, so the Gaussian is
isotropic in the camera's pixels even when the working size does not keep the aspect ratio.

**How.** A Gaussian of the window is below the 1e-4 cut beyond ``r = sigma * sqrt(2 ln 1e4)``
(4.3 sigma), so every point only touches a (2r+1)^2 patch: the outer product of two 1-D
Gaussians (float32), max-ed in place into the map's patch (``cv2.max`` on a view of the map,
no index arrays). The 1-D Gaussians of a group of frames are computed in one vectorised call; each map
is then normalised over the box its patches touched (every other pixel is 0). Exact up to the
1e-4 cut, which the definition applies anyway. The frames of a batch are spread over up to
:data:`MAX_THREADS` threads (NumPy releases the GIL), never more than OpenCV's own thread count
(1 inside a worker of :mod:`dreyeve.study.parallel`); the maps do not depend on the thread
count.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np

from ..data import GARMIN_SIZE, MAP_CUTOFF, SIGMA_FULL_RES_PX

#: Most threads a batch of maps is rendered with (see the module docstring).
MAX_THREADS = 8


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
            values together (the group's 1-D Gaussians are computed in one call; the maps do
            not depend on it).
    Returns:
        float32 array (N, height, width).
    """
    reach = math.sqrt(2 * math.log(1 / cutoff)) + 0.05
    patch = (2 * math.ceil(reach * sigma[0]) + 1) * (2 * math.ceil(reach * sigma[1]) + 1)
    per_group = max(1, max_patch_elements // patch)
    maps = np.zeros((len(points), *size), np.float32)
    boxes = np.zeros((len(points), 4), np.int64)  # rows [0, 1), columns [2, 3) touched
    first, load = 0, 0
    for i, p in enumerate(points):
        if i > first and load + len(p) > per_group:
            _render_group(points[first:i], maps[first:i], boxes[first:i], sigma, reach)
            first, load = i, 0
        load += len(p)
    _render_group(points[first:], maps[first:], boxes[first:], sigma, reach)
    if normalise:
        # A map whose points all lie outside the image peaks below 1: its relative cut reaches
        # further out than the patches did, so render it again with a wide enough reach.
        # A peak below float32's smallest positive value is 0 in the map (and its reach could
        # overflow): that map stays empty.
        peaks = np.array([_peak(p, size, sigma) for p in points])
        vanishing = float(np.finfo(np.float32).smallest_subnormal)
        for i in np.flatnonzero((peaks >= vanishing) & (peaks < 0.99)):
            wide = math.sqrt(2 * math.log(1 / (cutoff * peaks[i]))) + 0.05
            maps[i] = 0
            _render_group([points[i]], maps[i:i + 1], boxes[i:i + 1], sigma, wide)
        cut = np.float32(cutoff)
        for frame, (r0, r1, c0, c1) in zip(maps, boxes, strict=True):
            view = frame[r0:r1, c0:c1]  # every pixel outside it is 0
            if view.size == 0:
                continue
            peak = view.max()
            if peak > 0:
                view /= peak
                view[view < cut] = 0
    return maps


def _threads(n_tasks: int) -> int:
    return max(1, min(n_tasks, os.cpu_count() or 1, cv2.getNumThreads(), MAX_THREADS))


def _peak(points: np.ndarray, size: tuple[int, int], sigma: tuple[float, float]) -> float:
    """Largest Gaussian value any point gives inside the image (1 for a point inside)."""
    p = np.asarray(points, np.float64).reshape(-1, 2)
    if len(p) == 0:
        return 0.0
    dx = np.clip(p[:, 0], 0, size[1] - 1) - p[:, 0]
    dy = np.clip(p[:, 1], 0, size[0] - 1) - p[:, 1]
    return float(np.exp(-0.5 * ((dx / sigma[1]) ** 2 + (dy / sigma[0]) ** 2)).max())


def _render_group(points: list[np.ndarray], out: np.ndarray, boxes: np.ndarray,
                  sigma: tuple[float, float], reach: float) -> None:
    """Max of truncated Gaussians (``reach`` in sigmas) of a group of frames into ``out``
    (n, H, W), which must be zero and C-contiguous; ``boxes`` (n, 4) receives each map's touched rows and
    columns ``(r0, r1, c0, c1)``."""
    n, height, width = out.shape
    counts = [len(p) for p in points]
    if sum(counts) == 0:
        return
    pts = np.concatenate([np.asarray(p, np.float64).reshape(-1, 2) for p in points])
    sy, sx = sigma
    ry, rx = int(math.ceil(reach * sy)), int(math.ceil(reach * sx))
    # Patches are centred on the integer pixel nearest each point (halves to even); the 1-D
    # Gaussians of all points of the group in one call each, in float64, then float32.
    cx = np.rint(pts[:, 0]).astype(np.int64)
    cy = np.rint(pts[:, 1]).astype(np.int64)
    xs = cx[:, None] + np.arange(-rx, rx + 1)[None, :]  # (P, 2rx+1)
    ys = cy[:, None] + np.arange(-ry, ry + 1)[None, :]  # (P, 2ry+1)
    gx = np.exp(-0.5 * ((xs - pts[:, :1]) / sx) ** 2).astype(np.float32)
    gy = np.exp(-0.5 * ((ys - pts[:, 1:]) / sy) ** 2).astype(np.float32)
    x0 = (cx - rx).tolist()
    y0 = (cy - ry).tolist()
    starts = np.concatenate([[0], np.cumsum(counts)]).tolist()
    side_y, side_x = 2 * ry + 1, 2 * rx + 1

    def one(k: int) -> None:
        frame = out[k]
        values = np.empty((side_y, side_x), np.float32)
        r_lo, r_hi, c_lo, c_hi = height, 0, width, 0
        for j in range(starts[k], starts[k + 1]):
            # the patch clipped to the image (off-image rows and columns add nothing)
            a, b = max(0, -y0[j]), min(side_y, height - y0[j])
            c, d = max(0, -x0[j]), min(side_x, width - x0[j])
            if a >= b or c >= d:
                continue
            # the outer product gy[j] gx[j]^T: each value one float32 product, as gy * gx
            # (OpenCV's small-matrix product, no thread pool of its own)
            cv2.gemm(gy[j].reshape(-1, 1), gx[j].reshape(1, -1), 1.0, None, 0.0, dst=values)
            view = frame[y0[j] + a: y0[j] + b, x0[j] + c: x0[j] + d]
            cv2.max(view, values[a:b, c:d], dst=view)  # in place, in the map
            r_lo, r_hi = min(r_lo, y0[j] + a), max(r_hi, y0[j] + b)
            c_lo, c_hi = min(c_lo, x0[j] + c), max(c_hi, x0[j] + d)
        if r_lo < r_hi:
            boxes[k] = (r_lo, r_hi, c_lo, c_hi)

    busy = [k for k in range(n) if counts[k]]
    threads = _threads(len(busy))
    if threads > 1:
        with ThreadPoolExecutor(threads) as pool:
            list(pool.map(one, busy))
    else:
        for k in busy:
            one(k)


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
