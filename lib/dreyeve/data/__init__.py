"""The DR(eye)VE release as it is downloaded: reader, layout facts, sub-sequence rule, fixture
writer, and the reader of the synthetic world's truth folder.

``from dreyeve import data; ds = data.open_dataset(root)`` is the entry point; the names below are
re-exported from :mod:`dreyeve.data.reader` and :mod:`dreyeve.data.layout`.
"""

from .layout import *  # noqa: F403 (the release's constants)
from .layout import parse_runs
from .reader import (
    Dataset,
    DatasetError,
    DatasetFormatError,
    DatasetMissingError,
    Run,
    RunDesign,
    VideoReader,
    etg_index_per_garmin,
    open_dataset,
    read_design,
    read_gaze,
    read_missing_gt,
    read_speed_course,
    read_subsequences,
    resize,
    resolve_root,
)
from .subsequences import annotated_frame_counts, subsequence_mask

__all__ = [
    "Dataset", "DatasetError", "DatasetFormatError", "DatasetMissingError", "Run", "RunDesign",
    "VideoReader", "annotated_frame_counts", "etg_index_per_garmin", "open_dataset",
    "parse_runs", "read_design", "read_gaze", "read_missing_gt", "read_speed_course",
    "read_subsequences", "resize", "resolve_root", "subsequence_mask",
]
