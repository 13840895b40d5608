"""Thesis Fig. 3.24 (:func:`clip_actions`, :func:`action_svm`): a linear SVM (C = 1) on the
multi-branch model's last-layer activations (:meth:`dreyeve.models.MultiBranch.features`,
unrolled), classifying the action of each clip: STILL where the car's trajectory label
(:func:`dreyeve.analysis.trajectory.trajectory_labels`: speed below 5 km/h) is ``still`` on
most of the clip's frames, LEFT / RIGHT where it is ``curving`` (smoothed course rate above
5 deg/s) on most frames and the course changes by less / more than 0 degrees over the clip
(course clockwise from North: a right turn raises it), STRAIGHT otherwise. Clips from the
test runs, class-balanced, scored by cross-validation grouped by run (no run in both the
training and the scoring folds); accuracy and the row-normalised confusion matrix.
"""

from __future__ import annotations

import hashlib
import math
import os
import sys
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import torch
from scipy import stats as sps

from ... import data
from ...analysis.trajectory import run_trajectories
from ...evaluation import protocol as protocol_module
from ...preprocess.clips import ClipDataset
from ...study import cache
from ...study.progress import progress_bar
from ...training.loop import collate_samples

# --------------------------------------------------------------------------------------------
# Fig. 3.24: driving actions from the network's activations

#: The actions of Fig. 3.24, in its order.
ACTIONS = ("STRAIGHT", "LEFT", "RIGHT", "STILL")
#: Clips at least this many of a class are kept for the SVM (fewer: the class is left out).
MIN_CLIPS_PER_ACTION = 4


def clip_action(trajectory: Sequence[str], heading_change_deg: float) -> str:
    """The action of one clip from its frames' trajectory labels (``still`` / ``straight`` /
    ``curving``) and the course change over it (degrees, clockwise positive): STILL or a turn
    where that label holds on most frames (ties: the first in still, curving, straight order),
    the turn RIGHT for a positive change, LEFT otherwise; STRAIGHT else."""
    labels = np.asarray(trajectory)
    counts = {k: int(np.sum(labels == k)) for k in ("still", "curving", "straight")}
    majority = max(counts, key=lambda k: counts[k])
    if majority == "still":
        return "STILL"
    if majority == "curving":
        return "RIGHT" if heading_change_deg > 0 else "LEFT"
    return "STRAIGHT"


def clip_actions(dataset: data.Dataset, runs: Sequence[int] | None = None, *,
                 clip_length: int = 16, frame_step: int = 5) -> pd.DataFrame:
    """The action of every clip ending at frames ``clip_length - 1, + frame_step, ...`` of
    ``runs`` (default: the test runs), by the rule of the module docstring.

    Returns: ``run, frame, action, heading_change_deg, speed_kmh`` (at the clip's last frame).
    """
    runs = list(runs if runs is not None else protocol_module.Protocol().select_runs(dataset))
    trajectories = run_trajectories(dataset, runs)
    rows = []
    for number, part in trajectories.groupby("run"):
        part = part.sort_values("frame")
        labels = part["trajectory"].to_numpy()
        course = np.rad2deg(np.unwrap(np.deg2rad(part["course_deg"].to_numpy(np.float64))))
        speed = part["speed_kmh"].to_numpy(np.float64)
        frames = part["frame"].to_numpy()
        for i in range(clip_length - 1, len(frames), frame_step):
            change = float(course[i] - course[i - clip_length + 1])
            rows.append({"run": int(number), "frame": int(frames[i]),
                         "action": clip_action(labels[i - clip_length + 1:i + 1], change),
                         "heading_change_deg": change, "speed_kmh": float(speed[i])})
    return pd.DataFrame(rows, columns=["run", "frame", "action", "heading_change_deg",
                                       "speed_kmh"])


def balanced_clips(actions: pd.DataFrame, *, max_per_action: int,
                   min_per_action: int = MIN_CLIPS_PER_ACTION) -> pd.DataFrame:
    """The same number of clips of every action that has at least ``min_per_action``: the
    smallest such count (at most ``max_per_action``), evenly spaced over each action's clips in
    (run, frame) order."""
    counts = actions["action"].value_counts()
    kept = [a for a in ACTIONS if counts.get(a, 0) >= min_per_action]
    if not kept:
        return actions.iloc[:0]
    n = int(min(max_per_action, min(counts[a] for a in kept)))
    parts = []
    for action in kept:
        rows = actions[actions["action"] == action].sort_values(["run", "frame"])
        picked = np.unique(np.linspace(0, len(rows) - 1, n).round().astype(int))
        parts.append(rows.iloc[picked])
    return pd.concat(parts, ignore_index=True)


def weights_digest(model: torch.nn.Module) -> str:
    """Short hash of a network's state (every parameter and buffer, by name, shape, dtype and
    value)."""
    digest = hashlib.sha256()
    for name, tensor in model.state_dict().items():
        a = tensor.detach().to("cpu").contiguous().numpy()
        digest.update(f"{name}{a.shape}{a.dtype}".encode())
        digest.update(a.tobytes())
    return digest.hexdigest()[:20]


