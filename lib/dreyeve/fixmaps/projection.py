"""The full release, projected: what each per-frame stage costs at the paper's resolution, how
long the 555,000-frame release would take on one machine and on N Dask workers, and how much
disk each derived product takes.

**What is measured.** A few consecutive garmin frames of one run of the dataset at hand, with
their glasses frames, brought to the release's sizes (roof 1080x1920, glasses 720x960; frames
of a smaller video are resized up, a 1080p release is used as it is), go through each stage's
own code, on one thread (OpenCV, torch and the BLAS limited to one thread, as in a worker of
:mod:`dreyeve.study.parallel`):

* ``registration``: :func:`dreyeve.fixmaps.registration.register_frames` with the pipeline's
  settings, SIFT at the original's height whatever the profile's (at most 540 rows: a profile's
  ``max_height`` suits its own videos, not 1080p ones), the glasses frame and the earlier roof frames of the
  roof-homography mode matched against each roof frame, RANSAC); frames before the largest
  offset (which have fewer pairs) are left out of the cost;
* ``fixation maps``: the run's own projected gaze windows rendered by Eq. 3.1 at 1080x1920 and
  quantised to the 16-bit map stack (:func:`dreyeve.fixmaps.pipeline.maps_from_points`);
* ``optical flow``: :func:`dreyeve.preprocess.flow.estimate_flow` between consecutive roof
  frames at 1080x1920 (the clip caches estimate flow at the video's resolution);
* ``clip caches``: the clip inputs at the paper's sides (448, 256, 112): RGB and target
  resized, flow vectors resized and colour-coded (and their mirrored coding), segmentation
  probabilities (19 classes) resized and quantised (:mod:`dreyeve.preprocess.clips`);
* ``segmentation``: a segmentation network's own cost is not measured (no weights ship with the
  project); its probabilities' disk is part of the clip caches.

Timings are the median over the measured frames (wall clock of one thread). On the synthetic
world, frames resized up to 1080p are smoother than real video: SIFT then finds fewer keypoints,
so matching (a small share) is underestimated; the image pyramids, the flow and the maps cost
what their sizes make them cost.

It sits in :mod:`dreyeve.fixmaps`, the lowest room that may import both the registration and
the model inputs (:mod:`dreyeve.preprocess`) whose costs it measures.

**The projection.** Stages run as one task per run (:func:`dreyeve.study.parallel.map_jobs`),
the release's 74 runs of 7,500 frames: with N workers of one core each, a stage takes
``ceil(74 / N)`` rounds of one run, ``ceil(74 / N) * 7500 * cost`` (equal runs; more than 74
workers cannot help, and reading the videos is assumed to keep up). One machine is this one:
as many workers as it has cores.

**Disk.** Per garmin frame and for the release: the run registrations (compressed ``.npz``,
measured on the sample), the fixation-map stack (16-bit, at 1080x1920) and the clip caches at
the paper's sides (:func:`dreyeve.preprocess.clips.cache_bytes_per_frame`).
"""

from __future__ import annotations

import io
import math
import os
import time
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import replace

import cv2
import numpy as np
import pandas as pd

from .. import data, thesis
from ..data import CITYSCAPES_CLASSES, ETG_SIZE, GARMIN_FRAMES_PER_RUN, GARMIN_SIZE
from ..preprocess import clips, flow
from . import homography, pipeline, registration

#: Garmin frames of the release and its runs (thesis Sec. 3.1; 74 runs of 7,500 frames).
RELEASE_FRAMES: int = int(thesis.RELEASE_SUMMARY["frames"])
RELEASE_RUNS: int = int(thesis.RELEASE_SUMMARY["videos"])
#: Worker counts of the projection's columns besides this machine.
DEFAULT_WORKERS: tuple[int, ...] = (8, 32, 74)

STAGES = ("registration", "fixation maps", "optical flow", "clip caches", "segmentation")


@contextmanager
def one_thread() -> Iterator[None]:
    """OpenCV, torch and the BLAS / OpenMP pools on one thread (as in a worker), restored after."""
    import torch
    from threadpoolctl import threadpool_limits

    saved_cv, saved_torch = cv2.getNumThreads(), torch.get_num_threads()
    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    try:
        with threadpool_limits(1):
            yield
    finally:
        cv2.setNumThreads(saved_cv)
        torch.set_num_threads(saved_torch)


