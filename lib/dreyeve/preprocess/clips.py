"""The 16-frame clips of the multi-branch model, served from per-run memory-mapped caches
(thesis Secs. 3.2.2 and 3.3.2, Alg. 1; shared reference, sections 2 and 5).

A sample is the clip of ``clip_length`` (16) consecutive roof (garmin) frames named by its LAST
frame ``(run, frame)``; its target is the fixation map of that frame (``video_saliency.avi``).
Per modality (RGB, optical flow, semantic segmentation) a sample holds three streams:

* ``<m>_resized``: the clip, each frame resized to ``full_size`` (aspect not kept), then to
  ``stream_size``;
* ``<m>_cropped``: the clip resized to ``full_size``, then to ``precrop_size``, then cropped to
  ``stream_size`` at offsets ``(y, x)``, the SAME crop for every frame and every modality,
  offsets drawn uniformly from ``[0, precrop_size - stream_size)`` (the original's [0, 144));
* ``<m>_last``: the last frame at ``full_size``.

Inputs (float32 tensors (C, T, H, W), T = ``clip_length``, or 1 for ``_last``; time runs from
the oldest frame to the named one):

* ``rgb``: RGB 0..255 minus the mean frame of the training runs at that stream's resolution
  (the cropped stream subtracts the same crop of the mean frame). The mean frame is the average,
  over the training runs present, of each run's release ``mean_frame.png``
  (:meth:`dreyeve.data.Run.mean_frame`), resized through the same chain as the frames.
* ``flow``: the Middlebury colour coding (:func:`dreyeve.preprocess.flow.flow_to_colour`) of the
  flow (:func:`~dreyeve.preprocess.flow.run_flow`) into each frame, 0..255, minus each channel's
  mean over the training runs (one frame a second of each, ``statistics_step``) at that
  resolution. Vectors are kept in pixels of the roof video's own resolution, sampled on the
  working grid (so a colour's hue is the direction in the camera's geometry, as in the original,
  which coded the flow before resizing the images), and every stream of a frame is normalised by
  the largest vector of that frame at ``full_size``. Colour = ``flow_to_colour(vectors,
  max_radius)`` of the cached float16 vectors, computed once for the caches, beside the coding
  of the x-negated vectors that mirrored samples use.
* ``seg``: the 19 Cityscapes class probabilities of the segmentation source
  (:func:`dreyeve.preprocess.segmentation.segmentation_source`), no mean subtraction.

Targets (float32 (1, H, W), each normalised to sum 1; a crop that holds no fixation is all
zero): ``target_resized`` (``stream_size``), ``target_cropped`` (cropped exactly like the
inputs), ``target_full`` (``full_size``, the refined output's). Also ``run``, ``frame``, ``crop``
((y, x) offsets in pixels of ``precrop_size``) and ``mirrored``.

Augmentation, in training only: the crop offsets and, with probability ``mirror_probability``
(0.5), a horizontal mirror of every stream and target, drawn from
``numpy.random.default_rng((seed, epoch, index))``. The crop is taken first (offsets refer to
the un-mirrored frame), then mirrored; RGB is mirrored after its mean is subtracted; the flow
is mirrored as vectors (columns reversed, x negated: :func:`~dreyeve.preprocess.flow.mirror_flow`)
and then colour-coded (served from the cached coding of the x-negated vectors, columns
reversed: the same values). Validation and test samples are neither mirrored nor randomly cropped:
their cropped stream is the centre crop.

Splits (:func:`split_samples`): ``train``: the training runs' frames whose whole window lies
outside the run's validation frames; ``val``: the central :data:`VALIDATION_FRAMES_PER_RUN` of
:data:`dreyeve.data.GARMIN_FRAMES_PER_RUN` frames of each training run (frames 3500-3999 of a
7500-frame run), on runs of other lengths the same central share (``round(500 n / 7500)``
frames, at least one); ``test``: the test runs' frames of
:meth:`dreyeve.data.protocol.Protocol.frames` (15, 20, ...). Every split leaves out the
frames of ``missing_gt.txt`` and frames whose window would start before frame 0.

Caches (:func:`build_caches`), per run, one ``.npy`` per modality, array and resolution (each
frame decoded once, resized to ``full_size`` and from there to ``precrop_size`` and
``stream_size``; equal sizes share one array), under ``data/cache/clips/NN/``, opened with
``np.load(mmap_mode="r")``, shapes (N, H, W[, C]) for the run's N frames:

==================  ========  ====================================================================
array               dtype     content
==================  ========  ====================================================================
``rgb<S>``          uint8     RGB frames
``flow_colour<S>``  uint8     colour-coded flow
``flow_colour_``    uint8     colour coding of the x-negated vectors (a mirrored sample flips its
``mirrored<S>``               columns: :func:`~dreyeve.preprocess.flow.mirror_flow` then coding)
``flow_vectors<S>`` float16   flow vectors (u, v), pixels of the roof video's own resolution
``flow_radius``     float32   (N,) each frame's largest flow vector at ``full_size`` (the colour
                              normalisation)
``seg<S>``          uint8     19 class probabilities in steps of 1/255, each pixel's 19 values
                              summing to exactly 255 (largest-remainder rounding); half the disk
                              of float16 for an error of at most 1/255 per class
``target<S>``       uint8     fixation maps
==================  ========  ====================================================================

Each entry's key (:func:`dreyeve.study.cache.make_key`) holds the run, the array, its size and
``full_size``, the name, size and modification time of the input video it decodes, the flow
parameters (flow) or the segmentation source's version (seg), and the code: the recursive code
version of the reader and of :mod:`dreyeve.preprocess.flow` and the source of this module; the
file name also covers the numpy and OpenCV versions (:data:`CLIP_CACHE_LIBRARIES`). An
array is written into a temporary file (``np.lib.format.open_memmap``) chunk by chunk and renamed
when complete, so an interrupted build never leaves a file under the final name; an array
that exists and opens with its recorded shape is not rebuilt (a finished run costs nothing), and
temporary files of dead builds are removed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import os
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch
from torch.utils.data import Dataset as TorchDataset

from .. import data
from ..data import (
    CITYSCAPES_CLASSES,
    GARMIN_FPS,
    GARMIN_FRAMES_PER_RUN,
    GARMIN_VIDEO,
    MEAN_FRAME_FILE,
    SALIENCY_VIDEO,
)
from ..data.protocol import Protocol
from ..study import cache
from ..study.atomic import atomic_write_bytes
from ..study.parallel import map_jobs
from ..study.progress import progress_bar
from .flow import FlowParams, flow_to_colour, mirror_flow, run_flow
from .segmentation import SOURCE_KINDS, ProbabilitySource, segmentation_source

#: The model's input modalities (branches), in the thesis's order.
MODALITIES = ("rgb", "flow", "seg")
#: The streams of a modality, and of the targets (``target_<stream>``).
INPUT_STREAMS = ("resized", "cropped", "last")
TARGET_STREAMS = ("resized", "cropped", "full")
#: The splits of :func:`split_samples`.
CLIP_SPLITS = ("train", "val", "test")
#: Thesis Sec. 3.3.3: "the 500 frames in the middle of each training sequence" (of
#: :data:`dreyeve.data.GARMIN_FRAMES_PER_RUN`) form the validation set.
VALIDATION_FRAMES_PER_RUN = 500
#: Cache kind (folder under ``data/cache/``) of the clip arrays and statistics.
CLIP_CACHE_KIND = "clips"
#: Distributions whose versions key the caches (they decode, resize and estimate the flow).
CLIP_CACHE_LIBRARIES = ("numpy", "opencv-python-headless")
#: Memory (bytes) one chunk of a cache build may hold per intermediate array.
BUILD_CHUNK_BYTES = 1 << 27


# --------------------------------------------------------------------------------------------
# settings


@dataclass(frozen=True)
class ClipSpec:
    """Sizes and settings of the clips; the defaults are the paper's (shared reference, sec. 5).

    Sizes are the sides (px) of square images (height = width; the aspect ratio is not kept);
    ``stream_size <= precrop_size <= full_size``.
    """

    clip_length: int = 16  # frames per clip, the last one names the sample
    full_size: int = 448  # last frame and refined target
    precrop_size: int = 256  # the cropped stream is cut from frames of this size
    stream_size: int = 112  # resized and cropped streams
    modalities: tuple[str, ...] = MODALITIES  # branches whose inputs are served
    flow: FlowParams = field(default_factory=FlowParams)  # flow estimate of the flow branch
    segmentation_source: str = "degraded"  # kind of dreyeve.preprocess.segmentation source
    seed: int = 0  # crop offsets and mirroring: default_rng((seed, epoch, index))
    mirror_probability: float = 0.5  # training only
    statistics_step: int = int(GARMIN_FPS)  # flow channel means from every n-th frame

    def __post_init__(self) -> None:
        for name in ("clip_length", "full_size", "precrop_size", "stream_size",
                     "statistics_step"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise ValueError(f"ClipSpec.{name} must be a positive integer, got {value!r}")
        if not self.stream_size <= self.precrop_size <= self.full_size:
            raise ValueError(f"ClipSpec sizes must satisfy stream_size <= precrop_size <= "
                             f"full_size, got {self.stream_size}, {self.precrop_size}, "
                             f"{self.full_size}")
        modalities = tuple(self.modalities)
        unknown = [m for m in modalities if m not in MODALITIES]
        if unknown or not modalities or len(set(modalities)) != len(modalities):
            raise ValueError(f"ClipSpec.modalities must be distinct names among "
                             f"{', '.join(MODALITIES)}, got {self.modalities!r}")
        object.__setattr__(self, "modalities", modalities)
        if self.segmentation_source not in SOURCE_KINDS:
            raise ValueError(f"ClipSpec.segmentation_source must be one of "
                             f"{', '.join(SOURCE_KINDS)}, got {self.segmentation_source!r}")
        if not 0.0 <= self.mirror_probability <= 1.0:
            raise ValueError(f"ClipSpec.mirror_probability must be in [0, 1], got "
                             f"{self.mirror_probability}")
        if self.seed < 0:
            raise ValueError(f"ClipSpec.seed must be non-negative, got {self.seed}")

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> ClipSpec:
        """A spec from a profile's flat keys: ``clip_full_size``, ``clip_precrop_size``,
        ``clip_stream_size``, ``clip_segmentation_source`` and ``seed``; absent keys keep the
        paper's values."""
        names = {"clip_full_size": "full_size", "clip_precrop_size": "precrop_size",
                 "clip_stream_size": "stream_size",
                 "clip_segmentation_source": "segmentation_source", "seed": "seed"}
        return cls(**{field_name: params[key] for key, field_name in names.items()
                      if key in params})

    @property
    def sides(self) -> tuple[int, ...]:
        """The distinct working resolutions (px), largest first."""
        return tuple(sorted({self.full_size, self.precrop_size, self.stream_size},
                            reverse=True))

    @property
    def crop_range(self) -> int:
        """Crop offsets are drawn from ``[0, crop_range)`` on each axis."""
        return max(self.precrop_size - self.stream_size, 1)

    @property
    def centre_crop(self) -> tuple[int, int]:
        """The (y, x) offsets of the cropped stream outside training."""
        offset = (self.precrop_size - self.stream_size) // 2
        return offset, offset

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


