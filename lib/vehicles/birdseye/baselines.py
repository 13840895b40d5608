"""Sec. 4.2.4's geometric baselines (l.1110-1114), on boxes in fractions of their frames.

* :class:`HomographyModel` ("homo"): one homography fitted by least squares (reprojection
  error) to the correspondences between the **bottom corners** of the frontal boxes and of the
  bird's-eye boxes of the training set (the image-bottom corners, ``y_max``, of both: our
  reading, the thesis does not say which). A prediction projects the two frontal bottom corners:
  their x span is the box's, their mean y its bottom; the height is the training boxes' mean
  (it cannot come from the projection).
* :class:`GridModel` ("grid"): both frames quantised into a regular grid (the thesis: 108x192
  cells on 1080x1920, a 10x quantisation along both axes). Every frontal cell holds a discrete
  distribution over the bird's-eye cells, counted from the training boxes' **top-left and
  bottom-right** corners (each box pair adds a TL -> TL and a BR -> BR sample to the frontal
  cell of its corner). A prediction samples, for each frontal corner, a bird's-eye cell from
  its cell's distribution (seeded) and takes the cell's centre. A frontal cell no training
  corner fell in borrows the distribution of the nearest one that has samples (``fallback=
  "nearest"``; ``"global"``: the distribution of every training corner of the same kind).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .metrics import ordered


def bottom_corners(boxes: np.ndarray) -> np.ndarray:
    """``(N, 4)`` boxes -> ``(2N, 2)`` points: (x_min, y_max) of every box, then (x_max, y_max)."""
    b = np.asarray(boxes, dtype=float)
    return np.concatenate([b[:, [0, 3]], b[:, [2, 3]]])


def apply_homography(h: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``(N, 2)`` points mapped by the 3x3 homography ``h`` (homogeneous division)."""
    p = np.c_[np.asarray(points, dtype=float), np.ones(len(points))] @ h.T
    return p[:, :2] / p[:, 2:3]


@dataclass
class HomographyModel:
    """The "homo" baseline (module docstring). Fitted by :meth:`fit`.

    Attributes:
        h: the 3x3 homography, frontal fractions -> bird's-eye fractions.
        mean_height: the training bird's-eye boxes' mean height (fraction of the frame).
    """

    h: np.ndarray | None = None
    mean_height: float = 0.0

    def fit(self, frontal: np.ndarray, birdeye: np.ndarray) -> HomographyModel:
        """Least squares on the bottom corners: OpenCV's all-points fit (DLT, then
        Levenberg-Marquardt on the reprojection error)."""
        import cv2

        src = bottom_corners(frontal).astype(np.float64)
        dst = bottom_corners(birdeye).astype(np.float64)
        h, _ = cv2.findHomography(src, dst, 0)
        if h is None:
            raise ValueError("the homography fit failed (degenerate correspondences)")
        self.h = h / h[2, 2]
        b = np.asarray(birdeye, dtype=float)
        self.mean_height = float((b[:, 3] - b[:, 1]).mean())
        return self

    def predict(self, frontal: np.ndarray) -> np.ndarray:
        """``(N, 4)`` frontal boxes (fractions) -> ``(N, 4)`` bird's-eye boxes (fractions)."""
        if self.h is None:
            raise RuntimeError("fit the model first")
        n = len(frontal)
        p = apply_homography(self.h, bottom_corners(frontal))
        left, right = p[:n], p[n:]
        bottom = (left[:, 1] + right[:, 1]) / 2
        return np.stack([np.minimum(left[:, 0], right[:, 0]), bottom - self.mean_height,
                         np.maximum(left[:, 0], right[:, 0]), bottom], axis=1)


