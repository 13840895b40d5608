"""The sequences as the challenge wrote them, and detection inside each camera's ROI.

A sequence folder holds ``seqinfo.ini`` (MOT header), ``img1/<frame:06d>.jpg`` and ``roi.png``
(255 inside the region of interest, Fig. 4.4). Three detectors, each returning MOT rows
(``frame, id = -1, left, top, width, height, conf``, 1-based):

* ``noisy_truth`` (default): the truth boxes with each side jittered by a share of the box's
  size, missed at ``miss_rate``, and ``false_rate`` false alarms per frame (random boxes of a
  vehicle's size inside the ROI) -- the substitute for the thesis's SSD, whose COCO weights
  cannot be had here; the rates are parameters, stated in the notebook;
* ``background``: background subtraction (the cameras are static: the clip's per-pixel median
  is the empty road), the foreground mask opened and closed with OpenCV, its connected
  components of ``min_area_px`` or more;
* ``file``: any detector's output in MOT text (``<seq>/det/det.txt``, the MOT layout).

Then the ROI and edge rules of Sec. 4.1.1 and 4.1.2: a detection is kept when its box's centre
lies inside the ROI and further than ``edge_px`` from every frame border (thesis 100 px at
1920x1080, scaled to the frame's width here).
"""

from __future__ import annotations

import configparser
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..scenes.traffic import read_mot

DETECTORS: tuple[str, ...] = ("noisy_truth", "background", "file")
#: The thesis's edge margin (px) at its 1920-px-wide frames (l.997).
THESIS_EDGE_PX = 100.0
THESIS_WIDTH_PX = 1920


@dataclass(frozen=True)
class Sequence:
    """One camera's video: name ``L<location>_C<camera>``, folder, length, size, frame rate."""

    name: str
    folder: Path
    frames: int
    width: int
    height: int
    fps: float

    @property
    def location(self) -> int:
        return int(self.name.split("_")[0][1:])

    @property
    def camera(self) -> int:
        return int(self.name.split("_")[1][1:])

    def frame_path(self, frame: int) -> Path:
        return self.folder / "img1" / f"{frame:06d}.jpg"

    def roi(self) -> np.ndarray:
        """uint8 (H, W); the whole frame when the sequence has no ``roi.png``."""
        import cv2

        path = self.folder / "roi.png"
        if not path.is_file():
            return np.full((self.height, self.width), 255, dtype=np.uint8)
        mask = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if mask is None or mask.shape != (self.height, self.width):
            raise ValueError(f"{path}: not a {self.height}x{self.width} mask")
        return mask


def read_sequence(folder: str | Path) -> Sequence:
    """A sequence from its ``seqinfo.ini``."""
    folder = Path(folder)
    parser = configparser.ConfigParser()
    if not parser.read(folder / "seqinfo.ini"):
        raise FileNotFoundError(folder / "seqinfo.ini")
    s = parser["Sequence"]
    return Sequence(s.get("name", folder.name), folder, int(s["seqLength"]), int(s["imWidth"]),
                    int(s["imHeight"]), float(s.get("frameRate", "30")))


def sequences(root: str | Path) -> list[Sequence]:
    """Every sequence under ``root/traffic`` (or ``root`` itself), by name."""
    root = Path(root)
    base = root / "traffic" if (root / "traffic").is_dir() else root
    return [read_sequence(p) for p in sorted(base.iterdir()) if (p / "seqinfo.ini").is_file()]


def truth_path(root: str | Path, seq: Sequence) -> Path:
    """The truth of ``seq`` in the world's layout (evaluation only)."""
    return Path(root) / "_truth" / "traffic" / seq.name / "gt" / "gt.txt"


@dataclass(frozen=True)
class DetectSettings:
    """Which detector and its rates (module docstring); part of every cache key.

    Attributes:
        detector: one of :data:`DETECTORS`.
        miss_rate: share of truth boxes dropped (``noisy_truth``).
        jitter: standard deviation of each side's shift, as a share of the box's side.
        false_rate: mean false alarms per frame (Poisson).
        min_visibility: truth boxes less visible than this are never detected (hidden cars).
        edge_px: the edge rule's margin at this frame width (None: the thesis's, scaled).
        min_area_px: least box area kept (every detector).
        foreground_diff: ``background``: least channel difference (0-255) from the empty road.
        seed: seed of the noise.
    """

    detector: str = "noisy_truth"
    miss_rate: float = 0.1
    jitter: float = 0.05
    false_rate: float = 0.05
    min_visibility: float = 0.3
    edge_px: float | None = None
    min_area_px: float = 16.0
    foreground_diff: float = 30.0
    seed: int = 0

    def edge(self, width: int) -> float:
        return (THESIS_EDGE_PX * width / THESIS_WIDTH_PX if self.edge_px is None
                else float(self.edge_px))


DET_COLUMNS = ["frame", "id", "left", "top", "width", "height", "conf"]


