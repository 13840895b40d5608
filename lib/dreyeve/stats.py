"""Where drivers look: the dataset analyses of thesis Sec. 3.1.3 (Figs. 3.6-3.9, Table 3.5).

Pure functions on arrays (tested on constructed inputs in ``tests/test_stats.py``) and one pass
over a release (:func:`collect`) that reads what the analyses need through :mod:`dreyeve.data`,
so everything runs on the real release or on the synthetic world alike.

Conventions:

* Images and maps are (H, W) arrays at the *analysis size* (height, width) in pixels; points are
  ``(x, y)`` in pixels of that size, x to the right, y down, pixel centres at integer positions.
* A fixation map seen as a distribution: ``p = map / map.sum()``; its moment-matched 2-D
  Gaussian has mean ``mu = sum p (x, y)`` (px) and covariance ``Sigma = sum p (q - mu)(q - mu)^T``
  (px^2), so ``det(Sigma)`` is in px^4.
* Speed ranges are left-closed ``[lo, hi)`` km/h (:data:`SPEED_EDGES_KMH`).
* Trajectory labels (still / straight / curving) follow
  :func:`dreyeve.synth.motion.trajectory_labels`: still where speed < 5 km/h, else curving where
  the |course rate| smoothed over 1 s exceeds 5 deg/s, else straight.
* Semantic classes are the 19 Cityscapes train ids (:data:`CLASS_NAMES`); any other value (e.g.
  255, "ignore") is left out of every histogram.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
from scipy import stats as sps

from . import data, thesis
from .synth.motion import trajectory_labels

# ------------------------------------------------------------------------------------------
# constants and thesis references

#: Speed-range edges (km/h) of the Fig. 3.7 analysis: [0, 10), [10, 30), [30, 50), [50, 70),
#: [70, inf). Five ranges, as the five panels (a)-(e) of thesis Fig. 3.7.
SPEED_EDGES_KMH: tuple[float, ...] = (0.0, 10.0, 30.0, 50.0, 70.0, math.inf)

#: The nine thresholds of thesis Fig. 3.9 (shared reference, section 6).
THRESHOLDS: tuple[float, ...] = (0.00, 0.12, 0.25, 0.37, 0.50, 0.62, 0.75, 0.87, 1.00)

#: Tolerance of the thresholding: mask = map >= level - THRESHOLD_TOL, so the 1.00 level keeps
#: the pixels at the map's maximum (after normalisation to max 1) and is never empty.
THRESHOLD_TOL = 1e-6

#: Cityscapes train ids 0..18 (the labels of the segmentation model the thesis used, [221]).
CLASS_NAMES: tuple[str, ...] = data.CITYSCAPES_CLASSES

LANDSCAPE_ORDER = ("Downtown", "Countryside", "Highway")
#: Fig. 3.7 bar colours of the thesis caption: downtown red, countryside green, highway blue.
LANDSCAPE_COLOURS = {"Downtown": "tab:red", "Countryside": "tab:green", "Highway": "tab:blue"}
TRAJECTORY_ORDER = ("still", "straight", "curving")

#: Thesis reference (Sec. 3.1.3, Fig. 3.9): classes with a positive trend, "the real focus".
THESIS_RISING_CLASSES: tuple[str, ...] = ("road", "car", "person")
#: Thesis reference (Fig. 3.7): det(Sigma) decreases monotonically with speed (no values given
#: in the text; the figure's numbers are not reproduced here).
THESIS_SPREAD_TREND = "decreasing"

#: Kendall-tau cut of the trend test (see :func:`classify_trends`).
TREND_TAU_CUT = 0.5


# ------------------------------------------------------------------------------------------
# maps as distributions


def normalise_max(fmap: np.ndarray) -> np.ndarray:
    """(H, W) map scaled to max 1 (float64); an all-zero or non-finite map gives zeros."""
    m = np.asarray(fmap, dtype=np.float64)
    top = float(m.max()) if m.size else 0.0
    return m / top if top > 0 and math.isfinite(top) else np.zeros_like(m)


def normalise_sum(fmap: np.ndarray) -> np.ndarray:
    """(H, W) map scaled to sum 1 (float64); an all-zero map gives zeros."""
    m = np.asarray(fmap, dtype=np.float64)
    total = float(m.sum())
    return m / total if total > 0 else np.zeros_like(m)


def map_moments(fmap: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of a non-negative (H, W) map seen as a distribution over pixels.

    Returns:
        mu (2,) ``(x, y)`` in px, Sigma (2, 2) in px^2 (order x, y). NaNs for an all-zero map.
    """
    p = normalise_sum(fmap)
    if not p.any():
        return np.full(2, np.nan), np.full((2, 2), np.nan)
    h, w = p.shape
    px = p.sum(axis=0)  # (W,) marginal over x
    py = p.sum(axis=1)  # (H,) marginal over y
    xs = np.arange(w, dtype=np.float64)
    ys = np.arange(h, dtype=np.float64)
    mx, my = px @ xs, py @ ys
    vxx = px @ (xs - mx) ** 2
    vyy = py @ (ys - my) ** 2
    vxy = (ys - my) @ p @ (xs - mx)
    return np.array([mx, my]), np.array([[vxx, vxy], [vxy, vyy]])


