"""Reader of the public DR(eye)VE release, in its layout, unchanged.

The layout (see ``shared/reference/dreyeve-dataset-and-protocol.md``, section 1)::

    ROOT/
      dr(eye)ve_design.txt      run  time_of_day  weather  landscape  driver  set  (tabs)
      subsequences.txt          run  start  end  type                             (tabs)
      missing_gt.txt            frames with no fixation map
      01/ ... 74/
        video_garmin.avi        roof-mounted camera, 25 fps
        video_etg.avi           eye-tracking-glasses scene camera, 30 fps
        video_saliency.avi      fixation maps, one per garmin frame
        etg_samples.txt         gaze samples at 60 Hz (one header line, spaces)
        speed_course_coord.txt  frame  speed  course  lat  lon                   (tabs)
        mean_frame.png, mean_gt.png

Its parts: :mod:`.text_files` (the text files), :mod:`.videos` (AVI chunks, the frame reader,
the one resize), :mod:`.runs` (a run folder, the release, :func:`open_dataset`) and
:mod:`.errors`; every public name is importable from here (and from :mod:`dreyeve.data`).

Conventions chosen here (and tested in ``tests/test_data_reader.py``):

* Every frame index this module returns or accepts is **0-based** (the first frame of a video
  is 0), the way ``etg_samples.txt`` already writes ``frame_gar``.
* ``subsequences.txt`` is read as **1-based, inclusive** frame numbers, the convention of the
  original metric code (which subtracts 1). :meth:`Dataset.subsequences` returns 0-based
  inclusive ``start``/``end``; pass ``subsequence_base=0`` to :func:`open_dataset` to read a file
  written with 0-based numbers instead. Ranges of one run may **overlap** (the reference gives no
  rule against it, and an error range ``e`` naturally lies inside an annotated stretch); every
  count and mask takes a frame once (:mod:`dreyeve.data.subsequences`). A range must end inside
  its run's roof video when the run folder is present.
* ``dr(eye)ve_design.txt`` must list each of the release's 74 runs exactly once.
* ``speed_course_coord.txt`` frame numbers must be consecutive integers starting at 0 or 1; the
  returned ``frame`` column is the 0-based garmin index (row order), and the base found in the file
  is kept in ``DataFrame.attrs["file_frame_base"]``. :meth:`Run.speed_course` requires one row per
  roof-video frame. Speed and course are required on every row: speed in
  [0, :data:`MAX_PLAUSIBLE_SPEED_KMH`] km/h, course in [0, 360) degrees; lat/lon are both empty
  (or ``NaN``) or both given, in [-90, 90] / [-180, 180]. An optional header line is
  recognised only as a first line made of names (every field starts with a letter or ``#`` and
  holds no ``.``).
* ``etg_samples.txt`` starts with exactly the header ``frame_etg frame_gar X Y event_type code``.
  Gaze ``x``/``y`` are in pixels of ``video_etg.avi`` as stored (960x720 in the real release),
  not bounded (the tracker may report points off the scene camera's frame); NaN coordinates
  (blinks, losses) stay NaN, infinite ones are errors. :meth:`Run.gaze` requires every
  ``frame_gar`` / ``frame_etg`` to be a frame of the roof / glasses video.
* Numbers in the text files are plain ASCII decimals (``12``, ``-3.5``, ``1e-3``); anything else
  Python's ``float`` would take (``1_000``, ``inf``, non-ASCII digits) is an error. Frame and run
  numbers are integers: ``7`` or, with the same value, ``7.0``; ``2.7``, ``1e3`` or ``NaN`` are
  errors. Fields are separated by tabs or spaces only (other control or non-ASCII blanks are
  errors). Lines end at ``\\n``, ``\\r\\n`` or ``\\r`` only; a leading UTF-8 byte-order mark is
  ignored; blank lines are skipped.
* Frame indices passed to this module's methods are Python or NumPy integers: a ``bool`` or any
  float, even ``3.0``, is a :class:`DatasetFormatError` naming the video (a run number of
  :meth:`Dataset.run`, a ``TypeError``); :meth:`VideoReader.read` takes negative indices from the
  end; ranges need ``0 <= start <= stop <= n_frames`` and ``step >= 1``.
* Colour frames are RGB ``uint8`` arrays of shape (height, width, 3); fixation-map frames are 2-D
  ``uint8`` arrays (height, width); ``size`` arguments are (height, width), two positive integers.
* Videos: in an AVI (RIFF) file the frames' chunks are located from the container (its ``idx1``
  index when the file has one, else by walking the ``movi`` lists, OpenDML ``AVIX`` parts
  included); a frame whose chunk is missing or cut short by the end of the file is an error, not
  data. For Motion-JPEG streams each frame's chunk must also hold a whole JPEG image (start- and
  end-of-image markers). Other codecs get the chunk check only, and other containers no check
  beyond OpenCV's own decoding failures; damage inside a chunk that a decoder conceals is not
  detected. A zero-length ("dropped") frame chunk is an error in a Motion-JPEG stream; in other
  streams it is counted as a frame, which may not match the decoder's numbering.

Malformed input raises :class:`DatasetFormatError` (a ``ValueError``) naming the file and, for text
files, the 1-based line number; missing files or folders raise :class:`DatasetMissingError` (a
``FileNotFoundError``) naming the path. Nothing is skipped silently.
"""

from .errors import DatasetError, DatasetFormatError, DatasetMissingError
from .runs import Dataset, Run, open_dataset, resolve_root
from .text_files import (
    MAX_PLAUSIBLE_SPEED_KMH,
    RunDesign,
    etg_index_per_garmin,
    read_design,
    read_gaze,
    read_missing_gt,
    read_speed_course,
    read_subsequences,
)
from .videos import AviFrameChunks, VideoReader, index_avi_frames, resize

__all__ = [
    "MAX_PLAUSIBLE_SPEED_KMH", "AviFrameChunks", "Dataset", "DatasetError", "DatasetFormatError",
    "DatasetMissingError", "Run", "RunDesign", "VideoReader", "etg_index_per_garmin",
    "index_avi_frames", "open_dataset", "read_design", "read_gaze", "read_missing_gt",
    "read_speed_course", "read_subsequences", "resize", "resolve_root",
]
