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
  written with 0-based numbers instead.
* ``speed_course_coord.txt`` frame numbers must be consecutive integers starting at 0 or 1; the
  returned ``frame`` column is the 0-based garmin index (row order), and the base found in the file
  is kept in ``DataFrame.attrs["file_frame_base"]``.
* Gaze ``x``/``y`` are in pixels of ``video_etg.avi`` as stored (960x720 in the real release);
  NaN coordinates (blinks, losses) stay NaN.
* Colour frames are RGB ``uint8`` arrays of shape (height, width, 3); fixation-map frames are 2-D
  ``uint8`` arrays (height, width); ``size`` arguments are (height, width).

Malformed input raises :class:`DatasetFormatError` (a ``ValueError``) naming the file and, for text
files, the 1-based line number; missing files or folders raise :class:`DatasetMissingError` (a
``FileNotFoundError``) naming the path. Nothing is skipped silently.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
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
    SALIENCY_VIDEO,
    SPEED_FILE,
    SPLITS,
    SUBSEQUENCE_TYPES,
    SUBSEQUENCES_FILE,
    TIMES_OF_DAY,
    TRUTH_DIR,
    WEATHERS,
)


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


def _read_lines(path: Path) -> list[str]:
    if not path.is_file():
        raise DatasetMissingError(f"{path}: file not found")
    with open(path, encoding="utf-8", errors="strict", newline=None) as fh:
        try:
            return fh.read().splitlines()
        except UnicodeDecodeError as exc:
            raise DatasetFormatError(path, f"not UTF-8 text ({exc})") from exc


def _split_fields(line: str, sep: str | None) -> list[str]:
    """Split on a tab (keeping empty fields) or on runs of whitespace."""
    if sep == "\t":
        return [f.strip() for f in line.rstrip("\r\n").split("\t")]
    return line.split()


def _to_int(path: Path, lineno: int, name: str, text: str) -> int:
    try:
        value = float(text)
    except ValueError:
        raise DatasetFormatError(path, f"{name} {text!r} is not a number", lineno) from None
    if not math.isfinite(value) or value != int(value):
        raise DatasetFormatError(path, f"{name} {text!r} is not an integer", lineno)
    return int(value)


