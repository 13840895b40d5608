"""Tracking by detection (Fig. 4.2's first module): each detection is assigned to an existing
tracklet or starts a new one.

The thesis (and its released code) starts a dlib correlation tracker per vehicle. Here each
tracklet carries a constant-velocity Kalman filter on its box (centre, width, height and the
centre's velocity); every frame the filters predict, the detections are assigned to the
predictions by the Hungarian method on IoU (pairs below ``iou_min`` are refused), an assigned
tracklet is corrected by its detection, an unassigned detection starts a tracklet, and a
tracklet unseen for more than ``max_age`` frames ends (the vehicle left the ROI). Why not an
OpenCV tracker: the correlation trackers (KCF, CSRT) live in opencv-contrib, which the lock
does not hold; the detector runs on every frame of static cameras, so association alone
suffices, is deterministic and costs nothing per pixel. Like a correlation tracker it can swap
identities when two vehicles cross: the labelling step measures what that costs.

Output: MOT rows ``frame, id, left, top, width, height, conf`` with the tracklet's id (the
detection's own box), only for frames where the tracklet had a detection.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment


@dataclass(frozen=True)
class TrackSettings:
    """Association and filter settings; part of every cache key.

    Attributes:
        iou_min: least IoU between a prediction and a detection to assign them.
        max_age: frames a tracklet may go undetected before it ends.
        process_noise: the filter's acceleration noise (px per frame squared).
        measure_noise: the detections' noise (px).
    """

    iou_min: float = 0.2
    max_age: int = 2
    process_noise: float = 1.0
    measure_noise: float = 1.0


def corners(table: pd.DataFrame) -> np.ndarray:
    """MOT ``left, top, width, height`` (1-based) -> ``(N, 4)`` 0-based ``x0, y0, x1, y1``."""
    x0 = table["left"].to_numpy(float) - 1
    y0 = table["top"].to_numpy(float) - 1
    return np.stack([x0, y0, x0 + table["width"].to_numpy(float),
                     y0 + table["height"].to_numpy(float)], axis=1)


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of every box of ``a`` (N, 4) with every box of ``b`` (M, 4), corners."""
    a = np.asarray(a, float).reshape(-1, 4)
    b = np.asarray(b, float).reshape(-1, 4)
    ix = np.clip(np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0],
                                                                        b[None, :, 0]), 0, None)
    iy = np.clip(np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1],
                                                                        b[None, :, 1]), 0, None)
    inter = ix * iy
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


class Kalman:
    """Constant-velocity filter on ``(cx, cy, w, h, vx, vy)``."""

    def __init__(self, box: np.ndarray, s: TrackSettings):
        x0, y0, x1, y1 = box
        self.x = np.array([(x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0, 0.0, 0.0])
        self.P = np.diag([s.measure_noise ** 2] * 4 + [100.0, 100.0])
        self.F = np.eye(6)
        self.F[0, 4] = self.F[1, 5] = 1.0
        self.H = np.eye(4, 6)
        q = s.process_noise ** 2
        self.Q = np.diag([q / 4, q / 4, q / 4, q / 4, q, q])
        self.R = np.eye(4) * s.measure_noise ** 2

    def predict(self) -> np.ndarray:
        self.x = self.F @ self.x
        self.P = self.F @ self.P @ self.F.T + self.Q
        return self.box()

    def update(self, box: np.ndarray) -> None:
        x0, y0, x1, y1 = box
        z = np.array([(x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0])
        y = z - self.H @ self.x
        S = self.H @ self.P @ self.H.T + self.R
        K = self.P @ self.H.T @ np.linalg.inv(S)
        self.x = self.x + K @ y
        self.P = (np.eye(6) - K @ self.H) @ self.P

    def box(self) -> np.ndarray:
        cx, cy, w, h = self.x[:4]
        w, h = max(w, 1.0), max(h, 1.0)
        return np.array([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2])


def track(dets: pd.DataFrame, s: TrackSettings, *, first_id: int = 1) -> pd.DataFrame:
    """Tracklets of one sequence's detections (module docstring); ids from ``first_id`` on, in
    the order the tracklets start."""
    live: dict[int, tuple[Kalman, int]] = {}  # id -> (filter, last frame seen)
    next_id = first_id
    out: list[pd.DataFrame] = []
    if dets.empty:
        return dets.iloc[:0].copy()
    by_frame = dict(iter(dets.groupby("frame", sort=True)))
    for frame in range(int(dets["frame"].min()), int(dets["frame"].max()) + 1):
        group = by_frame.get(frame, dets.iloc[:0])
        boxes = corners(group)
        ids = [i for i, (_, last) in live.items() if frame - last <= s.max_age + 1]
        live = {i: live[i] for i in ids}
        predicted = np.array([live[i][0].predict() for i in ids]).reshape(-1, 4)
        assigned = np.full(len(group), -1)
        if len(ids) and len(group):
            iou = iou_matrix(predicted, boxes)
            rows, cols = linear_sum_assignment(-iou)
            for r, c in zip(rows, cols, strict=True):
                if iou[r, c] >= s.iou_min:
                    assigned[c] = ids[r]
        for k in range(len(group)):
            if assigned[k] < 0:
                assigned[k] = next_id
                live[next_id] = (Kalman(boxes[k], s), int(frame))
                next_id += 1
            else:
                kf = live[int(assigned[k])][0]
                kf.update(boxes[k])
                live[int(assigned[k])] = (kf, int(frame))
        out.append(group.assign(id=assigned))
    return pd.concat(out, ignore_index=True)


def keep_long(tracks: pd.DataFrame, min_length: int) -> pd.DataFrame:
    """The tracklets with at least ``min_length`` detections (the released code keeps those of
    more than 5)."""
    sizes = tracks.groupby("id")["frame"].transform("size")
    return tracks[sizes >= min_length].reset_index(drop=True)
