"""Building the caches: every frame decoded once, written chunk by chunk into temporaries renamed
when complete (:func:`dreyeve.study.atomic.atomic_path`); runs in parallel.
"""

from __future__ import annotations

import contextlib
import os
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from ... import data
from ...data import (
    CITYSCAPES_CLASSES,
    GARMIN_VIDEO,
)
from ...study.atomic import atomic_path, remove_dead_temporaries
from ...study.parallel import map_jobs
from ...study.progress import progress_bar
from ..flow import flow_to_colour, run_flow
from ..segmentation import ProbabilitySource, segmentation_source
from .entries import ArrayEntry, _array_layout, _cached_modalities, run_cache
from .images import quantise_probabilities, resize_image
from .spec import BUILD_CHUNK_BYTES, ClipSpec
from .splits import _as_dataset


def remove_stale_temporaries(path: Path) -> list[Path]:
    """Delete the temporary files of ``path`` left by builds whose process is gone or by an
    earlier build of this process (named by :func:`dreyeve.study.atomic.atomic_path`, which
    records the writer's process id); returns them."""
    return remove_dead_temporaries(path, include_own=True)


def _write_group(entries: Mapping[str, ArrayEntry], n_frames: int, chunk_frames: int,
                 fill: Callable[[int, int], dict[str, np.ndarray]]) -> None:
    """Fill the arrays of ``entries`` chunk by chunk (``fill(start, stop)`` -> name -> the
    arrays of frames start..stop-1) into temporary files, then rename them all (on any error
    every temporary is removed and no final name is written)."""
    for entry in entries.values():
        entry.path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(entry.path)
    with contextlib.ExitStack() as renames:
        temporaries = {name: renames.enter_context(atomic_path(entry.path))
                       for name, entry in entries.items()}
        maps: dict[str, np.ndarray] = {}
        try:
            for name, entry in entries.items():
                maps[name] = np.lib.format.open_memmap(temporaries[name], mode="w+",
                                                       dtype=np.dtype(entry.dtype),
                                                       shape=entry.shape)
            for start in range(0, n_frames, chunk_frames):
                stop = min(start + chunk_frames, n_frames)
                values = fill(start, stop)
                for name, array in maps.items():
                    array[start:stop] = values[name]
            for array in maps.values():
                array.flush()
        finally:
            maps.clear()  # the memory maps are closed before their files are renamed or removed