def noisy_truth(gt: pd.DataFrame, seq: Sequence, s: DetectSettings) -> pd.DataFrame:
    """The truth boxes with misses, jitter and false alarms (module docstring)."""
    rng = np.random.default_rng([s.seed, 211, seq.location, seq.camera])
    gt = gt[gt["visibility"] >= s.min_visibility]
    kept = gt[rng.random(len(gt)) >= s.miss_rate]
    w, h = kept["width"].to_numpy(float), kept["height"].to_numpy(float)
    x0 = kept["left"].to_numpy(float) + rng.normal(0, s.jitter, len(kept)) * w
    y0 = kept["top"].to_numpy(float) + rng.normal(0, s.jitter, len(kept)) * h
    x1 = kept["left"].to_numpy(float) + w + rng.normal(0, s.jitter, len(kept)) * w
    y1 = kept["top"].to_numpy(float) + h + rng.normal(0, s.jitter, len(kept)) * h
    rows = pd.DataFrame({"frame": kept["frame"].to_numpy(), "id": -1, "left": x0, "top": y0,
                         "width": np.maximum(x1 - x0, 1.0), "height": np.maximum(y1 - y0, 1.0),
                         "conf": 1.0})
    # false alarms: boxes of the truth's median size centred on random ROI pixels
    roi_r, roi_c = np.nonzero(seq.roi())
    med_w = float(np.median(gt["width"])) if len(gt) else 10.0
    med_h = float(np.median(gt["height"])) if len(gt) else 10.0
    false = []
    for frame in range(1, seq.frames + 1):
        for _ in range(int(rng.poisson(s.false_rate))):
            if len(roi_r) == 0:
                break
            k = int(rng.integers(len(roi_r)))
            false.append((frame, -1, roi_c[k] + 1 - med_w / 2, roi_r[k] + 1 - med_h / 2, med_w,
                          med_h, 0.5))
    if false:
        rows = pd.concat([rows, pd.DataFrame(false, columns=DET_COLUMNS)], ignore_index=True)
    return rows.sort_values(["frame", "left"], kind="stable").reset_index(drop=True)


def background(seq: Sequence, s: DetectSettings) -> pd.DataFrame:
    """Foreground blobs of every frame against the clip's background (module docstring): the
    cameras are static, so the per-pixel median of the frames is the empty road; a pixel is
    foreground where a channel differs from it by more than ``s.foreground_diff``; the mask is
    opened and closed (OpenCV), its connected components of ``min_area_px`` or more are the
    boxes."""
    import cv2

    images = np.stack([cv2.imread(str(seq.frame_path(f))) for f in range(1, seq.frames + 1)])
    empty = np.median(images, axis=0)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    rows = []
    for frame, image in enumerate(images, start=1):
        mask = (np.abs(image - empty).max(axis=2) > s.foreground_diff).astype(np.uint8)
        mask = cv2.morphologyEx(cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel),
                                cv2.MORPH_CLOSE, kernel)
        n, _, stats, _ = cv2.connectedComponentsWithStats(mask)
        for k in range(1, n):
            x, y, w, h, area = (int(v) for v in stats[k])
            if area >= s.min_area_px:
                rows.append((frame, -1, x + 1.0, y + 1.0, float(w), float(h), 1.0))
    return pd.DataFrame(rows, columns=DET_COLUMNS)


def from_file(seq: Sequence) -> pd.DataFrame:
    """A detector's boxes from ``<seq>/det/det.txt`` (MOT text)."""
    table = read_mot(seq.folder / "det" / "det.txt")
    return table[DET_COLUMNS].assign(id=-1).astype({"left": float, "top": float})


def roi_filter(dets: pd.DataFrame, seq: Sequence, s: DetectSettings) -> pd.DataFrame:
    """The detections whose centre lies in the ROI and beyond the edge margin, of area at
    least ``min_area_px``."""
    if dets.empty:
        return dets.reset_index(drop=True)
    roi = seq.roi()
    cx = dets["left"].to_numpy() - 1 + dets["width"].to_numpy() / 2
    cy = dets["top"].to_numpy() - 1 + dets["height"].to_numpy() / 2
    edge = s.edge(seq.width)
    inside = (cx >= edge) & (cx < seq.width - edge) & (cy >= edge) & (cy < seq.height - edge)
    r = np.clip(np.floor(cy).astype(int), 0, seq.height - 1)
    c = np.clip(np.floor(cx).astype(int), 0, seq.width - 1)
    inside &= roi[r, c] > 0
    inside &= dets["width"].to_numpy() * dets["height"].to_numpy() >= s.min_area_px
    return dets[inside].reset_index(drop=True)


def detect(root: str | Path, seq: Sequence, s: DetectSettings) -> pd.DataFrame:
    """The chosen detector's boxes for ``seq``, ROI and edge rules applied."""
    if s.detector == "noisy_truth":
        dets = noisy_truth(read_mot(truth_path(root, seq)), seq, s)
    elif s.detector == "background":
        dets = background(seq, s)
    elif s.detector == "file":
        dets = from_file(seq)
    else:
        raise ValueError(f"unknown detector {s.detector!r}; one of {DETECTORS}")
    return roi_filter(dets, seq, s)