def _timed(items: Iterable, clock: list[float]) -> Iterator:
    """Yield ``items``, appending the time of each request to ``clock`` (the time a consumer
    spends on item i is ``clock[i + 1] - clock[i]``)."""
    for item in items:
        clock.append(time.perf_counter())
        yield item
    clock.append(time.perf_counter())


def _paper_frames(run: data.Run, start: int, count: int) -> tuple[list[np.ndarray],
                                                                    list[np.ndarray]]:
    index = run.etg_indices()
    roofs = [data.resize(f, GARMIN_SIZE) for _, f in run.garmin_frames(start, start + count)]
    etg = run.video(data.ETG_VIDEO)
    glasses = [data.resize(etg.read(int(index[t])), ETG_SIZE)
               for t in range(start, start + len(roofs))]
    return roofs, glasses


def measure_stage_costs(dataset: data.Dataset, run: int | None = None, *, frames: int = 6,
                        gaze_params=None, flow_params=None, clip_spec=None) -> pd.DataFrame:
    """Seconds per garmin frame of each stage at the release's resolution, on one thread, and
    the disk each derived product takes per frame (see the module docstring).

    Args:
        dataset: where the frames come from (the synthetic world or the release).
        run: the run sampled (default: the first present).
        frames: garmin frames timed per stage (the registration reads as many more as its
            largest roof offset first).
        gaze_params: :class:`dreyeve.fixmaps.pipeline.GazeParams` (default: the pipeline's).
        flow_params: :class:`dreyeve.preprocess.flow.FlowParams` (default: DIS medium).
        clip_spec: :class:`dreyeve.preprocess.clips.ClipSpec` (default: the paper's sizes).
    Returns:
        One row per stage (index ``stage``): ``seconds_per_frame`` (NaN: not measured),
        ``frames_timed``, ``product``, ``bytes_per_frame`` and ``note``.
    """
    if frames < 1:
        raise ValueError(f"frames must be at least 1, got {frames}")
    gaze_params = gaze_params or pipeline.GazeParams()
    # the release's frames get the original's SIFT height, not one chosen for a smaller video
    release_registration = replace(gaze_params.registration,
                                   max_height=homography.RegistrationParams().max_height)
    flow_params = flow_params or flow.FlowParams()
    clip_spec = clip_spec or clips.ClipSpec()
    number = int(run) if run is not None else int(dataset.runs[0])
    the_run = dataset.run(number)
    offsets = pipeline.direct_offsets(gaze_params.roof_homographies, gaze_params.half_window)
    lead = max(offsets)
    count = min(the_run.n_frames, lead + frames)
    roofs, glasses = _paper_frames(the_run, 0, count)
    video = the_run.video(data.GARMIN_VIDEO)
    native = (video.height, video.width)
    source = ("frames as they are" if native == GARMIN_SIZE
              else f"{native[1]}x{native[0]} frames resized to {GARMIN_SIZE[1]}x{GARMIN_SIZE[0]}")
    rows: dict[str, dict] = {}

    with one_thread():
        rows["registration"] = _registration_cost(roofs, glasses, number, count, lead, offsets,
                                                  release_registration, gaze_params, source)
        rows["fixation maps"] = _map_cost(the_run, frames, gaze_params)
        rows["optical flow"], vectors = _flow_cost(roofs, frames, flow_params)
        rows["clip caches"] = _clip_cost(roofs, vectors, frames, clip_spec)
    rows["segmentation"] = dict(
        seconds_per_frame=np.nan, frames_timed=0, product="(inside the clip caches)",
        bytes_per_frame=0.0, note="a segmentation network's cost: not measured (no weights)")
    table = pd.DataFrame.from_dict(rows, orient="index")
    table.index.name = "stage"
    table.attrs["source"] = f"run {number:02d} of {dataset.root}: {source}"
    return table


