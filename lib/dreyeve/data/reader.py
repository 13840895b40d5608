"""Reader of the public DR(eye)VE release, in its layout, unchanged.

The layout (see ``shared/reference/dreyeve-dataset-and-protocol.md``, section 1)::

    ROOT/
      dr(eye)ve_design.txt      run  time_of_day  weather  landscape  driver  set  (tabs)
      subsequences.txt          run  start  end  type                             (tabs)
      missing_gt.txt            frames with no fixation map
      01/ ... 74/
        video_garmin.avi        roof-mounted camera, 25 fps
        video_etg.avi           eye-tracking-glasses scene camera, 30 fps
        video_saliency.avi      fixation maps, one per garmin frame
        etg_samples.txt         gaze samples at 60 Hz (one header line, spaces)
        speed_course_coord.txt  frame  speed  course  lat  lon                   (tabs)
        mean_frame.png, mean_gt.png

Conventions chosen here (and tested in ``tests/test_data_reader.py``):

* Every frame index this module returns or accepts is **0-based** (the first frame of a video
  is 0), the way ``etg_samples.txt`` already writes ``frame_gar``.
* ``subsequences.txt`` is read as **1-based, inclusive** frame numbers, the convention of the
  original metric code (which subtracts 1). :meth:`Dataset.subsequences` returns 0-based
  inclusive ``start``/``end``; pass ``subsequence_base=0`` to :func:`open_dataset` to read a file
  written with 0-based numbers instead. Ranges of one run may **overlap** (the reference gives no
  rule against it, and an error range ``e`` naturally lies inside an annotated stretch); every
  count and mask takes a frame once (:mod:`dreyeve.data.subsequences`). A range must end inside
  its run's roof video when the run folder is present.
* ``dr(eye)ve_design.txt`` must list each of the release's 74 runs exactly once.
* ``speed_course_coord.txt`` frame numbers must be consecutive integers starting at 0 or 1; the
  returned ``frame`` column is the 0-based garmin index (row order), and the base found in the file
  is kept in ``DataFrame.attrs["file_frame_base"]``. :meth:`Run.speed_course` requires one row per
  roof-video frame. Speed and course are required on every row: speed in
  [0, :data:`MAX_PLAUSIBLE_SPEED_KMH`] km/h, course in [0, 360) degrees; lat/lon are both empty
  (or ``NaN``) or both given, in [-90, 90] / [-180, 180]. An optional header line is
  recognised only as a first line made of names (every field starts with a letter or ``#`` and
  holds no ``.``).
* ``etg_samples.txt`` starts with exactly the header ``frame_etg frame_gar X Y event_type code``.
  Gaze ``x``/``y`` are in pixels of ``video_etg.avi`` as stored (960x720 in the real release),
  not bounded (the tracker may report points off the scene camera's frame); NaN coordinates
  (blinks, losses) stay NaN, infinite ones are errors. :meth:`Run.gaze` requires every
  ``frame_gar`` / ``frame_etg`` to be a frame of the roof / glasses video.
* Numbers in the text files are plain ASCII decimals (``12``, ``-3.5``, ``1e-3``); anything else
  Python's ``float`` would take (``1_000``, ``inf``, non-ASCII digits) is an error. Frame and run
  numbers are integers: ``7`` or, with the same value, ``7.0``; ``2.7``, ``1e3`` or ``NaN`` are
  errors. Fields are separated by tabs or spaces only (other control or non-ASCII blanks are
  errors). Lines end at ``\\n``, ``\\r\\n`` or ``\\r`` only; a leading UTF-8 byte-order mark is
  ignored; blank lines are skipped.
* Frame indices passed to this module's methods are Python or NumPy integers: a ``bool`` or any
  float, even ``3.0``, is a :class:`DatasetFormatError` naming the video (a run number of
  :meth:`Dataset.run`, a ``TypeError``); :meth:`VideoReader.read` takes negative indices from the
  end; ranges need ``0 <= start <= stop <= n_frames`` and ``step >= 1``.
* Colour frames are RGB ``uint8`` arrays of shape (height, width, 3); fixation-map frames are 2-D
  ``uint8`` arrays (height, width); ``size`` arguments are (height, width), two positive integers.
* Videos: in an AVI (RIFF) file the frames' chunks are located from the container (its ``idx1``
  index when the file has one, else by walking the ``movi`` lists, OpenDML ``AVIX`` parts
  included); a frame whose chunk is missing or cut short by the end of the file is an error, not
  data. For Motion-JPEG streams each frame's chunk must also hold a whole JPEG image (start- and
  end-of-image markers). Other codecs get the chunk check only, and other containers no check
  beyond OpenCV's own decoding failures; damage inside a chunk that a decoder conceals is not
  detected. A zero-length ("dropped") frame chunk is an error in a Motion-JPEG stream; in other
  streams it is counted as a frame, which may not match the decoder's numbering.

Malformed input raises :class:`DatasetFormatError` (a ``ValueError``) naming the file and, for text
files, the 1-based line number; missing files or folders raise :class:`DatasetMissingError` (a
``FileNotFoundError``) naming the path. Nothing is skipped silently.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import struct
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from .layout import (
    DESIGN_FILE,
    DRIVERS,
    ETG_VIDEO,
    GARMIN_FPS,
    GARMIN_VIDEO,
    GAZE_EVENTS,
    GAZE_FILE,
    LANDSCAPES,
    MEAN_FRAME_FILE,
    MEAN_GT_FILE,
    MISSING_GT_FILE,
    ROOT_ENV_VAR,
    RUNS,
    SALIENCY_VIDEO,
    SPEED_FILE,
    SPLITS,
    SUBSEQUENCE_TYPES,
    SUBSEQUENCES_FILE,
    TIMES_OF_DAY,
    TRUTH_DIR,
    WEATHERS,
)

#: Highest speed (km/h) ``speed_course_coord.txt`` may hold: above what the recording car can
#: reach on the public roads of the release, so a larger value is a GPS or export fault.
MAX_PLAUSIBLE_SPEED_KMH = 250.0


class DatasetError(Exception):
    """Base class of the reader's errors."""