# --------------------------------------------------------------------------------------------
# splits


def validation_frames(n_frames: int) -> range:
    """The validation frames of a training run of ``n_frames`` frames: the central
    ``round(500 * n_frames / 7500)`` frames (at least one); 3500..3999 for 7500 frames."""
    if n_frames < 1:
        raise ValueError(f"a run has at least one frame, got {n_frames}")
    share = VALIDATION_FRAMES_PER_RUN * n_frames / GARMIN_FRAMES_PER_RUN
    length = min(n_frames, max(1, int(np.floor(share + 0.5))))
    start = (n_frames - length) // 2
    return range(start, start + length)


def _as_dataset(dataset: data.Dataset | str | os.PathLike[str]) -> data.Dataset:
    return dataset if isinstance(dataset, data.Dataset) else data.open_dataset(dataset)


def split_samples(dataset: data.Dataset | str | os.PathLike[str], split: str,
                  spec: ClipSpec | None = None) -> list[tuple[int, int]]:
    """The samples ``(run, last frame)`` of ``split`` ("train", "val" or "test"), sorted.

    train: frames of the training runs whose window ``[frame - clip_length + 1, frame]`` lies
    inside the run and outside its :func:`validation_frames`; val: the validation frames of the
    training runs whose window lies inside the run; test: the frames of ``Protocol().frames(n)``
    of the test runs. Runs are those present, their split read from the design file; frames of
    ``missing_gt.txt`` are left out.
    """
    if split not in CLIP_SPLITS:
        raise ValueError(f"split must be one of {', '.join(CLIP_SPLITS)}, got {split!r}")
    spec = spec or ClipSpec()
    dataset = _as_dataset(dataset)
    missing = dataset.missing_gt()
    missing_pairs = {(int(r), int(f)) for r, f in zip(missing["run"], missing["frame"],
                                                       strict=True)}
    run_split = "test" if split == "test" else "train"
    first = spec.clip_length - 1
    samples: list[tuple[int, int]] = []
    for number in dataset.runs:
        run = dataset.run(number)
        if run.design.split != run_split:
            continue
        n = run.n_frames
        if split == "test":
            frames: Iterable[int] = Protocol().frames(n)
        else:
            held_out = validation_frames(n)
            if split == "val":
                frames = held_out
            else:
                frames = [f for f in range(n) if f - first > held_out[-1] or f < held_out[0]]
        samples.extend((number, int(f)) for f in frames
                       if first <= f < n and (number, int(f)) not in missing_pairs)
    return samples


