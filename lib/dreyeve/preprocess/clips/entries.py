"""The caches' entries: one memory-mapped ``.npy`` per run, modality, array and side, keyed by
what produced it (conventions: :mod:`dreyeve.preprocess.clips`).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ... import data
from ...data import (
    CITYSCAPES_CLASSES,
    GARMIN_VIDEO,
    SALIENCY_VIDEO,
)
from ...study import cache
from ..segmentation import ProbabilitySource
from .spec import CLIP_CACHE_KIND, CLIP_CACHE_LIBRARIES, MODALITIES, ClipSpec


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


@lru_cache(maxsize=4)
def _own_source_digest(versions: tuple[tuple[str, int, int], ...]) -> str:
    digest = hashlib.sha256()
    for name, _, _ in versions:
        digest.update(name.encode())
        digest.update((_PACKAGE_DIR / name).read_bytes())
    return digest.hexdigest()[:16]


_PACKAGE_DIR = Path(__file__).resolve().parent


def cache_code_version() -> str:
    """The code part of the clip caches' keys: the recursive code version of the reader and of
    the flow module, and the source of this package's modules (the segmentation sources are
    keyed by their own ``version``)."""
    versions = tuple((p.name, p.stat().st_mtime_ns, p.stat().st_size)
                     for p in sorted(_PACKAGE_DIR.glob("*.py")))
    return (f"{cache.code_version('dreyeve.data.reader', 'dreyeve.preprocess.flow')}:"
            f"{_own_source_digest(versions)}")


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
            parts["working_size"] = spec.working_size((video.height, video.width))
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
