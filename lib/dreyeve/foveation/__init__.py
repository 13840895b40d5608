"""Foveation as the DR(eye)VE perceptual experiment ran it (thesis Sec. 3.4): an open equivalent
of the Space Variant Imaging System toolbox (SVIS) with the experiment's multi-fovea resolution
maps.

``foveate`` (``codec``) blurs a frame away from a set of fixations; ``resolution_map`` and
``kept_resolution`` (``resmap``) give the map and the share of resolution a frame keeps;
``top_fixations`` (``fixations``) takes the fixations from an attention map; ``stimuli`` makes
the experiment's foveated clips and their manifest; ``pyramid`` holds the
pyramid, the expand variants and the blending tables; ``constants`` the toolbox's constants,
``validate`` the argument checks and ``plots`` the figures.
Defaults reproduce the compiled 1.0.5 build the experiment used (5 levels, its odd expand on
MATLAB's column-major buffers), bit for bit.
"""

from .codec import foveate, foveate_map, variant_change
from .constants import (
    BLENDING_BLOCKS,
    BLENDING_DENSE,
    EXPAND_1_0_5,
    EXPAND_SOURCE,
    EXPAND_SYMMETRIC,
    LEVELS_1_0_5,
    LEVELS_SOURCE,
)
from .fixations import top_fixations
from .pyramid import blending_table, pyramid_shapes
from .resmap import (
    base_map,
    clip_kept_resolution,
    half_resolution_px,
    kept_resolution,
    resolution_map,
)
from .stimuli import (
    SOURCES,
    StimulusSet,
    StimulusSettings,
    kept_resolution_by_source,
    kept_resolution_ratio,
    make_stimuli,
    read_manifest,
    select_clips,
)

__all__ = [
    "BLENDING_BLOCKS", "BLENDING_DENSE", "EXPAND_1_0_5", "EXPAND_SOURCE", "EXPAND_SYMMETRIC",
    "LEVELS_1_0_5",
    "LEVELS_SOURCE", "SOURCES", "StimulusSet", "StimulusSettings", "base_map", "blending_table",
    "clip_kept_resolution", "foveate", "foveate_map", "half_resolution_px", "kept_resolution", "kept_resolution_by_source",
    "kept_resolution_ratio", "make_stimuli", "pyramid_shapes", "read_manifest",
    "resolution_map", "select_clips", "top_fixations", "variant_change",
]