# --------------------------------------------------------------------------------------------
# image helpers


def resize_image(image: np.ndarray, side: int) -> np.ndarray:
    """(H, W[, C]) image, any number of channels, resized to (side, side) by
    :func:`dreyeve.data.resize` (area averaging when shrinking, bilinear otherwise)."""
    return data.resize(image, (side, side))


def quantise_probabilities(probabilities: np.ndarray) -> np.ndarray:
    """(..., C) probabilities summing to 1 over the last axis -> uint8 in steps of 1/255 whose
    values sum to exactly 255 per pixel (largest-remainder rounding)."""
    scaled = np.clip(np.asarray(probabilities, np.float64), 0.0, None)
    total = scaled.sum(axis=-1, keepdims=True)
    scaled = scaled * (255.0 / np.where(total > 0, total, 1.0))
    floor = np.floor(scaled)
    short = (255 - floor.sum(axis=-1)).astype(np.int64)  # 0 .. C-1 units still to give
    order = np.argsort(floor - scaled, axis=-1, kind="stable")  # largest remainder first
    rank = np.empty_like(order)
    np.put_along_axis(rank, order, np.arange(scaled.shape[-1]), axis=-1)
    return (floor + (rank < short[..., None])).astype(np.uint8)


# --------------------------------------------------------------------------------------------
# cache entries


