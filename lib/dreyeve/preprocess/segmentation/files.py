"""The probability files' layout: their paths, reading, writing and fingerprint.
"""

from __future__ import annotations

import hashlib
import io
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ... import data
from ...study.atomic import atomic_write_bytes
from .interface import _N_CLASSES, _UNREADABLE


def probability_file_path(directory: str | os.PathLike[str], run: int, frame: int) -> Path:
    """``<directory>/<run:02d>/<frame:06d>.npz`` (frame: 0-based garmin index)."""
    return Path(directory) / f"{int(run):02d}" / f"{int(frame):06d}.npz"


def read_probability_file(path: str | os.PathLike[str]) -> np.ndarray:
    """The (19, H, W) float32 class scores of one probability file (layout: module docstring).

    Raises:
        DatasetMissingError: the file is absent.
        DatasetFormatError: not one array, a shape other than (19, H, W) / (1, 19, H, W), or
            non-finite values; the message names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise data.DatasetMissingError(f"{path}: segmentation file not found")
    try:
        archive = np.load(path)
    except _UNREADABLE as exc:  # not a zip, a damaged one, or a pickle (never loaded)
        raise data.DatasetFormatError(path, f"not a numpy .npz archive ({exc})") from exc
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise data.DatasetFormatError(path, "a bare .npy array, expected an .npz archive "
                                      "(np.savez_compressed)")
    with archive:
        if len(archive.files) != 1:
            raise data.DatasetFormatError(path, f"expected one array, found {len(archive.files)}")
        try:
            scores = archive[archive.files[0]]
        except _UNREADABLE as exc:
            raise data.DatasetFormatError(path, f"damaged array ({exc})") from exc
    if scores.ndim == 4 and scores.shape[0] == 1:
        scores = scores[0]
    if scores.ndim != 3 or scores.shape[0] != _N_CLASSES or 0 in scores.shape:
        raise data.DatasetFormatError(
            path, f"expected shape (1, 19, H, W) or (19, H, W), found {scores.shape}")
    if not np.issubdtype(scores.dtype, np.floating):
        raise data.DatasetFormatError(path, f"expected float scores, found {scores.dtype}")
    scores = scores.astype(np.float32)
    if not np.isfinite(scores).all():
        raise data.DatasetFormatError(path, "scores hold NaN or infinite values")
    return scores


def save_probabilities(directory: str | os.PathLike[str], run: int, frame: int,
                       probabilities: np.ndarray, dtype: type = np.float16) -> Path:
    """Write one frame's (19, H, W) probabilities as ``probability_file_path(directory, run,
    frame)`` (compressed, ``dtype``), atomically. Returns the path."""
    probabilities = np.asarray(probabilities)
    if probabilities.ndim != 3 or probabilities.shape[0] != _N_CLASSES:
        raise ValueError(f"expected (19, H, W) probabilities, got {probabilities.shape}")
    buffer = io.BytesIO()
    np.savez_compressed(buffer, probabilities=probabilities.astype(dtype))
    return atomic_write_bytes(probability_file_path(directory, run, frame), buffer.getvalue())


def _files_fingerprint(paths: Sequence[Path], root: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(paths):
        stat = path.stat()
        digest.update(f"{path.relative_to(root).as_posix()}:{stat.st_size}:{stat.st_mtime_ns}\n"
                      .encode())
    return digest.hexdigest()[:16]
