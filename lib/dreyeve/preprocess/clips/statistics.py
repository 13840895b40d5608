"""What the inputs are centred by: the training runs' mean frames and flow channel means.
"""

from __future__ import annotations

import io
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ... import data
from ...data import (
    GARMIN_VIDEO,
    MEAN_FRAME_FILE,
)
from ...study import cache
from ...study.atomic import atomic_write_bytes
from ...study.progress import progress_bar
from .build import _downsized, _flow_streams, flow_at_full_size
from .entries import _file_fingerprint, cache_code_version
from .spec import CLIP_CACHE_KIND, CLIP_CACHE_LIBRARIES, ClipSpec
from .splits import _as_dataset


@dataclass(frozen=True)
class ClipStatistics:
    """What the inputs are centred by, per working resolution (side, px).

    mean_frames: side -> (side, side, 3) float32 RGB mean frame of the training runs (0..255).
    flow_channel_means: side -> (3,) float32 mean of each colour channel of the coded flow.
    runs: the training runs they were computed from.
    """

    mean_frames: dict[int, np.ndarray]
    flow_channel_means: dict[int, np.ndarray]
    runs: tuple[int, ...]


def _training_runs(dataset: data.Dataset) -> list[int]:
    runs = [n for n in dataset.runs if dataset.run(n).design.split == "train"]
    if not runs:
        raise data.DatasetMissingError(
            f"{dataset.root}: no training run present; the mean frame and the flow channel "
            f"means that centre the clips are computed from the training runs")
    return runs


def _mean_frames(dataset: data.Dataset, runs: Sequence[int], spec: ClipSpec,
                 progress: bool) -> dict[int, np.ndarray]:
    sums = {side: np.zeros((side, side, 3), np.float64) for side in spec.sides}
    for number in progress_bar(runs, desc="mean frame", enabled=progress, leave=False):
        full = data.resize(dataset.run(number).mean_frame(), (spec.full_size, spec.full_size))
        for side, image in _downsized(full[None], spec).items():
            sums[side] += image[0]
    return {side: (total / len(runs)).astype(np.float32) for side, total in sums.items()}


def _flow_channel_means(dataset: data.Dataset, runs: Sequence[int], spec: ClipSpec,
                        progress: bool) -> dict[int, np.ndarray]:
    sums = {side: np.zeros(3, np.float64) for side in spec.sides}
    count = 0
    for number in progress_bar(runs, desc="flow channel means", enabled=progress, leave=False):
        run = dataset.run(number)
        frames = list(range(spec.statistics_step, run.n_frames, spec.statistics_step)) or [0]
        streams = _flow_streams(flow_at_full_size(run, frames, spec), spec)
        for side in spec.sides:
            sums[side] += streams[f"flow_colour{side}"].reshape(-1, 3).mean(axis=0) * len(frames)
        count += len(frames)
        run.close()
    return {side: (total / count).astype(np.float32) for side, total in sums.items()}


def clip_statistics(dataset: data.Dataset | str | os.PathLike[str],
                    spec: ClipSpec | None = None, *, progress: bool = False) -> ClipStatistics:
    """The mean frame (RGB) and the flow channel means of the training runs present, computed
    once per dataset and spec and cached (``data/cache/clips/statistics/``).

    The mean frame averages the runs' release mean frames (:meth:`dreyeve.data.Run.mean_frame`)
    resized to ``full_size`` and from there to the other sizes; the flow channel means average
    the coded flow of frames ``statistics_step, 2 * statistics_step, ...`` of every training run
    at each size. Modalities the spec does not serve get no entry.
    """
    spec = spec or ClipSpec()
    dataset = _as_dataset(dataset)
    wants_rgb, wants_flow = "rgb" in spec.modalities, "flow" in spec.modalities
    if not (wants_rgb or wants_flow):
        return ClipStatistics({}, {}, ())
    runs = _training_runs(dataset)
    inputs = {}
    for number in runs:
        run = dataset.run(number)
        png = run.path / MEAN_FRAME_FILE
        inputs[number] = {"mean_frame": _file_fingerprint(png) if png.is_file() else None,
                          "garmin": _file_fingerprint(run.file(GARMIN_VIDEO))}
    key = cache.make_key(code=cache_code_version(), statistics="clip centring", inputs=inputs,
                         sides=spec.sides, full_size=spec.full_size, rgb=wants_rgb,
                         flow=spec.flow.as_dict() if wants_flow else None,
                         working_scale=spec.working_scale if wants_flow else None,
                         statistics_step=spec.statistics_step)
    path = cache.entry_path(f"{CLIP_CACHE_KIND}/statistics", key, ".npz", CLIP_CACHE_LIBRARIES)
    if path.is_file():
        try:
            with np.load(path) as stored:
                arrays = {name: stored[name] for name in stored.files}
            return _statistics_from_arrays(arrays, runs)
        except (OSError, ValueError, KeyError, EOFError) as exc:
            warnings.warn(f"{path}: clip statistics cannot be read ({exc}); computing them "
                          f"again", UserWarning, stacklevel=2)
    arrays: dict[str, np.ndarray] = {"sides": np.asarray(spec.sides, np.int64)}
    if wants_rgb:
        for side, mean in _mean_frames(dataset, runs, spec, progress).items():
            arrays[f"mean_frame{side}"] = mean
    if wants_flow:
        for side, mean in _flow_channel_means(dataset, runs, spec, progress).items():
            arrays[f"flow_mean{side}"] = mean
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    atomic_write_bytes(path, buffer.getbuffer())
    return _statistics_from_arrays(arrays, runs)


def _statistics_from_arrays(arrays: Mapping[str, np.ndarray],
                            runs: Sequence[int]) -> ClipStatistics:
    sides = [int(s) for s in arrays["sides"]]
    means = {s: np.asarray(arrays[f"mean_frame{s}"], np.float32) for s in sides
             if f"mean_frame{s}" in arrays}
    flow = {s: np.asarray(arrays[f"flow_mean{s}"], np.float32) for s in sides
            if f"flow_mean{s}" in arrays}
    return ClipStatistics(means, flow, tuple(runs))
