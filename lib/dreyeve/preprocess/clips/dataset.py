"""The samples as tensors (:class:`ClipDataset`) and the notebooks' views of them: target
centres, cache sizes per profile, modality examples.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
import pandas as pd
import torch
from torch.utils.data import Dataset as TorchDataset

from ... import data
from ...data import (
    GARMIN_VIDEO,
)
from ...study import cache
from ..flow import FlowParams, flow_to_colour, mirror_flow, run_flow
from ..segmentation import ProbabilitySource
from .build import _checked_segmentation, build_caches, cache_bytes_per_frame
from .entries import run_cache
from .spec import CLIP_CACHE_KIND, ClipSpec
from .splits import _as_dataset, split_samples
from .statistics import clip_statistics


def _channels_first(frames: np.ndarray) -> torch.Tensor:
    """(T, H, W, C) -> float32 tensor (C, T, H, W)."""
    return torch.from_numpy(np.ascontiguousarray(frames.transpose(3, 0, 1, 2), np.float32))


def _target(map_uint8: np.ndarray) -> torch.Tensor:
    """(H, W) uint8 map -> (1, H, W) float32 summing to 1 (all zero for an empty map)."""
    values = np.asarray(map_uint8, np.float32)
    total = int(np.asarray(map_uint8).sum(dtype=np.int64))  # exact, whatever the pixel order
    if total > 0:
        values = values / np.float32(total)
    return torch.from_numpy(np.ascontiguousarray(values[None]))


class ClipDataset(TorchDataset):
    """The samples of one split as dicts of tensors (see the module docstring for the keys,
    shapes and units).

    Caches of the split's runs are built on construction when missing (``build=True``) and the
    statistics of the training runs computed; both are reused from ``data/cache/clips/``.
    ``__getitem__`` is deterministic for (seed, epoch, index); :meth:`set_epoch` changes the
    epoch. Memory maps are opened lazily, once per process, so ``DataLoader`` workers open their
    own (the epoch a worker sees is the one set when the workers started).

    Args:
        dataset: a :class:`dreyeve.data.Dataset` or its root.
        split: "train", "val" or "test".
        spec: sizes and settings (default: the paper's).
        segmentation: the seg branch's source (default: the spec's kind on the dataset).
        augment: random crops and mirroring; default: for the training split only.
        with_flow_vectors: also return the flow vectors ``flow_vectors_<stream>`` (2, T, H, W)
            float32, pixels of the roof video, mirrored with the sample.
        runs: keep only the split's samples of these runs (default: all of the split).
        build, workers, progress: build missing caches, in ``workers`` processes.
    """

    def __init__(self, dataset: data.Dataset | str | os.PathLike[str], split: str,
                 spec: ClipSpec | None = None, *, segmentation: ProbabilitySource | None = None,
                 augment: bool | None = None, with_flow_vectors: bool = False,
                 runs: Iterable[int] | None = None, build: bool = True,
                 workers: int | None = 1, progress: bool = False):
        self.spec = spec = spec or ClipSpec()
        dataset = _as_dataset(dataset)
        self.root = dataset.root
        self.split = split
        self.samples = split_samples(dataset, split, spec)
        if runs is not None:
            chosen = {int(r) for r in runs}
            self.samples = [s for s in self.samples if s[0] in chosen]
        self.augment = (split == "train") if augment is None else bool(augment)
        self.with_flow_vectors = bool(with_flow_vectors) and "flow" in spec.modalities
        self.epoch = 0
        segmentation = _checked_segmentation(dataset, spec, segmentation)
        runs = sorted({number for number, _ in self.samples})
        if build:
            build_caches(dataset, spec, runs, segmentation=segmentation, workers=workers,
                         progress=progress)
        self.caches = {n: run_cache(dataset, n, spec, segmentation=segmentation) for n in runs}
        for number, entries in self.caches.items():
            absent = [m for m in entries.entries if not entries.complete(m)]
            if absent:
                raise data.DatasetMissingError(
                    f"clip caches of run {number:02d} ({', '.join(absent)}) not built under "
                    f"{cache.cache_root() / CLIP_CACHE_KIND}: pass build=True or call "
                    f"build_caches")
        self.statistics = clip_statistics(dataset, spec, progress=progress)
        self._maps: dict[tuple[int, str], dict[str, np.ndarray]] = {}
        self._pid = os.getpid()

    def __len__(self) -> int:
        return len(self.samples)

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_maps"] = {}
        return state

    def set_epoch(self, epoch: int) -> None:
        """The epoch that enters the random draws."""
        if epoch < 0:
            raise ValueError(f"epoch must be non-negative, got {epoch}")
        self.epoch = int(epoch)

    def arrays(self, run: int, modality: str) -> dict[str, np.ndarray]:
        """The read-only memory maps of a run's modality ("rgb", "flow", "seg", "target"),
        opened once per process."""
        if self._pid != os.getpid():
            self._maps, self._pid = {}, os.getpid()
        key = (int(run), modality)
        if key not in self._maps:
            self._maps[key] = self.caches[int(run)].open(modality)
        return self._maps[key]

    def draw(self, index: int) -> tuple[tuple[int, int], bool]:
        """The crop offsets (y, x) and the mirror flag of sample ``index`` this epoch."""
        if not self.augment:
            return self.spec.centre_crop, False
        rng = np.random.default_rng((self.spec.seed, self.epoch, int(index)))
        y, x = (int(v) for v in rng.integers(0, self.spec.crop_range, size=2))
        return (y, x), bool(rng.random() < self.spec.mirror_probability)

    def __getitem__(self, index: int) -> dict[str, Any]:
        if not -len(self) <= index < len(self):
            raise IndexError(f"sample {index} of a split of {len(self)}")
        index = int(index) % len(self)
        run, frame = self.samples[index]
        crop, mirror = self.draw(index)
        return self.clip(run, frame, crop=crop, mirror=mirror)

    def clip(self, run: int, frame: int, *, crop: tuple[int, int],
             mirror: bool) -> dict[str, Any]:
        """The sample of the clip ending at ``frame`` of ``run``, cropped at ``crop`` = (y, x)
        (pixels of ``precrop_size``, in the un-mirrored frame) and mirrored or not."""
        spec = self.spec
        s, p, full = spec.stream_size, spec.precrop_size, spec.full_size
        y, x = (int(v) for v in crop)
        if not (0 <= y <= p - s and 0 <= x <= p - s):
            raise ValueError(f"crop offsets {crop} outside [0, {p - s}]")
        first = frame - spec.clip_length + 1
        if first < 0 or frame >= self.caches[run].n_frames:
            raise ValueError(f"the {spec.clip_length}-frame clip ending at frame {frame} leaves "
                             f"run {run:02d} ({self.caches[run].n_frames} frames)")
        window, last = slice(first, frame + 1), slice(frame, frame + 1)
        rows, cols = slice(y, y + s), slice(x, x + s)
        places = {"resized": (s, window, slice(None), slice(None)),
                  "cropped": (p, window, rows, cols), "last": (full, last, slice(None), slice(None))}
        out: dict[str, Any] = {}
        for modality in spec.modalities:
            arrays = self.arrays(run, modality)
            for stream, (side, frames, r, c) in places.items():
                name = f"{modality}_{stream}"
                if modality == "rgb":
                    values = arrays[f"rgb{side}"][frames, r, c].astype(np.float32)
                    values -= self.statistics.mean_frames[side][r, c]
                elif modality == "seg":
                    values = arrays[f"seg{side}"][frames, r, c].astype(np.float32) / 255.0
                else:
                    coded = "flow_colour_mirrored" if mirror else "flow_colour"
                    colour = arrays[f"{coded}{side}"][frames, r, c]
                    values = colour.astype(np.float32) - self.statistics.flow_channel_means[side]
                    if self.with_flow_vectors:
                        vectors = arrays[f"flow_vectors{side}"][frames, r, c]
                        out[f"flow_vectors_{stream}"] = _channels_first(
                            mirror_flow(vectors) if mirror else vectors)
                if mirror:
                    values = values[:, :, ::-1]
                out[name] = _channels_first(values)
        targets = self.arrays(run, "target")
        for stream, (side, r, c) in {"resized": (s, slice(None), slice(None)),
                                     "cropped": (p, rows, cols),
                                     "full": (full, slice(None), slice(None))}.items():
            values = targets[f"target{side}"][frame, r, c]
            out[f"target_{stream}"] = _target(values[:, ::-1] if mirror else values)
        out.update(run=int(run), frame=int(frame), crop=torch.tensor([y, x]),
                   mirrored=bool(mirror))
        return out


def target_centres(train: ClipDataset, samples: int) -> tuple[dict[str, np.ndarray], pd.DataFrame]:
    """Where the target peaks in the resized and in the cropped stream, for ``samples`` samples
    drawn evenly from ``train`` (a training-split :class:`ClipDataset`, random crops on).

    Returns:
        stream -> (P, 2) peak positions (x, y) px in the stream (samples whose cropped target
        holds no fixation left out), and a table per stream: ``samples``,
        ``median_distance_from_centre_px``, ``share_within_quarter_side``.
    """
    side = train.spec.stream_size
    picked = np.unique(np.linspace(0, len(train) - 1, min(samples, len(train))).astype(int))
    centres: dict[str, list] = {"resized": [], "cropped": []}
    for index in picked:
        sample = train[int(index)]
        for stream, points in centres.items():
            target = sample[f"target_{stream}"][0].numpy()
            if target.max() > 0:
                y, x = np.unravel_index(int(np.argmax(target)), target.shape)
                points.append((x, y))
    arrays = {k: np.array(v, float).reshape(-1, 2) for k, v in centres.items()}
    middle = (side - 1) / 2
    rows = {}
    for stream, points in arrays.items():
        distance = np.hypot(*(points - middle).T)
        rows[stream] = {"samples": len(points),
                        "median_distance_from_centre_px": float(np.median(distance)),
                        "share_within_quarter_side": float(np.mean(distance <= side / 4))}
    return arrays, pd.DataFrame(rows).T


def cache_size_table(profiles: Mapping[str, Mapping[str, Any]], release_frames: int) -> pd.DataFrame:
    """Cache sizes for each profile's clip settings (:meth:`ClipSpec.from_params`): KiB per
    frame per modality, the frames of the profile's dataset (a synthetic one's runs x frames,
    else the release's) and GiB for that dataset and for the whole release."""
    rows = []
    for name, settings in profiles.items():
        spec = ClipSpec.from_params(settings)
        per_frame = cache_bytes_per_frame(spec)
        frames = (len(data.parse_runs(settings["synthetic_runs"]))
                  * int(settings["synthetic_frames_per_run"])
                  if settings.get("dataset_source") == "synthetic" else release_frames)
        total = sum(per_frame.values())
        rows.append({"profile": name, "sides_px": "/".join(map(str, spec.sides)),
                     **{f"{m}_kib_per_frame": b / 1024 for m, b in per_frame.items()},
                     "frames": frames, "dataset_gib": total * frames / 2**30,
                     "release_gib": total * release_frames / 2**30})
    return pd.DataFrame(rows).set_index("profile")


def modality_examples(dataset: data.Dataset, runs: Iterable[int], *, flow_params: FlowParams,
                      segmentation: ProbabilitySource) -> list[dict[str, Any]]:
    """Thesis Fig. 3.15's rows: for the middle frame of each run, at the roof video's size, the
    RGB frame, the colour-coded flow into it, the segmentation's labels and the fixation map
    (dicts as :func:`dreyeve.preprocess.plots.modalities` takes them)."""
    rows = []
    for number in runs:
        run = dataset.run(number)
        frame = max(1, run.n_frames // 2)
        video = run.video(GARMIN_VIDEO)
        size = (video.height, video.width)
        vectors = run_flow(run, size, frames=[frame], params=flow_params)[0]
        d = run.design
        rows.append({"title": f"run {number:02d}, frame {frame} ({d.landscape}, {d.time_of_day})",
                     "rgb": run.garmin_frame(frame), "flow_colour": flow_to_colour(vectors),
                     "labels": segmentation.labels(number, [frame], size)[0],
                     "target": run.saliency_frame(frame)})
    return rows
