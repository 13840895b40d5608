"""The stimuli of the perceptual experiment (thesis Sec. 3.4.1; dreyeve-dataset-and-protocol.md, section 7):
foveated clips of the test runs, each foveated with one map source, encoded as WebM, with a
manifest.

**Selection** (:func:`select_clips`). Clips are windows of ``clip_frames`` consecutive roof frames
of the test runs. A share ``acting_share`` (half) of them contain acting frames (frames inside a
``k`` sub-sequence): for each such clip a run is drawn with probability proportional to its number
of acting sub-sequences that a window can hold, one of those sub-sequences uniformly, and a start
uniformly among the windows that contain it whole (a sub-sequence longer than a window: the
windows inside it), so that start frames are weighted towards the sub-sequences. The other clips
avoid acting frames altogether: a run uniformly among those with such a window, then a start
uniformly among its acting-free windows. Each clip's map source is ``ground_truth`` (the
release's fixation map), ``prediction`` (a model's) or ``central_baseline`` (the mean training
map): uniform, as a balanced draw (within the acting and within the acting-free clips each source
gets a third, +-1, shuffled). Clip ids (``c0000``, ...) are given after shuffling all clips,
so an id reveals neither source nor acting.

**Foveation.** Every frame is resized to ``frame_size`` (540x960 in the experiment), its map
(resized alike) gives the :func:`~dreyeve.foveation.top_fixations` (25), and
:func:`~dreyeve.foveation.foveate_map` blurs the frame with their resolution map; the frame's
:func:`~dreyeve.foveation.kept_resolution` is recorded, the clip's is their mean
(:func:`~dreyeve.foveation.clip_kept_resolution`). Maps are taken every ``map_step`` frames and
held in between (1: every frame, as the experiment did). A map with no positive value (a frame
without ground truth) keeps the fixations of the nearest earlier frame that had some (or the
nearest later one at a clip's start); so does a frame the predictor has no map for (it raises
``LookupError``, as a model predicting only the protocol's samples does). The manifest counts
these ``held_frames``.

**Encoding.** WebM through OpenCV's FFmpeg back end: VP8 (libvpx) by default, VP9 on request
(Chromium decodes both, not H.264); :func:`available_codecs` says which this machine writes.

**Cache.** A stimulus set lives in ``data/stimuli/<key>/``, the key covering the dataset, the
settings, the two predictors' names and versions, and the code. Each clip is written atomically
(video, then its ``<clip>.json`` record with the file's size and SHA-256): a clip with a record
matching its file is done, so an interrupted run resumes with the missing clips. The set is
complete when ``manifest.csv`` exists (written last, atomically), with one row per clip:
``clip_id, run, start, frames, source, acting, acting_frames, driver, landscape, time_of_day,
weather, kept_resolution, held_frames, file, bytes``.

**Modules** (one per part of the recipe): :mod:`.settings` (constants, :class:`StimulusSettings`),
:mod:`.selection`, :mod:`.sources` (maps and fixations), :mod:`.webm` (encoding), :mod:`.clip`
(one clip), :mod:`.stimulus_set` (the cached set and its manifest), :mod:`.summaries` (kept
resolution), :mod:`.speed` and :mod:`.profile` (a params profile's set; the trained model's
predictor is passed in by the caller, notebook 10). Everything is exported here.
"""


from .clip import (
    make_clip,
)
from .profile import (
    CENTRAL_PREDICTOR,
    MODEL_PREDICTION,
    PREDICTION_STAND_INS,
    PROFILE_KEYS,
    demo_stimuli,
    profile_predictors,
    profile_stimulus_set,
    settings_from_params,
    source_examples,
)
from .selection import (
    balanced_sources,
    run_windows,
    select_clips,
    test_runs,
)
from .settings import (
    CENTRAL_BASELINE,
    CODECS,
    EXPERIMENT_CLIP_FRAMES,
    EXPERIMENT_CLIPS,
    GROUND_TRUTH,
    MANIFEST_COLUMNS,
    MANIFEST_FILE,
    PREDICTION,
    SETTINGS_FILE,
    SOURCE_LETTERS,
    SOURCES,
    StimulusSettings,
)
from .sources import (
    clip_fixations,
    empty_map,
    ground_truth_predictor,
    map_or_none,
    predictor_id,
    release_map,
)
from .speed import (
    BUILDS,
    foveation_speed,
    speed_frames,
)
from .stimulus_set import (
    StimulusSet,
    make_stimuli,
    read_manifest,
    stimulus_key,
    stimulus_root,
    write_manifest,
)
from .summaries import (
    kept_resolution_by_source,
    kept_resolution_ratio,
    paired_kept_resolution,
)
from .webm import (
    WebmWriter,
    available_codecs,
    encode_webm,
    read_webm,
)

__all__ = [
    "BUILDS", "CENTRAL_BASELINE", "CENTRAL_PREDICTOR", "CODECS", "EXPERIMENT_CLIPS",
    "EXPERIMENT_CLIP_FRAMES", "GROUND_TRUTH", "MANIFEST_COLUMNS", "MANIFEST_FILE",
    "MODEL_PREDICTION", "PREDICTION", "PREDICTION_STAND_INS", "PROFILE_KEYS", "SETTINGS_FILE",
    "SOURCES", "SOURCE_LETTERS", "StimulusSet", "StimulusSettings", "WebmWriter",
    "available_codecs", "balanced_sources", "clip_fixations", "demo_stimuli", "empty_map",
    "encode_webm", "foveation_speed", "ground_truth_predictor", "kept_resolution_by_source",
    "kept_resolution_ratio", "make_clip", "make_stimuli", "map_or_none",
    "paired_kept_resolution", "predictor_id", "profile_predictors", "profile_stimulus_set",
    "read_manifest", "read_webm", "release_map", "run_windows", "select_clips",
    "settings_from_params", "source_examples", "speed_frames", "stimulus_key", "stimulus_root",
    "test_runs", "write_manifest",
]
