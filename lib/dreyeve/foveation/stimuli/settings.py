"""The stimuli's constants (sources, codecs, the manifest's columns) and their settings
(:class:`StimulusSettings`, a cache key)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ... import data
from ..constants import (
    BLENDING_BLOCKS,
    BLENDINGS,
    EXPAND_1_0_5,
    EXPAND_VARIANTS,
    FOVEATED_FRAME_SHAPE,
    LEVELS_1_0_5,
    TOP_FIXATIONS,
)
from ..validate import check_choice, check_shape

#: The three map sources of the experiment (G, P and C videoclips of thesis Sec. 3.4.1).
GROUND_TRUTH = "ground_truth"
PREDICTION = "prediction"
CENTRAL_BASELINE = "central_baseline"
SOURCES = (GROUND_TRUTH, PREDICTION, CENTRAL_BASELINE)
#: The thesis's letters for them.
SOURCE_LETTERS = {GROUND_TRUTH: "G", PREDICTION: "P", CENTRAL_BASELINE: "C"}
#: Codecs a stimulus can be encoded with (WebM), and their FourCC for OpenCV.
CODECS = {"vp8": "VP80", "vp9": "VP90"}
#: Clip length of the experiment: 40 s at 25 fps.
EXPERIMENT_CLIP_FRAMES = 1000
#: Stimulus clips the experiment sampled.
EXPERIMENT_CLIPS = 400
#: Columns of a stimulus manifest, in order.
MANIFEST_COLUMNS = ("clip_id", "run", "start", "frames", "source", "acting", "acting_frames",
                    "driver", "landscape", "time_of_day", "weather", "kept_resolution",
                    "held_frames", "file", "bytes")
MANIFEST_FILE = "manifest.csv"
SETTINGS_FILE = "settings.json"


@dataclass(frozen=True)
class StimulusSettings:
    """How the stimulus clips are chosen, foveated and encoded (a cache key: every field counts).

    Attributes:
        clips: clips in the pool (400 in the experiment).
        clip_frames: roof frames per clip (1000: 40 s at 25 fps in the experiment).
        acting_share: share of clips containing acting frames (one half).
        frame_size: (height, width) the frames are foveated and encoded at (540x960).
        fps: frame rate of the encoded clips (the roof camera's 25).
        codec: ``"vp8"`` or ``"vp9"`` (WebM).
        fixations: fixations taken from each map (25).
        map_step: a map every ``map_step`` frames, held in between (1: every frame).
        levels, expand, blending: the foveation build (:func:`~dreyeve.foveation.foveate`).
        seed: seed of the selection.
    """

    clips: int = EXPERIMENT_CLIPS
    clip_frames: int = EXPERIMENT_CLIP_FRAMES
    acting_share: float = 0.5
    frame_size: tuple[int, int] = FOVEATED_FRAME_SHAPE
    fps: float = data.GARMIN_FPS
    codec: str = "vp8"
    fixations: int = TOP_FIXATIONS
    map_step: int = 1
    levels: int = LEVELS_1_0_5
    expand: str = EXPAND_1_0_5
    blending: str = BLENDING_BLOCKS
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("clips", "clip_frames", "fixations", "map_step", "levels"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise ValueError(f"StimulusSettings.{name} must be a positive int, got {value!r}")
        if not 0.0 <= float(self.acting_share) <= 1.0:
            raise ValueError(f"StimulusSettings.acting_share must be in [0, 1], got "
                             f"{self.acting_share!r}")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"StimulusSettings.fps must be positive, got {self.fps!r}")
        object.__setattr__(self, "frame_size", check_shape(self.frame_size, "frame_size"))
        check_choice(self.codec, tuple(CODECS), "codec")
        check_choice(self.expand, EXPAND_VARIANTS, "expand")
        check_choice(self.blending, BLENDINGS, "blending")
