"""Optical flow of the roof camera, the multi-branch model's motion input (thesis Sec. 3.3).

Convention: the flow of garmin frame ``t`` is the dense displacement from frame ``t - 1`` to frame
``t``, defined on frame ``t - 1``'s pixel grid (OpenCV's ``calc(prev, next)``), in pixels of the
size it is returned at, (u, v) = (x to the right, y down); frame 0 has zero flow. Flow is computed
on grey frames at the video's own resolution and then resized (vectors scaled with the axes); the
clip caches estimate it on grey frames first shrunk to a working resolution tied to the clip size
(:mod:`dreyeve.preprocess.working`, ``run_flow(..., working=)``).

Estimators (OpenCV): DIS (dense inverse search, Kroeger et al. 2016) and Farneback's polynomial
expansion; :data:`DEFAULT_METHOD` is chosen in notebook ``05_model_inputs`` from their measured
end-point error against the synthetic world's true motion field and their speed.

The network sees flow as the original did: colour-coded with the Middlebury wheel (Baker et al.,
IJCV 2011: hue = direction, saturation = magnitude), the magnitude normalised by the frame's own
maximum radius (:func:`flow_to_colour`). Direction and normalised magnitude are recovered from the
colour by :func:`colour_to_flow`; the vectors themselves are kept by the caches (float16).
"""

from __future__ import annotations

import sys
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from datetime import UTC, datetime

import cv2
import numpy as np
import pandas as pd

from .. import data
from ..data import truth
from ..study import cache
from ..study.progress import progress_bar

FLOW_METHODS = ("dis", "farneback")
#: The estimator the model inputs use (see the module docstring for how it was chosen).
DEFAULT_METHOD = "dis"

#: Middlebury colour wheel: number of hues between the primaries, in wheel order
#: red-yellow, yellow-green, green-cyan, cyan-blue, blue-magenta, magenta-red.
WHEEL_SEGMENTS = (15, 6, 4, 11, 13, 6)


@dataclass(frozen=True)
class FlowParams:
    """Settings of the flow estimate (part of every cache key)."""

    method: str = DEFAULT_METHOD  # "dis" or "farneback"
    dis_preset: str = "medium"  # DIS preset: "ultrafast", "fast" or "medium"
    farneback_levels: int = 4
    farneback_window: int = 15  # px
    farneback_iterations: int = 3

    def __post_init__(self) -> None:
        if self.method not in FLOW_METHODS:
            raise ValueError(f"flow method must be one of {', '.join(FLOW_METHODS)}, "
                             f"got {self.method!r}")
        if self.dis_preset not in _DIS_PRESETS:
            raise ValueError(f"DIS preset must be one of {', '.join(_DIS_PRESETS)}, "
                             f"got {self.dis_preset!r}")

    def as_dict(self) -> dict:
        return asdict(self)


