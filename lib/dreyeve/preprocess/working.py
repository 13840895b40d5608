"""The working resolution of the model inputs made from the roof frames at a smaller size: the
``degraded`` segmentation and the clip caches' optical flow are computed on the roof frames
shrunk, aspect ratio kept, to :data:`WORKING_SCALE` times the size they are then resized to
(never beyond the roof's own resolution), not at the roof's resolution.

With the default and ci clips (64 and 32 px) that is 128x228 and 64x114 px instead of 270x480;
the paper's clips (448 px) work at the roof's resolution, as before.
"""

from __future__ import annotations

#: How many times the output size (on its tighter axis) the working resolution keeps; 0: the
#: roof's own resolution always.
WORKING_SCALE = 2


def working_size(native: tuple[int, int], size: tuple[int, int],
                 scale: int = WORKING_SCALE) -> tuple[int, int]:
    """(height, width) at which frames of ``native`` (height, width) are processed for an
    output of ``size`` (height, width): ``native`` shrunk by the one factor that makes each
    axis at least ``scale`` times the output's, no larger than ``native`` (``native`` itself
    when ``scale`` is 0)."""
    height, width = int(native[0]), int(native[1])
    if scale < 0:
        raise ValueError(f"working scale must be non-negative, got {scale}")
    if scale == 0:
        return height, width
    factor = scale * max(int(size[0]) / height, int(size[1]) / width)
    if factor >= 1.0:
        return height, width
    return max(1, round(height * factor)), max(1, round(width * factor))
