"""A trained model as a :class:`dreyeve.evaluation.protocol.Predictor`: the maps it predicts
for the protocol's test frames, computed run by run in batches under ``torch.inference_mode``."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from .. import data
from ..preprocess.clips import ClipDataset, ClipSpec
from ..study import cache
from .loop import collate, collate_samples, pick_device


@dataclass
class ModelPredictor:
    """Predictions of ``model`` on the clips ending at each evaluated frame.

    ``predict(run, frame)`` returns the (F, F) map (sum 1, F = the spec's ``full_size``) of the
    clip ending at ``frame``; the first request of a run predicts every test sample of that run
    (batches of ``batch_size``) and keeps them until another run is asked for.

    Attributes:
        name: the predictor's name in the tables.
        version: identifies the weights (their cache key): it keys the evaluation cache.
        branches: for a multi-branch model, the subset of branches summed (Table 3.9).
        threads: torch intra-op threads while predicting (0: every core).
        cache_predictions: keep each run's predicted maps on disk (:meth:`predict_run`); at the
            thesis's 448 px that is 0.8 MB per test frame.
    """

    name: str
    model: nn.Module
    dataset_root: str | os.PathLike[str]
    spec: ClipSpec
    version: str
    batch_size: int = 8
    branches: Sequence[str] | None = None
    threads: int = 0
    split: str = "test"
    cache_predictions: bool = True
    _run: int | None = field(default=None, init=False, repr=False)
    _maps: dict[int, np.ndarray] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        if self.branches is not None:
            self.branches = tuple(self.branches)
            self.version = f"{self.version}:{'+'.join(self.branches)}"

    def predict(self, run: data.Run, frame: int) -> np.ndarray:
        if run.number != self._run:
            self._maps = self.predict_run(run.number)
            self._run = run.number
        try:
            return self._maps[int(frame)]
        except KeyError:
            raise KeyError(f"{self.name}: frame {frame} of run {run.number:02d} is not a "
                           f"{self.split} sample (no full clip ends there)") from None

    def predict_run(self, number: int, frames: Iterable[int] | None = None
                    ) -> dict[int, np.ndarray]:
        """frame -> (F, F) float32 map for the run's samples (all, or those in ``frames``).

        All of a run's samples are predicted once and cached under ``data/cache/predictions/``
        (with :attr:`cache_predictions`), keyed by the weights (:attr:`version`), the clip
        caches the inputs come from (their keys cover the input files, the segmentation source
        and the code), the samples, the batch size and this module's code: the notebooks that
        evaluate a model, average its maps per speed range and histogram them share one
        forward pass.
        """
        clips = ClipDataset(self.dataset_root, self.split, self.spec, runs=[number],
                            augment=False)
        wanted = None if frames is None else {int(f) for f in frames}
        indices = [i for i, (_, f) in enumerate(clips.samples) if wanted is None or f in wanted]
        sample_frames = [int(clips.samples[i][1]) for i in indices]
        if wanted is not None or not self.cache_predictions or not indices:
            return dict(zip(sample_frames, self.predict_samples(clips, indices), strict=True))
        inputs = sorted(entry.path.name for group in clips.caches[number].entries.values()
                        for entry in group.values())
        key = cache.make_key(code=(sys.modules[__name__],), version=self.version, run=number,
                             split=self.split, spec=self.spec.as_dict(), inputs=inputs,
                             frames=sample_frames, batch_size=self.batch_size)
        maps = cache.cached_array(
            "predictions", key, lambda: np.stack(self.predict_samples(clips, indices)),
            shape=(len(indices), None, None), dtype=np.float32, finite=True)
        return dict(zip(sample_frames, maps, strict=True))

    def predict_frames(self, number: int, frames: Sequence[int]) -> dict[int, np.ndarray]:
        """frame -> (F, F) map for any frames of a run whose 16-frame clip lies inside it
        (not only the protocol's), centre crop, not mirrored."""
        clips = ClipDataset(self.dataset_root, self.split, self.spec, runs=[number],
                            augment=False)
        device = next(self.model.parameters()).device
        self.model.eval()
        out = {}
        with torch.inference_mode():
            for frame in frames:
                sample = clips.clip(number, int(frame), crop=self.spec.centre_crop, mirror=False)
                batch = collate_samples([sample], device)
                maps = (self.model.predict(batch, branches=self.branches)
                        if self.branches is not None else self.model.predict(batch))
                out[int(frame)] = maps[0].to("cpu", torch.float32).numpy()
        return out

    def predict_samples(self, clips: ClipDataset, indices: Sequence[int]) -> list[np.ndarray]:
        """(F, F) maps of the clips ``indices`` of ``clips``."""
        device = next(self.model.parameters()).device
        previous = torch.get_num_threads()
        if self.threads:
            torch.set_num_threads(self.threads)
        self.model.eval()
        out: list[np.ndarray] = []
        try:
            with torch.inference_mode():
                for start in range(0, len(indices), self.batch_size):
                    batch = collate(clips, indices[start:start + self.batch_size], device)
                    maps = (self.model.predict(batch, branches=self.branches)
                            if self.branches is not None else self.model.predict(batch))
                    out.extend(maps.to("cpu", torch.float32).numpy())
        finally:
            torch.set_num_threads(previous)
        return out


def move_to_best_device(model: nn.Module) -> nn.Module:
    """``model`` on the GPU when one exists, else the CPU."""
    return model.to(pick_device())
