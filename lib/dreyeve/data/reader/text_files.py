"""The release's text files: the design table, sub-sequences, missing ground truth, speed and
course, gaze samples (conventions: :mod:`dreyeve.data.reader`).
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..layout import (
    DRIVERS,
    GAZE_EVENTS,
    LANDSCAPES,
    RUNS,
    SPLITS,
    SUBSEQUENCE_TYPES,
    TIMES_OF_DAY,
    WEATHERS,
)
from .errors import DatasetFormatError, DatasetMissingError

#: Highest speed (km/h) ``speed_course_coord.txt`` may hold: above what the recording car can
#: reach on the public roads of the release, so a larger value is a GPS or export fault.
MAX_PLAUSIBLE_SPEED_KMH = 250.0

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