_DIS_PRESETS = {"ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
                "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
                "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM}


def _grey(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image


def estimate_flow(previous: np.ndarray, current: np.ndarray,
                  params: FlowParams = FlowParams()) -> np.ndarray:
    """Dense flow from ``previous`` to ``current`` (RGB or grey uint8 images of equal size).

    Returns:
        (H, W, 2) float32, pixels of the input, on ``previous``'s grid.
    """
    a, b = _grey(previous), _grey(current)
    if a.shape != b.shape:
        raise ValueError(f"frames differ in size: {a.shape} and {b.shape}")
    if params.method == "dis":
        dis = cv2.DISOpticalFlow_create(_DIS_PRESETS[params.dis_preset])
        return dis.calc(a, b, None)
    return cv2.calcOpticalFlowFarneback(
        a, b, None, pyr_scale=0.5, levels=params.farneback_levels,
        winsize=params.farneback_window, iterations=params.farneback_iterations, poly_n=5,
        poly_sigma=1.1, flags=0)


def resize_flow(flow: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H, W, 2) flow resized to ``size`` = (height, width), vectors scaled with each axis."""
    h, w = flow.shape[:2]
    if (h, w) == tuple(size):
        return flow.astype(np.float32, copy=False)
    out = cv2.resize(flow, (size[1], size[0]), interpolation=cv2.INTER_AREA
                     if size[0] * size[1] < h * w else cv2.INTER_LINEAR)
    out[..., 0] *= size[1] / w
    out[..., 1] *= size[0] / h
    return out


def mirror_flow(flow: np.ndarray) -> np.ndarray:
    """Flow of the horizontally mirrored frames: columns reversed and the x component negated.

    flow: (..., H, W, 2). Returns a new array.
    """
    out = flow[..., ::-1, :].copy()
    out[..., 0] *= -1
    return out


def run_flow(run: data.Run, size: tuple[int, int] | None = None, *,
             frames: Iterable[int] | None = None, params: FlowParams = FlowParams(),
             working: tuple[int, int] | None = None, progress: bool = False) -> np.ndarray:
    """The flow of garmin frames of a run (see the module convention), at ``size``.

    Args:
        size: (height, width) of the result; None = the video's own.
        frames: 0-based garmin frames (default: all); frame 0 gets zero flow.
        working: (height, width) the frames are shrunk to (area averaging) before the flow is
            estimated (:func:`dreyeve.preprocess.working.working_size`); None = the video's own
            resolution, as the module convention says.
    Returns:
        (N, H, W, 2) float32, pixels of ``size``.
    """
    video = run.video(data.GARMIN_VIDEO)
    native = (video.height, video.width)
    size = native if size is None else (int(size[0]), int(size[1]))
    working = native if working is None else (int(working[0]), int(working[1]))
    if not (0 < working[0] <= native[0] and 0 < working[1] <= native[1]):
        raise ValueError(f"working size {working} must be positive and no larger than the "
                         f"video's {native} (height, width)")
    wanted = list(range(run.n_frames)) if frames is None else [int(f) for f in frames]
    out = np.zeros((len(wanted), *size, 2), np.float32)
    if not wanted:
        return out
    positions: dict[int, list[int]] = {}
    for i, f in enumerate(wanted):
        positions.setdefault(f, []).append(i)
    needed = sorted({f - 1 for f in positions if f > 0} | {f for f in positions if f > 0})
    previous_frame, previous = None, None
    for f in progress_bar(needed, desc=f"flow run {run.number:02d}", enabled=progress,
                          leave=False):
        current = video.read(f)
        if working != native:
            current = cv2.resize(_grey(current), (working[1], working[0]),
                                 interpolation=cv2.INTER_AREA)
        if previous_frame == f - 1 and f in positions:
            flow = resize_flow(estimate_flow(previous, current, params), size)
            for i in positions[f]:
                out[i] = flow
        previous_frame, previous = f, current
    return out


# --------------------------------------------------------------------------------------------
# Middlebury colour coding


def colour_wheel() -> np.ndarray:
    """(55, 3) float64 RGB in [0, 1] of the Middlebury wheel, from red through yellow, green,
    cyan, blue and magenta back towards red."""
    ry, yg, gc, cb, bm, mr = WHEEL_SEGMENTS
    rows = []
    ramps = ((ry, (1, 0, 0), (1, 1, 0)), (yg, (1, 1, 0), (0, 1, 0)), (gc, (0, 1, 0), (0, 1, 1)),
             (cb, (0, 1, 1), (0, 0, 1)), (bm, (0, 0, 1), (1, 0, 1)), (mr, (1, 0, 1), (1, 0, 0)))
    for n, start, end in ramps:
        a = np.arange(n)[:, None] / n
        rows.append((1 - a) * np.array(start, float) + a * np.array(end, float))
    return np.concatenate(rows)


_WHEEL = colour_wheel()
_WHEEL32 = _WHEEL.astype(np.float32)


def _hue(angle01: np.ndarray) -> np.ndarray:
    """Wheel colour (..., 3) at positions in [0, 1) around the wheel, linearly interpolated."""
    n = len(_WHEEL)
    position = np.asarray(angle01) * n
    below = np.floor(position)
    k0 = below.astype(np.int64) % n
    frac = (position - below)[..., None].astype(_WHEEL32.dtype)
    c0 = _WHEEL32[k0]
    return c0 + frac * (_WHEEL32[(k0 + 1) % n] - c0)


def flow_to_colour(flow: np.ndarray, max_radius: float | np.ndarray | None = None) -> np.ndarray:
    """Middlebury colour coding of flow (..., H, W, 2) -> (..., H, W, 3) uint8 RGB.

    The magnitude is divided by ``max_radius`` (default: each frame's own largest magnitude, as
    the original inputs); zero flow is white, the largest vector of a frame fully saturated.
    Direction (u, v) maps to the wheel position ``atan2(-v, -u) / (2 pi) + 1/2``. Computed in
    float32.
    """
    f = np.asarray(flow, np.float32)
    u, v = f[..., 0], f[..., 1]
    radius = np.hypot(u, v)
    if max_radius is None:
        max_radius = radius.max(axis=(-2, -1), keepdims=True)
    else:
        max_radius = np.asarray(max_radius, np.float32)
        max_radius = max_radius.reshape(max_radius.shape + (1, 1)) if max_radius.ndim else \
            max_radius
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(max_radius > 0, radius / np.maximum(max_radius, np.float32(1e-12)),
                     np.float32(0))
    position = (np.arctan2(-v, -u) * np.float32(1 / np.pi) + 1) * np.float32(0.5)
    colour = _hue(position % np.float32(1.0))
    r = np.minimum(r, 1.0)[..., None]
    colour = 1 - r * (1 - colour)
    return np.clip(np.rint(colour * 255), 0, 255).astype(np.uint8)


def colour_to_flow(colour: np.ndarray, max_radius: float) -> np.ndarray:
    """Inverse of :func:`flow_to_colour` for one frame: (H, W, 3) uint8 -> (H, W, 2) float32 flow,
    given the radius the frame was normalised by. Exact up to the 8-bit quantisation.

    Every wheel colour has one channel at 1 and one at 0, so the saturation is ``1 - min`` and the
    hue's (max, min) channels name the wheel segment, its middle channel the place in it.
    """
    c = np.asarray(colour, np.float64) / 255.0
    r = 1.0 - c.min(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        hue = np.where(r[..., None] > 1e-9, 1 - (1 - c) / np.maximum(r[..., None], 1e-9), 1.0)
    hue = np.clip(hue, 0.0, 1.0)
    top, low = hue.argmax(axis=-1), hue.argmin(axis=-1)
    red, green, blue = hue[..., 0], hue[..., 1], hue[..., 2]
    starts = np.cumsum((0, *WHEEL_SEGMENTS[:-1]))
    # (channel at 1, channel at 0) -> (segment, place in the segment from 0 to 1)
    cases = [((0, 2), 0, green), ((1, 2), 1, 1 - red), ((1, 0), 2, blue),
             ((2, 0), 3, 1 - green), ((2, 1), 4, red), ((0, 1), 5, 1 - blue)]
    position = np.zeros(hue.shape[:-1])
    for (hi, lo), segment, place in cases:
        sel = (top == hi) & (low == lo)
        position[sel] = starts[segment] + place[sel] * WHEEL_SEGMENTS[segment]
    angle = (position / len(_WHEEL) * 2 - 1) * np.pi  # atan2(-v, -u)
    magnitude = r * max_radius
    return np.stack([-magnitude * np.cos(angle), -magnitude * np.sin(angle)],
                    axis=-1).astype(np.float32)


# --------------------------------------------------------------------------------------------
# against the synthetic truth


def endpoint_error(estimate: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Per-pixel end-point error |estimate - true| (px) of (..., 2) flows."""
    return np.linalg.norm(np.asarray(estimate, np.float64) - np.asarray(true, np.float64),
                          axis=-1)


def _truth_flow_key(dataset: data.Dataset, runs: Iterable[int] | None, **parts) -> str:
    """Cache key of a measurement against the true flow: the dataset's identity, the runs, each
    run's ``flow.npz`` (name, size, modification time), ``parts``, this module's code and the
    OpenCV version (its flow estimators)."""
    if not truth.truth_available(dataset.root):
        raise data.DatasetMissingError(
            f"{dataset.root}: no truth folder; the flow error needs the synthetic world")
    numbers = [int(n) for n in (dataset.runs if runs is None else runs)]
    files = []
    for number in numbers:
        path = truth.truth_dir(dataset.root, number) / "flow.npz"
        stat = path.stat() if path.is_file() else None
        files.append(f"{number}:{stat.st_size}:{stat.st_mtime_ns}" if stat else f"{number}:-")
    return cache.make_key(code=(sys.modules[__name__],), dataset=dataset.identity()["sha256"],
                          runs=numbers, truth_flow=files,
                          libraries=cache.library_versions(("opencv-python-headless",)), **parts)


def flow_errors(dataset: data.Dataset, runs: Iterable[int] | None = None, *,
                params: FlowParams = FlowParams(), progress: bool = False) -> pd.DataFrame:
    """End-point error of the estimated flow against the synthetic world's true motion field, on
    every frame the truth holds a field for, at the roof video's resolution. Cached under
    ``data/cache/flow/errors/`` (key: :func:`_truth_flow_key` with ``params``).

    Returns:
        One row per frame: ``run, frame`` (the later frame of the pair), ``landscape,
        time_of_day, weather``, ``epe_median_px``, ``epe_p95_px``, ``epe_mean_px``,
        ``valid_share`` (pixels with an exact true motion).
    """
    key = _truth_flow_key(dataset, runs, params=asdict(params))
    return cache.cached_table("flow/errors", key,
                              lambda: _flow_errors(dataset, runs, params=params,
                                                   progress=progress),
                              columns=["run", "frame", "epe_median_px"])


def _flow_errors(dataset: data.Dataset, runs: Iterable[int] | None = None, *,
                 params: FlowParams = FlowParams(), progress: bool = False) -> pd.DataFrame:
    """:func:`flow_errors`, computed."""
    rows = []
    for number in progress_bar(list(dataset.runs if runs is None else runs), desc="flow error",
                               enabled=progress):
        run = dataset.run(number)
        fields = truth.load_true_flow(dataset.root, number)
        d = run.design
        for k, frame in enumerate(fields["frames"]):
            estimate = estimate_flow(run.garmin_frame(int(frame) - 1), run.garmin_frame(int(frame)),
                                     params)
            valid = fields["valid"][k]
            error = endpoint_error(estimate, fields["flow"][k].astype(np.float32))[valid]
            rows.append({"run": number, "frame": int(frame), "landscape": d.landscape,
                         "time_of_day": d.time_of_day, "weather": d.weather,
                         "epe_median_px": float(np.median(error)) if error.size else np.nan,
                         "epe_p95_px": float(np.percentile(error, 95)) if error.size else np.nan,
                         "epe_mean_px": float(error.mean()) if error.size else np.nan,
                         "valid_share": float(valid.mean())})
        run.close()
    return pd.DataFrame(rows)


def flow_error_table(errors: pd.DataFrame) -> pd.DataFrame:
    """``flow_error.csv``: per group (``overall``, each landscape, each time of day) the median
    over frames of the per-frame median and 95th-percentile EPE (px), and the frames."""
    groups = {"overall": errors}
    for column in ("landscape", "time_of_day"):
        for value in sorted(errors[column].unique()):
            groups[f"{column}={value}"] = errors[errors[column] == value]
    rows = [{"group": name, "epe_median_px": float(g["epe_median_px"].median()),
             "epe_p95_px": float(g["epe_p95_px"].median()), "frames": len(g)}
            for name, g in groups.items()]
    return pd.DataFrame(rows).set_index("group")


def error_by_row(dataset: data.Dataset, runs: Iterable[int] | None = None, *, bands: int = 9,
                 params: FlowParams = FlowParams()) -> pd.DataFrame:
    """Median EPE and median true flow magnitude (px) per horizontal band of image rows, pooled
    over every true flow field of ``runs``: columns ``row_centre, epe_median_px,
    true_magnitude_px, pixels``. Cached under ``data/cache/flow/error_by_row/``."""
    key = _truth_flow_key(dataset, runs, params=asdict(params), bands=int(bands))
    return cache.cached_table("flow/error_by_row", key,
                              lambda: _error_by_row(dataset, runs, bands=bands, params=params),
                              columns=["row_centre", "epe_median_px"])


def _error_by_row(dataset: data.Dataset, runs: Iterable[int] | None, *, bands: int,
                  params: FlowParams) -> pd.DataFrame:
    """:func:`error_by_row`, computed."""
    errors: list[list[np.ndarray]] = [[] for _ in range(bands)]
    magnitudes: list[list[np.ndarray]] = [[] for _ in range(bands)]
    height = 0
    for number in dataset.runs if runs is None else runs:
        run = dataset.run(number)
        fields = truth.load_true_flow(dataset.root, number)
        for k, frame in enumerate(fields["frames"]):
            true = fields["flow"][k].astype(np.float32)
            estimate = estimate_flow(run.garmin_frame(int(frame) - 1),
                                     run.garmin_frame(int(frame)), params)
            error, valid = endpoint_error(estimate, true), fields["valid"][k]
            height = true.shape[0]
            for b, rows in enumerate(np.array_split(np.arange(height), bands)):
                sel = valid[rows]
                errors[b].append(error[rows][sel])
                magnitudes[b].append(np.linalg.norm(true[rows], axis=-1)[sel])
        run.close()
    out = []
    for b, rows in enumerate(np.array_split(np.arange(height), bands)):
        e, m = np.concatenate(errors[b] or [np.zeros(0)]), np.concatenate(magnitudes[b] or
                                                                            [np.zeros(0)])
        out.append({"row_centre": float(rows.mean()) if rows.size else np.nan,
                    "epe_median_px": float(np.median(e)) if e.size else np.nan,
                    "true_magnitude_px": float(np.median(m)) if m.size else np.nan,
                    "pixels": int(e.size)})
    return pd.DataFrame(out)


def compare_methods(dataset: data.Dataset, candidates: Iterable[FlowParams],
                    runs: Iterable[int] | None = None) -> pd.DataFrame:
    """Each estimator's error against the truth and its speed, on the same frames.

    Returns: one row per candidate: ``method, dis_preset, epe_median_px`` (median over frames of
    the per-frame median), ``epe_p95_px``, ``day_epe_median_px`` (frames not at night),
    ``ms_per_frame`` (wall time per frame pair at the video's resolution on this machine,
    decoding the two frames included), ``measured_utc`` (when: the table is cached under
    ``data/cache/flow/methods/``, so a rerun shows the first run's timings).
    """
    candidates = list(candidates)
    key = _truth_flow_key(dataset, runs, candidates=[asdict(c) for c in candidates])
    return cache.cached_table("flow/methods", key,
                              lambda: _compare_methods(dataset, candidates, runs),
                              columns=["method", "epe_median_px", "ms_per_frame"])


def _compare_methods(dataset: data.Dataset, candidates: list[FlowParams],
                     runs: Iterable[int] | None) -> pd.DataFrame:
    """:func:`compare_methods`, computed (the errors too: a cached table would time nothing)."""
    import time

    measured = datetime.now(UTC).strftime("%Y-%m-%d %H:%M")
    rows = []
    for params in candidates:
        started = time.perf_counter()
        errors = _flow_errors(dataset, runs, params=params)
        elapsed = time.perf_counter() - started
        day = errors[errors["time_of_day"] != "Night"]
        rows.append({"method": params.method,
                     "dis_preset": params.dis_preset if params.method == "dis" else "",
                     "epe_median_px": float(errors["epe_median_px"].median()),
                     "epe_p95_px": float(errors["epe_p95_px"].median()),
                     "day_epe_median_px": float(day["epe_median_px"].median()),
                     "ms_per_frame": 1000 * elapsed / max(len(errors), 1),
                     "measured_utc": measured})
    return pd.DataFrame(rows)