def _registration_cost(roofs, glasses, number: int, count: int, lead: int, offsets,
                       release_registration, gaze_params, source: str) -> dict:
    """The registration's row: median seconds per frame in the steady state (frames past the
    largest roof offset) and the bytes per frame of the run registration it saves."""
    clock: list[float] = []
    arrays = registration.register_frames(_timed(zip(roofs, glasses, strict=True), clock),
                                          count, release_registration, offsets)
    per_frame = np.diff(clock)  # [i]: the work on frame i (until the next request)
    steady = per_frame[lead:] if count > lead else per_frame
    reg = registration.RunRegistration(
        run=number, etg_index=np.arange(count), roof_size=GARMIN_SIZE, etg_size=ETG_SIZE,
        **arrays)
    buf = io.BytesIO()
    reg.save(buf)
    return dict(
        seconds_per_frame=float(np.median(steady)), frames_timed=int(steady.size),
        product="run registrations (.npz)", bytes_per_frame=buf.tell() / count,
        note=f"SIFT at most {release_registration.max_height} rows, "
             f"{release_registration.sift_features or 'all'} keypoints, "
             f"{gaze_params.roof_homographies} roof pairs {offsets}; {source}")


def _map_cost(the_run: data.Run, frames: int, gaze_params) -> dict:
    """The fixation maps' row: Eq. 3.1 maps of the run's own gaze windows rendered at the
    release's size and quantised to 16 bits."""
    points, _, own = pipeline.run_window_points(the_run, gaze_params)
    sample = points[: min(frames, len(points))]
    times = []
    for p in sample:
        start = time.perf_counter()
        maps = pipeline.maps_from_points([p], own.roof_size, GARMIN_SIZE, gaze_params)
        np.rint(maps * 65535).astype(np.uint16)
        times.append(time.perf_counter() - start)
    return dict(
        seconds_per_frame=float(np.median(times)), frames_timed=len(times),
        product="fixation-map stack (uint16)",
        bytes_per_frame=float(2 * GARMIN_SIZE[0] * GARMIN_SIZE[1]),
        note=f"Eq. 3.1 at {GARMIN_SIZE[1]}x{GARMIN_SIZE[0]}, "
             f"{np.mean([len(p) for p in sample]):.0f} gaze points per window")


def _flow_cost(roofs, frames: int, flow_params) -> tuple[dict, list[np.ndarray]]:
    """The optical flow's row (between consecutive roof frames), and the vectors estimated."""
    times, vectors = [], []
    for previous, current in zip(roofs[: frames], roofs[1: frames + 1], strict=False):
        start = time.perf_counter()
        vectors.append(flow.estimate_flow(previous, current, flow_params))
        times.append(time.perf_counter() - start)
    row = dict(
        seconds_per_frame=float(np.median(times)) if times else np.nan,
        frames_timed=len(times), product="(inside the clip caches)", bytes_per_frame=0.0,
        note=f"{flow_params.method}"
             f"{' ' + flow_params.dis_preset if flow_params.method == 'dis' else ''} "
             f"at {GARMIN_SIZE[1]}x{GARMIN_SIZE[0]}")
    return row, vectors


def _clip_cost(roofs, vectors, frames: int, clip_spec) -> dict:
    """The clip caches' row: the streams of one frame at the paper's sides."""
    cost = _clip_stream_cost(roofs[: frames], vectors, clip_spec)
    per_frame_bytes = clips.cache_bytes_per_frame(clip_spec)
    return dict(
        seconds_per_frame=cost, frames_timed=min(frames, len(vectors)),
        product=f"clip caches ({', '.join(per_frame_bytes)})",
        bytes_per_frame=float(sum(per_frame_bytes.values())),
        note=f"sides {'/'.join(map(str, clip_spec.sides))} px; resizing and coding only "
             f"(flow estimated above)")