def _chunk_frames(bytes_per_frame: int, requested: int | None) -> int:
    if requested is not None:
        if requested < 1:
            raise ValueError(f"chunk_frames must be positive, got {requested}")
        return int(requested)
    return max(1, min(256, BUILD_CHUNK_BYTES // max(bytes_per_frame, 1)))


def _downsized(full: np.ndarray, spec: ClipSpec) -> dict[int, np.ndarray]:
    """side -> (N, side, side[, C]) of frames given at ``full_size`` (the chain full -> side)."""
    out = {spec.full_size: full}
    for side in spec.sides[1:]:
        out[side] = np.stack([resize_image(frame, side) for frame in full])
    return out


def flow_at_full_size(run: data.Run, frames: Sequence[int], spec: ClipSpec) -> np.ndarray:
    """(N, full, full, 2) float16 flow into ``frames`` (:func:`run_flow`, frame 0 zero) at
    ``full_size``, estimated at the spec's working resolution (:meth:`ClipSpec.working_size`),
    in pixels of the roof video's own resolution."""
    video = run.video(GARMIN_VIDEO)
    vectors = run_flow(run, (spec.full_size, spec.full_size), frames=frames, params=spec.flow,
                       working=spec.working_size((video.height, video.width)))
    vectors[..., 0] *= video.width / spec.full_size
    vectors[..., 1] *= video.height / spec.full_size
    return vectors.astype(np.float16)


def _flow_streams(vectors_full: np.ndarray, spec: ClipSpec) -> dict[str, np.ndarray]:
    """Arrays of the flow cache for float16 vectors at full size."""
    vectors = {spec.full_size: vectors_full}
    wide = vectors_full.astype(np.float32)
    for side in spec.sides[1:]:
        vectors[side] = np.stack([resize_image(v, side) for v in wide]).astype(np.float16)
    radius = np.hypot(wide[..., 0], wide[..., 1]).reshape(len(wide), -1).max(axis=1)
    out: dict[str, np.ndarray] = {"flow_radius": radius.astype(np.float32)}
    for side, v in vectors.items():
        out[f"flow_vectors{side}"] = v
        out[f"flow_colour{side}"] = flow_to_colour(v.astype(np.float32), max_radius=radius)
        # the coding of the x-negated vectors, so that a mirrored sample only flips columns
        negated = v.astype(np.float32) * np.array([-1.0, 1.0], np.float32)
        out[f"flow_colour_mirrored{side}"] = flow_to_colour(negated, max_radius=radius)
    return out


def _fill_function(modality: str, run: data.Run, spec: ClipSpec,
                   segmentation: ProbabilitySource | None
                   ) -> Callable[[int, int], dict[str, np.ndarray]]:
    full = (spec.full_size, spec.full_size)

    def rgb(start: int, stop: int) -> dict[str, np.ndarray]:
        frames = np.stack([data.resize(f, full) for _, f in run.garmin_frames(start, stop)])
        return {f"rgb{s}": a for s, a in _downsized(frames, spec).items()}

    def target(start: int, stop: int) -> dict[str, np.ndarray]:
        maps = np.stack([data.resize(m, full) for _, m in run.saliency_frames(start, stop)])
        return {f"target{s}": a for s, a in _downsized(maps, spec).items()}

    def flow(start: int, stop: int) -> dict[str, np.ndarray]:
        return _flow_streams(flow_at_full_size(run, range(start, stop), spec), spec)

    def seg(start: int, stop: int) -> dict[str, np.ndarray]:
        assert segmentation is not None
        probabilities = segmentation.probabilities(run, list(range(start, stop)), full)
        expected = (stop - start, len(CITYSCAPES_CLASSES), *full)
        if probabilities.shape != expected:
            raise ValueError(f"segmentation source {segmentation.name!r} returned "
                             f"{probabilities.shape} for frames {start}..{stop - 1} of run "
                             f"{run.number:02d}, expected {expected}")
        channels_last = np.ascontiguousarray(np.asarray(probabilities, np.float32)
                                             .transpose(0, 2, 3, 1))
        return {f"seg{s}": quantise_probabilities(a)
                for s, a in _downsized(channels_last, spec).items()}

    return {"rgb": rgb, "target": target, "flow": flow, "seg": seg}[modality]


def _bytes_per_frame(modality: str, spec: ClipSpec) -> int:
    channels = {"rgb": 3, "target": 1, "flow": 8, "seg": 2 * len(CITYSCAPES_CLASSES)}[modality]
    return channels * 4 * sum(s * s for s in spec.sides)


def build_run_cache(dataset: data.Dataset, number: int, spec: ClipSpec, *,
                    segmentation: ProbabilitySource | None = None,
                    chunk_frames: int | None = None) -> dict[str, str]:
    """Build the missing caches of run ``number``; returns modality -> "built" or "reused".

    A modality whose arrays are all present and readable is reused; otherwise its missing and
    unreadable arrays (a :class:`UserWarning` names each unreadable one) are built.
    """
    entries = run_cache(dataset, number, spec, segmentation=segmentation)
    run = dataset.run(number)
    report = {}
    for modality, group in entries.entries.items():
        missing = {}
        for name, entry in group.items():
            if entry.path.is_file():
                try:
                    entry.open()
                    continue
                except ValueError as exc:
                    warnings.warn(f"{exc}; building it again", UserWarning, stacklevel=3)
            missing[name] = entry
        if not missing:
            report[modality] = "reused"
            continue
        chunk = _chunk_frames(_bytes_per_frame(modality, spec), chunk_frames)
        _write_group(missing, entries.n_frames, chunk,
                     _fill_function(modality, run, spec, segmentation))
        report[modality] = "built"
    run.close()
    return report


def _build_job(root: str, number: int, spec: ClipSpec,
               segmentation: ProbabilitySource | None,
               chunk_frames: int | None) -> tuple[int, dict[str, str]]:
    dataset = data.open_dataset(root)
    try:
        return number, build_run_cache(dataset, number, spec, segmentation=segmentation,
                                       chunk_frames=chunk_frames)
    finally:
        dataset.close()


def default_segmentation(dataset: data.Dataset, spec: ClipSpec) -> ProbabilitySource | None:
    """The spec's segmentation source on ``dataset`` (None when the spec has no seg branch)."""
    if "seg" not in spec.modalities:
        return None
    options = ({"seed": spec.seed, "working_scale": spec.working_scale}
               if spec.segmentation_source == "degraded" else {})
    return segmentation_source(spec.segmentation_source, dataset.root, **options)


def cache_bytes_per_frame(spec: ClipSpec) -> dict[str, int]:
    """Bytes on disk one garmin frame takes in the caches, per cached modality (the spec's
    modalities and ``target``), from the arrays' shapes and dtypes (headers aside)."""
    return {modality: sum(int(np.prod(shape[1:], dtype=np.int64)) * np.dtype(dtype).itemsize
                          for shape, dtype, _ in _array_layout(modality, spec, 1).values())
            for modality in _cached_modalities(spec)}


def _checked_segmentation(dataset: data.Dataset, spec: ClipSpec,
                          segmentation: ProbabilitySource | None) -> ProbabilitySource | None:
    if "seg" not in spec.modalities:
        return None
    if segmentation is None:
        return default_segmentation(dataset, spec)
    if segmentation.name != spec.segmentation_source:
        raise ValueError(f"segmentation source {segmentation.name!r} given, but the spec names "
                         f"{spec.segmentation_source!r}")
    return segmentation


def build_caches(dataset: data.Dataset | str | os.PathLike[str], spec: ClipSpec | None = None,
                 runs: Iterable[int] | None = None, *,
                 segmentation: ProbabilitySource | None = None, workers: int | None = 1,
                 chunk_frames: int | None = None,
                 progress: bool = False) -> dict[int, dict[str, str]]:
    """Build the missing clip caches of ``runs`` (default: every run present).

    Args:
        segmentation: the source of the seg modality (default: the spec's kind on the dataset).
        workers: processes (one run each at a time; None or 0: one per CPU core); the source
            must then be picklable.
        chunk_frames: frames decoded per chunk (default: what fits :data:`BUILD_CHUNK_BYTES`).
    Returns:
        run -> modality -> "built" or "reused".
    """
    spec = spec or ClipSpec()
    dataset = _as_dataset(dataset)
    segmentation = _checked_segmentation(dataset, spec, segmentation)
    report: dict[int, dict[str, str]] = {}
    pending = []
    for number in dataset.runs if runs is None else runs:
        entries = run_cache(dataset, number, spec, segmentation=segmentation).entries
        if all(_readable(entry) for group in entries.values() for entry in group.values()):
            report[number] = dict.fromkeys(entries, "reused")
        else:
            pending.append(number)
    jobs = [(str(dataset.root), n, spec, segmentation, chunk_frames) for n in pending]
    if (workers or os.cpu_count() or 1) == 1 or len(jobs) <= 1:
        results = (_build_job(*job) for job in progress_bar(jobs, desc="clip caches",
                                                              enabled=progress))
    else:
        results = map_jobs(_build_job, jobs, workers=workers, desc="clip caches",
                           progress=progress)
    report.update(results)
    return dict(sorted(report.items()))


def _readable(entry: ArrayEntry) -> bool:
    try:
        entry.open()
    except ValueError:
        return False
    return True