@dataclass(frozen=True)
class ArrayEntry:
    """One cached array of a run: its final path, shape and dtype."""

    name: str
    path: Path
    shape: tuple[int, ...]
    dtype: str

    def open(self) -> np.ndarray:
        """The array, memory-mapped read-only; raises ``ValueError`` naming the file when it is
        unreadable or not of the recorded shape and dtype."""
        try:
            array = np.load(self.path, mmap_mode="r")
        except (OSError, ValueError, EOFError) as exc:
            raise ValueError(f"{self.path}: cached clip array {self.name!r} cannot be read "
                             f"({exc})") from None
        if array.shape != self.shape or array.dtype != np.dtype(self.dtype):
            raise ValueError(f"{self.path}: cached clip array {self.name!r} holds "
                             f"{array.dtype}{array.shape}, expected {self.dtype}{self.shape}")
        return array


@lru_cache(maxsize=1)
def _own_source_digest(mtime_ns: int, size: int) -> str:
    return hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:16]


def cache_code_version() -> str:
    """The code part of the clip caches' keys: the recursive code version of the reader and of
    the flow module, and the source of this module."""
    stat = Path(__file__).stat()
    return (f"{cache.code_version('dreyeve.data.reader', 'dreyeve.preprocess.flow')}:"
            f"{_own_source_digest(stat.st_mtime_ns, stat.st_size)}")


def _file_fingerprint(path: Path) -> str:
    stat = path.stat()
    return f"{path.name}:{stat.st_size}:{stat.st_mtime_ns}"


