"""Constants of the Space Variant Imaging System toolbox (SVIS, Geisler & Perry 2002) as the
DR(eye)VE perceptual experiment (thesis Sec. 3.4) called it; every other module of the room
reads them from here.

Two builds of the toolbox differ: the compiled 1.0.5 build that the experiment ran (5 pyramid
levels, an older "odd expand" upsampling) and the later public C++ source (8 levels, another odd
expand). Defaults throughout the room are the 1.0.5 build's, i.e. what the participants saw.
"""

from __future__ import annotations

#: Eccentricity (degrees) at which resolution halves (``svisresmap`` 'halfres').
HALFRES_DEG = 2.3
#: Horizontal visual angle (degrees) that the resolution map spans over the frame's columns
#: (``svisresmap`` 'maparc'), as the experiment set it.
MAPARC_DEG = 230.8
#: (height, width) of the frames the experiment foveated (1080x1920 resized by half).
FOVEATED_FRAME_SHAPE = (540, 960)
#: Fixations the experiment took from each attention map: its largest pixels.
TOP_FIXATIONS = 25
#: Largest value of a resolution map (full resolution) and of a blending mask (source only).
FULL = 255

#: Pyramid levels of the compiled 1.0.5 build (the experiment) and of the later public source.
LEVELS_1_0_5 = 5
LEVELS_SOURCE = 8
#: Upsampling variants: the 1.0.5 build's odd expand (on MATLAB's column-major buffers) and
#: the later source's; "symmetric" is this project's earlier reading of the 1.0.5 lines (the
#: odd/odd pixel averaged from its four edge neighbours, the same in either orientation),
#: which no build ran: kept only to show what the correction changed (notebook 10).
EXPAND_1_0_5 = "1.0.5"
EXPAND_SOURCE = "source"
EXPAND_SYMMETRIC = "symmetric"
EXPAND_VARIANTS = (EXPAND_1_0_5, EXPAND_SOURCE, EXPAND_SYMMETRIC)

#: Conversion of the resolution map to uint8: MATLAB's rounding (``svisresmap.m``, halves away
#: from zero) or the C++ ``CreateResmap``'s truncation.
ROUNDING_MATLAB = "matlab"
ROUNDING_TRUNCATE = "truncate"
ROUNDINGS = (ROUNDING_MATLAB, ROUNDING_TRUNCATE)

#: Blending inside the toolbox's runs of non-zero mask blocks, or at every pixel.
BLENDING_BLOCKS = "blocks"
BLENDING_DENSE = "dense"
BLENDINGS = (BLENDING_BLOCKS, BLENDING_DENSE)
#: Side (pixels, full resolution) of the toolbox's mask blocks at level 0; ``<< level`` above.
REGION_BLOCK_PX = 32

#: Gaussian scale of level 0's pass band; level l uses ``SIGMA_0 / 2**l``.
SIGMA_0 = 0.248
#: Contrast criterion that defines each level's critical frequency.
CRITERION = 0.5

#: Order of equal values in ``top_fixations``: MATLAB's stable sort over its column-major
#: index, or over the row-major (C) index.
TIES_COLUMN_MAJOR = "column-major"
TIES_ROW_MAJOR = "row-major"
TIE_ORDERS = (TIES_COLUMN_MAJOR, TIES_ROW_MAJOR)
#: Where ``top_fixations`` puts a fovea: one pixel right of and below each maximum, as the
#: original's 1-based index round trip did, or on the maximum itself.
OFFSET_MATLAB = "matlab"
OFFSET_NONE = "none"
OFFSETS = (OFFSET_MATLAB, OFFSET_NONE)

#: Kept-resolution statistics: the mean of R / 255 (thesis Sec. 3.4.3) or the original code's
#: per-pixel uint8 rounding of R / 255 (the share of pixels with R >= 128).
KEPT_MEAN = "mean"
KEPT_ROUNDED = "rounded"
KEPT_STATISTICS = (KEPT_MEAN, KEPT_ROUNDED)
