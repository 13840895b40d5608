"""The splits' samples (train, val, test): which clips each split serves (conventions:
:mod:`dreyeve.preprocess.clips`).
"""

from __future__ import annotations

import os
from collections.abc import Iterable

import numpy as np

from ... import data
from ...data import (
    GARMIN_FRAMES_PER_RUN,
)
from ...data.protocol import Protocol
from .spec import CLIP_SPLITS, VALIDATION_FRAMES_PER_RUN, ClipSpec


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
