"""WebM through OpenCV's FFmpeg back end: VP8 (libvpx) by default, VP9 on request (Chromium
decodes both, not H.264); :func:`available_codecs` says which this machine writes."""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

import cv2
import numpy as np

from ...study.atomic import atomic_path
from ..validate import check_choice, check_shape
from .settings import CODECS


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[None]:
    """Silence file descriptor 2 for a moment: OpenCV's FFmpeg writer prints a harmless notice
    about WebM codec tags with fprintf when it opens (it then writes the right tag)."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


class WebmWriter:
    """Frames to a WebM file through OpenCV's FFmpeg back end.

    Args:
        path: the file to write (its name must end in ``.webm``).
        size: (height, width) of every frame; ``fps``: frame rate; ``codec``: ``vp8``/``vp9``.
    """

    def __init__(self, path: str | os.PathLike[str], size: tuple[int, int], fps: float,
                 codec: str = "vp8"):
        check_choice(codec, tuple(CODECS), "codec")
        self.path = Path(path)
        if self.path.suffix != ".webm":
            raise ValueError(f"{self.path}: a WebM file name must end in .webm")
        self.size = check_shape(size, "size")
        with _quiet_stderr():
            self._writer = cv2.VideoWriter(str(self.path), cv2.CAP_FFMPEG,
                                           cv2.VideoWriter_fourcc(*CODECS[codec]), float(fps),
                                           (self.size[1], self.size[0]))
        if not self._writer.isOpened():
            raise RuntimeError(f"{self.path}: OpenCV cannot write {codec} WebM here (its FFmpeg "
                               f"back end lacks the encoder); available: {available_codecs()}")
        self.frames = 0

    def write(self, rgb: np.ndarray) -> None:
        """Append one (height, width, 3) uint8 RGB frame."""
        if rgb.shape != (*self.size, 3) or rgb.dtype != np.uint8:
            raise ValueError(f"{self.path}: frame must be {(*self.size, 3)} uint8, got "
                             f"{rgb.shape} {rgb.dtype}")
        self._writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        self.frames += 1

    def close(self) -> None:
        self._writer.release()

    def __enter__(self) -> WebmWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def encode_webm(path: str | os.PathLike[str], frames: Iterable[np.ndarray], *, fps: float,
                codec: str = "vp8") -> Path:
    """Encode RGB uint8 frames (all of one size) as a WebM file, atomically (a temporary name
    in the same folder, renamed when complete: :func:`dreyeve.study.atomic.atomic_path`);
    returns the path."""
    path = Path(path)
    it = iter(frames)
    first = next(it, None)
    if first is None:
        raise ValueError(f"{path}: no frames to encode")
    with atomic_path(path, suffix=".webm") as tmp, \
            WebmWriter(tmp, first.shape[:2], fps, codec) as writer:
        writer.write(first)
        for frame in it:
            writer.write(frame)
    return path


def read_webm(path: str | os.PathLike[str]) -> list[np.ndarray]:
    """Decode every frame of a video file as RGB uint8 (for checks)."""
    capture = cv2.VideoCapture(str(path))
    frames = []
    try:
        while True:
            ok, bgr = capture.read()
            if not ok:
                break
            frames.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    finally:
        capture.release()
    return frames


def available_codecs() -> list[str]:
    """The codecs of :data:`CODECS` this machine's OpenCV writes and reads back."""
    found = []
    frame = np.zeros((32, 32, 3), np.uint8)
    with tempfile.TemporaryDirectory() as tmp:
        for codec in CODECS:
            path = Path(tmp) / f"probe_{codec}.webm"
            try:
                encode_webm(path, [frame, frame], fps=25.0, codec=codec)
            except RuntimeError:
                continue
            if len(read_webm(path)) == 2:
                found.append(codec)
    return found
