"""Sec. 4.4: Warp and Learn, novel views of a vehicle from one image.

Modules, in the order the study uses them:

* :mod:`.geometry`: planar patches from the 2-D keypoints (Eq. 4.16), the appearance prior,
  the visibility model, the symmetry-aware homographies, warping and dewarping (Eqs. 4.19-4.20).
* :mod:`.data`: the world's turntable views at the chosen size in LAB, the family CADs (the
  medoids), their 2.5-D sketches rendered by pyvista, and the seeds of the image-completion
  network.
* :mod:`.nets`: the image-completion network (a small U-Net), the PatchGAN discriminator, the
  viewpoint-conditioned encoder-decoder (the pure-learning competitor) and the feature network
  trained from scratch on the world's renders (for the perceptual and Frechet distances).
* :mod:`.train`: the fits (self-supervised with the dewarping trick, the competitor on pairs,
  the feature network), cached by data, settings and code.
* :mod:`.metrics`: L1, SSIM, the perceptual distance, the Frechet distance.
* :mod:`.evaluate`: the novel views at Table 4.5's azimuths, the per-azimuth table with
  bootstrap intervals, the statements.
* :mod:`.plots`: the figures.

Conventions: images are square, ``S`` pixels a side; colour in OpenCV's 8-bit CIE-LAB scaled to
``[-1, 1]`` (``x / 127.5 - 1``) inside the networks, uint8 RGB outside; views are
(azimuth, elevation, distance factor) in the Pascal convention (azimuth 0 the front, 90 the
left side; distances multiples of the vehicle's length).
"""

from __future__ import annotations

from .. import code_version as _room_version


def code_version() -> str:
    """Short hash of this room's source and of the rooms below it (figures excepted): the code
    part of every cache key of this room."""
    return _room_version("novelview")