def _clip_stream_cost(roofs: Sequence[np.ndarray], vectors: Sequence[np.ndarray],
                      spec) -> float:
    """Median seconds per frame to make one frame's clip-cache streams from full-size inputs:
    RGB and the target resized to every side, flow vectors resized and colour-coded (plain and
    mirrored), and 19-class segmentation probabilities (given at the full side, as a source
    returns them) resized and quantised."""
    full = spec.full_size
    rng = np.random.default_rng(0)
    # a segmentation source hands the cache probabilities at the full side already
    scores = rng.random((full, full, len(CITYSCAPES_CLASSES)), np.float32)
    probabilities = scores / scores.sum(axis=-1, keepdims=True)
    target = np.zeros(GARMIN_SIZE, np.uint8)
    times = []
    for roof, vector in zip(roofs, vectors, strict=False):
        start = time.perf_counter()
        for image in (roof, target):
            first = clips.resize_image(image, full)
            for side in spec.sides[1:]:
                clips.resize_image(first, side)
        vec = flow.resize_flow(vector, (full, full))
        radius = float(np.hypot(vec[..., 0], vec[..., 1]).max())
        for side in spec.sides:
            v = vec if side == full else clips.resize_image(vec, side)
            flow.flow_to_colour(v, max_radius=radius)
            flow.flow_to_colour(v * np.array([-1.0, 1.0], np.float32), max_radius=radius)
        for side in spec.sides:
            clips.quantise_probabilities(probabilities if side == full
                                         else clips.resize_image(probabilities, side))
        times.append(time.perf_counter() - start)
    return float(np.median(times)) if times else np.nan


def release_projection(costs: pd.DataFrame, *, workers: Sequence[int] = DEFAULT_WORKERS,
                       machine_cores: int | None = None, release_frames: int = RELEASE_FRAMES,
                       release_runs: int = RELEASE_RUNS) -> pd.DataFrame:
    """The release projected from :func:`measure_stage_costs`' table.

    Columns: ``ms_per_frame`` (one core), ``core_hours`` (the whole release on one core),
    ``hours_1_machine`` (this machine: ``machine_cores`` workers, default its CPU count; kept
    in ``attrs["machine_cores"]``), ``hours_N_workers`` for each N of ``workers``,
    ``kib_per_frame`` and ``release_gib`` of the stage's product; a ``total`` row sums the
    measured stages (NaN costs left out).
    """
    cores = int(machine_cores or os.cpu_count() or 1)
    frames_per_run = release_frames / release_runs
    seconds = costs["seconds_per_frame"].astype(float)

    def hours(n_workers: int) -> pd.Series:
        rounds = math.ceil(release_runs / max(1, int(n_workers)))
        return seconds * frames_per_run * rounds / 3600

    out = pd.DataFrame(index=costs.index)
    out["ms_per_frame"] = 1e3 * seconds
    out["core_hours"] = seconds * release_frames / 3600
    out["hours_1_machine"] = hours(cores)
    for n in workers:
        out[f"hours_{int(n)}_workers"] = hours(n)
    out["kib_per_frame"] = costs["bytes_per_frame"].astype(float) / 1024
    out["release_gib"] = costs["bytes_per_frame"].astype(float) * release_frames / 2**30
    out["product"] = costs["product"]
    total = out.drop(columns="product").sum(axis=0, min_count=1)
    out.loc["total"] = [*total.to_numpy(), "all of the above"]
    out.attrs["machine_cores"] = cores
    return out


def readme_lines(projection: pd.DataFrame, source: str = "") -> list[str]:
    """Markdown table lines of :func:`release_projection` for the README."""
    hour_columns = [c for c in projection.columns if c.startswith("hours_")]
    cores = projection.attrs.get("machine_cores")

    def label(column: str) -> str:
        if column == "hours_1_machine":
            return f"h, 1 machine ({cores} cores)" if cores else "h, 1 machine"
        return column.replace("hours_", "h, ").replace("_", " ")

    head = ["stage", "ms/frame (1 core)", *(label(c) for c in hour_columns),
            "disk GiB (release)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for stage, row in projection.iterrows():
        cells = [str(stage), _fmt(row["ms_per_frame"]), *(_fmt(row[c]) for c in hour_columns),
                 _fmt(row["release_gib"])]
        lines.append("| " + " | ".join(cells) + " |")
    if source:
        lines.append(f"\nMeasured on {source}; {RELEASE_FRAMES:,} frames in {RELEASE_RUNS} runs "
                     f"of {GARMIN_FRAMES_PER_RUN:,}.")
    return lines


def _fmt(value: float) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    return f"{value:,.1f}" if abs(value) >= 10 else f"{value:.2f}"


__all__ = ["RELEASE_FRAMES", "RELEASE_RUNS", "DEFAULT_WORKERS", "STAGES", "one_thread",
           "measure_stage_costs", "release_projection", "readme_lines"]