def det_sigma(fmap: np.ndarray) -> float:
    """det of the covariance of the moment-matched Gaussian of an (H, W) map, px^4."""
    _, cov = map_moments(fmap)
    return float(np.linalg.det(cov)) if np.isfinite(cov).all() else math.nan


def gaussian_image(size: tuple[int, int], mu: Sequence[float], cov: np.ndarray) -> np.ndarray:
    """An (H, W) anisotropic Gaussian N(mu, cov) sampled at pixel centres (max 1).

    mu ``(x, y)`` px, cov (2, 2) px^2 (order x, y). Used to draw the fitted Gaussians.
    """
    h, w = size
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    d = np.stack([xx - mu[0], yy - mu[1]], axis=-1)
    inv = np.linalg.inv(np.asarray(cov, dtype=np.float64))
    q = np.einsum("...i,ij,...j->...", d, inv, d)
    return np.exp(-0.5 * q)


def peak_xy(fmap: np.ndarray, blur_px: float = 2.0) -> tuple[float, float]:
    """``(x, y)`` px of the maximum of an (H, W) map after a Gaussian blur of ``blur_px``."""
    m = np.asarray(fmap, dtype=np.float64)
    if blur_px > 0:
        m = cv2.GaussianBlur(m, (0, 0), blur_px)
    y, x = np.unravel_index(int(np.argmax(m)), m.shape)
    return float(x), float(y)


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


# ------------------------------------------------------------------------------------------
# speed, trajectory, conditions


def speed_bin_names(edges: Sequence[float] = SPEED_EDGES_KMH) -> list[str]:
    """Names ``"lo-hi"`` km/h (``"lo+"`` for the open last range) of the ranges ``edges``."""
    names = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        names.append(f"{lo:g}+" if math.isinf(hi) else f"{lo:g}-{hi:g}")
    return names


def speed_bins(speed_kmh: np.ndarray, edges: Sequence[float] = SPEED_EDGES_KMH) -> np.ndarray:
    """(N,) int index of the left-closed range ``[edges[i], edges[i+1])`` of each speed (km/h).

    -1 for NaN or speeds outside ``[edges[0], edges[-1])``.
    """
    s = np.asarray(speed_kmh, dtype=np.float64)
    idx = np.searchsorted(np.asarray(edges, dtype=np.float64), s, side="right") - 1
    bad = ~np.isfinite(s) | (idx < 0) | (idx >= len(edges) - 1)
    return np.where(bad, -1, idx).astype(np.int64)