@dataclass
class GridModel:
    """The "grid" baseline (module docstring).

    Attributes:
        rows, cols: cells along y and x, the same for both frames.
        seed: seed of the sampling at prediction.
        fallback: ``"nearest"`` or ``"global"``, for frontal cells without training corners.
        counts: frontal cell -> (bird's-eye cells, counts), filled by :meth:`fit`.
    """

    rows: int
    cols: int
    seed: int = 0
    fallback: str = "nearest"
    counts: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    global_counts: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    def cell(self, points: np.ndarray) -> np.ndarray:
        """``(N, 2)`` points (fractions) -> ``(N,)`` flat cell indices ``row * cols + col``."""
        p = np.asarray(points, dtype=float)
        c = np.clip(np.floor(p[:, 0] * self.cols), 0, self.cols - 1).astype(int)
        r = np.clip(np.floor(p[:, 1] * self.rows), 0, self.rows - 1).astype(int)
        return r * self.cols + c

    def centre(self, cells: np.ndarray) -> np.ndarray:
        """``(N,)`` flat cell indices -> ``(N, 2)`` their centres (fractions)."""
        cells = np.asarray(cells)
        return np.stack([(cells % self.cols + 0.5) / self.cols,
                         (cells // self.cols + 0.5) / self.rows], axis=1)

    @staticmethod
    def _tally(keys: np.ndarray, values: np.ndarray) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        pairs, n = np.unique(np.stack([keys, values], axis=1), axis=0, return_counts=True)
        out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for key in np.unique(pairs[:, 0]):
            sel = pairs[:, 0] == key
            out[int(key)] = (pairs[sel, 1], n[sel])
        return out

    def fit(self, frontal: np.ndarray, birdeye: np.ndarray) -> GridModel:
        f, b = np.asarray(frontal, dtype=float), np.asarray(birdeye, dtype=float)
        f_tl, f_br = self.cell(f[:, :2]), self.cell(f[:, 2:])
        b_tl, b_br = self.cell(b[:, :2]), self.cell(b[:, 2:])
        self.counts = self._tally(np.r_[f_tl, f_br], np.r_[b_tl, b_br])
        for kind, cells in (("tl", b_tl), ("br", b_br)):
            values, n = np.unique(cells, return_counts=True)
            self.global_counts[kind] = (values, n)
        return self

    def density(self, cell: int) -> tuple[np.ndarray, np.ndarray]:
        """The distribution of frontal ``cell`` over bird's-eye cells: (cells, probabilities);
        empty arrays where no training corner fell in it."""
        if cell not in self.counts:
            return np.zeros(0, int), np.zeros(0)
        cells, n = self.counts[cell]
        return cells, n / n.sum()

    def _source(self, cell: int, kind: str) -> tuple[np.ndarray, np.ndarray]:
        if cell in self.counts:
            return self.counts[cell]
        if self.fallback == "global":
            return self.global_counts[kind]
        seen = np.fromiter(self.counts, dtype=int)
        d = np.hypot(seen // self.cols - cell // self.cols, seen % self.cols - cell % self.cols)
        return self.counts[int(seen[np.lexsort((seen, d))[0]])]

    def predict(self, frontal: np.ndarray, seed: int | None = None) -> np.ndarray:
        """``(N, 4)`` frontal boxes (fractions) -> ``(N, 4)`` bird's-eye boxes (fractions),
        ordered; each corner sampled from its cell's distribution."""
        if not self.counts:
            raise RuntimeError("fit the model first")
        rng = np.random.default_rng(self.seed if seed is None else seed)
        f = np.asarray(frontal, dtype=float)
        out = np.empty((len(f), 4))
        for k, (kind, cells) in enumerate((("tl", self.cell(f[:, :2])),
                                           ("br", self.cell(f[:, 2:])))):
            picked = np.empty(len(cells), dtype=int)
            for i, c in enumerate(cells):
                values, n = self._source(int(c), kind)
                picked[i] = values[rng.choice(len(values), p=n / n.sum())]
            out[:, 2 * k:2 * k + 2] = self.centre(picked)
        return ordered(out)[0]
