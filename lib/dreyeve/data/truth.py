"""Reader of the synthetic world's truth folder (``ROOT/_truth/NN/``), the one place it is read.

The real release has no such folder. Only checks against the truth (``dreyeve.fixmaps.truth_checks``,
the synthetic-world notebook, validation columns of the analyses) call this; every analysis reads
the release files through :mod:`dreyeve.data` as it would real data. The format is documented in
:mod:`dreyeve.synth`, which writes it. Sizes are (height, width) in pixels.
"""

from __future__ import annotations

import hashlib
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


# --------------------------------------------------------------------------------------------
# the expected maps of the synthetic driver model (drawn by dreyeve.synth.write_expected_maps)

#: Folder of the expected maps under the synthetic world's ``_truth/``: ``<run:02d>.npz`` each.
EXPECTED_MAPS_DIR = "expected_maps"
#: The truth files of a run whose bytes the expected maps were drawn from (world, cameras, gaze).
EXPECTED_MAPS_SOURCES = ("meta.json", "frames.npz", "gaze.npz")


def expected_maps_path(root, run: int) -> Path:
    """``ROOT/_truth/expected_maps/<run:02d>.npz``."""
    return Path(root) / TRUTH_DIR / EXPECTED_MAPS_DIR / f"{int(run):02d}.npz"


def truth_source_digest(root, run: int) -> str:
    """Hash of the bytes of the run's truth files the expected maps depend on
    (:data:`EXPECTED_MAPS_SOURCES`): a regenerated world makes older expected maps stale."""
    digest = hashlib.sha256()
    for name in EXPECTED_MAPS_SOURCES:
        digest.update(name.encode())
        digest.update((truth_dir(root, run) / name).read_bytes())
    return digest.hexdigest()[:20]


@dataclass(frozen=True)
class ExpectedMaps:
    """The expected maps of one run, as :func:`dreyeve.synth.write_expected_maps` wrote them.

    ``frames`` (F,) 0-based garmin frames; ``maps`` (F, h, w) float32, each the mean over the
    draws of the frame's oracle map normalised to sum 1, then rescaled to maximum 1 (all zero
    where no draw had a gaze point: ``counts`` 0); ``counts`` (F,) draws that contributed;
    ``split_half_cc`` (F,) CC between the means of the odd and of the even draws (how settled
    the Monte Carlo mean is); ``convergence`` (2, 2, F): rows the odd draws' mean and the full
    mean, columns CC and KLD, against the release's own draw (draw 0) at the maps' size (NaN where
    a draw had no gaze point); ``draws`` the draws made; ``map_scale`` the maps' size over the
    roof video's; ``source_digest`` :func:`truth_source_digest` when they were drawn; ``path``
    the file.
    """

    frames: np.ndarray
    maps: np.ndarray
    counts: np.ndarray
    split_half_cc: np.ndarray
    convergence: np.ndarray
    draws: int
    map_scale: float
    source_digest: str
    path: Path

    def is_fresh(self, root) -> bool:
        return self.source_digest == truth_source_digest(root, int(self.path.stem))

    def map_of(self, frame: int) -> np.ndarray:
        """(h, w) float32 expected map of ``frame`` (uniform where no draw had a gaze point)."""
        hit = np.searchsorted(self.frames, int(frame))
        if hit >= len(self.frames) or self.frames[hit] != int(frame):
            raise KeyError(f"{self.path}: frame {frame} has no expected map (frames "
                           f"{self.frames[0]}..{self.frames[-1]} every "
                           f"{int(np.diff(self.frames[:2])[0]) if len(self.frames) > 1 else 1}); "
                           "write them for the protocol's frames")
        if self.counts[hit] == 0:
            return np.full(self.maps.shape[1:], 1.0, np.float32)
        return self.maps[hit]


def load_expected_maps(root, run: int) -> ExpectedMaps:
    """Read ``ROOT/_truth/expected_maps/<run:02d>.npz`` (:func:`expected_maps_path`).

    Raises: FileNotFoundError naming the file when it is absent; ValueError naming it when it
    lacks a field."""
    path = expected_maps_path(root, run)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no expected maps; dreyeve.synth.write_expected_maps "
                                "draws them (synthetic world only)")
    with np.load(path, allow_pickle=False) as z:
        fields = ("frames", "maps", "counts", "split_half_cc", "convergence", "draws",
                  "map_scale", "source_digest")
        absent = [f for f in fields if f not in z.files]
        if absent:
            raise ValueError(f"{path}: not an expected-maps file (missing {absent})")
        return ExpectedMaps(z["frames"].astype(np.int64), z["maps"].astype(np.float32),
                            z["counts"].astype(np.int64), z["split_half_cc"].astype(np.float64),
                            z["convergence"].astype(np.float64), int(z["draws"]), float(z["map_scale"]), str(z["source_digest"]), path)