def _array_layout(modality: str, spec: ClipSpec, n_frames: int) -> dict[str, tuple]:
    """name -> (shape, dtype, side or None) of the arrays a modality caches."""
    n_classes = len(CITYSCAPES_CLASSES)
    layout: dict[str, tuple] = {}
    for side in spec.sides:
        square = (n_frames, side, side)
        if modality == "rgb":
            layout[f"rgb{side}"] = ((*square, 3), "uint8", side)
        elif modality == "flow":
            layout[f"flow_colour{side}"] = ((*square, 3), "uint8", side)
            layout[f"flow_colour_mirrored{side}"] = ((*square, 3), "uint8", side)
            layout[f"flow_vectors{side}"] = ((*square, 2), "float16", side)
        elif modality == "seg":
            layout[f"seg{side}"] = ((*square, n_classes), "uint8", side)
        elif modality == "target":
            layout[f"target{side}"] = (square, "uint8", side)
        else:
            raise ValueError(f"unknown cached modality {modality!r}")
    if modality == "flow":
        layout["flow_radius"] = ((n_frames,), "float32", None)
    return layout


@dataclass(frozen=True)
class RunCache:
    """The cache entries of one run: modality ("rgb", "flow", "seg", "target") -> array name
    -> :class:`ArrayEntry`."""

    run: int
    n_frames: int
    native_size: tuple[int, int]  # (height, width) of the roof video
    entries: dict[str, dict[str, ArrayEntry]]

    def complete(self, modality: str) -> bool:
        return all(entry.path.is_file() for entry in self.entries[modality].values())

    def open(self, modality: str) -> dict[str, np.ndarray]:
        """name -> read-only memory map of a modality's arrays."""
        return {name: entry.open() for name, entry in self.entries[modality].items()}

    def size_on_disk(self) -> int:
        """Bytes of the run's cache files present (every modality and resolution)."""
        return sum(entry.path.stat().st_size for group in self.entries.values()
                   for entry in group.values() if entry.path.is_file())


def _cached_modalities(spec: ClipSpec) -> tuple[str, ...]:
    return (*[m for m in MODALITIES if m in spec.modalities], "target")


def run_cache(dataset: data.Dataset, number: int, spec: ClipSpec, *,
              segmentation: ProbabilitySource | None = None) -> RunCache:
    """The entries (paths, shapes) of run ``number``'s caches for ``spec``; nothing is built."""
    run = dataset.run(number)
    video = run.video(GARMIN_VIDEO)
    n_frames = video.n_frames
    code = cache_code_version()
    entries: dict[str, dict[str, ArrayEntry]] = {}
    for modality in _cached_modalities(spec):
        source_file = run.file(SALIENCY_VIDEO if modality == "target" else GARMIN_VIDEO)
        parts: dict[str, Any] = {"run": number, "modality": modality, "n_frames": n_frames,
                                 "full_size": spec.full_size,
                                 "input": _file_fingerprint(source_file)}
        if modality == "flow":
            parts["flow"] = spec.flow.as_dict()
        if modality == "seg":
            if segmentation is None:
                raise ValueError("the seg modality needs a segmentation source")
            parts["segmentation"] = segmentation.version
        group = {}
        for name, (shape, dtype, side) in _array_layout(modality, spec, n_frames).items():
            key = cache.make_key(code=code, array=name, side=side, dtype=dtype, **parts)
            path = cache.entry_path(f"{CLIP_CACHE_KIND}/{number:02d}", key, ".npy",
                                    CLIP_CACHE_LIBRARIES)
            group[name] = ArrayEntry(name, path, tuple(shape), dtype)
        entries[modality] = group
    return RunCache(number, n_frames, (video.height, video.width), entries)


# --------------------------------------------------------------------------------------------
# building


def _umask() -> int:
    current = os.umask(0)
    os.umask(current)
    return current


def _temporary_path(path: Path) -> Path:
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temporaries(path: Path) -> list[Path]:
    """Delete the temporary files of ``path`` left by builds whose process is gone; returns
    them."""
    removed = []
    for tmp in path.parent.glob(f".{path.name}.*.tmp"):
        pid_text = tmp.name[len(path.name) + 2:-len(".tmp")]
        if pid_text.isdigit() and int(pid_text) != os.getpid() and _pid_alive(int(pid_text)):
            continue
        tmp.unlink(missing_ok=True)
        removed.append(tmp)
    return removed


