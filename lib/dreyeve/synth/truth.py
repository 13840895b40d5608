"""Loading the synthetic world's truth (``ROOT/_truth/NN/``) and a plain read-back check.

Only validation code may read the truth; the analyses read the release files through
``dreyeve.data`` like real data.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from .design import DESIGN, design_text
from .writer import TRUTH_DIR


def truth_dir(root, run: int) -> Path:
    return Path(root) / TRUTH_DIR / f"{int(run):02d}"


def load_meta(root, run: int) -> dict:
    """``meta.json`` of a run: generation parameters, sizes, sigma, episodes, events, missing."""
    return json.loads((truth_dir(root, run) / "meta.json").read_text())


def load_frames(root, run: int) -> dict[str, np.ndarray]:
    """Per-garmin-frame truth arrays of ``frames.npz`` (see the package docstring)."""
    with np.load(truth_dir(root, run) / "frames.npz") as z:
        return {k: z[k] for k in z.files}


def load_labels(root, run: int) -> np.ndarray:
    """Semantic labels (N, H, W) uint8 Cityscapes train ids of the roof frames."""
    with np.load(truth_dir(root, run) / "labels.npz") as z:
        return z["labels"]


def load_objects(root, run: int) -> pd.DataFrame:
    """Objects in view per garmin frame: frame, oid, cls, x0, y0, x1, y1 (roof px), distance_m."""
    with np.load(truth_dir(root, run) / "objects.npz") as z:
        box = z["box"]
        return pd.DataFrame({"frame": z["frame"], "oid": z["oid"], "cls": z["cls"], "x0": box[:, 0],
                             "y0": box[:, 1], "x1": box[:, 2], "y1": box[:, 3], "distance_m": z["distance_m"]})


def true_gaze(root, run: int) -> pd.DataFrame:
    """True gaze samples: t_s, frame_gar, frame_etg, x, y (roof px of frame_gar), etg_x, etg_y
    (true, glasses px), event, target_cls, episode ('' outside annotated sub-sequences)."""
    with np.load(truth_dir(root, run) / "gaze.npz") as z:
        return pd.DataFrame({
            "t_s": z["t"], "frame_gar": z["frame_gar"], "frame_etg": z["frame_etg"],
            "x": z["roof_xy"][:, 0], "y": z["roof_xy"][:, 1], "etg_x": z["etg_xy"][:, 0],
            "etg_y": z["etg_xy"][:, 1], "event": z["event"], "target_cls": z["target_cls"],
            "episode": z["episode"],
        })


def check_dataset(root, runs=None) -> dict:
    """Read the release files back in plain Python and check their formats and counts.

    Raises AssertionError naming the file on the first problem; returns per-run counts
    {run: {'frames', 'etg_frames', 'samples'}}. Video frame counts are read with OpenCV.
    """
    import cv2

    root = Path(root)
    assert (root / "dr(eye)ve_design.txt").read_text() == design_text(), "dr(eye)ve_design.txt"
    runs = runs or [d.run for d in DESIGN if (root / f"{d.run:02d}").is_dir()]
    out = {}
    for line in (root / "subsequences.txt").read_text().splitlines():
        r, a, b, t = line.split("\t")
        assert int(a) >= 1 and int(b) >= int(a) and t in "kiue", f"subsequences.txt: {line!r}"
    for line in (root / "missing_gt.txt").read_text().splitlines():
        r, f = line.split("\t")
        int(r), int(f)
    for run in runs:
        d = root / f"{run:02d}"
        rows = (d / "speed_course_coord.txt").read_text().splitlines()
        n = len(rows)
        for i, row in enumerate(rows):
            f = row.split("\t")
            assert len(f) == 5 and int(f[0]) == i, f"{d}/speed_course_coord.txt line {i + 1}"
            assert 0 <= float(f[2]) < 360
            assert (f[3] != "") == (i % 25 == 0) and (f[4] != "") == (i % 25 == 0)
        lines = (d / "etg_samples.txt").read_text().splitlines()
        assert lines[0] == "frame_etg frame_gar X Y event_type code", f"{d}/etg_samples.txt header"
        n_etg = int(round(n * 30 / 25))
        assert len(lines) - 1 == 2 * n_etg, f"{d}/etg_samples.txt: {len(lines) - 1} samples"
        for k, line in enumerate(lines[1:]):
            fe, fg, x, y, ev, code = line.split(" ")
            assert int(fe) == k // 2 and int(fg) == min(int(k * 25 / 60), n - 1), f"{d}/etg_samples.txt line {k + 2}"
            assert ev in ("Fixation", "Saccade", "Blink", "-")
            assert (x == "NaN") == (y == "NaN")
        counts = {}
        for name, expect in (("video_garmin.avi", n), ("video_etg.avi", n_etg), ("video_saliency.avi", n)):
            cap = cv2.VideoCapture(str(d / name))
            counts[name] = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
            cap.release()
            assert counts[name] == expect, f"{d}/{name}: {counts[name]} frames, expected {expect}"
        for name in ("mean_frame.png", "mean_gt.png"):
            assert cv2.imread(str(d / name)) is not None, f"{d}/{name}"
        out[run] = {"frames": n, "etg_frames": n_etg, "samples": len(lines) - 1}
    return out
