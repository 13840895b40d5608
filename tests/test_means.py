"""A run's means as the reader serves them, checked by value: the mean frame (read, or computed
from one frame a second when ``mean_frame.png`` is absent) and the mean fixation map."""

from __future__ import annotations

import cv2
import numpy as np

from dreyeve import data

#: The fixture's runs have 50 roof frames at 25 fps: one frame a second is frames 0 and 25.
SECOND_FRAMES = (0, 25)


def test_stored_mean_frame_is_the_png_in_rgb(release):
    run = data.open_dataset(release).run(1)
    stored = run.mean_frame()
    png = cv2.cvtColor(cv2.imread(str(run.path / data.MEAN_FRAME_FILE)), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(stored, png)
    assert stored.dtype == np.uint8 and stored.shape == (90, 160, 3)
    assert not np.array_equal(stored, png[..., ::-1])  # the channels differ: order is tested


def test_computed_mean_frame_is_the_mean_of_one_frame_a_second(release):
    run = data.open_dataset(release).run(1)
    (run.path / data.MEAN_FRAME_FILE).unlink()
    for size in (None, (45, 80)):
        computed = run.mean_frame(size)
        assert computed.dtype == np.uint8
        frames = np.stack([run.garmin_frame(i, size) for i in SECOND_FRAMES]).astype(np.float64)
        mean = frames.mean(axis=0)
        assert computed.shape == mean.shape
        # the mean of the frames it averages, within rounding, and rounded (not truncated):
        # measured mean signed error -0.005 (truncation: -0.24, half the pixels end in .5)
        assert np.abs(computed - mean).max() <= 0.5
        assert abs((computed - mean).mean()) < 0.05
        # and these inputs tell the rule apart: the mean of every frame, or the first frame
        # alone, is far from it (the scene moves: measured up to 123 and 128 levels apart)
        every = np.stack([f for _, f in run.garmin_frames(size=size)]).astype(np.float64)
        assert np.abs(computed - every.mean(axis=0)).max() > 5
        assert np.abs(computed - frames[0]).max() > 5


def test_mean_gt_is_the_png_and_the_mean_of_the_runs_maps(release):
    run = data.open_dataset(release).run(2)
    mean_gt = run.mean_gt()
    png = cv2.imread(str(run.path / data.MEAN_GT_FILE), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(mean_gt, png)
    assert mean_gt.dtype == np.uint8 and mean_gt.shape == (90, 160) and mean_gt.max() == 255
    # The fixture wrote it as 255 x the mean of the run's maps / its maximum: against the maps
    # as decoded (below the frame-index blocks of the top 6 rows) the mean difference is
    # 0.59 and the largest 6.0 levels (measured; JPEG and 8-bit rounding).
    maps = np.stack([m for _, m in run.saliency_frames()]).astype(np.float64).mean(axis=0)
    maps = 255 * maps / maps[6:].max()
    diff = np.abs(mean_gt.astype(np.float64) - maps)[6:]
    assert diff.mean() < 1.0 and diff.max() < 8.0
    small = run.mean_gt((45, 80))
    assert small.shape == (45, 80) and small.dtype == np.uint8
    area = cv2.resize(mean_gt, (80, 45), interpolation=cv2.INTER_AREA)
    assert np.abs(small.astype(int) - area.astype(int)).max() <= 1