def _write_group(entries: Mapping[str, ArrayEntry], n_frames: int, chunk_frames: int,
                 fill: Callable[[int, int], dict[str, np.ndarray]]) -> None:
    """Fill the arrays of ``entries`` chunk by chunk (``fill(start, stop)`` -> name -> the
    arrays of frames start..stop-1) into temporary files, then rename them all."""
    for entry in entries.values():
        entry.path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(entry.path)
    temporaries = {name: _temporary_path(entry.path) for name, entry in entries.items()}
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
        maps.clear()
        mode = 0o666 & ~_umask()
        for name, entry in entries.items():
            os.chmod(temporaries[name], mode)
            os.replace(temporaries[name], entry.path)
    except BaseException:
        maps.clear()
        for tmp in temporaries.values():
            tmp.unlink(missing_ok=True)
        raise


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
    ``full_size``, in pixels of the roof video's own resolution."""
    video = run.video(GARMIN_VIDEO)
    vectors = run_flow(run, (spec.full_size, spec.full_size), frames=frames, params=spec.flow)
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
    options = {"seed": spec.seed} if spec.segmentation_source == "degraded" else {}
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


# --------------------------------------------------------------------------------------------
# statistics of the training runs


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


# --------------------------------------------------------------------------------------------
# the dataset


def _channels_first(frames: np.ndarray) -> torch.Tensor:
    """(T, H, W, C) -> float32 tensor (C, T, H, W)."""
    return torch.from_numpy(np.ascontiguousarray(frames.transpose(3, 0, 1, 2), np.float32))


def _target(map_uint8: np.ndarray) -> torch.Tensor:
    """(H, W) uint8 map -> (1, H, W) float32 summing to 1 (all zero for an empty map)."""
    values = np.asarray(map_uint8, np.float32)
    total = int(np.asarray(map_uint8).sum(dtype=np.int64))  # exact, whatever the pixel order
    if total > 0:
        values = values / np.float32(total)
    return torch.from_numpy(np.ascontiguousarray(values[None]))


