"""A stimulus set on disk: its cache key, its manifest, and :func:`make_stimuli`, which
chooses, foveates, encodes and describes the clips (cached, resumable)."""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ... import data, paths
from ...study import cache
from ...study.atomic import atomic_write_text
from ...study.parallel import map_jobs
from .clip import make_clip
from .selection import select_clips
from .settings import (
    CENTRAL_BASELINE,
    GROUND_TRUTH,
    MANIFEST_COLUMNS,
    MANIFEST_FILE,
    PREDICTION,
    SETTINGS_FILE,
    SOURCES,
    StimulusSettings,
)
from .sources import ground_truth_predictor, predictor_id

# --------------------------------------------------------------------------------------------
# a stimulus set


@dataclass(frozen=True)
class StimulusSet:
    """A complete stimulus set on disk: ``folder`` holds the clips and ``manifest.csv``."""

    folder: Path
    manifest: pd.DataFrame

    def clip_path(self, clip_id: str) -> Path:
        return self.folder / f"{clip_id}.webm"


def stimulus_root() -> Path:
    """``data/stimuli/``: every stimulus set, one folder per key."""
    return paths.DATA_DIR / "stimuli"


def read_manifest(folder: str | os.PathLike[str]) -> pd.DataFrame:
    """The manifest of a stimulus folder, checked: the columns of :data:`MANIFEST_COLUMNS`,
    unique ids, known sources, and a file in the folder for every clip.

    Raises:
        FileNotFoundError: no manifest (the set is incomplete); ValueError naming the file and
            line of a bad row.
    """
    path = Path(folder) / MANIFEST_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no manifest (an incomplete or missing stimulus set)")
    table = pd.read_csv(path, dtype={"clip_id": str})
    missing = [c for c in MANIFEST_COLUMNS if c not in table.columns]
    if missing:
        raise ValueError(f"{path}: missing columns {missing}")
    for i, row in enumerate(table.itertuples(index=False)):
        line = i + 2  # the header is line 1
        if row.source not in SOURCES:
            raise ValueError(f"{path}: line {line}: unknown source {row.source!r}")
        if not (Path(folder) / str(row.file)).is_file() or Path(str(row.file)).name != row.file:
            raise ValueError(f"{path}: line {line}: clip file {row.file!r} is not in {folder}")
    if table["clip_id"].duplicated().any():
        dup = int(np.flatnonzero(table["clip_id"].duplicated().to_numpy())[0])
        raise ValueError(f"{path}: line {dup + 2}: clip id {table['clip_id'][dup]!r} repeated")
    table["acting"] = table["acting"].astype(str).str.lower().map({"true": True, "false": False})
    if table["acting"].isna().any():
        raise ValueError(f"{path}: column acting must hold True/False")
    return table[list(MANIFEST_COLUMNS)]


def write_manifest(folder: str | os.PathLike[str], table: pd.DataFrame) -> Path:
    """Write ``manifest.csv`` atomically (the columns of :data:`MANIFEST_COLUMNS`)."""
    missing = [c for c in MANIFEST_COLUMNS if c not in table.columns]
    if missing:
        raise ValueError(f"manifest lacks columns {missing}")
    text = table[list(MANIFEST_COLUMNS)].to_csv(index=False, float_format="%.6g",
                                                lineterminator="\n")
    return atomic_write_text(Path(folder) / MANIFEST_FILE, text)


def stimulus_key(dataset: data.Dataset, settings: StimulusSettings, prediction, central,
                 runs: Sequence[int] | None = None) -> str:
    """The cache key of a stimulus set (module docstring)."""
    return cache.make_key(code=(sys.modules[__name__],), dataset=dataset.identity(),
                          settings=asdict(settings), prediction=predictor_id(prediction),
                          central=predictor_id(central),
                          runs=None if runs is None else sorted(int(r) for r in runs))


def make_stimuli(dataset: data.Dataset, settings: StimulusSettings, *, prediction,
                 central, runs: Sequence[int] | None = None, workers: int | None = None,
                 progress: bool = True, folder: str | os.PathLike[str] | None = None
                 ) -> StimulusSet:
    """The stimulus set of ``settings``: chosen, foveated, encoded and described (cached,
    resumable; module docstring).

    Args:
        prediction: the model's :class:`~dreyeve.evaluation.protocol.Predictor` (the
            ``prediction`` clips); ``central``: the central baseline's (the mean training map).
        runs: runs to draw from; None = the test runs.
        workers: processes (None or 0: one per core; :func:`dreyeve.study.parallel.map_jobs`).
        folder: where to write; None = ``data/stimuli/<key>/``.
    """
    key = stimulus_key(dataset, settings, prediction, central, runs)
    out = Path(folder) if folder is not None else stimulus_root() / key
    if (out / MANIFEST_FILE).is_file():
        try:
            return StimulusSet(out, read_manifest(out))
        except (ValueError, FileNotFoundError):
            (out / MANIFEST_FILE).unlink(missing_ok=True)  # remade below, clip by clip
    out.mkdir(parents=True, exist_ok=True)
    selection = select_clips(dataset, settings, runs=runs)
    predictors = {GROUND_TRUTH: ground_truth_predictor(), PREDICTION: prediction,
                  CENTRAL_BASELINE: central}
    atomic_write_text(out / SETTINGS_FILE, json.dumps({
        "key": key, "settings": asdict(settings), "dataset": dataset.identity(),
        "predictors": {s: predictor_id(p) for s, p in predictors.items()}}, indent=2))
    jobs = [(str(dataset.root), dataset.subsequence_base, settings, predictors[row["source"]],
             row, str(out)) for row in selection.to_dict("records")]
    records = {r["clip_id"]: r for r in map_jobs(make_clip, jobs, workers=workers,
                                                 desc="stimulus clips", progress=progress)}
    table = selection.copy()
    table["kept_resolution"] = [records[c]["kept_resolution"] for c in table["clip_id"]]
    table["held_frames"] = [records[c]["held_frames"] for c in table["clip_id"]]
    table["file"] = [f"{c}.webm" for c in table["clip_id"]]
    table["bytes"] = [records[c]["bytes"] for c in table["clip_id"]]
    write_manifest(out, table)
    return StimulusSet(out, read_manifest(out))
