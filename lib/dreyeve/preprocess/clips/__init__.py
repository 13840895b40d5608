"""The 16-frame clips of the multi-branch model, served from per-run memory-mapped caches
(thesis Secs. 3.2.2 and 3.3.2, Alg. 1; dreyeve-dataset-and-protocol.md, sections 2 and 5).

A sample is the clip of ``clip_length`` (16) consecutive roof (garmin) frames named by its LAST
frame ``(run, frame)``; its target is the fixation map of that frame (``video_saliency.avi``).
Per modality (RGB, optical flow, semantic segmentation) a sample holds three streams:

* ``<m>_resized``: the clip, each frame resized to ``full_size`` (aspect not kept), then to
  ``stream_size``;
* ``<m>_cropped``: the clip resized to ``full_size``, then to ``precrop_size``, then cropped to
  ``stream_size`` at offsets ``(y, x)``, the SAME crop for every frame and every modality,
  offsets drawn uniformly from ``[0, precrop_size - stream_size)`` (the original's [0, 144));
* ``<m>_last``: the last frame at ``full_size``.

Inputs (float32 tensors (C, T, H, W), T = ``clip_length``, or 1 for ``_last``; time runs from
the oldest frame to the named one):

* ``rgb``: RGB 0..255 minus the mean frame of the training runs at that stream's resolution
  (the cropped stream subtracts the same crop of the mean frame). The mean frame is the average,
  over the training runs present, of each run's release ``mean_frame.png``
  (:meth:`dreyeve.data.Run.mean_frame`), resized through the same chain as the frames.
* ``flow``: the Middlebury colour coding (:func:`dreyeve.preprocess.flow.flow_to_colour`) of the
  flow (:func:`~dreyeve.preprocess.flow.run_flow`) into each frame, 0..255, minus each channel's
  mean over the training runs (one frame a second of each, ``statistics_step``) at that
  resolution. The flow is estimated on the roof frames shrunk to the spec's working resolution
  (:meth:`ClipSpec.working_size`: ``working_scale`` times ``full_size`` on the tighter axis,
  aspect kept, at most the roof's; :mod:`dreyeve.preprocess.working`). Vectors are kept in
  pixels of the roof video's own resolution, sampled on the clip grid (so a colour's hue is the direction in the camera's geometry, as in the original,
  which coded the flow before resizing the images), and every stream of a frame is normalised by
  the largest vector of that frame at ``full_size``. Colour = ``flow_to_colour(vectors,
  max_radius)`` of the cached float16 vectors, computed once for the caches, beside the coding
  of the x-negated vectors that mirrored samples use.
* ``seg``: the 19 Cityscapes class probabilities of the segmentation source
  (:func:`dreyeve.preprocess.segmentation.segmentation_source`), no mean subtraction; the
  ``degraded`` source degrades the truth at the same working resolution as the flow.

Targets (float32 (1, H, W), each normalised to sum 1; a crop that holds no fixation is all
zero): ``target_resized`` (``stream_size``), ``target_cropped`` (cropped exactly like the
inputs), ``target_full`` (``full_size``, the refined output's). Also ``run``, ``frame``, ``crop``
((y, x) offsets in pixels of ``precrop_size``) and ``mirrored``.

Augmentation, in training only: the crop offsets and, with probability ``mirror_probability``
(0.5), a horizontal mirror of every stream and target, drawn from
``numpy.random.default_rng((seed, epoch, index))``. The crop is taken first (offsets refer to
the un-mirrored frame), then mirrored; RGB is mirrored after its mean is subtracted; the flow
is mirrored as vectors (columns reversed, x negated: :func:`~dreyeve.preprocess.flow.mirror_flow`)
and then colour-coded (served from the cached coding of the x-negated vectors, columns
reversed: the same values). Validation and test samples are neither mirrored nor randomly cropped:
their cropped stream is the centre crop.

Splits (:func:`split_samples`): ``train``: the training runs' frames whose whole window lies
outside the run's validation frames; ``val``: the central :data:`VALIDATION_FRAMES_PER_RUN` of
:data:`dreyeve.data.GARMIN_FRAMES_PER_RUN` frames of each training run (frames 3500-3999 of a
7500-frame run), on runs of other lengths the same central share (``round(500 n / 7500)``
frames, at least one); ``test``: the test runs' frames of
:meth:`dreyeve.data.protocol.Protocol.frames` (15, 20, ...). Every split leaves out the
frames of ``missing_gt.txt`` and frames whose window would start before frame 0.

Caches (:func:`build_caches`), per run, one ``.npy`` per modality, array and resolution (each
frame decoded once, resized to ``full_size`` and from there to ``precrop_size`` and
``stream_size``; equal sizes share one array), under ``data/cache/clips/NN/``, opened with
``np.load(mmap_mode="r")``, shapes (N, H, W[, C]) for the run's N frames:

==================  ========  ====================================================================
array               dtype     content
==================  ========  ====================================================================
``rgb<S>``          uint8     RGB frames
``flow_colour<S>``  uint8     colour-coded flow
``flow_colour_``    uint8     colour coding of the x-negated vectors (a mirrored sample flips its
``mirrored<S>``               columns: :func:`~dreyeve.preprocess.flow.mirror_flow` then coding)
``flow_vectors<S>`` float16   flow vectors (u, v), pixels of the roof video's own resolution
``flow_radius``     float32   (N,) each frame's largest flow vector at ``full_size`` (the colour
                              normalisation)
``seg<S>``          uint8     19 class probabilities in steps of 1/255, each pixel's 19 values
                              summing to exactly 255 (largest-remainder rounding); half the disk
                              of float16 for an error of at most 1/255 per class
``target<S>``       uint8     fixation maps
==================  ========  ====================================================================

Each entry's key (:func:`dreyeve.study.cache.make_key`) holds the run, the array, its size and
``full_size``, the name, size and modification time of the input video it decodes, the flow
parameters and working resolution (flow) or the segmentation source's version (seg, which
names its working scale), and the code: the recursive code
version of the reader and of :mod:`dreyeve.preprocess.flow` and the source of this package; the
file name also covers the numpy and OpenCV versions (:data:`CLIP_CACHE_LIBRARIES`). An
array is written into a temporary file (``np.lib.format.open_memmap`` on a name of
:func:`dreyeve.study.atomic.atomic_path`) chunk by chunk and renamed when complete, so an interrupted build never leaves a file under the final name; an array
that exists and opens with its recorded shape is not rebuilt (a finished run costs nothing), and
temporary files of dead builds are removed.

The package's modules follow the stages: :mod:`.spec` (settings), :mod:`.splits`, :mod:`.images`
(resize, quantisation), :mod:`.entries` (cache entries and keys), :mod:`.build`,
:mod:`.statistics` and :mod:`.dataset` (:class:`ClipDataset` and the notebooks' views); every
public name is importable from here.
"""