class ClipDataset(TorchDataset):
    """The samples of one split as dicts of tensors (see the module docstring for the keys,
    shapes and units).

    Caches of the split's runs are built on construction when missing (``build=True``) and the
    statistics of the training runs computed; both are reused from ``data/cache/clips/``.
    ``__getitem__`` is deterministic for (seed, epoch, index); :meth:`set_epoch` changes the
    epoch. Memory maps are opened lazily, once per process, so ``DataLoader`` workers open their
    own (the epoch a worker sees is the one set when the workers started).

    Args:
        dataset: a :class:`dreyeve.data.Dataset` or its root.
        split: "train", "val" or "test".
        spec: sizes and settings (default: the paper's).
        segmentation: the seg branch's source (default: the spec's kind on the dataset).
        augment: random crops and mirroring; default: for the training split only.
        with_flow_vectors: also return the flow vectors ``flow_vectors_<stream>`` (2, T, H, W)
            float32, pixels of the roof video, mirrored with the sample.
        runs: keep only the split's samples of these runs (default: all of the split).
        build, workers, progress: build missing caches, in ``workers`` processes.
    """

    def __init__(self, dataset: data.Dataset | str | os.PathLike[str], split: str,
                 spec: ClipSpec | None = None, *, segmentation: ProbabilitySource | None = None,
                 augment: bool | None = None, with_flow_vectors: bool = False,
                 runs: Iterable[int] | None = None, build: bool = True,
                 workers: int | None = 1, progress: bool = False):
        self.spec = spec = spec or ClipSpec()
        dataset = _as_dataset(dataset)
        self.root = dataset.root
        self.split = split
        self.samples = split_samples(dataset, split, spec)
        if runs is not None:
            chosen = {int(r) for r in runs}
            self.samples = [s for s in self.samples if s[0] in chosen]
        self.augment = (split == "train") if augment is None else bool(augment)
        self.with_flow_vectors = bool(with_flow_vectors) and "flow" in spec.modalities
        self.epoch = 0
        segmentation = _checked_segmentation(dataset, spec, segmentation)
        runs = sorted({number for number, _ in self.samples})
        if build:
            build_caches(dataset, spec, runs, segmentation=segmentation, workers=workers,
                         progress=progress)
        self.caches = {n: run_cache(dataset, n, spec, segmentation=segmentation) for n in runs}
        for number, entries in self.caches.items():
            absent = [m for m in entries.entries if not entries.complete(m)]
            if absent:
                raise data.DatasetMissingError(
                    f"clip caches of run {number:02d} ({', '.join(absent)}) not built under "
                    f"{cache.cache_root() / CLIP_CACHE_KIND}: pass build=True or call "
                    f"build_caches")
        self.statistics = clip_statistics(dataset, spec, progress=progress)
        self._maps: dict[tuple[int, str], dict[str, np.ndarray]] = {}
        self._pid = os.getpid()

    def __len__(self) -> int:
        return len(self.samples)

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_maps"] = {}
        return state

    def set_epoch(self, epoch: int) -> None:
        """The epoch that enters the random draws."""
        if epoch < 0:
            raise ValueError(f"epoch must be non-negative, got {epoch}")
        self.epoch = int(epoch)

    def arrays(self, run: int, modality: str) -> dict[str, np.ndarray]:
        """The read-only memory maps of a run's modality ("rgb", "flow", "seg", "target"),
        opened once per process."""
        if self._pid != os.getpid():
            self._maps, self._pid = {}, os.getpid()
        key = (int(run), modality)
        if key not in self._maps:
            self._maps[key] = self.caches[int(run)].open(modality)
        return self._maps[key]

    def draw(self, index: int) -> tuple[tuple[int, int], bool]:
        """The crop offsets (y, x) and the mirror flag of sample ``index`` this epoch."""
        if not self.augment:
            return self.spec.centre_crop, False
        rng = np.random.default_rng((self.spec.seed, self.epoch, int(index)))
        y, x = (int(v) for v in rng.integers(0, self.spec.crop_range, size=2))
        return (y, x), bool(rng.random() < self.spec.mirror_probability)

    def __getitem__(self, index: int) -> dict[str, Any]:
        if not -len(self) <= index < len(self):
            raise IndexError(f"sample {index} of a split of {len(self)}")
        index = int(index) % len(self)
        run, frame = self.samples[index]
        crop, mirror = self.draw(index)
        return self.clip(run, frame, crop=crop, mirror=mirror)

    def clip(self, run: int, frame: int, *, crop: tuple[int, int],
             mirror: bool) -> dict[str, Any]:
        """The sample of the clip ending at ``frame`` of ``run``, cropped at ``crop`` = (y, x)
        (pixels of ``precrop_size``, in the un-mirrored frame) and mirrored or not."""
        spec = self.spec
        s, p, full = spec.stream_size, spec.precrop_size, spec.full_size
        y, x = (int(v) for v in crop)
        if not (0 <= y <= p - s and 0 <= x <= p - s):
            raise ValueError(f"crop offsets {crop} outside [0, {p - s}]")
        first = frame - spec.clip_length + 1
        if first < 0 or frame >= self.caches[run].n_frames:
            raise ValueError(f"the {spec.clip_length}-frame clip ending at frame {frame} leaves "
                             f"run {run:02d} ({self.caches[run].n_frames} frames)")
        window, last = slice(first, frame + 1), slice(frame, frame + 1)
        rows, cols = slice(y, y + s), slice(x, x + s)
        places = {"resized": (s, window, slice(None), slice(None)),
                  "cropped": (p, window, rows, cols), "last": (full, last, slice(None), slice(None))}
        out: dict[str, Any] = {}
        for modality in spec.modalities:
            arrays = self.arrays(run, modality)
            for stream, (side, frames, r, c) in places.items():
                name = f"{modality}_{stream}"
                if modality == "rgb":
                    values = arrays[f"rgb{side}"][frames, r, c].astype(np.float32)
                    values -= self.statistics.mean_frames[side][r, c]
                elif modality == "seg":
                    values = arrays[f"seg{side}"][frames, r, c].astype(np.float32) / 255.0
                else:
                    coded = "flow_colour_mirrored" if mirror else "flow_colour"
                    colour = arrays[f"{coded}{side}"][frames, r, c]
                    values = colour.astype(np.float32) - self.statistics.flow_channel_means[side]
                    if self.with_flow_vectors:
                        vectors = arrays[f"flow_vectors{side}"][frames, r, c]
                        out[f"flow_vectors_{stream}"] = _channels_first(
                            mirror_flow(vectors) if mirror else vectors)
                if mirror:
                    values = values[:, :, ::-1]
                out[name] = _channels_first(values)
        targets = self.arrays(run, "target")
        for stream, (side, r, c) in {"resized": (s, slice(None), slice(None)),
                                     "cropped": (p, rows, cols),
                                     "full": (full, slice(None), slice(None))}.items():
            values = targets[f"target{side}"][frame, r, c]
            out[f"target_{stream}"] = _target(values[:, ::-1] if mirror else values)
        out.update(run=int(run), frame=int(frame), crop=torch.tensor([y, x]),
                   mirrored=bool(mirror))
        return out


