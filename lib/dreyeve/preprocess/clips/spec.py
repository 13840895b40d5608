"""The clips' settings: the modalities and streams, :class:`ClipSpec` (conventions:
:mod:`dreyeve.preprocess.clips`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...data import (
    GARMIN_FPS,
)
from ..flow import FlowParams
from ..segmentation import SOURCE_KINDS
from ..working import WORKING_SCALE, working_size

#: The model's input modalities (branches), in the thesis's order.
MODALITIES = ("rgb", "flow", "seg")
#: The streams of a modality, and of the targets (``target_<stream>``).
INPUT_STREAMS = ("resized", "cropped", "last")
TARGET_STREAMS = ("resized", "cropped", "full")
#: The splits of :func:`split_samples`.
CLIP_SPLITS = ("train", "val", "test")
#: Thesis Sec. 3.3.3: "the 500 frames in the middle of each training sequence" (of
#: :data:`dreyeve.data.GARMIN_FRAMES_PER_RUN`) form the validation set.
VALIDATION_FRAMES_PER_RUN = 500
#: Cache kind (folder under ``data/cache/``) of the clip arrays and statistics.
CLIP_CACHE_KIND = "clips"
#: Distributions whose versions key the caches (they decode, resize and estimate the flow).
CLIP_CACHE_LIBRARIES = ("numpy", "opencv-python-headless")
#: Memory (bytes) one chunk of a cache build may hold per intermediate array.
BUILD_CHUNK_BYTES = 1 << 27





@dataclass(frozen=True)
class ClipSpec:
    """Sizes and settings of the clips; the defaults are the paper's (dreyeve-dataset-and-protocol.md, sec. 5).

    Sizes are the sides (px) of square images (height = width; the aspect ratio is not kept);
    ``stream_size <= precrop_size <= full_size``.
    """

    clip_length: int = 16  # frames per clip, the last one names the sample
    full_size: int = 448  # last frame and refined target
    precrop_size: int = 256  # the cropped stream is cut from frames of this size
    stream_size: int = 112  # resized and cropped streams
    modalities: tuple[str, ...] = MODALITIES  # branches whose inputs are served
    flow: FlowParams = field(default_factory=FlowParams)  # flow estimate of the flow branch
    segmentation_source: str = "degraded"  # kind of dreyeve.preprocess.segmentation source
    seed: int = 0  # crop offsets and mirroring: default_rng((seed, epoch, index))
    mirror_probability: float = 0.5  # training only
    statistics_step: int = int(GARMIN_FPS)  # flow channel means from every n-th frame
    working_scale: int = WORKING_SCALE  # flow and degraded seg at this x full_size (0: roof's)

    def __post_init__(self) -> None:
        for name in ("clip_length", "full_size", "precrop_size", "stream_size",
                     "statistics_step"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise ValueError(f"ClipSpec.{name} must be a positive integer, got {value!r}")
        scale = self.working_scale
        if isinstance(scale, bool) or not isinstance(scale, int | np.integer) or scale < 0:
            raise ValueError(f"ClipSpec.working_scale must be a non-negative integer, got "
                             f"{scale!r}")
        if not self.stream_size <= self.precrop_size <= self.full_size:
            raise ValueError(f"ClipSpec sizes must satisfy stream_size <= precrop_size <= "
                             f"full_size, got {self.stream_size}, {self.precrop_size}, "
                             f"{self.full_size}")
        modalities = tuple(self.modalities)
        unknown = [m for m in modalities if m not in MODALITIES]
        if unknown or not modalities or len(set(modalities)) != len(modalities):
            raise ValueError(f"ClipSpec.modalities must be distinct names among "
                             f"{', '.join(MODALITIES)}, got {self.modalities!r}")
        object.__setattr__(self, "modalities", modalities)
        if self.segmentation_source not in SOURCE_KINDS:
            raise ValueError(f"ClipSpec.segmentation_source must be one of "
                             f"{', '.join(SOURCE_KINDS)}, got {self.segmentation_source!r}")
        if not 0.0 <= self.mirror_probability <= 1.0:
            raise ValueError(f"ClipSpec.mirror_probability must be in [0, 1], got "
                             f"{self.mirror_probability}")
        if self.seed < 0:
            raise ValueError(f"ClipSpec.seed must be non-negative, got {self.seed}")

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> ClipSpec:
        """A spec from a profile's flat keys: ``clip_full_size``, ``clip_precrop_size``,
        ``clip_stream_size``, ``clip_segmentation_source`` and ``seed``; absent keys keep the
        paper's values."""
        names = {"clip_full_size": "full_size", "clip_precrop_size": "precrop_size",
                 "clip_stream_size": "stream_size",
                 "clip_segmentation_source": "segmentation_source", "seed": "seed"}
        return cls(**{field_name: params[key] for key, field_name in names.items()
                      if key in params})

    @property
    def sides(self) -> tuple[int, ...]:
        """The distinct working resolutions (px), largest first."""
        return tuple(sorted({self.full_size, self.precrop_size, self.stream_size},
                            reverse=True))

    def working_size(self, native: tuple[int, int]) -> tuple[int, int]:
        """(height, width) at which the flow and the ``degraded`` segmentation of roof frames
        of ``native`` (height, width) are computed: :func:`dreyeve.preprocess.working.
        working_size` for ``full_size`` (``native`` itself when ``working_scale`` is 0)."""
        return working_size(native, (self.full_size, self.full_size), self.working_scale)

    @property
    def crop_range(self) -> int:
        """Crop offsets are drawn from ``[0, crop_range)`` on each axis."""
        return max(self.precrop_size - self.stream_size, 1)

    @property
    def centre_crop(self) -> tuple[int, int]:
        """The (y, x) offsets of the cropped stream outside training."""
        offset = (self.precrop_size - self.stream_size) // 2
        return offset, offset

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)