from __future__ import annotations

from .build import (
    build_caches,
    build_run_cache,
    cache_bytes_per_frame,
    default_segmentation,
    flow_at_full_size,
    remove_stale_temporaries,
)
from .dataset import (
    ClipDataset,
    cache_size_table,
    modality_examples,
    target_centres,
)
from .entries import (
    ArrayEntry,
    RunCache,
    cache_code_version,
    run_cache,
)
from .images import (
    quantise_probabilities,
    resize_image,
)
from .spec import (
    BUILD_CHUNK_BYTES,
    CLIP_CACHE_KIND,
    CLIP_CACHE_LIBRARIES,
    CLIP_SPLITS,
    INPUT_STREAMS,
    MODALITIES,
    TARGET_STREAMS,
    VALIDATION_FRAMES_PER_RUN,
    ClipSpec,
)
from .splits import (
    split_samples,
    validation_frames,
)
from .statistics import (
    ClipStatistics,
    clip_statistics,
)

__all__ = [
    "MODALITIES", "INPUT_STREAMS", "TARGET_STREAMS", "CLIP_SPLITS", "VALIDATION_FRAMES_PER_RUN",
    "CLIP_CACHE_KIND", "CLIP_CACHE_LIBRARIES", "BUILD_CHUNK_BYTES", "ClipSpec",
    "validation_frames", "split_samples", "resize_image", "quantise_probabilities", "ArrayEntry",
    "cache_code_version", "RunCache", "run_cache", "remove_stale_temporaries", "flow_at_full_size",
    "build_run_cache", "default_segmentation", "cache_bytes_per_frame", "build_caches",
    "ClipStatistics", "clip_statistics", "ClipDataset", "target_centres", "cache_size_table",
    "modality_examples",
]