def target_centres(train: ClipDataset, samples: int) -> tuple[dict[str, np.ndarray], pd.DataFrame]:
    """Where the target peaks in the resized and in the cropped stream, for ``samples`` samples
    drawn evenly from ``train`` (a training-split :class:`ClipDataset`, random crops on).

    Returns:
        stream -> (P, 2) peak positions (x, y) px in the stream (samples whose cropped target
        holds no fixation left out), and a table per stream: ``samples``,
        ``median_distance_from_centre_px``, ``share_within_quarter_side``.
    """
    side = train.spec.stream_size
    picked = np.unique(np.linspace(0, len(train) - 1, min(samples, len(train))).astype(int))
    centres: dict[str, list] = {"resized": [], "cropped": []}
    for index in picked:
        sample = train[int(index)]
        for stream, points in centres.items():
            target = sample[f"target_{stream}"][0].numpy()
            if target.max() > 0:
                y, x = np.unravel_index(int(np.argmax(target)), target.shape)
                points.append((x, y))
    arrays = {k: np.array(v, float).reshape(-1, 2) for k, v in centres.items()}
    middle = (side - 1) / 2
    rows = {}
    for stream, points in arrays.items():
        distance = np.hypot(*(points - middle).T)
        rows[stream] = {"samples": len(points),
                        "median_distance_from_centre_px": float(np.median(distance)),
                        "share_within_quarter_side": float(np.mean(distance <= side / 4))}
    return arrays, pd.DataFrame(rows).T


def cache_size_table(profiles: Mapping[str, Mapping[str, Any]], release_frames: int) -> pd.DataFrame:
    """Cache sizes for each profile's clip settings (:meth:`ClipSpec.from_params`): KiB per
    frame per modality, the frames of the profile's dataset (a synthetic one's runs x frames,
    else the release's) and GiB for that dataset and for the whole release."""
    rows = []
    for name, settings in profiles.items():
        spec = ClipSpec.from_params(settings)
        per_frame = cache_bytes_per_frame(spec)
        frames = (len(data.parse_runs(settings["synthetic_runs"]))
                  * int(settings["synthetic_frames_per_run"])
                  if settings.get("dataset_source") == "synthetic" else release_frames)
        total = sum(per_frame.values())
        rows.append({"profile": name, "sides_px": "/".join(map(str, spec.sides)),
                     **{f"{m}_kib_per_frame": b / 1024 for m, b in per_frame.items()},
                     "frames": frames, "dataset_gib": total * frames / 2**30,
                     "release_gib": total * release_frames / 2**30})
    return pd.DataFrame(rows).set_index("profile")


def modality_examples(dataset: data.Dataset, runs: Iterable[int], *, flow_params: FlowParams,
                      segmentation: ProbabilitySource) -> list[dict[str, Any]]:
    """Thesis Fig. 3.15's rows: for the middle frame of each run, at the roof video's size, the
    RGB frame, the colour-coded flow into it, the segmentation's labels and the fixation map
    (dicts as :func:`dreyeve.preprocess.plots.modalities` takes them)."""
    rows = []
    for number in runs:
        run = dataset.run(number)
        frame = max(1, run.n_frames // 2)
        video = run.video(GARMIN_VIDEO)
        size = (video.height, video.width)
        vectors = run_flow(run, size, frames=[frame], params=flow_params)[0]
        d = run.design
        rows.append({"title": f"run {number:02d}, frame {frame} ({d.landscape}, {d.time_of_day})",
                     "rgb": run.garmin_frame(frame), "flow_colour": flow_to_colour(vectors),
                     "labels": segmentation.labels(number, [frame], size)[0],
                     "target": run.saliency_frame(frame)})
    return rows