def trajectory_shares(labels: np.ndarray, groups: np.ndarray) -> pd.DataFrame:
    """Percent of still / straight / curving frames per group.

    labels, groups: (N,) per-frame trajectory label and group (e.g. landscape).
    Returns: DataFrame indexed by group, columns ``still, straight, curving`` (percent, rows sum
    to 100) and ``frames``.
    """
    table = pd.crosstab(pd.Series(np.asarray(groups), name="group"),
                        pd.Series(np.asarray(labels), name="trajectory"))
    table = table.reindex(columns=list(TRAJECTORY_ORDER), fill_value=0)
    frames = table.sum(axis=1)
    out = table.div(frames, axis=0) * 100.0
    out["frames"] = frames
    out.columns.name = None
    return out


def run_trajectories(dataset: data.Dataset, runs: Iterable[int] | None = None) -> pd.DataFrame:
    """Per garmin frame of every run: ``run, frame, speed_kmh, course_deg, trajectory`` and the
    run's design (``landscape, time_of_day, weather, driver``), from ``speed_course_coord.txt``."""
    parts = []
    for n in dataset.runs if runs is None else runs:
        run = dataset.run(n)
        sc = run.speed_course()
        labels = trajectory_labels(sc["speed_kmh"].to_numpy(), sc["course_deg"].to_numpy(),
                                   data.GARMIN_FPS)
        design = run.design
        parts.append(pd.DataFrame({
            "run": n, "frame": sc["frame"].to_numpy(), "speed_kmh": sc["speed_kmh"].to_numpy(),
            "course_deg": sc["course_deg"].to_numpy(), "trajectory": labels,
            "landscape": design.landscape, "time_of_day": design.time_of_day,
            "weather": design.weather, "driver": design.driver}))
    return pd.concat(parts, ignore_index=True)


def trajectory_table(trajectories: pd.DataFrame) -> pd.DataFrame:
    """Table 3.5: measured shares per landscape beside the thesis's (``thesis_*`` columns).

    trajectories: as :func:`run_trajectories` (columns ``landscape``, ``trajectory``).
    """
    ours = trajectory_shares(trajectories["trajectory"].to_numpy(),
                             trajectories["landscape"].to_numpy())
    ours = ours.reindex([g for g in LANDSCAPE_ORDER if g in ours.index])
    ours.index.name = "landscape"
    for k in TRAJECTORY_ORDER:
        ours[f"thesis_{k}"] = [thesis.TRAJECTORY_SHARES_PERCENT[g][k] for g in ours.index]
    return ours


def subsequence_shares_by_weather(dataset: data.Dataset, n_frames: dict[int, int]) -> pd.DataFrame:
    """Percent of each weather's frames inside annotated sub-sequences of each type.

    n_frames: run -> number of garmin frames (the runs present). Sub-sequences are clipped to
    the run's frames. Returns: DataFrame indexed by weather, one column per type (``k`` acting,
    ``i`` inattentive, ``u`` uninteresting, ``e`` error; percent of all frames of the weather)
    plus ``annotated`` (their sum) and ``frames``.
    """
    subs = dataset.subsequences()
    subs = subs[subs["run"].isin(list(n_frames))]
    weather = {n: dataset.design[n].weather for n in n_frames}
    rows = []
    for w in data.WEATHERS:
        runs = [n for n in n_frames if weather[n] == w]
        total = sum(n_frames[n] for n in runs)
        part = subs[subs["run"].isin(runs)]
        row: dict[str, float] = {"weather": w}
        for kind in data.SUBSEQUENCE_TYPES:
            sel = part[part["type"] == kind]
            end = np.minimum(sel["end"].to_numpy(), sel["run"].map(n_frames).to_numpy() - 1)
            count = float(np.clip(end - sel["start"].to_numpy() + 1, 0, None).sum())
            row[kind] = 100.0 * count / total if total else math.nan
        row["annotated"] = sum(row[k] for k in data.SUBSEQUENCE_TYPES)
        row["frames"] = total
        rows.append(row)
    return pd.DataFrame(rows).set_index("weather")


# ------------------------------------------------------------------------------------------
# semantic classes inside the thresholded map