class DatasetMissingError(DatasetError, FileNotFoundError):
    """A file or folder the layout requires is absent."""


class DatasetFormatError(DatasetError, ValueError):
    """A file does not follow the release's format.

    Attributes:
        path: the offending file.
        line: 1-based line number in a text file, or None.
    """

    def __init__(self, path: str | os.PathLike[str], message: str, line: int | None = None):
        self.path = Path(path)
        self.line = line
        where = f"{self.path}, line {line}" if line is not None else str(self.path)
        super().__init__(f"{where}: {message}")


# --------------------------------------------------------------------------------------------
# text files

_ASCII_SPACE = " \t"
_FIELD_SPACE = re.compile(r"[ \t]+")
_INTEGER_TEXT = re.compile(r"[+-]?[0-9]+(?:\.0+)?")
_DECIMAL_TEXT = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_NAN_TEXT = re.compile(r"[+-]?nan", re.IGNORECASE)
_HEADER_NAME = re.compile(r"[#A-Za-z][^.]*")


def _read_lines(path: Path) -> list[str]:
    """The lines of a UTF-8 text file (a leading byte-order mark dropped), split at ``\\n``,
    ``\\r\\n`` or ``\\r`` only."""
    if not path.is_file():
        raise DatasetMissingError(f"{path}: file not found")
    with open(path, encoding="utf-8-sig", errors="strict", newline=None) as fh:
        try:
            text = fh.read()
        except UnicodeDecodeError as exc:
            raise DatasetFormatError(path, f"not UTF-8 text ({exc})") from exc
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    return lines


def _is_blank(line: str) -> bool:
    return not line.strip(_ASCII_SPACE)


def _split_fields(line: str, sep: str | None) -> list[str]:
    """Split on a tab (keeping empty fields) or on runs of ASCII blanks."""
    if sep == "\t":
        return [f.strip(_ASCII_SPACE) for f in line.split("\t")]
    stripped = line.strip(_ASCII_SPACE)
    return _FIELD_SPACE.split(stripped) if stripped else []


def _to_int(path: Path, lineno: int, name: str, text: str) -> int:
    if _INTEGER_TEXT.fullmatch(text):
        return int(text.split(".")[0])
    if _DECIMAL_TEXT.fullmatch(text) or _NAN_TEXT.fullmatch(text):
        raise DatasetFormatError(path, f"{name} {text!r} is not an integer", lineno)
    raise DatasetFormatError(path, f"{name} {text!r} is not a number", lineno)


def _to_float(path: Path, lineno: int, name: str, text: str, *, allow_empty: bool = False,
              allow_nan: bool = False) -> float:
    """A finite decimal; NaN only for ``allow_nan`` (``NaN``) or ``allow_empty`` (``''``)."""
    if text == "":
        if allow_empty:
            return math.nan
        raise DatasetFormatError(path, f"{name} is empty", lineno)
    if _NAN_TEXT.fullmatch(text):
        if allow_nan:
            return math.nan
        raise DatasetFormatError(path, f"{name} is {text!r}; a number is required", lineno)
    if not _DECIMAL_TEXT.fullmatch(text):
        raise DatasetFormatError(path, f"{name} {text!r} is not a number", lineno)
    value = float(text)
    if not math.isfinite(value):
        raise DatasetFormatError(path, f"{name} {text!r} is not finite", lineno)
    return value


