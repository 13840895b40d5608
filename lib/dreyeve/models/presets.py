"""Named architecture presets of the driver-attention models (thesis Secs. 3.2-3.3).

``paper`` is exactly the thesis's network (dreyeve-dataset-and-protocol.md, section 5): C3D widths 64, 128, 256,
256, 512, 512, a REFINE stack of 32, 16, 8 and 1 channels, 16-frame clips, 112x112 streams and a
448x448 refined output. ``fast`` is this project's cheaper variant (beyond the thesis): the same
C3D encoder on every second frame of the clip (8 of 16), half its convolution work.
``fast_dense`` is ``fast`` with the encoder's stride 4 instead of 8 (pool3 pools time only), so
small streams keep a coarse map near the thesis's 14 cells a side (12 at 48 px; about 1.6x the
encoder's work of ``fast`` at the default's width), in the multi-branch model and RMDN; Sec. 3.2's
network keeps the thesis's stride (:data:`dreyeve.models.coarse_fine.SEC_3_2_ENCODER_STRIDE`). ``separable`` is the variant tried first, (2+1)D depthwise-separable convolutions in place of every
3x3x3 one, also on every second frame; on the default synthetic world it trained worse than
``fast`` at the same steps (notebook 07 and the models issue's notes give the figures), so it is
kept only to compare.

The ``ci`` and ``default`` profiles use these presets with multipliers (``width`` scales every
channel count of the encoder and decoder; the stream sizes come from the clip loader's
``clip_*`` parameters), so they differ from ``paper`` only by parameters.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

#: Input channels of each modality: RGB, colour-coded flow, 19 Cityscapes class probabilities.
MODALITY_CHANNELS = {"rgb": 3, "flow": 3, "seg": 19}
#: Fewest channels a width multiplier leaves in a REFINE or decoder layer (see Preset.scaled).
MIN_HEAD_CHANNELS = 8


@dataclass(frozen=True)
class Preset:
    """Sizes of one architecture (channel counts before any ``width`` multiplier)."""

    name: str
    encoder: str  # "c3d" (3x3x3 convolutions) or "separable" ((2+1)D depthwise-separable)
    encoder_widths: tuple[int, ...] = (64, 128, 256, 256, 512, 512)  # conv1 .. conv4b
    refine_widths: tuple[int, ...] = (32, 16, 8)  # REFINE convolutions before the 1-channel one
    decoder_widths: tuple[int, ...] = (256, 128, 64, 32)  # Sec. 3.2 decoder (Fig. 3.11)
    clip_length: int = 16  # frames the loader serves per clip
    frame_stride: int = 1  # the encoder sees frames stride-1, 2*stride-1, ... of the clip
    stream_size: int = 112  # resized and cropped streams (px)
    full_size: int = 448  # last frame and refined output (px)
    #: multiplies the RGB and flow inputs (0..255 scale minus the training mean) before the first
    #: layer; 1 is the original's scale (which C3D's Sports-1M weights expect). Networks trained
    #: from scratch learn several times faster at 1/128 (measured on the ci world, see
    #: notebook 07), so the synthetic profiles set that.
    input_scale: float = 1.0
    #: spatial downsampling of the C3D encoder before pool4: 8 in the thesis (pool1-3 halve
    #: space), 4 where pool3 pools time only. At the thesis's 112-px streams 8 leaves a coarse
    #: map of 14 cells a side; at the synthetic profiles' 48-px streams it leaves 6, and even
    #: the world's own expected map scores below the mean training map through 8 x 8 cells
    #: (notebook 07's gap study), so ``fast_dense`` keeps 12. No layer or weight changes.
    encoder_stride: int = 8

    @property
    def frames_seen(self) -> int:
        return self.clip_length // self.frame_stride

    def scaled(self, width: float = 1.0, resolution: float = 1.0) -> Preset:
        """This preset with every channel count times ``width`` and the stream and full sizes
        times ``resolution`` (multiples of 8 for the streams). Encoder layers keep at least 1
        channel; the REFINE and decoder layers at least :data:`MIN_HEAD_CHANNELS`, because they
        are cheap (a few channels at the output's resolution) and a 1-channel REFINE cannot
        mix the coarse map with the frame's colours."""
        if width <= 0 or resolution <= 0:
            raise ValueError(f"width and resolution multipliers must be positive, got {width}, "
                             f"{resolution}")

        def channels(values: tuple[int, ...], floor: int = 1) -> tuple[int, ...]:
            return tuple(max(min(floor, v), round(v * width)) for v in values)

        stream = max(8, int(round(self.stream_size * resolution / 8)) * 8)
        return replace(self, encoder_widths=channels(self.encoder_widths),
                       refine_widths=channels(self.refine_widths, MIN_HEAD_CHANNELS),
                       decoder_widths=channels(self.decoder_widths, MIN_HEAD_CHANNELS),
                       stream_size=stream,
                       full_size=max(stream, int(round(self.full_size * resolution))))


PRESETS: dict[str, Preset] = {
    "paper": Preset(name="paper", encoder="c3d"),
    "fast": Preset(name="fast", encoder="c3d", frame_stride=2),
    "separable": Preset(name="separable", encoder="separable", frame_stride=2),
    "fast_dense": Preset(name="fast_dense", encoder="c3d", frame_stride=2, encoder_stride=4),
}


def get_preset(preset: str | Preset, *, width: float = 1.0, resolution: float = 1.0,
               input_scale: float | None = None) -> Preset:
    """A named preset (or a :class:`Preset` as it is), scaled by the multipliers, with
    ``input_scale`` when given."""
    if isinstance(preset, Preset):
        base = preset
    else:
        try:
            base = PRESETS[preset]
        except KeyError:
            raise ValueError(f"unknown model preset {preset!r}; known: "
                             f"{', '.join(PRESETS)}") from None
    if input_scale is not None:
        if not input_scale > 0:
            raise ValueError(f"input_scale must be positive, got {input_scale}")
        base = replace(base, input_scale=float(input_scale))
    if width == 1.0 and resolution == 1.0:
        return base
    return base.scaled(width, resolution)
