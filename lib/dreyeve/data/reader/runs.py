"""A run folder and the whole release: :class:`Run`, :class:`Dataset`, :func:`open_dataset`
(conventions: :mod:`dreyeve.data.reader`).
"""

from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Callable, Iterator
from functools import cached_property
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from ..layout import (
    DESIGN_FILE,
    ETG_VIDEO,
    GARMIN_FPS,
    GARMIN_VIDEO,
    GAZE_FILE,
    MEAN_FRAME_FILE,
    MEAN_GT_FILE,
    MISSING_GT_FILE,
    ROOT_ENV_VAR,
    SALIENCY_VIDEO,
    SPEED_FILE,
    SUBSEQUENCES_FILE,
    TRUTH_DIR,
)
from .errors import DatasetFormatError, DatasetMissingError
from .text_files import (
    RunDesign,
    _data_line_numbers,
    _read_lines,
    _speed_row_lines,
    etg_index_per_garmin,
    read_design,
    read_gaze,
    read_missing_gt,
    read_speed_course,
    read_subsequences,
)
from .videos import VideoReader, _index_integer, resize


def _refuse_first(path: Path, bad: np.ndarray, values: np.ndarray, *, header_lines: int,
                  message: str) -> None:
    """Raise :class:`DatasetFormatError` naming the file line of the first row where ``bad``
    holds (rows are ``path``'s data lines after ``header_lines``); ``message`` says why, its
    ``{value}`` filled with that row's entry of ``values``."""
    rows = np.flatnonzero(bad)
    if rows.size:
        row = int(rows[0])
        line = _data_line_numbers(_read_lines(path), header_lines)[row]
        raise DatasetFormatError(path, message.format(value=values[row]), line)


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
            _refuse_first(path, values >= n_frames, values, header_lines=1,
                          message=f"{column} {{value}} is past the end of {name} ({n_frames} "
                                  f"frames)")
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
            _refuse_first(path, (runs == number) & (values >= n_frames), values, header_lines=0,
                          message=f"{column} frame {{value}} of run {int(number)} is past the "
                                  f"end of its {GARMIN_VIDEO} ({n_frames} frames; 0-based)")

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
    from ...paths import resolve_repo_path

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
