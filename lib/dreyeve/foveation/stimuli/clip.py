"""One stimulus clip: foveated with its source's maps, encoded, and recorded
(:func:`make_clip`; a clip whose record matches its file is done)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ... import data
from ...study.atomic import atomic_write_text, file_sha256
from ..codec import foveate_map
from ..resmap import clip_kept_resolution, kept_resolution, resolution_map
from .settings import StimulusSettings
from .sources import clip_fixations
from .webm import encode_webm

# --------------------------------------------------------------------------------------------
# one clip


def _finished(folder: Path, clip_id: str) -> dict | None:
    """The record of a clip whose video matches it, else None."""
    record_path, video = folder / f"{clip_id}.json", folder / f"{clip_id}.webm"
    try:
        record = json.loads(record_path.read_text())
    except (OSError, ValueError):
        return None
    if not video.is_file() or video.stat().st_size != record.get("bytes") \
            or file_sha256(video) != record.get("sha256"):
        return None
    return record


def make_clip(dataset_root: str, subsequence_base: int, settings: StimulusSettings,
              predictor, clip: dict, folder: str) -> dict:
    """Foveate and encode one clip (a row of :func:`select_clips`) with ``predictor``'s maps
    into ``folder/<clip_id>.webm`` and its record ``<clip_id>.json``; a clip already done is
    not redone. Returns the record (``clip_id, frames, kept_resolution, kept_per_frame,
    held_frames, bytes, sha256``)."""
    out = Path(folder)
    done = _finished(out, clip["clip_id"])
    if done is not None:
        return done
    dataset = data.open_dataset(dataset_root, subsequence_base=subsequence_base)
    run = dataset.run(int(clip["run"]))
    start, frames = int(clip["start"]), int(clip["frames"])
    size = settings.frame_size
    fixations, held = clip_fixations(run, start, frames, predictor, size=size,
                                     k=settings.fixations, map_step=settings.map_step)
    kept: list[float] = []

    def foveated() -> Iterator[np.ndarray]:
        for (_, frame), fix in zip(run.garmin_frames(start, start + frames, 1, size), fixations,
                                   strict=True):
            r = resolution_map(size, fix)
            kept.append(kept_resolution(r))
            yield foveate_map(frame, r, levels=settings.levels, expand=settings.expand,
                              blending=settings.blending)

    video = encode_webm(out / f"{clip['clip_id']}.webm", foveated(), fps=settings.fps,
                        codec=settings.codec)
    dataset.close()
    if len(kept) != frames:
        raise RuntimeError(f"{run}: read {len(kept)} of the {frames} frames of clip "
                           f"{clip['clip_id']}")
    record = {"clip_id": clip["clip_id"], "frames": frames,
              "kept_resolution": clip_kept_resolution(kept), "kept_per_frame": kept,
              "held_frames": int(held), "bytes": video.stat().st_size,
              "sha256": file_sha256(video)}
    atomic_write_text(out / f"{clip['clip_id']}.json", json.dumps(record))
    return record