def clip_features(model: torch.nn.Module, dataset: data.Dataset, spec,
                  samples: Sequence[tuple[int, int]], *, batch_size: int = 16,
                  progress: bool = False) -> np.ndarray:
    """(N, D) float32 last-layer activations (``model.features``, unrolled) of the centre-crop,
    un-mirrored clips ending at ``samples`` = (run, frame) of the test split's runs.

    Cached under ``data/cache/clip_features/``, keyed by the network's weights
    (:func:`weights_digest`), the clip caches the inputs come from (their keys cover the input
    files, the segmentation source and the code), the spec, the samples, this module's code and
    the network's.
    """
    runs = sorted({r for r, _ in samples})
    clips = ClipDataset(dataset, "test", spec, runs=runs, augment=False)
    samples = [(int(r), int(f)) for r, f in samples]
    if not samples:
        return np.zeros((0, 0), np.float32)

    def compute() -> np.ndarray:
        device = next(model.parameters()).device
        model.eval()
        out = []
        with torch.inference_mode():
            for start in progress_bar(range(0, len(samples), batch_size), desc="activations",
                                      enabled=progress):
                part = samples[start:start + batch_size]
                batch = collate_samples([clips.clip(r, f, crop=spec.centre_crop, mirror=False)
                                         for r, f in part], device)
                out.append(model.features(batch).flatten(1).to("cpu", torch.float32).numpy())
        return np.concatenate(out)

    inputs = sorted(entry.path.name for number in runs
                    for group in clips.caches[number].entries.values()
                    for entry in group.values())
    # the network's own module too: an edited forward pass with unchanged weights (the
    # untrained control's seeded ones) must not serve the old activations
    key = cache.make_key(code=(sys.modules[__name__], sys.modules[type(model).__module__]),
                         weights=weights_digest(model),
                         network=type(model).__name__, spec=spec.as_dict(), inputs=inputs,
                         samples=samples)
    return cache.cached_array("clip_features", key, compute, shape=(len(samples), None),
                              dtype=np.float32, finite=True)


@dataclass
class ActionSVM:
    """What :func:`action_svm` measured."""

    accuracy: float
    chance: float
    confusion: pd.DataFrame  # rows: true action, columns: predicted, each row summing to 1
    counts: pd.DataFrame  # the same, clip counts
    predictions: pd.DataFrame  # run, frame, action, predicted
    folds: int
    binomial_p: float  # accuracy against chance, one-sided binomial test
    notes: list[str] = field(default_factory=list)


def action_svm(features: np.ndarray, clips: pd.DataFrame, *, C: float = 1.0, folds: int = 5,
               seed: int = 0) -> ActionSVM:
    """A linear SVM (``LinearSVC(C)`` after standardising each feature on the training folds)
    classifying ``clips["action"]`` from ``features`` (N, D), scored by cross-validation grouped
    by run (``GroupKFold`` with min(``folds``, runs) folds): every clip is predicted by an SVM
    that saw no clip of its run. The folds' predictions are cached under
    ``data/cache/action_svm/``."""
    from sklearn.model_selection import GroupKFold
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import LinearSVC

    labels = clips["action"].to_numpy()
    groups = clips["run"].to_numpy()
    present = [a for a in ACTIONS if a in set(labels)]
    notes = []
    n_groups = len(np.unique(groups))
    if len(present) < 2 or n_groups < 2:
        notes.append(f"{len(present)} action(s) over {n_groups} run(s): no SVM can be scored")
        empty = pd.DataFrame(np.nan, index=pd.Index(present, name="true"), columns=present)
        return ActionSVM(math.nan, math.nan, empty, empty, clips.assign(predicted=""), 0,
                         math.nan, notes)
    k = min(folds, n_groups)
    splits = list(GroupKFold(n_splits=k).split(features, labels, groups))

    def fold(split: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        train, test = split
        if len(set(labels[train])) < 2:
            return np.full(len(test), labels[train][0], dtype=object)
        svm = make_pipeline(StandardScaler(), LinearSVC(C=C, max_iter=20000, random_state=seed))
        svm.fit(features[train], labels[train])
        return svm.predict(features[test])

    def compute() -> pd.DataFrame:
        out = np.empty(len(labels), dtype=object)
        # liblinear releases the GIL: the folds fit side by side in threads (each fold's SVM is
        # the same whatever runs beside it)
        with ThreadPoolExecutor(max(1, min(k, os.cpu_count() or 1))) as pool:
            for (_, test), fold_predictions in zip(splits, pool.map(fold, splits), strict=True):
                out[test] = fold_predictions
        return pd.DataFrame({"predicted": out.astype(str)})

    # the fits are cached: keyed by the features, the labels, the folds, the settings, this
    # module's code and scikit-learn's version
    key = cache.make_key(code=(sys.modules[__name__],), features=cache.array_digest(features),
                         labels=list(map(str, labels)), groups=list(map(str, groups)), C=C,
                         folds=k, seed=seed, libraries=cache.library_versions(("scikit-learn",)))
    predicted = cache.cached_table("action_svm", key, compute,
                                   columns=["predicted"])["predicted"].to_numpy(dtype=object)
    for train, _ in splits:
        if len(set(labels[train])) < 2:
            notes.append("a fold's training clips held one action only")
    counts = pd.crosstab(pd.Series(labels, name="true"), pd.Series(predicted, name="predicted"))
    counts = counts.reindex(index=present, columns=present, fill_value=0)
    confusion = counts.div(counts.sum(axis=1).replace(0, np.nan), axis=0)
    correct = int((predicted == labels).sum())
    chance = 1.0 / len(present)
    p = float(sps.binomtest(correct, len(labels), chance, alternative="greater").pvalue)
    return ActionSVM(correct / len(labels), chance, confusion, counts,
                     clips.assign(predicted=predicted), k, p, notes)
