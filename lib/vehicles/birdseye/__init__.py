"""Sec. 4.2: mapping vehicles seen by a dashboard camera into a bird's-eye occupancy map.

Modules, in the order the study uses them:

* :mod:`.pairs`: the pairs (frontal box and crop, bird's-eye box) from the SVA rig of
  :mod:`vehicles.scenes.sva`, read through the released list format, with the world's truth
  beside for evaluation only; the splits by run.
* :mod:`.postprocess`: Sec. 4.2.2's discriminator f(e(t)) (Eq. 4.7), a rule-based filter of
  unreliable boxes, and its precision and recall against the truth.
* :mod:`.metrics`: Table 4.2's box metrics (IoU, centroid distance, height, width and
  aspect-ratio errors, Eq. 4.9).
* :mod:`.baselines`: Sec. 4.2.4's homography and grid models.
* :mod:`.nets`: SDPN (Fig. 4.10), the parameter-matched MLP, the appearance branches (a small
  CNN trained from scratch, the substitute; a ResNet50 of torchvision's layout for a user's
  ImageNet state dict).
* :mod:`.train`: the fit (MSE on coordinates in [-1, 1], Adam), the cached predictions.
* :mod:`.evaluate`: Table 4.2 with bootstrap intervals, Fig. 4.11's distance bins, the split by
  family and orientation, the statements.
* :mod:`.plots`: the figures.

Conventions: boxes are ``(x_min, y_min, x_max, y_max)``; in the data, fractions of their frame
(``[0, 1]``, the released format's); networks predict ``[-1, 1]`` (``2 * fraction - 1``); the
metrics take pixels of the thesis's 1920x1080 bird's-eye frame (:data:`THESIS_FRAME`) unless told
otherwise.
"""

from __future__ import annotations

from .. import code_version as _room_version

#: The thesis's frames, pixels (width, height): the unit of Table 4.2's centroid distance.
THESIS_FRAME: tuple[int, int] = (1920, 1080)


def code_version() -> str:
    """Short hash of this room's source and of the rooms below it (figures excepted): the code
    part of every cache key of this room."""
    return _room_version("birdseye")
