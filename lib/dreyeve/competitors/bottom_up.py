"""Unsupervised bottom-up saliency, the STAND-INS of this project for the bottom-up competitors
of thesis Table 3.8 (Mathe et al. [117], Wang et al. [200], [201]); none of them is a
re-implementation of those methods, they are classic bottom-up cues measured by the same
harness:

* :func:`spectral_residual`: Hou & Zhang's spectral residual on the frame (grey, resized to
  :data:`SR_WIDTH` px wide; log amplitude spectrum minus its 3x3 local mean, back with the
  original phase, squared magnitude, Gaussian blur of :data:`SR_BLUR_PX` px at that width).
* :func:`motion_contrast`: motion that the camera's own motion does not explain: the flow into
  the frame (:func:`dreyeve.preprocess.flow.run_flow`) minus the 8-parameter planar (road
  plane) flow model fitted to it by iteratively reweighted least squares, the residual
  magnitude (zero within :data:`BORDER_FRAC` of the border, where the
  flow is unreliable), its centre-surround difference (difference of Gaussians, clipped at 0) and a blur.
* ``spatiotemporal``: the two above, each scaled to maximum 1, averaged (from the cached maps of
  the other two: :func:`cue_maps`).

Maps are (h, w) float32 at the working size (:data:`WORK_WIDTH` px wide, the roof video's
aspect), summing to 1; the harness resizes them.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from .. import data
from ..evaluation.protocol import Protocol
from ..preprocess.flow import FlowParams, run_flow
from ..study import cache
from ..study.parallel import map_jobs

#: Hou & Zhang's working width (px) and the blur of the saliency map (px at that width).
SR_WIDTH = 64
SR_BLUR_PX = 8.0
#: Side of the local-mean filter of the log amplitude spectrum.
SR_AVERAGE = 3
#: Working width (px) of the motion contrast (the height keeps the roof video's aspect).
WORK_WIDTH = 128
#: Difference of Gaussians of the motion contrast: centre and surround sigmas, and the final
#: blur, as fractions of the working width.
DOG_CENTRE = 0.015
DOG_SURROUND = 0.08
MOTION_BLUR = 0.03
#: Border (fraction of each side) where the flow estimate is unreliable: no motion contrast.
BORDER_FRAC = 0.05
#: Iterations of the robust planar-flow fit (Cauchy weights, scale 2.385 x the MAD).
IRLS_ITERATIONS = 4
#: The stand-ins' names, each with the Table 3.8 row it stands in for.
STAND_INS = {"spectral_residual": "wang_2018", "motion_contrast": "mathe_2015",
             "spatiotemporal": "wang_2015"}


def _normalise(m: np.ndarray) -> np.ndarray:
    m = np.clip(np.asarray(m, np.float64), 0, None)
    total = m.sum()
    if not np.isfinite(total) or total <= 0:
        m = np.ones_like(m)
        total = m.sum()
    return (m / total).astype(np.float32)


def working_size(native: tuple[int, int], width: int) -> tuple[int, int]:
    """(height, width) with ``width`` columns and the aspect of ``native`` (height, width)."""
    return max(1, int(round(native[0] * width / native[1]))), int(width)


def spectral_residual(frame: np.ndarray, *, width: int = SR_WIDTH,
                      blur_px: float = SR_BLUR_PX) -> np.ndarray:
    """Spectral-residual saliency of an (H, W, 3) uint8 RGB (or (H, W) grey) frame.

    Returns: (h, ``width``) float32 map summing to 1 (h keeps the frame's aspect).
    """
    grey = frame if frame.ndim == 2 else cv2.cvtColor(np.ascontiguousarray(frame),
                                                     cv2.COLOR_RGB2GRAY)
    h, w = working_size(grey.shape[:2], width)
    image = cv2.resize(grey.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)
    spectrum = np.fft.fft2(image)
    log_amplitude = np.log(np.abs(spectrum) + 1e-9)
    residual = log_amplitude - cv2.blur(log_amplitude, (SR_AVERAGE, SR_AVERAGE),
                                        borderType=cv2.BORDER_REFLECT)
    saliency = np.abs(np.fft.ifft2(np.exp(residual + 1j * np.angle(spectrum)))) ** 2
    saliency = cv2.GaussianBlur(saliency, (0, 0), blur_px, borderType=cv2.BORDER_REFLECT)
    return _normalise(saliency)


def planar_flow_residual(flow: np.ndarray, iterations: int = IRLS_ITERATIONS) -> np.ndarray:
    """(H, W, 2) flow minus the 8-parameter planar flow model (the instantaneous flow of a plane
    under camera motion: u = a1 + a2 x + a3 y + a7 x^2 + a8 x y, v = a4 + a5 x + a6 y + a7 x y +
    a8 y^2, x and y in [-1, 1]) fitted by iteratively reweighted least squares.

    Returns: (H, W) magnitude of the residual, pixels. (Weighted normal equations, 8 x 8.)
    """
    h, w = flow.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    x = (xs.ravel() - (w - 1) / 2) / max((w - 1) / 2, 1)
    y = (ys.ravel() - (h - 1) / 2) / max((h - 1) / 2, 1)
    one, zero = np.ones_like(x), np.zeros_like(x)
    rows_u = np.stack([one, x, y, zero, zero, zero, x * x, x * y], axis=1)
    rows_v = np.stack([zero, zero, zero, one, x, y, x * y, y * y], axis=1)
    design = np.concatenate([rows_u, rows_v])
    target = np.concatenate([flow[..., 0].ravel(), flow[..., 1].ravel()]).astype(np.float64)
    weights = np.ones(x.size)
    residual = np.hypot(flow[..., 0].ravel(), flow[..., 1].ravel())
    for _ in range(max(1, iterations)):
        both = np.concatenate([weights, weights])
        weighted = design * both[:, None]
        coef = np.linalg.solve(design.T @ weighted + 1e-9 * np.eye(8), weighted.T @ target)
        fitted = design @ coef
        residual = np.hypot(*(target - fitted).reshape(2, -1))
        scale = 2.385 * max(float(np.median(residual)), 1e-6)
        weights = 1.0 / (1.0 + (residual / scale) ** 2)
    return residual.reshape(h, w)


def motion_contrast(flow: np.ndarray) -> np.ndarray:
    """Motion-contrast saliency of an (h, w, 2) flow field (pixels of that grid).

    Returns: (h, w) float32 map summing to 1 (uniform when nothing moves against the camera's
    motion).
    """
    w = flow.shape[1]
    residual = planar_flow_residual(np.asarray(flow, np.float64))
    h = flow.shape[0]
    by, bx = int(round(BORDER_FRAC * h)), int(round(BORDER_FRAC * w))
    inner = np.zeros_like(residual)
    inner[by:h - by, bx:w - bx] = residual[by:h - by, bx:w - bx]
    residual = inner
    centre = cv2.GaussianBlur(residual, (0, 0), max(DOG_CENTRE * w, 0.5))
    surround = cv2.GaussianBlur(residual, (0, 0), DOG_SURROUND * w)
    contrast = np.clip(centre - surround, 0, None)
    return _normalise(cv2.GaussianBlur(contrast, (0, 0), MOTION_BLUR * w))


def combine(spectral: np.ndarray, motion: np.ndarray) -> np.ndarray:
    """The spatiotemporal stand-in from its two cues: the spectral-residual map resized to the
    motion contrast's (h, w), each scaled to maximum 1, averaged; sum 1."""
    h, w = motion.shape[:2]
    sr = cv2.resize(np.asarray(spectral, np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
    return _normalise(sr / max(sr.max(), 1e-12) + motion / max(motion.max(), 1e-12))


def spatiotemporal(frame: np.ndarray, flow: np.ndarray) -> np.ndarray:
    """The spatiotemporal stand-in of a frame and the flow into it, at the flow's (h, w)."""
    return combine(spectral_residual(frame), motion_contrast(flow))


# --------------------------------------------------------------------------------------------
# predictors


@dataclass
class BottomUpPredictor:
    """A :class:`dreyeve.evaluation.protocol.Predictor` of one stand-in (``kind``: a key of
    :data:`STAND_INS`). The first request of a run computes the maps of every frame the protocol
    evaluates there (the flow of those frames in one pass) and keeps them until another run is
    asked for."""

    kind: str
    flow: FlowParams = field(default_factory=FlowParams)
    protocol: Protocol = field(default_factory=Protocol)
    name: str = ""
    version: str = field(init=False)
    _run: int | None = field(default=None, init=False, repr=False)
    _maps: dict[int, np.ndarray] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        if self.kind not in STAND_INS:
            raise ValueError(f"unknown bottom-up stand-in {self.kind!r}; known: "
                             f"{', '.join(STAND_INS)}")
        self.name = self.name or self.kind
        self.version = cache.make_key(code=(sys.modules[__name__],), kind=self.kind,
                                      flow=self.flow.as_dict())

    def maps(self, run: data.Run, frames: list[int]) -> dict[int, np.ndarray]:
        """frame -> (h, w) map for ``frames`` of ``run``; the spectral residual and the motion
        contrast of a run's frames are cached (:func:`cue_maps`), so the spatiotemporal
        stand-in reuses what the other two computed."""
        if self.kind == "spatiotemporal":
            sr = cue_maps(run, frames, "spectral_residual", self.flow)
            mc = cue_maps(run, frames, "motion_contrast", self.flow)
            return {f: combine(a, b) for f, a, b in zip(frames, sr, mc, strict=True)}
        return dict(zip(frames, cue_maps(run, frames, self.kind, self.flow), strict=True))

    def predict(self, run: data.Run, frame: int) -> np.ndarray:
        if run.number != self._run:
            self._maps = self.maps(run, list(self.protocol.frames(run.n_frames)))
            self._run = run.number
        if int(frame) not in self._maps:
            self._maps.update(self.maps(run, [int(frame)]))
        return self._maps[int(frame)]


#: The cues every stand-in is made of, each cached per run (:func:`cue_maps`).
CUES = ("spectral_residual", "motion_contrast")


def _cue_key(run: data.Run, frames: Sequence[int], kind: str, flow: FlowParams) -> str:
    """Cache key of :func:`cue_maps`: the roof video (name, size, modification time), the
    frames, the flow settings (motion contrast only) and this module's code."""
    video_path = run.file(data.GARMIN_VIDEO)
    stat = video_path.stat()
    return cache.make_key(code=(sys.modules[__name__],), kind=kind,
                          frames=[int(f) for f in frames],
                          video=f"{run.path.name}/{video_path.name}:{stat.st_size}:"
                                f"{stat.st_mtime_ns}",
                          flow=flow.as_dict() if kind == "motion_contrast" else None)


def cue_maps(run: data.Run, frames: Sequence[int], kind: str, flow: FlowParams) -> np.ndarray:
    """(N, h, w) float32 maps of one cue (``spectral_residual`` or ``motion_contrast``) for
    ``frames`` of ``run``, cached under ``data/cache/bottom_up/`` keyed by the roof video (name,
    size, modification time), the frames, the flow settings and this module's code."""
    frames = [int(f) for f in frames]
    key = _cue_key(run, frames, kind, flow)

    def compute() -> np.ndarray:
        if kind == "spectral_residual":
            return np.stack([spectral_residual(run.garmin_frame(f)) for f in frames])
        video = run.video(data.GARMIN_VIDEO)
        size = working_size((video.height, video.width), WORK_WIDTH)
        flows = run_flow(run, size, frames=frames, params=flow)
        return np.stack([motion_contrast(v) for v in flows])

    if kind not in CUES:
        raise ValueError(f"unknown cue {kind!r}")
    return cache.cached_array("bottom_up", key, compute, finite=True, dtype=np.float32)


def _cue_job(root: str, number: int, frames: list[int], flow: FlowParams) -> int:
    """Both cues of one run (a task of :func:`build_cue_maps`; idempotent, the cache writes
    each entry atomically)."""
    dataset = data.open_dataset(root)
    try:
        run = dataset.run(number)
        for kind in CUES:
            cue_maps(run, frames, kind, flow)
        run.close()
    finally:
        dataset.close()
    return number


def build_cue_maps(dataset: data.Dataset, flow: FlowParams, *, protocol: Protocol = Protocol(),
                   workers: int | None = None, progress: bool = False) -> list[int]:
    """Compute the cue maps missing from the cache for the frames ``protocol`` evaluates, one
    task per run on the parallel backend (:func:`dreyeve.study.parallel.map_jobs`; ``workers``
    None: one per core), so that the stand-ins' evaluation reads them. Most of the cost is the
    flow of each run (OpenCV's DIS barely uses a second thread), hence one process per run.

    Returns:
        The runs whose maps were computed (the others were cached).
    """
    jobs = []
    for number in protocol.select_runs(dataset):
        run = dataset.run(number)
        frames = list(protocol.frames(run.n_frames))
        if not all(cache.entry_file("bottom_up", _cue_key(run, frames, kind, flow),
                                    cache.NPY_CODEC).exists() for kind in CUES):
            jobs.append((str(dataset.root), number, frames, flow))
    done = list(map_jobs(_cue_job, jobs, workers=workers, desc="bottom-up cue maps",
                         progress=progress))
    return sorted(done)


def stand_in_predictors(flow: FlowParams) -> dict[str, BottomUpPredictor]:
    """Every stand-in of :data:`STAND_INS` as a predictor, by name."""
    return {kind: BottomUpPredictor(kind=kind, flow=flow) for kind in STAND_INS}


__all__ = ["CUES", "STAND_INS", "BottomUpPredictor", "build_cue_maps", "combine", "cue_maps", "motion_contrast", "planar_flow_residual",
           "spatiotemporal", "spectral_residual", "stand_in_predictors", "working_size"]
