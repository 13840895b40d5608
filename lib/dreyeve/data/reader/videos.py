"""The release's videos: AVI chunk indexing (so a damaged frame is an error, not data), the
frame reader and the one resize (conventions: :mod:`dreyeve.data.reader`).
"""

from __future__ import annotations

import os
import struct
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .errors import DatasetFormatError, DatasetMissingError

_RIFF_CHUNK = struct.Struct("<4sI")
_IDX1_ENTRY = struct.Struct("<4sIII")
_JPEG_START, _JPEG_END = b"\xff\xd8", b"\xff\xd9"
_MJPEG_CODECS = frozenset({"MJPG", "mjpg"})


@dataclass(frozen=True)
class AviFrameChunks:
    """Where the frames of an AVI file's first video stream lie, from its container.

    Attributes:
        codec: the stream's FourCC (e.g. ``MJPG``).
        declared_frames: the frame count its stream header declares.
        chunk_ids: the chunk ids of the stream's frames (e.g. ``{b"00dc", b"00db"}``).
        offsets: (n,) int64 file offset of each complete frame chunk's data, in frame order.
        sizes: (n,) int64 byte size of each of those chunks.
        cut_short: whether the file ends inside the chunk of frame ``n`` (so it holds only a
            part of that frame).
    """

    codec: str
    declared_frames: int
    chunk_ids: frozenset[bytes]
    offsets: np.ndarray
    sizes: np.ndarray
    cut_short: bool


def _read_chunk_header(fh, pos: int) -> tuple[bytes, int]:
    fh.seek(pos)
    head = fh.read(8)
    if len(head) < 8:
        return b"", -1
    return _RIFF_CHUNK.unpack(head)


def _video_stream_of_hdrl(data: bytes) -> tuple[int, str, int] | None:
    """(stream number, FourCC, declared frames) of the first video stream of an ``hdrl`` list's
    payload, or None. The FourCC is the format's ``biCompression``, else the ``fccHandler``."""
    pos, stream = 0, 0
    while pos + 12 <= len(data):
        cid, size = _RIFF_CHUNK.unpack_from(data, pos)
        if cid == b"LIST" and data[pos + 8:pos + 12] == b"strl":
            body = data[pos + 12:pos + 8 + size]
            kind, handler, compression, length = b"", b"", b"", 0
            inner = 0
            while inner + 8 <= len(body):
                sid, ssize = _RIFF_CHUNK.unpack_from(body, inner)
                payload = body[inner + 8:inner + 8 + ssize]
                if sid == b"strh" and len(payload) >= 36:
                    kind, handler = payload[0:4], payload[4:8]
                    length = struct.unpack_from("<I", payload, 32)[0]
                elif sid == b"strf" and len(payload) >= 20:
                    compression = payload[16:20]
                inner += 8 + ssize + (ssize & 1)
            if kind == b"vids":
                codec = (compression.strip(b"\x00 ") or handler.strip(b"\x00 "))
                return stream, codec.decode("latin-1"), int(length)
            stream += 1
        pos += 8 + size + (size & 1)
    return None