def _looks_numeric(text: str) -> bool:
    return bool(_DECIMAL_TEXT.fullmatch(text) or _NAN_TEXT.fullmatch(text))


def _check_run(path: Path, lineno: int, run: int) -> int:
    if run not in RUNS:
        raise DatasetFormatError(path, f"run {run} is not a run of the release ({RUNS[0]}.."
                                 f"{RUNS[-1]})", lineno)
    return run


def _data_line_numbers(lines: list[str], first: int) -> list[int]:
    """1-based numbers of the non-blank lines from index ``first`` on (the data rows)."""
    return [i + 1 for i in range(first, len(lines)) if not _is_blank(lines[i])]


@dataclass(frozen=True)
class RunDesign:
    """One line of ``dr(eye)ve_design.txt``: the recording conditions of a run."""

    run: int
    time_of_day: str  # Morning / Evening / Night
    weather: str  # Sunny / Cloudy / Rainy
    landscape: str  # Countryside / Highway / Downtown
    driver: str  # D1 .. D8
    split: str  # train / test

    @property
    def daytime(self) -> str:
        """Thesis Tables 3.3/3.4 call the time of day 'Daytime'."""
        return self.time_of_day


def read_design(path: str | os.PathLike[str]) -> dict[int, RunDesign]:
    """Parse ``dr(eye)ve_design.txt``: 6 tab-separated columns, extra columns ignored, one line
    for each run 1..74.

    Returns:
        run number -> :class:`RunDesign`.
    """
    path = Path(path)
    allowed = {
        "time_of_day": TIMES_OF_DAY,
        "weather": WEATHERS,
        "landscape": LANDSCAPES,
        "driver": DRIVERS,
    }
    designs: dict[int, RunDesign] = {}
    for lineno, line in enumerate(_read_lines(path), start=1):
        if _is_blank(line):
            continue
        fields = _split_fields(line, "\t" if "\t" in line else None)
        fields = [f for f in fields if f != ""]
        if len(fields) < 6:
            raise DatasetFormatError(
                path, f"expected 6 tab-separated columns (run time weather landscape driver "
                f"set), found {len(fields)}", lineno)
        run = _check_run(path, lineno, _to_int(path, lineno, "run", fields[0]))
        values = dict(zip(("time_of_day", "weather", "landscape", "driver"), fields[1:5],
                          strict=True))
        for key, value in values.items():
            if value not in allowed[key]:
                raise DatasetFormatError(
                    path, f"unknown {key} {value!r} (expected one of {', '.join(allowed[key])})",
                    lineno)
        if fields[5] not in SPLITS:
            raise DatasetFormatError(
                path, f"unknown set {fields[5]!r} (expected training_set or test_set)", lineno)
        if run in designs:
            raise DatasetFormatError(path, f"run {run} listed twice", lineno)
        designs[run] = RunDesign(run=run, split=SPLITS[fields[5]], **values)
    absent = [run for run in RUNS if run not in designs]
    if absent:
        shown = ", ".join(str(r) for r in absent[:10]) + (" ..." if len(absent) > 10 else "")
        raise DatasetFormatError(path, f"{len(absent)} run(s) of the release not listed: {shown}")
    return designs


def read_subsequences(path: str | os.PathLike[str], *, base: int = 1) -> pd.DataFrame:
    """Parse ``subsequences.txt`` (``run start end type``, tabs, no header).

    Args:
        base: the frame numbering of the file: 1 (the original metric code's reading, default)
            or 0.

    Returns:
        DataFrame with columns ``run, start, end, type``; ``start``/``end`` are 0-based
        inclusive garmin frame indices. Overlapping ranges are kept as written.
    """
    if base not in (0, 1) or isinstance(base, bool):
        raise ValueError(f"subsequence base must be 0 or 1, got {base!r}")
    path = Path(path)
    rows = []
    for lineno, line in enumerate(_read_lines(path), start=1):
        if _is_blank(line):
            continue
        fields = _split_fields(line, None)
        if len(fields) != 4:
            raise DatasetFormatError(
                path, f"expected 4 columns (run start end type), found {len(fields)}", lineno)
        run = _check_run(path, lineno, _to_int(path, lineno, "run", fields[0]))
        start = _to_int(path, lineno, "start", fields[1]) - base
        end = _to_int(path, lineno, "end", fields[2]) - base
        kind = fields[3]
        if kind not in SUBSEQUENCE_TYPES:
            raise DatasetFormatError(
                path, f"unknown sub-sequence type {kind!r} (expected k, i, u or e)", lineno)
        if start < 0 or end < start:
            raise DatasetFormatError(
                path, f"bad frame range {fields[1]}..{fields[2]} for base {base}", lineno)
        rows.append((run, start, end, kind))
    return pd.DataFrame(rows, columns=["run", "start", "end", "type"]).astype(
        {"run": "int64", "start": "int64", "end": "int64", "type": "object"})