def class_histograms(labels: np.ndarray, fmap: np.ndarray,
                     thresholds: Sequence[float] = THRESHOLDS,
                     n_classes: int = len(CLASS_NAMES), tol: float = THRESHOLD_TOL) -> np.ndarray:
    """Pixel counts of each class inside the thresholded map, one row per threshold.

    labels: (H, W) integer class ids (values outside 0..n_classes-1 ignored); fmap: (H, W)
    non-negative map, normalised here to max 1; mask_t = map >= t - tol. An all-zero map gives
    zeros. Returns: (T, n_classes) int64 counts.
    """
    lab = np.asarray(labels).ravel().astype(np.int64)
    m = normalise_max(fmap).ravel()
    if lab.shape != m.shape:
        raise ValueError(f"labels {np.shape(labels)} and map {np.shape(fmap)} differ in shape")
    out = np.zeros((len(thresholds), n_classes), dtype=np.int64)
    if not m.any():
        return out
    valid = (lab >= 0) & (lab < n_classes)
    for i, t in enumerate(thresholds):
        sel = valid & (m >= t - tol)
        out[i] = np.bincount(lab[sel], minlength=n_classes)
    return out


def class_shares(counts: np.ndarray) -> np.ndarray:
    """(T, C) counts -> (T, C) shares, each row summing to 1 (NaN rows where a row is empty)."""
    c = np.asarray(counts, dtype=np.float64)
    total = c.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, c / total, np.nan)


def classify_trends(shares: np.ndarray, thresholds: Sequence[float] = THRESHOLDS,
                    names: Sequence[str] = CLASS_NAMES, *,
                    tau_cut: float = TREND_TAU_CUT) -> pd.DataFrame:
    """Trend of each class's share across the thresholds.

    Test: Kendall's tau between threshold and share; ``rising`` (true focus) where
    tau >= ``tau_cut``, ``falling`` (circumstantial) where tau <= -``tau_cut``, else ``flat``;
    ``absent`` where the class never falls inside a mask. Also reports the least-squares slope
    (share per unit threshold) and the share at the lowest and highest threshold.

    shares: (T, C) as :func:`class_shares`. Returns DataFrame indexed by class name.
    """
    s = np.asarray(shares, dtype=np.float64)
    t = np.asarray(thresholds, dtype=np.float64)
    rows = []
    for j, name in enumerate(names):
        y = s[:, j]
        ok = np.isfinite(y)
        if ok.sum() < 2 or not np.any(y[ok] > 0):
            rows.append((name, math.nan, math.nan, y[0], y[-1], "absent"))
            continue
        slope = float(np.polyfit(t[ok], y[ok], 1)[0])
        tau = float(sps.kendalltau(t[ok], y[ok]).statistic)
        tau = 0.0 if not math.isfinite(tau) else tau
        trend = "rising" if tau >= tau_cut else "falling" if tau <= -tau_cut else "flat"
        rows.append((name, tau, slope, y[0], y[-1], trend))
    return pd.DataFrame(rows, columns=["class", "kendall_tau", "slope", "share_at_min",
                                       "share_at_max", "trend"]).set_index("class")


def probability_map_path(segmentation_dir: str | os.PathLike[str], run: int, frame: int) -> Path:
    """``<segmentation_dir>/<run:02d>/<frame:06d>.npz`` (frame 0-based garmin index)."""
    return Path(segmentation_dir) / f"{int(run):02d}" / f"{int(frame):06d}.npz"


def load_probability_map(path: str | os.PathLike[str]) -> np.ndarray:
    """Labels of one frame from a saved class-probability map.

    The file is a compressed numpy archive (``np.savez_compressed``) holding one array of shape
    (1, 19, H, W) or (19, H, W) (the original layout: (1, 19, 270, 480)), class scores over the
    Cityscapes train ids. Returns (H, W) uint8 argmax over the classes.
    """
    path = Path(path)
    if not path.is_file():
        raise data.DatasetMissingError(f"{path}: segmentation file not found")
    with np.load(path) as z:
        if len(z.files) != 1:
            raise data.DatasetFormatError(path, f"expected one array, found {len(z.files)}")
        prob = z[z.files[0]]
    if prob.ndim == 4 and prob.shape[0] == 1:
        prob = prob[0]
    if prob.ndim != 3 or prob.shape[0] != len(CLASS_NAMES):
        raise data.DatasetFormatError(path, f"expected shape (1, 19, H, W), found {prob.shape}")
    return np.argmax(prob, axis=0).astype(np.uint8)