def index_avi_frames(path: str | os.PathLike[str]) -> AviFrameChunks | None:
    """Locate every frame chunk of the first video stream of an AVI file.

    Uses the ``idx1`` index when the file is a single complete RIFF with one; otherwise walks the
    chunks of every ``movi`` list (``LIST rec`` groups and OpenDML ``RIFF AVIX`` parts included),
    stopping where the file ends. Chunk headers are read, never the frames' data.

    Returns:
        The chunks found, or None when the file is not a RIFF AVI with a video stream.
    """
    path = Path(path)
    file_size = path.stat().st_size
    with open(path, "rb") as fh:
        head = fh.read(12)
        if len(head) < 12 or head[:4] != b"RIFF" or head[8:12] != b"AVI ":
            return None
        stream = None
        movi_lists: list[tuple[int, int]] = []  # (start of the 'movi' FourCC, end) per list
        idx1: tuple[int, int] | None = None
        riff_pos, riff_count = 0, 0
        while riff_pos + 12 <= file_size:
            cid, riff_size = _read_chunk_header(fh, riff_pos)
            form = fh.read(4)
            if cid != b"RIFF" or form not in (b"AVI ", b"AVIX"):
                break
            riff_count += 1
            riff_end = riff_pos + 8 + riff_size
            pos = riff_pos + 12
            while pos + 8 <= min(riff_end, file_size):
                cid, size = _read_chunk_header(fh, pos)
                if cid == b"LIST":
                    kind = fh.read(4)
                    if kind == b"hdrl" and stream is None:
                        stream = _video_stream_of_hdrl(
                            fh.read(max(0, min(size - 4, file_size - pos - 12))))
                    elif kind == b"movi":
                        movi_lists.append((pos + 8, pos + 8 + size))
                elif cid == b"idx1" and riff_count == 1:
                    idx1 = (pos + 8, size)
                pos += 8 + size + (size & 1)
            riff_pos = riff_end + (riff_size & 1)
        if stream is None or not movi_lists:
            return None
        number, codec, declared = stream
        ids = frozenset({f"{number:02d}dc".encode(), f"{number:02d}db".encode()})
        complete_file = riff_count == 1 and riff_pos >= file_size
        if idx1 is not None and complete_file and idx1[0] + idx1[1] <= file_size:
            offsets, sizes = _frames_from_idx1(fh, idx1, ids, movi_lists[0][0])
            if offsets is not None:
                return AviFrameChunks(codec, declared, ids, offsets, sizes, cut_short=False)
        offsets_list: list[int] = []
        sizes_list: list[int] = []
        cut_short = False
        for start, end in movi_lists:
            pos = start + 4
            while pos + 8 <= min(end, file_size) and not cut_short:
                cid, size = _read_chunk_header(fh, pos)
                if cid == b"LIST":  # a 'rec ' group: its chunks follow its 12-byte header
                    pos += 12
                    continue
                if cid in ids:
                    if pos + 8 + size > file_size:
                        cut_short = True
                        break
                    offsets_list.append(pos + 8)
                    sizes_list.append(size)
                pos += 8 + size + (size & 1)
            if cut_short:
                break
    return AviFrameChunks(codec, declared, ids, np.asarray(offsets_list, dtype=np.int64),
                          np.asarray(sizes_list, dtype=np.int64), cut_short)


def _frames_from_idx1(fh, idx1: tuple[int, int], ids: frozenset[bytes], movi_start: int):
    """Frame chunk offsets and sizes from an ``idx1`` chunk, or (None, None) if it is unusable.

    Entry offsets are relative to the ``movi`` FourCC (the usual case) or absolute; the first
    frame entry decides which, by pointing at a chunk header with its id.
    """
    fh.seek(idx1[0])
    raw = fh.read(idx1[1] - idx1[1] % _IDX1_ENTRY.size)
    entries = [e for e in _IDX1_ENTRY.iter_unpack(raw) if e[0] in ids]
    if not entries:
        return None, None
    file_size = os.fstat(fh.fileno()).st_size
    for base in (movi_start, 0):
        cid, size = _read_chunk_header(fh, base + entries[0][2])
        if cid == entries[0][0] and size == entries[0][3]:
            offsets = np.array([base + e[2] + 8 for e in entries], dtype=np.int64)
            sizes = np.array([e[3] for e in entries], dtype=np.int64)
            if (offsets + sizes > file_size).any():
                return None, None  # an entry points past the end: walk the chunks instead
            return offsets, sizes
    return None, None


