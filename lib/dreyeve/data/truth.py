"""Reader of the synthetic world's truth folder (``ROOT/_truth/NN/``), the one place it is read.

The real release has no such folder. Only checks against the truth (``dreyeve.fixmaps.truth_checks``,
the synthetic-world notebook, validation columns of the analyses) call this; every analysis reads
the release files through :mod:`dreyeve.data` as it would real data. The format is documented in
:mod:`dreyeve.synth`, which writes it. Sizes are (height, width) in pixels.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .layout import TRUTH_DIR


def truth_available(root) -> bool:
    """Whether ``root`` holds a truth folder (the synthetic world does, real data does not)."""
    return (Path(root) / TRUTH_DIR).is_dir()


def truth_dir(root, run: int) -> Path:
    """``ROOT/_truth/NN``."""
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


def load_true_flow(root, run: int) -> dict[str, np.ndarray]:
    """The roof camera's true motion field on a sample of frames (``flow.npz``): ``frames`` (K,)
    the later garmin frame f of each pair, ``flow`` (K, H, W, 2) float16 px from frame f - 1 to
    f on frame f - 1's grid, ``valid`` (K, H, W) bool where the truth is exact (ground and sky)
    and representable (a displacement beyond float16's range is stored as inf: not valid)."""
    path = truth_dir(root, run) / "flow.npz"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no true flow (a synthetic world older than generator "
                                f"1.3, or not the synthetic world)")
    with np.load(path) as z:
        fields = {k: z[k] for k in z.files}
    fields["valid"] = fields["valid"] & np.isfinite(fields["flow"]).all(axis=-1)
    return fields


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


@dataclass
class RunTruth:
    """The parts of a run's truth the validation uses."""

    frame_gar: np.ndarray  # (S,) garmin frame of each sample
    etg_xy: np.ndarray  # (S, 2) true gaze point in glasses pixels (NaN: blink / lost)
    written_xy: np.ndarray  # (S, 2) what etg_samples.txt holds (with measurement error)
    roof_xy: np.ndarray  # (S, 2) true gaze point in its own roof frame
    world: np.ndarray  # (S, 3) 3-D gaze point
    roof_K: np.ndarray  # (3, 3)
    roof_R: np.ndarray  # (N, 3, 3) world -> camera rotation per garmin frame
    roof_C: np.ndarray  # (N, 3) camera centre per garmin frame
    H_roof_next: np.ndarray  # (N, 3, 3) best-fit true roof t -> t+1 homography

    def project_into(self, samples: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """True position of the samples' 3-D points as seen by the roof camera of ``frames``."""
        P = self.world[samples]
        R, C = self.roof_R[frames], self.roof_C[frames]
        cam = np.einsum("nij,nj->ni", R, P - C)
        with np.errstate(invalid="ignore", divide="ignore"):
            uv = cam @ self.roof_K.T
            out = uv[:, :2] / uv[:, 2:3]
        out[cam[:, 2] <= 0] = np.nan
        return out


def load_run_truth(root, run: int) -> RunTruth:
    """The roof camera and gaze truth of a run that the checks of the pipeline use."""
    f = load_frames(root, run)
    with np.load(truth_dir(root, run) / "gaze.npz") as g:
        return RunTruth(frame_gar=g["frame_gar"], etg_xy=g["etg_xy"].astype(np.float64),
                        written_xy=g["written_xy"].astype(np.float64),
                        roof_xy=g["roof_xy"].astype(np.float64), world=g["world"],
                        roof_K=f["roof_K"], roof_R=f["roof_R"], roof_C=f["roof_C"],
                        H_roof_next=f["H_roof_next"])
