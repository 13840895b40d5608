"""Fig. 4.2's first module over every sequence of a traffic root: detection in the ROI, tracking,
the short tracklets dropped, each detection's crop; the truth joined beside for evaluation only.

``root`` is any folder in the challenge's layout (``traffic/<seq>/{seqinfo.ini,img1,roi.png}``,
optionally ``det/det.txt``); the truth (``_truth/traffic/<seq>/gt/gt.txt``) is needed by the
``noisy_truth`` detector and by the evaluation, nothing else. Tracklet ids are unique across
sequences (l.926): sequence k's ids start at ``k * ID_STRIDE + 1``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd

from dreyeve.study.cache import cached_array, cached_table, make_key
from dreyeve.study.progress import progress_bar

from ..scenes.traffic import read_mot
from . import code_version
from .detect import DetectSettings, Sequence, detect, sequences, truth_path
from .labels import crops as crop_boxes
from .labels import truth_identity
from .metrics import mot_metrics
from .track import TrackSettings, corners, keep_long, track

ID_STRIDE = 100_000


def run_sequence(root: Path, seq: Sequence, k: int, det: DetectSettings, trk: TrackSettings,
                 min_length: int) -> tuple[pd.DataFrame, dict]:
    """One sequence's tracklets (with ``truth``, evaluation only) and its tracking quality
    against the truth (all tracklets, before the short ones are dropped)."""
    dets = detect(root, seq, det)
    tracks = track(dets, trk, first_id=k * ID_STRIDE + 1)
    gt_file = truth_path(root, seq)
    gt = read_mot(gt_file) if gt_file.is_file() else None
    quality: dict = {"sequence": seq.name, "detections": len(dets),
                     "tracklets": int(tracks["id"].nunique()) if len(tracks) else 0}
    if gt is not None:
        # the truth a tracker can be asked for: visible enough and centred in the ROI
        seen = gt[gt["visibility"] >= det.min_visibility]
        from .detect import roi_filter

        quality.update(mot_metrics(roi_filter(seen, seq, det), tracks))
    kept = keep_long(tracks, min_length)
    kept = kept.rename(columns={"id": "tracklet"})
    kept.insert(0, "sequence", seq.name)
    kept.insert(1, "location", seq.location)
    kept.insert(2, "camera", seq.camera)
    kept["truth"] = truth_identity(kept, gt) if gt is not None else 0
    kept["frame_path"] = [str(seq.frame_path(int(f))) for f in kept["frame"]]
    quality["kept_tracklets"] = int(kept["tracklet"].nunique()) if len(kept) else 0
    return kept, quality


def run(root: str | Path, det: DetectSettings, trk: TrackSettings, min_length: int, *,
        progress: bool = True) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Every sequence's tracklets and tracking quality (cached by the root's name, which is
    its settings' key, the settings and the code)."""
    root = Path(root)
    seqs = sequences(root)
    quality_rows: list[dict] = []

    def compute() -> pd.DataFrame:
        parts = []
        for k, seq in enumerate(progress_bar(seqs, desc="detect and track", enabled=progress)):
            kept, quality = run_sequence(root, seq, k, det, trk, min_length)
            parts.append(kept)
            quality_rows.append(quality)
        table = pd.concat(parts, ignore_index=True)
        table.attrs = {}
        return table

    key = make_key(code=code_version(), kind="tracklets", root=root.name,
                   detect=dataclasses.asdict(det), track=dataclasses.asdict(trk),
                   min_length=min_length)
    tracklets = cached_table("reid/tracklets", key, compute,
                             columns=["sequence", "location", "camera", "frame", "tracklet",
                                      "truth", "frame_path"])

    def quality() -> pd.DataFrame:
        if not quality_rows:  # tracklets were served from the cache: measure again
            for k, seq in enumerate(seqs):
                quality_rows.append(run_sequence(root, seq, k, det, trk, min_length)[1])
        return pd.DataFrame(quality_rows)

    q = cached_table("reid/tracking_quality", key, quality, columns=["sequence", "mota"])
    return tracklets, q


def tracklet_crops(tracklets: pd.DataFrame, size: int) -> np.ndarray:
    """The crops of every row, ``(N, size, size, 3)`` uint8 RGB, cached by rows and size."""
    def compute() -> np.ndarray:
        return crop_boxes(tracklets["frame_path"].tolist(), corners(tracklets), size)

    key = make_key(code=code_version(), kind="crops", size=size,
                   rows=pd.util.hash_pandas_object(
                       tracklets[["frame_path", "left", "top", "width", "height"]],
                       index=False).to_numpy().tolist())
    return cached_array("reid/crops", key, compute, shape=(len(tracklets), size, size, 3),
                        dtype=np.uint8)
