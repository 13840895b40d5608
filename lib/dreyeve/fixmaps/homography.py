"""Homographies between views by SIFT, ratio-test matching and RANSAC (OpenCV).

Defaults are the original pipeline's (dreyeve-dataset-and-protocol.md, section 3): SIFT on frames at half the
full 1080p resolution (at most 540 rows: a smaller video is used as it is), matches kept when
the best descriptor distance is below 1/1.5 of the second best (VLFeat's ratio 1.5), RANSAC on
Hartley-normalised coordinates with a 0.05 threshold in normalised units, p = 0.99, at most 1000
trials, then a least-squares refit on the inliers; a homography needs at least 8 inliers.

One deviation, for using OpenCV's well-tested RANSAC instead of a hand-written one: OpenCV scores
a hypothesis by the one-way transfer error ``|H p - q|`` rather than the symmetric transfer
error; in normalised units both sides have unit scale, so the threshold means the same.

**Matching by one matrix product.** OpenCV's SIFT descriptors hold 128 integers in [0, 255]
(stored as float32), so every dot product, norm and squared distance ``|a|^2 + |b|^2 - 2 a.b``
between two of them, and every partial sum on the way, is an integer below 2^24: a float32
matrix product computes them exactly, whatever the order of its sums. :func:`match_many` therefore finds, for the descriptors of several images at once (the
glasses frame and the earlier roof frames of a garmin frame), the nearest and second-nearest
descriptor of one image with a single product, and keeps the same matches in the same order as
OpenCV's brute-force ``knnMatch(k=2)`` followed by the ratio test (a tie between the two nearest
fails the test either way). It checks the integer property and falls back on
``cv2.BFMatcher`` for descriptors without it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class RegistrationParams:
    """Settings of one homography estimate (defaults: the original pipeline's)."""

    max_height: int = 540  # SIFT runs on frames at most this many rows tall (half of 1080p)
    ratio: float = 1 / 1.5  # Lowe ratio: best / second-best descriptor distance below this
    ransac_threshold: float = 0.05  # in Hartley-normalised units
    ransac_confidence: float = 0.99
    ransac_max_iters: int = 1000
    min_inliers: int = 8
    sift_features: int = 0  # 0 = OpenCV's default (no cap)
    #: Not in the original pipeline: CLAHE contrast equalisation of the grey image before SIFT,
    #: which rescues dark (night) frames. Off by default.
    equalise: bool = False

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class Features:
    """SIFT keypoints of one image, in the image's own pixel coordinates."""

    points: np.ndarray  # (K, 2) float32, (x, y) pixels of the input image
    descriptors: np.ndarray | None  # (K, 128) float32

    def __post_init__(self) -> None:
        self._squared_norms: np.ndarray | None = None

    @property
    def squared_norms(self) -> np.ndarray:
        """(K,) float32 ``|d|^2`` of each descriptor (computed once, on first use)."""
        if self._squared_norms is None:
            d = self.descriptors
            self._squared_norms = (np.zeros(0, np.float32) if d is None
                                   else np.einsum("ij,ij->i", d, d).astype(np.float32))
        return self._squared_norms


@dataclass(frozen=True)
class HomographyEstimate:
    """A homography from source to destination pixels, or None when the gate failed."""

    H: np.ndarray | None  # (3, 3) float64
    matches: int
    inliers: int

    @property
    def ok(self) -> bool:
        return self.H is not None


#: Where OpenCV's SIFT reports a feature, in pixels of the image it ran on, right of and below
#: the feature's centre in the pixel-centre convention (pixel ``i`` covers ``[i - 0.5, i + 0.5]``,
#: the convention of ``cv2.resize`` and of the synthetic world's truth), as if SIFT doubled the
#: image (its octave -1) by a resize whose pixel ``j`` samples ``j / 2 - 0.25`` and reported
#: ``j / 2``. :func:`detect` subtracts it. Measured on Gaussian blobs at known centres with
#: OpenCV 5.1: +0.25 px on both axes; ``tests/test_fixmaps.py`` re-measures it, so that an
#: OpenCV that reports centres fails there instead of biasing every point.
SIFT_POSITION_OFFSET = 0.25

_SIFT_CACHE: dict[int, cv2.SIFT] = {}
_CLAHE = cv2.createCLAHE(clipLimit=3.0, tileGridSize=(8, 8))


def _sift(n_features: int) -> cv2.SIFT:
    if n_features not in _SIFT_CACHE:
        _SIFT_CACHE[n_features] = cv2.SIFT_create(nfeatures=n_features)
    return _SIFT_CACHE[n_features]


def detect(image: np.ndarray, params: RegistrationParams = RegistrationParams()) -> Features:
    """SIFT keypoints and descriptors of an RGB or grey uint8 image.

    The image is shrunk to at most ``params.max_height`` rows for detection; the points are
    returned in the input image's pixel coordinates (pixel-centre convention: SIFT's own
    :data:`SIFT_POSITION_OFFSET` removed, then mapped back from the shrunk frame as
    ``cv2.resize`` mapped them there).
    """
    grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
    scale = min(1.0, params.max_height / grey.shape[0])
    if scale < 1.0:
        grey = cv2.resize(grey, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    if params.equalise:
        grey = _CLAHE.apply(grey)
    keypoints, descriptors = _sift(params.sift_features).detectAndCompute(grey, None)
    points = (cv2.KeyPoint_convert(keypoints).reshape(-1, 2).astype(np.float32) if keypoints
              else np.zeros((0, 2), np.float32))
    points -= np.float32(SIFT_POSITION_OFFSET)
    if scale < 1.0:
        points = (points + 0.5) / scale - 0.5
    return Features(points, descriptors)


_NO_MATCH = (np.zeros((0, 2), np.float32), np.zeros((0, 2), np.float32))


def _integer_descriptors(d: np.ndarray) -> bool:
    """Whether float32 descriptors hold integers in [0, 255] (OpenCV's SIFT: always), few
    enough per descriptor (128 for SIFT) that every squared distance and dot product stays
    below 2^24, where float32 holds integers exactly."""
    return bool(d.dtype == np.float32 and d.ndim == 2 and d.size
                and d.shape[1] * 2 * 255**2 < 2**24 and d.min() >= 0 and d.max() <= 255
                and np.array_equal(d, np.rint(d)))


def match(a: Features, b: Features, ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """Ratio-test matches between two feature sets: matched points (M, 2) of ``a`` and ``b``."""
    return match_many([a], b, ratio)[0]


def match_many(queries: list[Features], train: Features, ratio: float
               ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Ratio-test matches of each of ``queries`` against ``train``, as :func:`match` of each
    pair: per query set, matched points (M, 2) of the query and of ``train``, in the query's
    keypoint order (the matches of OpenCV's brute-force ``knnMatch(k=2)`` and the ratio test,
    found with one matrix product for all query sets; see the module docstring)."""
    out = [_NO_MATCH] * len(queries)
    usable = [i for i, q in enumerate(queries)
              if q.descriptors is not None and len(q.points) >= 2]
    if train.descriptors is None or len(train.points) < 2 or not usable:
        return out
    if not all(_integer_descriptors(queries[i].descriptors) for i in usable) or \
            not _integer_descriptors(train.descriptors):
        for i in usable:
            out[i] = _match_bf(queries[i], train, ratio)
        return out
    stacked = np.concatenate([queries[i].descriptors for i in usable])
    q_norms = np.concatenate([queries[i].squared_norms for i in usable])
    # squared distances, exact integers in float32: |q|^2 + |t|^2 - 2 q.t
    d2 = stacked @ train.descriptors.T
    d2 *= -2
    d2 += q_norms[:, None]
    d2 += train.squared_norms[None, :]
    rows = np.arange(len(d2))
    best = d2.argmin(axis=1)
    first = d2[rows, best]
    d2[rows, best] = np.inf
    second = d2.min(axis=1)
    # OpenCV's distances are float32 square roots; the test compares them as it does
    keep = np.sqrt(first) < ratio * np.sqrt(second).astype(np.float64)
    start = 0
    for i in usable:
        q = queries[i]
        sel = np.flatnonzero(keep[start: start + len(q.points)])
        out[i] = (q.points[sel].reshape(-1, 2), train.points[best[start + sel]].reshape(-1, 2))
        start += len(q.points)
    return out


def _match_bf(a: Features, b: Features, ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`match` by OpenCV's brute-force matcher (descriptors that are not SIFT's)."""
    pairs = cv2.BFMatcher(cv2.NORM_L2).knnMatch(a.descriptors, b.descriptors, k=2)
    good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < ratio * p[1].distance]
    src = np.array([a.points[m.queryIdx] for m in good], np.float32).reshape(-1, 2)
    dst = np.array([b.points[m.trainIdx] for m in good], np.float32).reshape(-1, 2)
    return src, dst


def normalisation(points: np.ndarray) -> np.ndarray:
    """Hartley's similarity: centroid to the origin, mean distance sqrt(2). (3, 3)."""
    centre = points.mean(axis=0)
    spread = np.sqrt(((points - centre) ** 2).sum(axis=1)).mean()
    s = np.sqrt(2) / spread if spread > 0 else 1.0
    return np.array([[s, 0, -s * centre[0]], [0, s, -s * centre[1]], [0, 0, 1]], np.float64)


def apply(H: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a homography to (N, 2) points (NaN rows stay NaN); a batch (N, 3, 3) applies
    one homography per point."""
    p = np.asarray(points, np.float64)
    homog = np.concatenate([p, np.ones((len(p), 1))], axis=1)
    if H.ndim == 3:
        out = np.einsum("nij,nj->ni", H, homog)
    else:
        out = homog @ H.T
    with np.errstate(invalid="ignore", divide="ignore"):
        return out[:, :2] / out[:, 2:3]


def estimate(src: np.ndarray, dst: np.ndarray,
             params: RegistrationParams = RegistrationParams()) -> HomographyEstimate:
    """Homography mapping ``src`` points onto ``dst`` points (pixels), with the quality gate."""
    n = len(src)
    if n < max(4, params.min_inliers):
        return HomographyEstimate(None, n, 0)
    t_src, t_dst = normalisation(src), normalisation(dst)
    src_n = apply(t_src, src).astype(np.float32)
    dst_n = apply(t_dst, dst).astype(np.float32)
    H_n, mask = cv2.findHomography(src_n, dst_n, cv2.RANSAC, params.ransac_threshold,
                                   maxIters=params.ransac_max_iters,
                                   confidence=params.ransac_confidence)
    if H_n is None or mask is None:
        return HomographyEstimate(None, n, 0)
    inliers = mask.ravel().astype(bool)
    if inliers.sum() < params.min_inliers:
        return HomographyEstimate(None, n, int(inliers.sum()))
    refit, _ = cv2.findHomography(src_n[inliers], dst_n[inliers], 0)  # least squares
    if refit is not None:
        H_n = refit
    H = np.linalg.inv(t_dst) @ H_n @ t_src
    return HomographyEstimate(H / H[2, 2], n, int(inliers.sum()))


def register(a: Features, b: Features,
             params: RegistrationParams = RegistrationParams()) -> HomographyEstimate:
    """Match two feature sets and estimate the homography from ``a``'s image to ``b``'s."""
    return register_many([a], b, params)[0]


def register_many(sources: list[Features], target: Features,
                  params: RegistrationParams = RegistrationParams()
                  ) -> list[HomographyEstimate]:
    """:func:`register` of each of ``sources`` onto ``target`` (one matching product)."""
    return [estimate(src, dst, params) for src, dst in match_many(sources, target, params.ratio)]