def resize_labels(labels: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H, W) labels resized to ``size`` (height, width) by nearest neighbour."""
    if labels.shape == tuple(size):
        return labels
    return cv2.resize(labels, (size[1], size[0]), interpolation=cv2.INTER_NEAREST)


class SegmentationSource:
    """Per-frame semantic labels of a run: the synthetic world's truth or saved probability maps.

    source: ``"synthetic"`` (``_truth/NN/labels.npz`` of the synthetic world: validation data,
    read only when asked for) or ``"probability_maps"`` (files under ``segmentation_dir`` named
    as :func:`probability_map_path`).
    """

    def __init__(self, source: str, dataset_root: Path, segmentation_dir: str = ""):
        if source not in ("synthetic", "probability_maps"):
            raise ValueError(f"unknown segmentation source {source!r}")
        if source == "probability_maps" and not segmentation_dir:
            raise ValueError("segmentation_source 'probability_maps' needs segmentation_dir")
        self.source, self.root, self.dir = source, Path(dataset_root), segmentation_dir
        self._run, self._labels = None, None

    def labels(self, run: int, frame: int, size: tuple[int, int]) -> np.ndarray:
        """(H, W) uint8 labels of garmin frame ``frame`` of ``run`` at ``size``."""
        if self.source == "probability_maps":
            return resize_labels(load_probability_map(probability_map_path(self.dir, run, frame)),
                                 size)
        if self._run != run:
            from .synth import truth

            self._run, self._labels = run, truth.load_labels(self.root, run)
        return resize_labels(self._labels[frame], size)


# ------------------------------------------------------------------------------------------
# one pass over the release


@dataclass
class AttentionData:
    """What :func:`collect` gathers (maps at the analysis size (H, W), float64).

    frames: one row per analysed frame: ``run, frame, speed_kmh, trajectory, speed_bin`` (index
      into ``speed_names``, -1 outside), design columns, ``det_sigma`` (px^4), ``mu_x, mu_y``
      (px), ``var_x, var_y`` (px^2) of the frame's own map.
    run_maps: run -> mean of the sum-normalised maps of its analysed frames.
    run_frames: run -> the run's mean roof frame (H, W, 3) uint8.
    bin_maps: (B, H, W) mean sum-normalised map per speed range (zeros where empty).
    class_counts: (T, C) class pixel counts inside the thresholded maps, or None.
    """

    size: tuple[int, int]
    frames: pd.DataFrame
    run_maps: dict[int, np.ndarray]
    run_frames: dict[int, np.ndarray]
    bin_maps: np.ndarray
    speed_names: list[str]
    class_counts: np.ndarray | None = None
    thresholds: tuple[float, ...] = THRESHOLDS
    notes: list[str] = field(default_factory=list)


def _run_maps(run: data.Run, frames: np.ndarray, size: tuple[int, int], map_source: str,
              step: int):
    if frames.size == 0:
        return
    if map_source == "release":
        wanted = set(int(f) for f in frames)
        for i, m in run.saliency_frames(0, int(frames.max()) + 1, step, size):
            if i in wanted:
                yield i, m.astype(np.float64)
    elif map_source == "pipeline":
        from . import gaze

        yield from zip(frames.tolist(), gaze.fixation_maps(run, frames, size), strict=True)
    else:
        raise ValueError(f"unknown map source {map_source!r} (release or pipeline)")


def collect(dataset: data.Dataset, *, size: tuple[int, int], frame_step: int,
            map_source: str = "release", runs: Iterable[int] | None = None,
            segmentation: SegmentationSource | None = None,
            speed_edges: Sequence[float] = SPEED_EDGES_KMH,
            thresholds: Sequence[float] = THRESHOLDS, progress: bool = False) -> AttentionData:
    """Read every ``frame_step``-th frame's fixation map (and labels) of ``runs`` once.

    Frames listed in ``missing_gt.txt`` and all-zero maps are left out. ``size``: analysis
    (height, width) px; ``map_source``: ``"release"`` (``video_saliency.avi``) or
    ``"pipeline"`` (:func:`dreyeve.gaze.fixation_maps`).
    """
    from tqdm.auto import tqdm

    size = (int(size[0]), int(size[1]))
    runs = list(dataset.runs if runs is None else runs)
    traj = run_trajectories(dataset, runs)
    missing = dataset.missing_gt()
    names = speed_bin_names(speed_edges)
    bin_sum = np.zeros((len(names), *size))
    bin_n = np.zeros(len(names))
    counts = None if segmentation is None else np.zeros((len(thresholds), len(CLASS_NAMES)),
                                                        dtype=np.int64)
    rows, run_maps, run_frames, skipped = [], {}, {}, 0
    for n in tqdm(runs, disable=not progress, desc="runs"):
        run = dataset.run(n)
        t = traj[traj["run"] == n].set_index("frame")
        n_frames = min(run.n_frames, len(t))
        bad = set(missing.loc[missing["run"] == n, "frame"].tolist())
        frames = np.array([f for f in range(0, n_frames, frame_step) if f not in bad])
        acc, k = np.zeros(size), 0
        for f, m in _run_maps(run, frames, size, map_source, frame_step):
            p = normalise_sum(m)
            if not p.any():
                skipped += 1
                continue
            mu, cov = map_moments(p)
            b = int(speed_bins(np.array([t.at[f, "speed_kmh"]]), speed_edges)[0])
            if b >= 0:
                bin_sum[b] += p
                bin_n[b] += 1
            acc += p
            k += 1
            if counts is not None:
                counts += class_histograms(segmentation.labels(n, f, size), m, thresholds)
            rows.append((n, f, t.at[f, "speed_kmh"], t.at[f, "trajectory"], b,
                         float(np.linalg.det(cov)), mu[0], mu[1], cov[0, 0], cov[1, 1]))
        run_maps[n] = acc / max(k, 1)
        run_frames[n] = run.mean_frame(size)
        run.close()
    frames_df = pd.DataFrame(rows, columns=["run", "frame", "speed_kmh", "trajectory",
                                            "speed_bin", "det_sigma", "mu_x", "mu_y", "var_x",
                                            "var_y"])
    design = dataset.design_table().set_index("run")
    frames_df = frames_df.join(design[["landscape", "time_of_day", "weather", "driver"]],
                               on="run")
    bin_maps = bin_sum / np.maximum(bin_n, 1)[:, None, None]
    notes = [f"{skipped} all-zero maps left out"] if skipped else []
    return AttentionData(size, frames_df, run_maps, run_frames, bin_maps, names, counts,
                         tuple(thresholds), notes)


# ------------------------------------------------------------------------------------------
# tables from the collected data


def mean_of(maps: Iterable[np.ndarray]) -> np.ndarray:
    """Mean of equally shaped arrays (float64)."""
    maps = [np.asarray(m, dtype=np.float64) for m in maps]
    return np.mean(maps, axis=0)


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


def speed_table(att: AttentionData) -> pd.DataFrame:
    """Fig. 3.7 numbers per speed range: frames, Gaussian mean/covariance of the range's mean map
    (px, px^2 at the analysis size), det(Sigma) (px^4) and the landscape shares (percent)."""
    f = att.frames[att.frames["speed_bin"] >= 0]
    rows = []
    for b, name in enumerate(att.speed_names):
        sel = f[f["speed_bin"] == b]
        row: dict[str, object] = {"speed_range_kmh": name, "frames": len(sel)}
        mu, cov = map_moments(att.bin_maps[b])
        row.update(mu_x=mu[0], mu_y=mu[1], sigma_xx=cov[0, 0], sigma_yy=cov[1, 1],
                   sigma_xy=cov[0, 1],
                   det_sigma=float(np.linalg.det(cov)) if np.isfinite(cov).all() else math.nan)
        for g in LANDSCAPE_ORDER:
            row[f"share_{g.lower()}_pct"] = 100.0 * float((sel["landscape"] == g).mean()) \
                if len(sel) else math.nan
        rows.append(row)
    table = pd.DataFrame(rows).set_index("speed_range_kmh")
    table["thesis_det_trend"] = THESIS_SPREAD_TREND
    return table


def condition_variance(frames: pd.DataFrame,
                       conditions: Sequence[str] = ("time_of_day", "weather", "landscape",
                                                    "driver")) -> pd.DataFrame:
    """Spread of the per-frame maps aggregated by condition.

    frames: :attr:`AttentionData.frames`. Returns long table (condition, value) with ``frames``,
    median and mean of log10 det(Sigma) (px^4), and the mean per-frame variance along x and y
    (px^2).
    """
    f = frames[np.isfinite(frames["det_sigma"]) & (frames["det_sigma"] > 0)].copy()
    f["log10_det"] = np.log10(f["det_sigma"])
    parts = []
    for c in conditions:
        g = f.groupby(c).agg(frames=("det_sigma", "size"), median_det_sigma=("det_sigma", "median"),
                             mean_log10_det=("log10_det", "mean"), mean_var_x=("var_x", "mean"),
                             mean_var_y=("var_y", "mean"))
        g.index = pd.MultiIndex.from_product([[c], g.index], names=["condition", "value"])
        parts.append(g)
    return pd.concat(parts)


def semantic_table(att: AttentionData, tau_cut: float = TREND_TAU_CUT) -> pd.DataFrame:
    """Fig. 3.9 numbers: share (percent) of each class per threshold, trend, thesis reference."""
    shares = class_shares(att.class_counts)
    table = pd.DataFrame(100.0 * shares.T, index=pd.Index(CLASS_NAMES, name="class"),
                         columns=[f"share_pct_t{t:.2f}" for t in att.thresholds])
    trends = classify_trends(shares, att.thresholds, tau_cut=tau_cut)
    table = table.join(trends[["kendall_tau", "slope", "trend"]])
    table["thesis_trend"] = ["rising" if c in THESIS_RISING_CLASSES else "" for c in CLASS_NAMES]
    return table


# ------------------------------------------------------------------------------------------
# the closing check


def check_statements(speed: pd.DataFrame, trends: pd.DataFrame, trajectory: pd.DataFrame,
                     peak_vp_frac: float, *, tolerance_pp: float = 10.0,
                     vp_cut_frac: float = 0.1) -> pd.DataFrame:
    """The thesis's Sec. 3.1.3 statements against this run's numbers.

    speed: :func:`speed_table` (``det_sigma`` per range, ranges in increasing speed);
    trends: :func:`classify_trends` (``trend`` by class); trajectory: :func:`trajectory_table`;
    peak_vp_frac: distance of the whole-dataset mean map's peak from the vanishing point as a
    fraction of the image width.

    Rules: the spread shrinks with speed when Kendall's tau of det(Sigma) vs range is negative
    and the fastest non-empty range has a smaller det than the slowest; a class is a true focus
    when its trend is ``rising``; a landscape's straight share holds within ``tolerance_pp``
    percentage points; the attraction holds when the peak lies within ``vp_cut_frac`` of the
    width of the vanishing point.

    Returns: DataFrame ``statement, thesis, measured, holds`` (bool).
    """
    rows = []
    det = speed["det_sigma"].to_numpy(dtype=np.float64)
    ok = np.isfinite(det)
    if ok.sum() >= 2:
        tau = float(sps.kendalltau(np.arange(ok.sum()), det[ok]).statistic)
        holds = bool(tau < 0 and det[ok][-1] < det[ok][0])
    else:
        tau, holds = math.nan, False
    measured = ", ".join(f"{k}: {v:.3g}" for k, v in zip(speed.index[ok], det[ok], strict=True))
    rows.append(("spread of the mean map shrinks as speed grows (Fig. 3.7)",
                 "det(Sigma) decreases with speed", f"{measured} (tau {tau:.2f})", holds))
    rows.append(("gaze is attracted to the vanishing point (Fig. 3.6)",
                 "mean map peaks at the vanishing point",
                 f"peak at {100 * peak_vp_frac:.1f}% of the width from it",
                 bool(peak_vp_frac <= vp_cut_frac)))
    for c in THESIS_RISING_CLASSES:
        trend = trends["trend"].get(c, "absent")
        rows.append((f"{c} is a true focus of attention (Fig. 3.9)", "rising share",
                     f"{trend} (tau {trends['kendall_tau'].get(c, math.nan):.2f})",
                     trend == "rising"))
    for g in trajectory.index:
        ref, got = trajectory.at[g, "thesis_straight"], trajectory.at[g, "straight"]
        rows.append((f"{g}: the car goes straight most of the time (Table 3.5)",
                     f"{ref:.0f}% straight", f"{got:.1f}% straight",
                     bool(abs(got - ref) <= tolerance_pp)))
    if "Highway" in trajectory.index:
        hw, top = trajectory.at["Highway", "straight"], trajectory["straight"].max()
        rows.append(("highway runs go straight the most (up to 98%, Table 3.5)",
                     "Highway has the largest straight share",
                     f"Highway {hw:.1f}%, largest {top:.1f}%", bool(hw >= top)))
    return pd.DataFrame(rows, columns=["statement", "thesis", "measured", "holds"])


# ------------------------------------------------------------------------------------------
# small helpers the notebook uses


def segmentation_for(source: str, dataset_root: Path,
                     segmentation_dir: str = "") -> tuple[SegmentationSource | None, str]:
    """The segmentation source to use, or None with the reason the semantic analysis is skipped.

    ``"none"`` skips it; ``"probability_maps"`` without ``segmentation_dir`` skips it too (the
    release has no segmentation); ``"synthetic"`` needs the synthetic world's ``_truth`` folder.
    """
    if source == "none":
        return None, "segmentation_source is 'none'"
    if source == "probability_maps" and not segmentation_dir:
        return None, "segmentation_source 'probability_maps' but no segmentation_dir given"
    if source == "synthetic" and not (Path(dataset_root) / "_truth").is_dir():
        return None, f"{dataset_root} is not the synthetic world (no _truth folder)"
    return SegmentationSource(source, dataset_root, segmentation_dir), ""


def truth_vanishing_points(dataset: data.Dataset, size: tuple[int, int]
                           ) -> dict[int, tuple[float, float]]:
    """Synthetic world only (validation): run -> true vanishing point ``(x, y)`` px at the
    analysis ``size``, the median over the run's straight frames (all frames if none).

    The truth's ``vp`` is the road point 150 m ahead in the car's lane projected into the roof
    camera, per frame; in bends it leaves the image, hence the median over straight frames.
    """
    from .synth import truth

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


def strip_frames(n_frames: int, rows: int, step: int) -> list[int]:
    """Garmin frames of a Fig. 3.8 strip: ``rows`` frames ``step`` apart, the step shrunk to fit
    a run of ``n_frames`` frames."""
    step = max(1, min(int(step), (n_frames - 1) // max(rows - 1, 1)))
    return [k * step for k in range(rows) if k * step < n_frames]


def mean_panels(att: AttentionData, dataset: data.Dataset, example_run: int
                ) -> list[tuple[str, np.ndarray, np.ndarray, tuple[float, float]]]:
    """Fig. 3.6 panels ``(name, mean frame, mean map, estimated vanishing point)``: the example
    run, the whole dataset and each landscape present (means of the runs' means)."""
    groups = [(f"run {example_run:02d}", [example_run]), ("all runs", list(att.run_maps))]
    for g in LANDSCAPE_ORDER:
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
