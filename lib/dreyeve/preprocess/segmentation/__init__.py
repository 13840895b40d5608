"""Semantic segmentation sources of the segmentation branch (thesis Sec. 3.3.1).

The multi-branch model takes, per frame, 19 Cityscapes class probability maps in train-id order
(:data:`dreyeve.data.CITYSCAPES_CLASSES`); the original computed them with the Dilation-10
network, stored as 19x270x480 probabilities (dreyeve-dataset-and-protocol.md, section 5). No network weights are
available here, so every source follows one protocol, :class:`ProbabilitySource`, and
:func:`segmentation_source` picks one by name:

* ``oracle``: the synthetic world's truth labels (``ROOT/_truth/NN/labels.npz``) as one-hot
  probabilities; its :meth:`~OracleSource.labels` are the truth itself.
* ``degraded``: the truth degraded the way a real network errs (:func:`degrade`): small objects
  missed, plausible class pairs confused (:data:`CONFUSION_PAIRS`), class boundaries displaced
  and soft. Deterministic for a seed; the settings are a :class:`Degradation`.
* ``files``: per-frame probability files written by any segmenter, in the layout below.
* ``model``: a user-supplied segmenter run on the roof frames: a Python callable
  ``rgb (H, W, 3) uint8 -> (19, h, w) scores``, or a torch model (a TorchScript file read by
  ``torch.jit.load``, a ``torch.export`` ``.pt2`` file, or a loaded module); torch is imported
  only by this source, when it first runs a torch model.

Files layout (``files``; the same files the Fig. 3.9 analysis reads)::

    DIR/                     default ROOT/segmentation/
      NN/                    run, two digits (01..74)
        FFFFFF.npz           garmin frame, six digits, 0-based (000000 is the first frame)

Each ``.npz`` (``np.savez_compressed``; :func:`save_probabilities` writes one) holds exactly one
array, of shape (19, H, W) or (1, 19, H, W) (the original layout: (1, 19, 270, 480)), float16 or
float32 scores over the 19 train ids, any H and W.

Conventions:

* ``run``: a :class:`dreyeve.data.Run`, or a run number for the sources that read no video
  (oracle, degraded, files). Frames are 0-based garmin indices; sizes are (height, width) in
  pixels.
* ``probabilities`` returns (N, 19, H, W) float32 at the asked size, each pixel's 19 values
  summing to 1. Probabilities are resized per class with :func:`dreyeve.data.resize` (bilinear
  when enlarging, area averaging when shrinking, so that thin classes are not skipped by point
  sampling), then renormalised per pixel; labels are resized by nearest neighbour.
* Scores to probabilities (``scores="auto"``, files and model): an output is taken as
  probabilities when every value lies in [0, 1] and every pixel's 19 values sum to 1 within
  0.02 (float16 storage rounds); it is then renormalised. Otherwise it is taken as logits and a
  softmax over the class axis is applied. ``scores="probabilities"`` or ``"logits"`` forces one
  reading.
* ``version`` is a string that changes whenever a source's output would: it covers this package's
  code (:func:`dreyeve.study.cache.code_version`), the source's settings and a fingerprint of
  what it reads (truth or probability files: names, sizes, modification times; a model file: its
  bytes; a loaded torch module: its weights), taken once, on first access. A Python callable is
  known only by its qualified name, or by the ``version`` given with it.

The package's modules: :mod:`.interface` (the protocol, kinds, shared constants), :mod:`.arrays`,
:mod:`.degradation`, :mod:`.files` (the probability files), :mod:`.sources` (the four sources and
:func:`segmentation_source`) and :mod:`.quality` (mIoU against the truth); every public name is
importable from here.
"""

from __future__ import annotations

from .arrays import (
    area_weights,
    normalise_probabilities,
    one_hot,
    one_hot_resized,
    resize_labels,
    resize_probabilities,
    run_number,
    sample_labels,
    scores_to_probabilities,
)
from .degradation import (
    Degradation,
    absorb_small_objects,
    boundary_neighbours,
    component_areas,
    confused_partner,
    degrade,
    smooth_field,
)
from .files import (
    probability_file_path,
    read_probability_file,
    save_probabilities,
)
from .interface import (
    CONFUSION_PAIRS,
    DILATION10_SIZE,
    RENAMED_KINDS,
    SCORE_MODES,
    SEGMENTATION_DIR,
    SOURCE_KINDS,
    ProbabilitySource,
    RunLike,
)
from .quality import (
    confusion_matrix,
    iou_from_confusion,
    miou,
    quality_against_truth,
)
from .sources import (
    DegradedSource,
    FileSource,
    ModelSource,
    OracleSource,
    check_kind,
    segmentation_source,
)

__all__ = [
    "SEGMENTATION_DIR", "DILATION10_SIZE", "CONFUSION_PAIRS", "SOURCE_KINDS", "RENAMED_KINDS",
    "SCORE_MODES", "RunLike", "ProbabilitySource", "run_number", "one_hot", "one_hot_resized",
    "normalise_probabilities", "resize_probabilities", "area_weights",
    "resize_labels", "sample_labels", "scores_to_probabilities",
    "confusion_matrix", "iou_from_confusion", "miou", "Degradation", "smooth_field",
    "absorb_small_objects", "component_areas", "confused_partner", "boundary_neighbours",
    "degrade", "probability_file_path", "read_probability_file",
    "save_probabilities",
    "OracleSource", "DegradedSource", "FileSource", "ModelSource", "check_kind",
    "segmentation_source", "quality_against_truth",
]
