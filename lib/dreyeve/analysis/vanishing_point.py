"""The vanishing point of a road image, and how close the attention peaks to it (thesis Fig. 3.6).

Points are ``(x, y)`` px of the analysis size (height, width), as in :mod:`.attention`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np
import pandas as pd

from .. import data
from ..data import LANDSCAPES, truth
from .attention import AttentionData, mean_of, peak_xy

# ------------------------------------------------------------------------------------------
# vanishing point


#: Canny low thresholds tried in turn by :func:`estimate_vanishing_point` (high = 3 x low).
CANNY_LOW_LEVELS = (40, 20, 10, 5)


def _inclined_segments(blurred: np.ndarray, low: int, min_deg: float, max_deg: float,
                       top_frac: float):
    """Hough segments (M, 4), directions (M, 2) and lengths (M,) inclined between ``min_deg``
    and ``max_deg``, or None unless both inclinations (left and right of the road) occur."""
    h, w = blurred.shape
    edges = cv2.Canny(blurred, low, 3 * low)
    edges[: int(top_frac * h)] = 0
    segs = cv2.HoughLinesP(edges, 1, np.pi / 180, threshold=max(10, w // 20),
                           minLineLength=max(8, w // 16), maxLineGap=max(2, w // 60))
    if segs is None:
        return None
    seg = np.asarray(segs, dtype=np.float64).reshape(-1, 4)
    d = seg[:, 2:] - seg[:, :2]
    length = np.hypot(d[:, 0], d[:, 1])
    angle = np.degrees(np.arctan2(np.abs(d[:, 1]), np.abs(d[:, 0])))
    keep = (angle >= min_deg) & (angle <= max_deg) & (length > 0)
    slope_sign = np.sign(d[:, 0] * d[:, 1])
    if not (np.any(keep & (slope_sign > 0)) and np.any(keep & (slope_sign < 0))):
        return None
    return seg[keep], d[keep], length[keep]


def estimate_vanishing_point(image: np.ndarray, *, min_deg: float = 15.0,
                             max_deg: float = 75.0, top_frac: float = 0.4,
                             outlier_frac: float = 0.05) -> tuple[float, float]:
    """Vanishing point ``(x, y)`` px of a road image (e.g. a run's mean roof frame).

    Estimator: Canny edges below the top ``top_frac`` of the image (thresholds lowered in turn,
    :data:`CANNY_LOW_LEVELS`, until segments of both inclinations appear), probabilistic Hough
    segments, keep those inclined between ``min_deg`` and ``max_deg`` from the horizontal (road edges and
    lane lines, not the horizon or poles), then the point nearest to all their lines in the
    least-squares sense, each line weighted by its segment length, refitted twice without the
    lines farther than ``outlier_frac`` of the width from the point. Needs segments of both
    inclinations (left and right of the road); otherwise, or if the point falls outside the
    image, it falls back on the image centre. ``image``: (H, W, 3) RGB or (H, W) uint8.
    """
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    grey = np.ascontiguousarray(grey, dtype=np.uint8)
    h, w = grey.shape
    centre = ((w - 1) / 2.0, (h - 1) / 2.0)
    blurred = cv2.GaussianBlur(grey, (5, 5), 1.0)
    found = None
    for low in CANNY_LOW_LEVELS:  # mean frames are soft: lower the edge thresholds until found
        found = _inclined_segments(blurred, low, min_deg, max_deg, top_frac)
        if found is not None:
            break
    if found is None:
        return centre
    seg, d, length = found
    normal = np.stack([-d[:, 1], d[:, 0]], axis=1) / length[:, None]
    offset = np.sum(normal * seg[:, :2], axis=1)
    weight = length.copy()
    point = None
    for _ in range(3):  # least squares, then refits without lines far from the point
        a = (normal * weight[:, None]).T @ normal
        b = (normal * weight[:, None]).T @ offset
        if abs(np.linalg.det(a)) < 1e-9:
            break
        point = np.linalg.solve(a, b)
        far = np.abs(normal @ point - offset) > outlier_frac * w
        weight = np.where(far, 0.0, length)
    if point is None:
        return centre
    x, y = point
    if not (0 <= x < w and 0 <= y < h):
        return centre
    return float(x), float(y)


def vanishing_point_table(att: AttentionData, truth_vp: dict[int, tuple[float, float]] | None
                          = None) -> pd.DataFrame:
    """Per run: estimated vanishing point (from the run's mean frame), the peak of the run's
    mean map and their distance (px at the analysis size, and as a fraction of the width).

    truth_vp: optional run -> true mean vanishing point (x, y) px at the analysis size (synthetic
    validation only); adds ``vp_true_x, vp_true_y, vp_error_px``.
    """
    h, w = att.size
    rows = []
    for n, m in att.run_maps.items():
        vx, vy = estimate_vanishing_point(att.run_frames[n])
        px, py = peak_xy(m)
        row = {"run": n, "vp_x": vx, "vp_y": vy, "peak_x": px, "peak_y": py,
               "peak_vp_px": math.hypot(px - vx, py - vy)}
        row["peak_vp_frac_width"] = row["peak_vp_px"] / w
        if truth_vp is not None and n in truth_vp:
            tx, ty = truth_vp[n]
            row.update(vp_true_x=tx, vp_true_y=ty, vp_error_px=math.hypot(vx - tx, vy - ty))
        rows.append(row)
    return pd.DataFrame(rows).set_index("run")


def truth_vanishing_points(dataset: data.Dataset, size: tuple[int, int]
                           ) -> dict[int, tuple[float, float]]:
    """Synthetic world only (validation): run -> true vanishing point ``(x, y)`` px at the
    analysis ``size``, the median over the run's straight frames (all frames if none).

    The truth's ``vp`` is the road point 150 m ahead in the car's lane projected into the roof
    camera, per frame; in bends it leaves the image, hence the median over straight frames.
    """
    out = {}
    for n in dataset.runs:
        video = dataset.run(n).video(data.GARMIN_VIDEO)
        frames = truth.load_frames(dataset.root, n)
        vp = frames["vp"].astype(np.float64)
        straight = frames["trajectory"] == "straight"
        scale = np.array([size[1] / video.width, size[0] / video.height])
        x, y = np.median((vp[straight] if straight.any() else vp) * scale, axis=0)
        out[n] = (float(x), float(y))
    return out


def mean_panels(att: AttentionData, dataset: data.Dataset, example_run: int
                ) -> list[tuple[str, np.ndarray, np.ndarray, tuple[float, float]]]:
    """Fig. 3.6 panels ``(name, mean frame, mean map, estimated vanishing point)``: the example
    run, the whole dataset and each landscape present (means of the runs' means)."""
    groups = [(f"run {example_run:02d}", [example_run]), ("all runs", list(att.run_maps))]
    for g in LANDSCAPES:
        runs = [n for n in att.run_maps if dataset.design[n].landscape == g]
        if runs:
            groups.append((g, runs))
    panels = []
    for name, runs in groups:
        frame = np.clip(np.rint(mean_of(att.run_frames[n] for n in runs)), 0, 255).astype(np.uint8)
        panels.append((name, frame, mean_of(att.run_maps[n] for n in runs),
                       estimate_vanishing_point(frame)))
    return panels


def panel_table(panels: Sequence[tuple[str, np.ndarray, np.ndarray, tuple[float, float]]],
                width: int) -> pd.DataFrame:
    """Per Fig. 3.6 panel: estimated vanishing point, mean-map peak, their distance (px and
    fraction of the image ``width``)."""
    rows = []
    for name, _, fmap, (vx, vy) in panels:
        px, py = peak_xy(fmap)
        dist = math.hypot(px - vx, py - vy)
        rows.append({"panel": name, "vp_x": vx, "vp_y": vy, "peak_x": px, "peak_y": py,
                     "peak_vp_px": dist, "peak_vp_frac_width": dist / width})
    table = pd.DataFrame(rows).set_index("panel")
    table["thesis_reference"] = "peak at the vanishing point (Fig. 3.6)"
    return table