def read_missing_gt(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Parse ``missing_gt.txt``: ``run frame`` per line (whitespace), frame 0-based.

    Returns an empty frame when the file is absent.
    """
    path = Path(path)
    if not path.exists():
        return pd.DataFrame({"run": pd.Series(dtype="int64"), "frame": pd.Series(dtype="int64")})
    rows = []
    for lineno, line in enumerate(_read_lines(path), start=1):
        if _is_blank(line):
            continue
        fields = _split_fields(line, None)
        if len(fields) != 2:
            raise DatasetFormatError(path, f"expected 2 columns (run frame), found {len(fields)}",
                                     lineno)
        run = _check_run(path, lineno, _to_int(path, lineno, "run", fields[0]))
        frame = _to_int(path, lineno, "frame", fields[1])
        if frame < 0:
            raise DatasetFormatError(path, f"negative frame {frame}", lineno)
        rows.append((run, frame))
    return pd.DataFrame(rows, columns=["run", "frame"]).astype("int64")


def _is_speed_header(lineno: int, fields: list[str]) -> bool:
    names = [f for f in fields if f != ""]
    return lineno == 1 and bool(names) and all(
        _HEADER_NAME.fullmatch(f) and not _looks_numeric(f) for f in names)


def read_speed_course(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Parse ``speed_course_coord.txt``.

    Tab separated, one row per garmin frame: ``frame speed_kmh course_deg lat lon``; lat/lon may
    be empty or ``NaN`` together (or the row may stop after the course), which gives NaN. Speed
    must lie in [0, :data:`MAX_PLAUSIBLE_SPEED_KMH`], course in [0, 360), lat in [-90, 90], lon in
    [-180, 180]. An optional header line (a first line of names) is skipped.

    Returns:
        DataFrame ``frame`` (0-based), ``speed_kmh``, ``course_deg``, ``lat``, ``lon``.
    """
    path = Path(path)
    lines = _read_lines(path)
    frames: list[int] = []
    values: list[tuple[float, float, float, float]] = []
    for lineno, line in enumerate(lines, start=1):
        if _is_blank(line):
            continue
        fields = _split_fields(line, "\t" if "\t" in line else None)
        while len(fields) > 5 and fields[-1] == "":
            fields.pop()
        if _is_speed_header(lineno, fields):
            continue
        if len(fields) not in (3, 5):
            raise DatasetFormatError(
                path, f"expected 5 tab-separated columns (frame speed course lat lon), found "
                f"{len(fields)}", lineno)
        frame = _to_int(path, lineno, "frame", fields[0])
        speed = _to_float(path, lineno, "speed", fields[1])
        course = _to_float(path, lineno, "course", fields[2])
        lat = _to_float(path, lineno, "lat", fields[3], allow_empty=True, allow_nan=True) \
            if len(fields) > 3 else math.nan
        lon = _to_float(path, lineno, "lon", fields[4], allow_empty=True, allow_nan=True) \
            if len(fields) > 4 else math.nan
        if not 0.0 <= speed <= MAX_PLAUSIBLE_SPEED_KMH:
            raise DatasetFormatError(
                path, f"speed {fields[1]} km/h outside [0, {MAX_PLAUSIBLE_SPEED_KMH:g}]", lineno)
        if not 0.0 <= course < 360.0:
            raise DatasetFormatError(path, f"course {fields[2]} degrees outside [0, 360)", lineno)
        if abs(lat) > 90.0 or abs(lon) > 180.0:  # False for NaN
            raise DatasetFormatError(
                path, f"lat/lon {fields[3]}, {fields[4]} outside [-90, 90] x [-180, 180]", lineno)
        if math.isnan(lat) != math.isnan(lon):
            raise DatasetFormatError(
                path, "lat and lon must both be given or both be empty (a GPS fix has both)",
                lineno)
        if frames and frame != frames[-1] + 1:
            raise DatasetFormatError(
                path, f"frame {frame} follows frame {frames[-1]} (frames must be consecutive)",
                lineno)
        if not frames and frame not in (0, 1):
            raise DatasetFormatError(path, f"first frame is {frame}, expected 0 or 1", lineno)
        frames.append(frame)
        values.append((speed, course, lat, lon))
    if not frames:
        raise DatasetFormatError(path, "no data rows")
    arr = np.asarray(values, dtype=np.float64)
    table = pd.DataFrame({
        "frame": np.arange(len(frames), dtype=np.int64),
        "speed_kmh": arr[:, 0],
        "course_deg": arr[:, 1],
        "lat": arr[:, 2],
        "lon": arr[:, 3],
    })
    table.attrs["file_frame_base"] = frames[0]
    return table


def _speed_row_lines(lines: list[str]) -> list[int]:
    """1-based line numbers of the data rows of ``speed_course_coord.txt`` (header skipped)."""
    first = 0
    for i, line in enumerate(lines):
        if _is_blank(line):
            continue
        fields = _split_fields(line, "\t" if "\t" in line else None)
        first = i + 1 if _is_speed_header(i + 1, fields) else i
        break
    return _data_line_numbers(lines, first)


_GAZE_COLUMNS = ("frame_etg", "frame_gar", "X", "Y", "event_type", "code")


def read_gaze(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Parse ``etg_samples.txt``: the header line ``frame_etg frame_gar X Y event_type code``,
    then 6 space-separated columns per sample.

    The last column is ignored. Events must be ``Fixation``, ``Saccade``, ``Blink`` or ``-``;
    frame indices non-negative integers; ``X``/``Y`` finite numbers or ``NaN``.

    Returns:
        DataFrame ``frame_etg, frame_gar`` (int64, 0-based), ``x, y`` (float64, ETG pixels, NaN
        kept), ``event`` (str).
    """
    path = Path(path)
    lines = _read_lines(path)
    if not lines:
        raise DatasetFormatError(path, "empty file (expected a header line)")
    if tuple(_split_fields(lines[0], None)) != _GAZE_COLUMNS:
        raise DatasetFormatError(
            path, f"expected the header line {' '.join(_GAZE_COLUMNS)!r}, found {lines[0]!r}", 1)
    n = len(lines) - 1
    frame_etg = np.empty(n, dtype=np.int64)
    frame_gar = np.empty(n, dtype=np.int64)
    xy = np.empty((n, 2), dtype=np.float64)
    events: list[str] = []
    allowed = set(GAZE_EVENTS)
    k = 0
    for lineno, line in enumerate(lines[1:], start=2):
        fields = _split_fields(line, None)
        if not fields:
            continue
        if len(fields) != 6:
            raise DatasetFormatError(
                path, f"expected 6 space-separated columns ({' '.join(_GAZE_COLUMNS)}), found "
                f"{len(fields)}", lineno)
        frame_etg[k] = _to_int(path, lineno, "frame_etg", fields[0])
        frame_gar[k] = _to_int(path, lineno, "frame_gar", fields[1])
        xy[k, 0] = _to_float(path, lineno, "X", fields[2], allow_nan=True)
        xy[k, 1] = _to_float(path, lineno, "Y", fields[3], allow_nan=True)
        if fields[4] not in allowed:
            raise DatasetFormatError(
                path, f"unknown event type {fields[4]!r} (expected one of "
                f"{', '.join(GAZE_EVENTS)})", lineno)
        if frame_etg[k] < 0 or frame_gar[k] < 0:
            raise DatasetFormatError(path, "negative frame index", lineno)
        events.append(fields[4])
        k += 1
    return pd.DataFrame({
        "frame_etg": frame_etg[:k],
        "frame_gar": frame_gar[:k],
        "x": xy[:k, 0],
        "y": xy[:k, 1],
        "event": pd.Series(events, dtype="object"),
    })


def etg_index_per_garmin(gaze, n_frames: int, n_etg: int) -> np.ndarray:
    """Glasses frame of each garmin frame: the median ``frame_etg`` of its samples; frames
    without samples by the nominal 30/25 clock, interpolated between neighbours."""
    index = np.full(n_frames, -1, dtype=np.int64)
    frames = gaze["frame_gar"].to_numpy()
    etg = gaze["frame_etg"].to_numpy()
    inside = frames < n_frames
    order = np.argsort(frames[inside], kind="stable")
    f_sorted, e_sorted = frames[inside][order], etg[inside][order]
    starts = np.searchsorted(f_sorted, np.arange(n_frames))
    stops = np.searchsorted(f_sorted, np.arange(n_frames), side="right")
    for t in np.flatnonzero(stops > starts):
        index[t] = int(np.median(e_sorted[starts[t]:stops[t]]))
    missing = index < 0
    if missing.all():
        index = np.rint(np.arange(n_frames) * n_etg / max(n_frames, 1)).astype(np.int64)
    elif missing.any():
        known = np.flatnonzero(~missing)
        index[missing] = np.rint(np.interp(np.flatnonzero(missing), known, index[known]))
    return np.clip(index, 0, n_etg - 1)




# --------------------------------------------------------------------------------------------
# videos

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


# --------------------------------------------------------------------------------------------
# runs and dataset


class Run:
    """One run folder ``NN/`` of the release."""

    def __init__(self, dataset: Dataset, number: int):
        self.dataset = dataset
        self.number = number
        self.path = dataset.root / f"{number:02d}"
        if not self.path.is_dir():
            raise DatasetMissingError(f"{self.path}: run folder not found")
        self._videos: dict[str, VideoReader] = {}

    def __repr__(self) -> str:
        return f"Run({self.number:02d}, {self.path})"

    # metadata ------------------------------------------------------------------------------
    @property
    def design(self) -> RunDesign:
        """Conditions of this run from ``dr(eye)ve_design.txt``."""
        try:
            return self.dataset.design[self.number]
        except KeyError:
            raise DatasetFormatError(self.dataset.root / DESIGN_FILE,
                                     f"run {self.number} is not listed") from None

    def file(self, name: str) -> Path:
        """Path of a file of this run, checked to exist."""
        path = self.path / name
        if not path.is_file():
            raise DatasetMissingError(f"{path}: file not found")
        return path

    def speed_course(self) -> pd.DataFrame:
        """Per garmin frame ``frame, speed_kmh, course_deg, lat, lon`` (NaN where absent).

        Raises:
            DatasetFormatError: also when the file's rows are not one per roof-video frame.
        """
        path = self.file(SPEED_FILE)
        table = self.dataset._cached(path, read_speed_course)
        n_frames = self.n_frames
        if len(table) > n_frames:
            line = _speed_row_lines(_read_lines(path))[n_frames]
            raise DatasetFormatError(
                path, f"{len(table)} rows but {GARMIN_VIDEO} has {n_frames} frames: this row "
                f"has no roof frame", line)
        if len(table) < n_frames:
            raise DatasetFormatError(
                path, f"{len(table)} rows but {GARMIN_VIDEO} has {n_frames} frames (one row per "
                f"frame expected)")
        return table

    def gaze(self) -> pd.DataFrame:
        """Gaze samples ``frame_etg, frame_gar, x, y, event`` (x, y in ETG video pixels).

        Raises:
            DatasetFormatError: also when a sample names a frame past the end of the roof
                (``frame_gar``) or glasses (``frame_etg``) video.
        """
        path = self.file(GAZE_FILE)
        table = self.dataset._cached(path, read_gaze)
        for column, name, n_frames in (("frame_gar", GARMIN_VIDEO, self.n_frames),
                                       ("frame_etg", ETG_VIDEO, self.n_etg_frames)):
            values = table[column].to_numpy()
            beyond = np.flatnonzero(values >= n_frames)
            if beyond.size:
                row = int(beyond[0])
                line = _data_line_numbers(_read_lines(path), 1)[row]
                raise DatasetFormatError(
                    path, f"{column} {values[row]} is past the end of {name} ({n_frames} "
                    f"frames)", line)
        return table

    def subsequences(self) -> pd.DataFrame:
        """This run's annotated sub-sequences (0-based inclusive ``start``/``end``)."""
        table = self.dataset.subsequences()
        return table[table["run"] == self.number].reset_index(drop=True)

    # videos --------------------------------------------------------------------------------
    def video(self, name: str) -> VideoReader:
        """The (cached) reader of one of the run's videos."""
        if name not in self._videos:
            self._videos[name] = VideoReader(self.file(name), grey=(name == SALIENCY_VIDEO))
        return self._videos[name]

    @property
    def n_frames(self) -> int:
        """Number of garmin (roof-camera) frames."""
        return self.video(GARMIN_VIDEO).n_frames

    @property
    def n_etg_frames(self) -> int:
        return self.video(ETG_VIDEO).n_frames

    def garmin_frame(self, i: int, size: tuple[int, int] | None = None) -> np.ndarray:
        """Roof-camera frame ``i``: RGB uint8 (H, W, 3)."""
        return self.video(GARMIN_VIDEO).read(i, size)

    def etg_frame(self, i: int, size: tuple[int, int] | None = None) -> np.ndarray:
        """Glasses-camera frame ``i`` (ETG index): RGB uint8 (H, W, 3)."""
        return self.video(ETG_VIDEO).read(i, size)

    def saliency_frame(self, i: int, size: tuple[int, int] | None = None) -> np.ndarray:
        """Released fixation map of garmin frame ``i``: uint8 (H, W), max 255."""
        return self.video(SALIENCY_VIDEO).read(i, size)

    def garmin_frames(self, start: int = 0, stop: int | None = None, step: int = 1,
                      size: tuple[int, int] | None = None) -> Iterator[tuple[int, np.ndarray]]:
        """Sequential ``(index, frame)`` over a range of roof-camera frames."""
        return self.video(GARMIN_VIDEO).iter_frames(start, stop, step, size)

    def etg_frames(self, start: int = 0, stop: int | None = None, step: int = 1,
                   size: tuple[int, int] | None = None) -> Iterator[tuple[int, np.ndarray]]:
        """Sequential ``(index, frame)`` over a range of glasses frames."""
        return self.video(ETG_VIDEO).iter_frames(start, stop, step, size)

    def saliency_frames(self, start: int = 0, stop: int | None = None, step: int = 1,
                        size: tuple[int, int] | None = None) -> Iterator[tuple[int, np.ndarray]]:
        """Sequential ``(index, map)`` over a range of released fixation maps."""
        return self.video(SALIENCY_VIDEO).iter_frames(start, stop, step, size)

    def etg_indices(self) -> np.ndarray:
        """(n_frames,) glasses frame of every garmin frame (:func:`etg_index_per_garmin`)."""
        return etg_index_per_garmin(self.gaze(), self.n_frames, self.n_etg_frames)

    def etg_index_for_garmin(self, i: int) -> int:
        """Glasses frame matching garmin frame ``i`` (:func:`etg_index_per_garmin`)."""
        roof = self.video(GARMIN_VIDEO)
        return int(self.etg_indices()[roof._check_index(i)])

    def close(self) -> None:
        for video in self._videos.values():
            video.close()
        self._videos.clear()

    # means ---------------------------------------------------------------------------------
    def mean_frame(self, size: tuple[int, int] | None = None) -> np.ndarray:
        """The release's ``mean_frame.png`` (RGB uint8); computed from one frame a second if absent."""
        path = self.path / MEAN_FRAME_FILE
        if path.is_file():
            return resize(_read_png(path, grey=False), size)
        acc = None
        count = 0
        for _, frame in self.garmin_frames(step=int(GARMIN_FPS), size=size):
            acc = frame.astype(np.float64) if acc is None else acc + frame
            count += 1
        if acc is None:
            raise DatasetFormatError(self.path / GARMIN_VIDEO, "video has no frames")
        return np.clip(np.rint(acc / count), 0, 255).astype(np.uint8)

    def mean_gt(self, size: tuple[int, int] | None = None) -> np.ndarray:
        """The release's ``mean_gt.png`` as a 2-D uint8 map."""
        return resize(_read_png(self.file(MEAN_GT_FILE), grey=True), size)


def _read_png(path: Path, *, grey: bool) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise DatasetFormatError(path, "cannot be read as an image")
    if image.dtype != np.uint8:
        image = cv2.normalize(image, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    if grey:
        return image if image.ndim == 2 else image[..., 0]
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
    return cv2.cvtColor(image[..., :3], cv2.COLOR_BGR2RGB)


_RUN_DIR = re.compile(r"^\d{2}$")


class Dataset:
    """A DR(eye)VE release on disk. Use :func:`open_dataset`."""

    def __init__(self, root: Path, *, subsequence_base: int = 1):
        self.root = root
        self.subsequence_base = subsequence_base
        self._cache: dict[tuple[str, int, int], object] = {}
        self._runs: dict[int, Run] = {}

    def __repr__(self) -> str:
        return f"Dataset({self.root}, runs={len(self.runs)})"

    def _cached(self, path: Path, parse: Callable[[Path], object]):
        """Parse a text file once per (path, mtime, size); a changed file is parsed again."""
        stat = path.stat()
        key = (str(path), stat.st_mtime_ns, stat.st_size)
        if key not in self._cache:
            self._cache[key] = parse(path)
        value = self._cache[key]
        return value.copy() if isinstance(value, pd.DataFrame) else value

    @property
    def design(self) -> dict[int, RunDesign]:
        """run -> :class:`RunDesign` for every run the design file lists."""
        return self._cached(self.root / DESIGN_FILE, read_design)

    @cached_property
    def runs(self) -> list[int]:
        """Sorted numbers of the run folders present."""
        return sorted(int(p.name) for p in self.root.iterdir() if p.is_dir() and
                      _RUN_DIR.match(p.name))

    def run(self, number: int) -> Run:
        """Run ``number`` (1..74), a Python or NumPy integer."""
        number = _index_integer(number, "run number")
        if number not in self._runs:
            self._runs[number] = Run(self, number)
        return self._runs[number]

    def subsequences(self) -> pd.DataFrame:
        """All annotated sub-sequences: ``run, start, end, type``, 0-based inclusive frames.

        Rows for runs whose folder is absent are kept (the file covers the whole release).

        Raises:
            DatasetFormatError: also for a range ending past the roof video of a run present.
        """
        path = self.root / SUBSEQUENCES_FILE
        table = self._cached(path, lambda p: read_subsequences(p, base=self.subsequence_base))
        self._check_frames_exist(path, table, "end")
        return table

    def missing_gt(self) -> pd.DataFrame:
        """Frames listed in ``missing_gt.txt`` (``run, frame``); empty when the file is absent.

        Raises:
            DatasetFormatError: also for a frame past the roof video of a run present.
        """
        path = self.root / MISSING_GT_FILE
        if not path.exists():
            return read_missing_gt(path)
        table = self._cached(path, read_missing_gt)
        self._check_frames_exist(path, table, "frame")
        return table

    def _check_frames_exist(self, path: Path, table: pd.DataFrame, column: str) -> None:
        """Raise naming the line of the first row of ``table`` (parsed from ``path``, one row per
        non-blank line) whose ``column`` is not a roof frame of its run, for the runs present."""
        runs = table["run"].to_numpy()
        values = table[column].to_numpy()
        for number in np.intersect1d(np.unique(runs), self.runs):
            n_frames = self.run(int(number)).n_frames
            beyond = np.flatnonzero((runs == number) & (values >= n_frames))
            if beyond.size:
                row = int(beyond[0])
                line = _data_line_numbers(_read_lines(path), 0)[row]
                raise DatasetFormatError(
                    path, f"{column} frame {values[row]} of run {int(number)} is past the end of "
                    f"its {GARMIN_VIDEO} ({n_frames} frames; 0-based)", line)

    def design_table(self) -> pd.DataFrame:
        """The design of the runs present, one row per run (thesis Tables 3.3/3.4)."""
        rows = [vars(self.run(n).design) for n in self.runs]
        return pd.DataFrame(rows, columns=["run", "time_of_day", "weather", "landscape",
                                           "driver", "split"])

    def identity(self) -> dict[str, object]:
        """A fingerprint of the dataset for provenance records.

        SHA-256 over the root-level text files and, per run, the names, sizes and modification
        times of its files (videos are not read: cheap enough to compute at every run).
        """
        digest = hashlib.sha256()
        for name in (DESIGN_FILE, SUBSEQUENCES_FILE, MISSING_GT_FILE):
            path = self.root / name
            if path.is_file():
                digest.update(name.encode())
                digest.update(path.read_bytes())
        for number in self.runs:
            for path in sorted((self.root / f"{number:02d}").iterdir()):
                if path.is_file():
                    stat = path.stat()
                    digest.update(f"{number}/{path.name}:{stat.st_size}:{stat.st_mtime_ns}"
                                  .encode())
        synthetic_marker = self.root / TRUTH_DIR
        return {
            "root": str(self.root),
            "runs": len(self.runs),
            "synthetic": synthetic_marker.is_dir(),
            "sha256": digest.hexdigest()[:16],
        }

    def close(self) -> None:
        for run in self._runs.values():
            run.close()


def resolve_root(root: str | os.PathLike[str] | None = None) -> Path:
    """The dataset root: ``root`` if given and non-empty, else ``$DREYEVE_ROOT``.

    A relative ``root`` is taken relative to the repository root.
    """
    from ..paths import resolve_repo_path

    if root is None or str(root) == "":
        env = os.environ.get(ROOT_ENV_VAR, "")
        if not env:
            raise DatasetMissingError(
                f"no dataset root given: pass dataset_root or set ${ROOT_ENV_VAR} to the folder "
                f"holding {DESIGN_FILE} and the run folders 01..74")
        root = env
    return resolve_repo_path(root)


def open_dataset(root: str | os.PathLike[str] | None = None, *,
                 subsequence_base: int = 1) -> Dataset:
    """Open a DR(eye)VE release at ``root`` (or ``$DREYEVE_ROOT``).

    Args:
        root: folder holding ``dr(eye)ve_design.txt`` and the run folders.
        subsequence_base: frame numbering of ``subsequences.txt`` (1, the original metric code's
            reading, or 0).
    """
    path = resolve_root(root)
    if not path.is_dir():
        raise DatasetMissingError(f"{path}: dataset root not found")
    if not (path / DESIGN_FILE).is_file():
        raise DatasetMissingError(f"{path / DESIGN_FILE}: file not found (is {path} a DR(eye)VE "
                                  f"root?)")
    dataset = Dataset(path, subsequence_base=subsequence_base)
    dataset.design  # noqa: B018 - parse now so a bad design file fails at open
    if not dataset.runs:
        raise DatasetMissingError(f"{path}: no run folders (01..74) found")
    return dataset
