"""Facts of the public DR(eye)VE release: file names, rates, sizes, value sets.

Every module of the project takes these from here (dreyeve-dataset-and-protocol.md, section 1). Sizes are
(height, width) in pixels.
"""

from __future__ import annotations

from typing import Any

DESIGN_FILE = "dr(eye)ve_design.txt"
SUBSEQUENCES_FILE = "subsequences.txt"
MISSING_GT_FILE = "missing_gt.txt"
GARMIN_VIDEO = "video_garmin.avi"
ETG_VIDEO = "video_etg.avi"
SALIENCY_VIDEO = "video_saliency.avi"
GAZE_FILE = "etg_samples.txt"
SPEED_FILE = "speed_course_coord.txt"
MEAN_FRAME_FILE = "mean_frame.png"
MEAN_GT_FILE = "mean_gt.png"

#: Folder the synthetic world writes beside the release with its truth (the real data has none).
TRUTH_DIR = "_truth"

#: Nominal rates of the release: roof camera (fps), glasses camera (fps), gaze samples (Hz).
GARMIN_FPS = 25.0
ETG_FPS = 30.0
GAZE_HZ = 60.0

#: Nominal per-run lengths and frame sizes (height, width) of the release.
GARMIN_FRAMES_PER_RUN = 7500
ETG_FRAMES_PER_RUN = 9000
GARMIN_SIZE = (1080, 1920)
ETG_SIZE = (720, 960)

#: How the released fixation maps (``video_saliency.avi``) were made (thesis Eq. 3.1, shared
#: reference section 3): the window of garmin frames whose gaze enters a map, centred on the
#: frame (thesis k = 25); the Gaussian's standard deviation in full-resolution (1080p) roof pixels,
#: the original code's sqrt(40) on a 1/5-scale grid (the thesis states sigma_s^2 = 200 instead:
#: :data:`dreyeve.thesis.SIGMA_STATED_PX`); values below ``MAP_CUTOFF`` of the maximum set to 0.
MAP_WINDOW_FRAMES = 25
SIGMA_FULL_RES_PX = (40.0 ** 0.5) * 5.0
MAP_CUTOFF = 1e-4

#: Run numbers of the release, and the split of the thesis (train 1-37, test 38-74).
RUNS = tuple(range(1, 75))
TRAIN_RUNS = tuple(range(1, 38))
TEST_RUNS = tuple(range(38, 75))

TIMES_OF_DAY = ("Morning", "Evening", "Night")
WEATHERS = ("Sunny", "Cloudy", "Rainy")
#: The order of thesis Table 3.5 (and alphabetical): every table and figure uses it.
LANDSCAPES = ("Countryside", "Downtown", "Highway")
DRIVERS = tuple(f"D{i}" for i in range(1, 9))
#: ``set`` column value of ``dr(eye)ve_design.txt`` -> split name used throughout the project.
SPLITS = {"training_set": "train", "test_set": "test"}
#: Split name -> the design file's spelling.
SET_NAMES = {split: name for name, split in SPLITS.items()}
#: Sub-sequence types: acting, inattentive, attentive-but-uninteresting, error.
SUBSEQUENCE_TYPES = ("k", "i", "u", "e")
SUBSEQUENCE_NAMES = {"k": "acting", "i": "inattentive", "u": "uninteresting", "e": "error"}
GAZE_EVENTS = ("Fixation", "Saccade", "Blink", "-")
#: The 19 Cityscapes classes in train-id order (segmentation labels, dreyeve-dataset-and-protocol.md sec. 5).
CITYSCAPES_CLASSES = (
    "road", "sidewalk", "building", "wall", "fence", "pole", "traffic light", "traffic sign",
    "vegetation", "terrain", "sky", "person", "rider", "car", "truck", "bus", "train",
    "motorcycle", "bicycle",
)

#: Environment variable naming the dataset root when no ``dataset_root`` is given.
ROOT_ENV_VAR = "DREYEVE_ROOT"


def parse_runs(value: Any) -> list[int]:
    """Run numbers from ``"all"``, a list of ints, or a string like ``"1-37"`` / ``"1,2,38"``.

    Raises:
        ValueError: for a malformed string or a run outside 1..74.
    """
    if value == "all":
        return list(RUNS)
    if isinstance(value, list | tuple):
        runs = [int(v) for v in value]
    else:
        runs = []
        for part in str(value).split(","):
            part = part.strip()
            if not part:
                continue
            try:
                if "-" in part:
                    lo, hi = part.split("-")
                    runs.extend(range(int(lo), int(hi) + 1))
                else:
                    runs.append(int(part))
            except ValueError:
                raise ValueError(f"bad run list {value!r}: {part!r} is not a run or a range "
                                 f"like 1-37") from None
    bad = [r for r in runs if r not in RUNS]
    if bad:
        raise ValueError(f"run(s) {bad} outside 1..74 in {value!r}")
    return runs
