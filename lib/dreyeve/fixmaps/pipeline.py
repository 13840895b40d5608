"""Gaze registration and fixation maps from the raw release (thesis Sec. 3.1.2).

The pipeline the original project never released, from the files every user has
(``video_etg.avi``, ``etg_samples.txt``, ``video_garmin.avi``):

1. **ETG -> roof homography per garmin frame** (:func:`registration_for`, computed by
   :func:`dreyeve.fixmaps.registration.register_run`): SIFT on the glasses frame
   that belongs to the garmin frame (the median ``frame_etg`` of its gaze samples) and on the roof
   frame, ratio test, RANSAC (:mod:`.homography`, the original settings). A frame with
   fewer than 8 inliers has no projection: its samples are dropped, and it is reported
   (``RunRegistration.etg_ok``).
2. **Roof -> roof homographies** between consecutive roof frames, *composed* into
   ``H_{t+i -> t}`` for |i| <= 12 (:func:`window_homographies`). Composition was kept over
   direct estimation between t and t+i: see ``notebooks/02_fixation_maps.ipynb`` for the measured
   comparison against the synthetic truth.
3. **Projection** (:func:`project_samples`): every non-NaN sample (saccades included, as the
   original) goes to its own roof frame; samples below the run's lower bound (in that frame's
   coordinates) are dropped as projection errors; then each is moved into every frame t of the
   window with ``H_{s -> t}``.
4. **Maps** (:func:`fixation_maps`): Eq. 3.1 by :mod:`.render` at any working size.

**Lower bound.** The original clicked, on each run's mean frame, a row below which gaze was
discarded (road just ahead and bonnet; 795-1029 px at 1080p). Here it is derived from the run's
own projected gaze: ``bound_y = median(y) + 6 * 1.4826 * MAD(y)`` of the registered samples'
roof-frame rows, clipped to [0.70, 1.0] of the frame height (:func:`lower_bound`). Gaze that far
below the bulk of a run's fixations is what the manual bound removed.

Everything per run is cached under ``data/cache/gaze/`` keyed by the run's input files, the
parameters and the code (:mod:`dreyeve.study.cache`).
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .. import data
from ..data import MAP_CUTOFF, MAP_WINDOW_FRAMES, SIGMA_FULL_RES_PX
from ..study import cache
from ..study.parallel import map_jobs
from . import homography, registration, render
from .registration import RunRegistration


@dataclass(frozen=True)
class GazeParams:
    """Every setting of the pipeline; part of the cache key."""

    registration: homography.RegistrationParams = field(
        default_factory=homography.RegistrationParams)
    window: int = MAP_WINDOW_FRAMES  # frames, centred on t (thesis k = 25)
    #: How roof(t+i) -> roof(t) is obtained for |i| <= window // 2 (see :func:`direct_offsets`):
    #: "composed" chains consecutive homographies; "direct" estimates every pair by SIFT;
    #: "binary" estimates the pairs 1, 2, 4, 8 frames apart and composes any other offset from
    #: at most three of them. Where an estimate is missing the consecutive chain stands in.
    roof_homographies: str = "binary"
    sigma_full_px: float = SIGMA_FULL_RES_PX
    cutoff: float = MAP_CUTOFF
    lower_bound_mads: float = 6.0  # robust standard deviations below the median gaze row
    lower_bound_min_fraction: float = 0.70  # never above this fraction of the frame height

    @property
    def half_window(self) -> int:
        return self.window // 2


def profile_gaze_params(registration_equalise: bool, registration_features: int,
                        registration_max_height: int) -> GazeParams:
    """The pipeline's settings from a profile's registration keys (the notebook parameters of the
    same names; the other settings are the pipeline's defaults). Notebooks 02 and 04 both build
    theirs here, so that 04's pipeline maps are the ones 02 cached."""
    return GazeParams(registration=homography.RegistrationParams(
        equalise=registration_equalise, sift_features=registration_features,
        max_height=registration_max_height))


def window_homographies(H_next: np.ndarray, half_window: int) -> np.ndarray:
    """``H_{t+i -> t}`` for every frame t and offset i in [-half_window, half_window].

    Args:
        H_next: (N - 1, 3, 3), roof t -> roof t + 1 (NaN rows where estimation failed).
    Returns:
        (2 * half_window + 1, N, 3, 3); entry [i + half_window, t] maps roof frame t + i into
        roof frame t; NaN outside the run or across a failed link.
    """
    n = len(H_next) + 1
    out = np.full((2 * half_window + 1, n, 3, 3), np.nan)
    out[half_window] = np.eye(3)
    with np.errstate(invalid="ignore", over="ignore"):
        inv_next = np.linalg.inv(np.where(np.isfinite(H_next), H_next, np.eye(3)))
    inv_next[~np.isfinite(H_next[:, 0, 0])] = np.nan
    for i in range(1, min(half_window, n - 1) + 1):  # offsets past the run's end stay NaN
        # forward: H_{t+i->t} = H_{t+i-1->t} @ inv(H_{t+i-1 -> t+i})
        prev = out[half_window + i - 1, : n - i]
        out[half_window + i, : n - i] = prev @ inv_next[i - 1: n - 1]
        # backward: H_{t-i->t} = H_{t-i+1->t} @ H_{t-i -> t-i+1}
        prev = out[half_window - i + 1, i:]
        out[half_window - i, i:] = prev @ H_next[: n - i]
    return out


def lower_bound(y_roof: np.ndarray, height: int, params: GazeParams = GazeParams()) -> float:
    """The run's lower image bound on valid gaze (pixel row of the roof video); see the module
    docstring for the rule."""
    y = y_roof[np.isfinite(y_roof)]
    if y.size == 0:
        return float(height)
    median = float(np.median(y))
    mad = float(np.median(np.abs(y - median))) * 1.4826
    bound = median + params.lower_bound_mads * mad
    return float(np.clip(bound, params.lower_bound_min_fraction * height, height))


@dataclass
class ProjectedGaze:
    """Gaze samples of a run in roof-frame coordinates.

    Attributes:
        source_frame: (S,) garmin frame each registered sample belongs to.
        points: (S, 2) the sample in its own roof frame (pixels of the roof video).
        dropped_unregistered: samples lost to a failed ETG->roof registration.
        dropped_below_bound: samples below the lower bound.
        bound_y: the lower bound (roof pixel row).
    """

    source_frame: np.ndarray
    points: np.ndarray
    dropped_unregistered: int
    dropped_below_bound: int
    bound_y: float


def project_samples(run: data.Run, reg: RunRegistration,
                    params: GazeParams = GazeParams()) -> ProjectedGaze:
    """Every non-NaN gaze sample projected into its own roof frame, lower bound applied."""
    gaze = run.gaze()
    frames = gaze["frame_gar"].to_numpy()
    xy = gaze[["x", "y"]].to_numpy(np.float64)
    keep = np.isfinite(xy).all(axis=1) & (frames < reg.n_frames)
    frames, xy = frames[keep], xy[keep]
    roof = homography.apply(reg.H_etg2roof[frames], xy)
    registered = np.isfinite(roof).all(axis=1)
    bound = lower_bound(roof[registered, 1], reg.roof_size[0], params)
    valid = registered & (roof[:, 1] <= bound)
    return ProjectedGaze(source_frame=frames[valid], points=roof[valid],
                         dropped_unregistered=int((~registered).sum()),
                         dropped_below_bound=int((registered & ~valid).sum()), bound_y=bound)


def direct_offsets(mode: str, half_window: int) -> tuple[int, ...]:
    """Frame offsets whose roof homographies are estimated directly in ``mode``."""
    if mode == "composed":
        return (1,)
    if mode == "direct":
        return tuple(range(1, half_window + 1))
    if mode == "binary":
        return tuple(2**j for j in range(half_window.bit_length()) if 2**j <= half_window)
    raise ValueError(f"roof_homographies must be 'composed', 'direct' or 'binary', got {mode!r}")


def run_window_homographies(reg: RunRegistration, half_window: int,
                            mode: str | None = None) -> np.ndarray:
    """The window homographies of a run (layout of :func:`window_homographies`).

    Backward offsets (frame t - i -> t) come from the direct estimates of ``mode`` (default:
    every estimate the registration holds); an offset without its own estimate is composed as
    ``H_{t-j -> t} @ H_{t-i -> t-j}`` with j the largest estimated offset below i, and a
    missing estimate falls back on the consecutive chain. Forward offsets are the inverses:
    ``H_{t+i -> t} = inv(H_{(t+i)-i -> t+i})``.
    """
    n = reg.n_frames
    W = window_homographies(reg.H_next, half_window)
    available = reg.H_back.shape[1] if reg.H_back.ndim == 4 else 0
    direct = set(range(1, available + 1)) if mode is None else set(
        direct_offsets(mode, half_window))
    direct &= set(range(1, min(available, half_window) + 1))
    hw = half_window
    reach = min(hw, n - 1)  # offsets past the run's end stay NaN
    for i in range(1, reach + 1):
        if i in direct:
            candidate = np.full((n, 3, 3), np.nan)
            candidate[i:] = reg.H_back[i:, i - 1]
        else:
            j = max((d for d in direct if d < i), default=0)
            if j == 0:
                continue
            # t - i -> t - j (offset i - j, already final for frame t - j), then t - j -> t
            candidate = np.full((n, 3, 3), np.nan)
            candidate[i:] = W[hw - j, i:] @ W[hw - (i - j), i - j: n - j]
        ok = np.isfinite(candidate[:, 0, 0])
        W[hw - i][ok] = candidate[ok]
    for i in range(1, reach + 1):
        back = W[hw - i, i:]  # frame t' - i -> t' for t' = i .. n-1
        ok = np.isfinite(back[:, 0, 0])
        with np.errstate(invalid="ignore"):
            inverse = np.linalg.inv(np.where(ok[:, None, None], back, np.eye(3)))
        forward = np.full((n - i, 3, 3), np.nan)
        forward[ok] = inverse[ok]
        W[hw + i, : n - i] = forward
    return W


@dataclass
class WindowSamples:
    """Every registered gaze sample moved into every frame of its window.

    Attributes:
        target: (P,) garmin frame t the sample was moved into.
        offset: (P,) i = source frame - t, in [-half_window, half_window].
        points: (P, 2) the sample in roof frame t (pixels of the roof video).
    """

    target: np.ndarray
    offset: np.ndarray
    points: np.ndarray

    def of_frame(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        """(offsets (P_t,), points (P_t, 2)) of the samples moved into frame ``t``."""
        sel = self.target == t
        return self.offset[sel], self.points[sel]


def window_samples(projected: ProjectedGaze, reg: RunRegistration,
                   params: GazeParams = GazeParams()) -> WindowSamples:
    """Each sample of frame s = t + i moved into every frame t of its window with
    ``H_{s -> t}`` (samples whose homography is missing are left out), sorted by target frame."""
    hw = params.half_window
    W = run_window_homographies(reg, hw)
    n = reg.n_frames
    src = projected.source_frame
    all_t, all_i, all_points = [], [], []
    for i in range(-hw, hw + 1):
        targets = src - i  # a sample of frame s = t + i lands in frame t
        inside = (targets >= 0) & (targets < n)
        t = targets[inside]
        moved = homography.apply(W[i + hw, t], projected.points[inside])
        ok = np.isfinite(moved).all(axis=1)
        all_t.append(t[ok])
        all_i.append(np.full(int(ok.sum()), i))
        all_points.append(moved[ok])
    t = np.concatenate(all_t)
    order = np.argsort(t, kind="stable")
    return WindowSamples(target=t[order], offset=np.concatenate(all_i)[order],
                         points=np.concatenate(all_points).reshape(-1, 2)[order])


def window_points(projected: ProjectedGaze, reg: RunRegistration,
                  params: GazeParams = GazeParams()) -> list[np.ndarray]:
    """Per garmin frame t, the (P_t, 2) points of the window's samples moved into frame t."""
    samples = window_samples(projected, reg, params)
    bounds = np.searchsorted(samples.target, np.arange(1, reg.n_frames))
    return np.split(samples.points, bounds)


# --------------------------------------------------------------------------------------------
# cached, parallel access


def _input_identity(run: data.Run) -> dict[str, tuple[int, int]]:
    out = {}
    for name in (data.ETG_VIDEO, data.GARMIN_VIDEO, data.GAZE_FILE):
        stat = run.file(name).stat()
        out[name] = (stat.st_size, stat.st_mtime_ns)
    return out


def map_settings(params: GazeParams) -> dict:
    """The settings of ``params`` that shape the maps beyond the registration (window, sigma,
    cutoff, lower bound, roof-homography mode): part of every map cache key."""
    return {k: v for k, v in asdict(params).items() if k != "registration"}


def registration_key(run: data.Run, params: GazeParams) -> str:
    """Cache key of a run's registration: its input files, the registration settings and the
    direct offsets (not the map settings), and the code that reads and registers them."""
    return cache.make_key(root=str(run.dataset.root), run=run.number,
                          inputs=_input_identity(run),
                          registration=asdict(params.registration),
                          offsets=direct_offsets(params.roof_homographies, params.half_window),
                          code=(registration,))


#: Run registrations in the cache: :meth:`RunRegistration.save`'s ``.npz`` as the payload.
_REGISTRATION_CODEC = cache.Codec.from_file_io(
    "run-registration-npz", ".npz", ("numpy",),
    save=lambda reg, fh: reg.save(fh), load=RunRegistration.load)


def registration_path(run: data.Run, params: GazeParams = GazeParams()) -> Path:
    """Cache entry of the run's registration (it may not exist yet)."""
    return cache.entry_file("gaze/registration", registration_key(run, params),
                            _REGISTRATION_CODEC)


def registration_for(run: data.Run, params: GazeParams = GazeParams(), *,
                     progress: bool = False) -> RunRegistration:
    """The run's registration, from the cache or computed (and cached) now.

    A cached registration is served only when it reads back intact and covers this run, each of
    its garmin frames and the roof video's size; otherwise the run is registered again
    (:func:`dreyeve.study.cache.cached_value`).
    """
    video = run.video(data.GARMIN_VIDEO)
    expected = (run.number, run.n_frames, (video.height, video.width))

    def check(reg: object) -> str | None:
        if not isinstance(reg, RunRegistration):
            return f"is a {type(reg).__name__}, not a run registration"
        found = (reg.run, reg.n_frames, tuple(reg.roof_size))
        if found != expected:
            return f"covers (run, frames, roof size) {found}, expected {expected}"
        return None

    def compute() -> RunRegistration:
        return registration.register_run(
            run, params.registration,
            direct_offsets(params.roof_homographies, params.half_window), progress=progress)

    return cache.cached_value("gaze/registration", registration_key(run, params), compute,
                              codec=_REGISTRATION_CODEC, check=check)


def _register_worker(root: str, number: int, params: GazeParams) -> int:
    dataset = data.open_dataset(root)
    registration_for(dataset.run(number), params)
    return number


def register_dataset(dataset: data.Dataset, runs: Iterable[int] | None = None,
                     params: GazeParams = GazeParams(), *, workers: int | None = None,
                     progress: bool = True) -> list[int]:
    """Register every run not yet in the cache, in parallel processes, with a progress bar.

    An interrupted call resumes: finished runs are cached (written atomically) and skipped.

    Returns:
        The runs that were computed now.
    """
    chosen = list(runs) if runs is not None else list(dataset.runs)
    todo = [r for r in chosen if not registration_path(dataset.run(r), params).is_file()]
    if not todo:
        return []
    jobs = [(str(dataset.root), r, params) for r in todo]
    for _ in map_jobs(_register_worker, jobs, workers=workers, desc="registering runs",
                      progress=progress):
        pass
    return todo


def run_window_points(run: data.Run, params: GazeParams = GazeParams()
                      ) -> tuple[list[np.ndarray], ProjectedGaze, RunRegistration]:
    """Per frame, the window's gaze points in that roof frame (roof-video pixels)."""
    reg = registration_for(run, params)
    projected = project_samples(run, reg, params)
    return window_points(projected, reg, params), projected, reg


def maps_from_points(points: Sequence[np.ndarray], video_size: tuple[int, int],
                     size: tuple[int, int], params: GazeParams = GazeParams()) -> np.ndarray:
    """Eq. 3.1 maps at working ``size`` from points in roof-video pixels."""
    sy, sx = size[0] / video_size[0], size[1] / video_size[1]
    scaled = [np.column_stack([(p[:, 0] + 0.5) * sx - 0.5, (p[:, 1] + 0.5) * sy - 0.5])
              if len(p) else p for p in points]
    return render.render_maps(scaled, size, sigma=render.sigma_at(size, params.sigma_full_px),
                              cutoff=params.cutoff)


def fixation_maps(run: data.Run, frames: Iterable[int] | None = None,
                  size: tuple[int, int] | None = None,
                  params: GazeParams = GazeParams()) -> np.ndarray:
    """Pipeline fixation maps of ``frames`` (0-based garmin indices; None = all) at ``size``.

    Computes and caches what is missing: the run's registration, and the run's whole map
    stack at this size (``data/cache/gaze/maps``, 16-bit, max 1 = 65535).

    Returns:
        float32 (N, height, width), each map normalised to max 1 (all zero: no valid gaze).
    """
    reg_key = registration_key(run, params)
    video = run.video(data.GARMIN_VIDEO)
    size = tuple(size) if size is not None else (video.height, video.width)
    key = cache.make_key(registration=reg_key, size=size, maps=map_settings(params),
                         code=(sys.modules[__name__],))

    def compute() -> np.ndarray:
        points, _, reg = run_window_points(run, params)
        maps = maps_from_points(points, reg.roof_size, size, params)
        return np.rint(maps * 65535).astype(np.uint16)

    stack = cache.cached_array("gaze/maps", key, compute, shape=(run.n_frames, *size),
                               dtype=np.uint16)
    index = np.arange(run.n_frames) if frames is None else np.asarray(list(frames), np.int64)
    return stack[index].astype(np.float32) / 65535


def registration_summary(dataset: data.Dataset, runs: Iterable[int] | None = None,
                         params: GazeParams = GazeParams()) -> pd.DataFrame:
    """Per run: frames, share of garmin frames whose ETG -> roof registration failed, median
    inliers, share of failed consecutive roof links, the lower bound, dropped samples."""
    rows = []
    for number in (runs if runs is not None else dataset.runs):
        run = dataset.run(number)
        reg = registration_for(run, params)
        projected = project_samples(run, reg, params)
        d = run.design
        rows.append({
            "run": number, "landscape": d.landscape, "time_of_day": d.time_of_day,
            "weather": d.weather, "split": d.split, "frames": reg.n_frames,
            "etg_failed_share": float(1 - reg.etg_ok.mean()),
            "etg_inliers_median": float(np.median(reg.etg_inliers)),
            "roof_link_failed_share": float(np.mean(~np.isfinite(reg.H_next[:, 0, 0])))
            if len(reg.H_next) else 0.0,
            "lower_bound_y": projected.bound_y,
            "lower_bound_fraction": projected.bound_y / reg.roof_size[0],
            "samples_kept": len(projected.source_frame),
            "samples_unregistered": projected.dropped_unregistered,
            "samples_below_bound": projected.dropped_below_bound,
        })
    return pd.DataFrame(rows).set_index("run")


def mean_of_training_pipeline_maps(dataset: data.Dataset, size: tuple[int, int] | None = None,
                                   params: GazeParams = GazeParams(), *,
                                   step: int = 1) -> np.ndarray:
    """Mean of the pipeline's fixation maps (:func:`fixation_maps`) over the training runs
    present (split ``train``, runs 1-37). Its counterpart on the released maps is
    :func:`dreyeve.evaluation.protocol.mean_of_training_release_maps`.

    Cached under ``data/cache/gaze/mean_map``. Returns float32 (H, W), sum 1.
    """
    from ..evaluation import baselines

    train = [r for r in dataset.runs if dataset.run(r).design.split == "train"]
    if not train:
        raise ValueError(f"{dataset.root}: no training runs present")
    first = dataset.run(train[0]).video(data.GARMIN_VIDEO)
    size = tuple(size) if size is not None else (first.height, first.width)
    key = cache.make_key(runs=[registration_key(dataset.run(r), params) for r in train],
                         size=size, step=step, maps=map_settings(params),
                         code=(sys.modules[__name__], baselines))

    def compute() -> np.ndarray:
        def stream():
            for r in train:
                run = dataset.run(r)
                yield fixation_maps(run, range(0, run.n_frames, step), size, params)

        return baselines.mean_map(stream())

    return cache.cached_array("gaze/mean_map", key, compute, shape=size, dtype=np.float32,
                              finite=True)
