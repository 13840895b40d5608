"""Sec. 4.1: unsupervised vehicle re-identification across traffic cameras (Fig. 4.2).

Modules, in the order the study uses them:

* :mod:`.detect`: the sequences as the challenge wrote them (MOT layout: ``seqinfo.ini``,
  ``img1/``, ``roi.png``), detection inside each camera's ROI (the truth boxes with noise, misses
  and false alarms at stated rates; OpenCV background subtraction; or boxes from a MOT file)
  and the thesis's edge rule.
* :mod:`.track`: IoU association with a constant-velocity Kalman filter per tracklet.
* :mod:`.metrics`: tracking quality against the truth (MOTA, IDF1, identity switches, computed
  from their definitions: ``motmetrics`` is not in the lock) and retrieval quality (mAP, CMC).
* :mod:`.labels`: the tracklets' crops, the triplets of Fig. 4.3 (Eqs. 4.1-4.3) and the share of
  wrong labels the tracker's errors cause, measured against the truth.
* :mod:`.nets`: the embedding networks (a small CNN from scratch, the labelled substitute; a
  VGG-16 of torchvision's layout for a user's ImageNet state dict), the hinge loss (Eq. 4.4).
* :mod:`.train`: the triplet fit (Fig. 4.5) and the cached embeddings.
* :mod:`.match`: the median-frame representation (Fig. 4.6), the colour-histogram baseline,
  the thesis's threshold rule across locations (Eq. 4.5) and its challenge-like score.
* :mod:`.evaluate`: the comparison table with bootstrap intervals and the statements.
* :mod:`.plots`: the figures.

Conventions: boxes are MOT's ``left, top, width, height`` in 1-based pixels in tables, and
``(x0, y0, x1, y1)`` 0-based pixel corners inside the computations; a sequence is named
``L<location>_C<camera>``. The truth (``_truth/``) is read only by the evaluation and by the
supervised ceiling, never by the unsupervised pipeline.
"""

from __future__ import annotations

from .. import code_version as _room_version


def code_version() -> str:
    """Short hash of this room's source and of the rooms below it (figures excepted): the code
    part of every cache key of this room."""
    return _room_version("reid")