def _to_float(path: Path, lineno: int, name: str, text: str, *, allow_empty: bool = False) -> float:
    if text == "" and allow_empty:
        return math.nan
    try:
        return float(text)
    except ValueError:
        raise DatasetFormatError(path, f"{name} {text!r} is not a number", lineno) from None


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
    """Parse ``dr(eye)ve_design.txt``: 6 tab-separated columns, extra columns ignored.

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
        if not line.strip():
            continue
        fields = _split_fields(line, "\t" if "\t" in line else None)
        fields = [f for f in fields if f != ""]
        if len(fields) < 6:
            raise DatasetFormatError(
                path, f"expected 6 tab-separated columns (run time weather landscape driver "
                f"set), found {len(fields)}", lineno)
        run = _to_int(path, lineno, "run", fields[0])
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
    return designs


def read_subsequences(path: str | os.PathLike[str], *, base: int = 1) -> pd.DataFrame:
    """Parse ``subsequences.txt`` (``run start end type``, tabs, no header).

    Args:
        base: the frame numbering of the file: 1 (the original metric code's reading, default)
            or 0.

    Returns:
        DataFrame with columns ``run, start, end, type``; ``start``/``end`` are 0-based
        inclusive garmin frame indices.
    """
    if base not in (0, 1):
        raise ValueError(f"subsequence base must be 0 or 1, got {base}")
    path = Path(path)
    rows = []
    for lineno, line in enumerate(_read_lines(path), start=1):
        if not line.strip():
            continue
        fields = line.split()
        if len(fields) != 4:
            raise DatasetFormatError(
                path, f"expected 4 columns (run start end type), found {len(fields)}", lineno)
        run = _to_int(path, lineno, "run", fields[0])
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
        if not line.strip():
            continue
        fields = line.split()
        if len(fields) != 2:
            raise DatasetFormatError(path, f"expected 2 columns (run frame), found {len(fields)}",
                                     lineno)
        rows.append((_to_int(path, lineno, "run", fields[0]),
                     _to_int(path, lineno, "frame", fields[1])))
    return pd.DataFrame(rows, columns=["run", "frame"]).astype("int64")


def read_speed_course(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Parse ``speed_course_coord.txt``.

    Tab separated, one row per garmin frame: ``frame speed_kmh course_deg lat lon``; lat/lon may
    be empty (or the row may stop after the course), which gives NaN. An optional header line
    (first line, non-numeric first field) is skipped.

    Returns:
        DataFrame ``frame`` (0-based), ``speed_kmh``, ``course_deg``, ``lat``, ``lon``.
    """
    path = Path(path)
    lines = _read_lines(path)
    frames: list[int] = []
    values: list[tuple[float, float, float, float]] = []
    for lineno, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        fields = _split_fields(line, "\t" if "\t" in line else None)
        while len(fields) > 5 and fields[-1] == "":
            fields.pop()
        if lineno == 1 and fields and not _looks_numeric(fields[0]):
            continue  # header
        if len(fields) not in (3, 5):
            raise DatasetFormatError(
                path, f"expected 5 tab-separated columns (frame speed course lat lon), found "
                f"{len(fields)}", lineno)
        frame = _to_int(path, lineno, "frame", fields[0])
        speed = _to_float(path, lineno, "speed", fields[1])
        course = _to_float(path, lineno, "course", fields[2])
        lat = _to_float(path, lineno, "lat", fields[3], allow_empty=True) if len(fields) > 3 \
            else math.nan
        lon = _to_float(path, lineno, "lon", fields[4], allow_empty=True) if len(fields) > 4 \
            else math.nan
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


def _looks_numeric(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


_GAZE_COLUMNS = ("frame_etg", "frame_gar", "X", "Y", "event_type", "code")


def read_gaze(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Parse ``etg_samples.txt``: one header line, then 6 space-separated columns.

    Columns ``frame_etg frame_gar X Y event_type code``; the last is ignored. Events must be
    ``Fixation``, ``Saccade``, ``Blink`` or ``-``.

    Returns:
        DataFrame ``frame_etg, frame_gar`` (int64, 0-based), ``x, y`` (float64, ETG pixels, NaN
        kept), ``event`` (str).
    """
    path = Path(path)
    lines = _read_lines(path)
    if not lines:
        raise DatasetFormatError(path, "empty file (expected a header line)")
    header = lines[0].split()
    if len(header) != len(_GAZE_COLUMNS) or _looks_numeric(header[0]):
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
        fields = line.split()
        if not fields:
            continue
        if len(fields) != 6:
            raise DatasetFormatError(
                path, f"expected 6 space-separated columns ({' '.join(_GAZE_COLUMNS)}), found "
                f"{len(fields)}", lineno)
        frame_etg[k] = _to_int(path, lineno, "frame_etg", fields[0])
        frame_gar[k] = _to_int(path, lineno, "frame_gar", fields[1])
        xy[k, 0] = _to_float(path, lineno, "X", fields[2])
        xy[k, 1] = _to_float(path, lineno, "Y", fields[3])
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


class VideoReader:
    """Frame-exact access to one video of the release.

    Random access seeks with OpenCV and checks the position it reached; sequential reads reuse
    the open stream. Frames are returned as RGB (or 2-D grey for ``grey=True``) ``uint8``.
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

    def _check_index(self, index: int) -> int:
        index = int(index)
        if index < 0:
            index += self.n_frames
        if not 0 <= index < self.n_frames:
            raise DatasetFormatError(
                self.path, f"frame {index} requested but the video has {self.n_frames} frames")
        return index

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
        """Frame ``index`` (0-based), optionally resized to ``size`` = (height, width)."""
        with self._lock:
            index = self._check_index(index)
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
        """Yield ``(index, frame)`` for ``range(start, stop, step)``, reading sequentially."""
        stop = self.n_frames if stop is None else stop
        if stop > self.n_frames:
            raise DatasetFormatError(
                self.path, f"frames up to {stop - 1} requested but the video has "
                f"{self.n_frames} frames")
        for index in range(start, stop, step):
            yield index, self.read(index, size)


def resize(frame: np.ndarray, size: tuple[int, int] | None) -> np.ndarray:
    """Resize to ``size`` = (height, width): area averaging when shrinking, bilinear otherwise."""
    if size is None:
        return frame
    height, width = int(size[0]), int(size[1])
    if frame.shape[:2] == (height, width):
        return frame
    shrink = height * width < frame.shape[0] * frame.shape[1]
    return cv2.resize(frame, (width, height),
                      interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)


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
        """Per garmin frame ``frame, speed_kmh, course_deg, lat, lon`` (NaN where absent)."""
        return self.dataset._cached(self.file(SPEED_FILE), read_speed_course)

    def gaze(self) -> pd.DataFrame:
        """Gaze samples ``frame_etg, frame_gar, x, y, event`` (x, y in ETG video pixels)."""
        return self.dataset._cached(self.file(GAZE_FILE), read_gaze)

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
        return int(self.etg_indices()[i])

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
        self._cache: dict[tuple[str, float, int], object] = {}
        self._runs: dict[int, Run] = {}

    def __repr__(self) -> str:
        return f"Dataset({self.root}, runs={len(self.runs)})"

    def _cached(self, path: Path, parse: Callable[[Path], object]):
        """Parse a text file once per (path, mtime, size); a changed file is parsed again."""
        stat = path.stat()
        key = (str(path), stat.st_mtime, stat.st_size)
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
        """Run ``number`` (1..74)."""
        number = int(number)
        if number not in self._runs:
            self._runs[number] = Run(self, number)
        return self._runs[number]

    def subsequences(self) -> pd.DataFrame:
        """All annotated sub-sequences: ``run, start, end, type``, 0-based inclusive frames.

        Rows for runs whose folder is absent are kept (the file covers the whole release).
        """
        return self._cached(self.root / SUBSEQUENCES_FILE,
                            lambda p: read_subsequences(p, base=self.subsequence_base))

    def missing_gt(self) -> pd.DataFrame:
        """Frames listed in ``missing_gt.txt`` (``run, frame``); empty when the file is absent."""
        path = self.root / MISSING_GT_FILE
        return self._cached(path, read_missing_gt) if path.exists() else read_missing_gt(path)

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