def _index_integer(value, what: str) -> int:
    """``value`` as an int when it is a Python or NumPy integer (not a bool), else raise."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise TypeError(f"{what} {value!r} is not an integer")
    return int(value)


class VideoReader:
    """Frame-exact access to one video of the release.

    Random access seeks with OpenCV and checks the position it reached; sequential reads reuse
    the open stream. Frames are returned as RGB (or 2-D grey for ``grey=True``) ``uint8``.
    Before a frame is decoded its chunk in the container is checked (:func:`index_avi_frames`;
    AVI files only): a frame missing from the file, cut short by its end, or (Motion JPEG) not a
    whole JPEG image is a :class:`DatasetFormatError` naming the file and frame.
    One reader is not shared across threads (a lock serialises access).
    """

    def __init__(self, path: str | os.PathLike[str], *, grey: bool = False):
        self.path = Path(path)
        self.grey = grey
        if not self.path.is_file():
            raise DatasetMissingError(f"{self.path}: file not found")
        self._lock = threading.Lock()
        self._cap: cv2.VideoCapture | None = None
        self._next = 0  # index of the frame the next read() returns
        self._chunks: AviFrameChunks | None = None
        self._chunks_indexed = False
        cap = self._open()
        self.n_frames = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        self.fps = float(cap.get(cv2.CAP_PROP_FPS))
        self.width = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        self.height = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))

    def _open(self) -> cv2.VideoCapture:
        if self._cap is not None:
            self._cap.release()
        cap = cv2.VideoCapture(str(self.path), cv2.CAP_FFMPEG)
        if not cap.isOpened():
            raise DatasetFormatError(self.path, "cannot be opened as a video")
        self._cap, self._next = cap, 0
        return cap

    def close(self) -> None:
        with self._lock:
            if self._cap is not None:
                self._cap.release()
                self._cap = None

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass

    def _index(self, value, what: str = "frame index") -> int:
        try:
            return _index_integer(value, what)
        except TypeError as exc:
            raise DatasetFormatError(self.path, str(exc)) from None

    def _check_index(self, index) -> int:
        index = self._index(index)
        if index < 0:
            index += self.n_frames
        if not 0 <= index < self.n_frames:
            raise DatasetFormatError(
                self.path, f"frame {index} requested but the video has {self.n_frames} frames")
        return index

    @property
    def frame_chunks(self) -> AviFrameChunks | None:
        """The container's frame chunks (:func:`index_avi_frames`), located on first use; None
        for a file that is not an AVI."""
        if not self._chunks_indexed:
            try:
                self._chunks = index_avi_frames(self.path)
            except OSError as exc:
                raise DatasetFormatError(self.path, f"cannot be read ({exc})") from exc
            self._chunks_indexed = True
        return self._chunks

    def _check_chunk(self, index: int) -> None:
        """Raise unless the file holds the whole chunk of frame ``index`` (see the class)."""
        chunks = self.frame_chunks
        if chunks is None:
            return
        held = len(chunks.offsets)
        if index >= held:
            state = "cut short" if chunks.cut_short and index == held else "missing"
            raise DatasetFormatError(
                self.path, f"frame {index} is {state}: the file ends after {held} complete "
                f"frames of the {chunks.declared_frames} its header declares")
        offset, size = int(chunks.offsets[index]), int(chunks.sizes[index])
        with open(self.path, "rb") as fh:
            fh.seek(offset - 8)
            head = fh.read(10)
            if head[:4] not in chunks.chunk_ids or _RIFF_CHUNK.unpack(head[:8])[1] != size:
                raise DatasetFormatError(
                    self.path, f"frame {index}: the container's index does not point at a "
                    f"frame chunk (offset {offset - 8})")
            if chunks.codec not in _MJPEG_CODECS:
                return
            fh.seek(offset + max(size - 16, 0))
            tail = fh.read(min(size, 16)).rstrip(b"\x00\xff")
        if head[8:10] != _JPEG_START or not tail.endswith(_JPEG_END):
            raise DatasetFormatError(
                self.path, f"frame {index} is not a whole JPEG image (its chunk lacks the "
                f"start- or end-of-image marker)")

    def _seek(self, index: int) -> None:
        cap = self._cap if self._cap is not None else self._open()
        if index == self._next:
            return
        if index > self._next and index - self._next <= 32:
            while self._next < index:
                if not cap.grab():
                    self._fail(self._next)
                self._next += 1
            return
        cap.set(cv2.CAP_PROP_POS_FRAMES, index)
        if int(round(cap.get(cv2.CAP_PROP_POS_FRAMES))) != index:
            # The backend could not land on the frame: replay from the start (slow but exact).
            cap = self._open()
            while self._next < index:
                if not cap.grab():
                    self._fail(self._next)
                self._next += 1
        self._next = index

    def _fail(self, index: int) -> None:
        raise DatasetFormatError(
            self.path, f"could not decode frame {index}: the video holds fewer frames than its "
            f"header's {self.n_frames}")

    def read(self, index: int, size: tuple[int, int] | None = None) -> np.ndarray:
        """Frame ``index`` (0-based; negative counts from the end), optionally resized to
        ``size`` = (height, width)."""
        size = _check_size(size)
        with self._lock:
            index = self._check_index(index)
            self._check_chunk(index)
            self._seek(index)
            assert self._cap is not None
            ok, bgr = self._cap.read()
            if not ok or bgr is None:
                self._open()  # leave the reader usable
                self._fail(index)
            self._next = index + 1
        return self._convert(bgr, size)

    def _convert(self, bgr: np.ndarray, size: tuple[int, int] | None) -> np.ndarray:
        if self.grey:
            frame = bgr[..., 0] if bgr.ndim == 3 else bgr
        else:
            frame = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        return resize(frame, size)

    def iter_frames(self, start: int = 0, stop: int | None = None, step: int = 1,
                    size: tuple[int, int] | None = None) -> Iterator[tuple[int, np.ndarray]]:
        """Yield ``(index, frame)`` for ``range(start, stop, step)``, reading sequentially.

        ``0 <= start <= stop <= n_frames`` (``stop`` None: ``n_frames``) and ``step >= 1``;
        the arguments are checked when this is called, before any frame is read.
        """
        start = self._index(start, "start")
        stop = self.n_frames if stop is None else self._index(stop, "stop")
        step = self._index(step, "step")
        if step < 1:
            raise DatasetFormatError(self.path, f"step {step} is not a positive integer")
        if start < 0 or stop < start:
            raise DatasetFormatError(
                self.path, f"frame range {start}..{stop} is negative or reversed")
        if stop > self.n_frames:
            raise DatasetFormatError(
                self.path, f"frames up to {stop - 1} requested but the video has "
                f"{self.n_frames} frames")
        size = _check_size(size)
        return self._frames(range(start, stop, step), size)

    def _frames(self, indices: range, size: tuple[int, int] | None):
        for index in indices:
            yield index, self.read(index, size)


def _check_size(size) -> tuple[int, int] | None:
    """``size`` as ``(height, width)`` ints, or None for None.

    Raises:
        ValueError: unless ``size`` is None or two positive integers (Python or NumPy ints;
            bools and floats are refused).
    """
    if size is None:
        return None
    problem = "must be (height, width), two positive integers"
    if isinstance(size, str | bytes) or not hasattr(size, "__len__") or len(size) != 2:
        raise ValueError(f"size {size!r} {problem}")
    height, width = size
    for value in (height, width):
        if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer) \
                or value < 1:
            raise ValueError(f"size {size!r} {problem}")
    return int(height), int(width)


def resize(frame: np.ndarray, size: tuple[int, int] | None) -> np.ndarray:
    """Resize an (H, W) or (H, W, C) image (any C) to ``size`` = (height, width): area averaging
    when shrinking, bilinear otherwise.

    Raises:
        ValueError: for a ``size`` that is not two positive integers (:func:`check_size`).
    """
    size = _check_size(size)
    if size is None:
        return frame
    height, width = size
    if frame.shape[:2] == (height, width):
        return frame
    shrink = height * width < frame.shape[0] * frame.shape[1]
    interpolation = cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
    if frame.ndim == 3 and frame.shape[2] > 4:  # OpenCV's area resize takes at most 4 channels
        parts = [cv2.resize(np.ascontiguousarray(frame[..., k:k + 4]), (width, height),
                            interpolation=interpolation) for k in range(0, frame.shape[2], 4)]
        return np.concatenate([q[..., None] if q.ndim == 2 else q for q in parts], axis=2)
    return cv2.resize(frame, (width, height), interpolation=interpolation)
