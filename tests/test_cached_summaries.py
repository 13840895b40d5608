"""The summaries that notebooks 04, 06-10 compute from many frames are cached: a second call with
the same inputs computes nothing and gives the same values; a changed input computes again."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from dreyeve import data
from dreyeve.analysis import attention
from dreyeve.analysis.segmentation import SegmentationSource
from dreyeve.evaluation import protocol
from dreyeve.experiments import summaries
from dreyeve.experiments.model_analysis import semantics
from dreyeve.foveation import stimuli

from conftest import tiny_world_with_private_data

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def world(_pristine_tiny_world, tmp_path_factory):
    with tiny_world_with_private_data(_pristine_tiny_world,
                                      tmp_path_factory.mktemp("cached_summaries")) as world:
        yield world


class _ShiftedReleasePredictor:
    """The release's own map of each test sample (frames 15, 20, ... of run 38), rolled
    ``shift`` pixels to the right, with a floor: a predictor whose ``version`` names the shift,
    counting the maps it computes."""

    name = "shifted_release"

    def __init__(self, root, shift: int):
        self.root, self.shift, self.version, self.calls = root, shift, f"shift={shift}", 0

    def predict(self, run: data.Run, frame: int) -> np.ndarray:
        self.calls += 1
        return np.roll(run.saliency_frame(frame).astype(np.float32), self.shift, axis=1) + 1e-3

    def predict_run(self, number: int, frames=None) -> dict[int, np.ndarray]:
        run = data.open_dataset(self.root).run(number)
        return {f: self.predict(run, f) for f in protocol.Protocol().frames(run.n_frames)}


def test_speed_range_maps_are_cached_by_the_predictor_s_version(world):
    ds = world["dataset"]
    size = (18, 32)
    predictor = _ShiftedReleasePredictor(world["root"], 0)
    pred, gt, table = summaries.speed_range_maps(ds, predictor, size=size)
    assert predictor.calls > 0 and table["frames"].sum() > 0
    assert pred.shape == gt.shape == (len(table), *size)
    predictor.calls = 0
    again = summaries.speed_range_maps(ds, predictor, size=size)
    assert predictor.calls == 0
    assert np.array_equal(again[0], pred) and np.array_equal(again[1], gt)
    pd.testing.assert_frame_equal(again[2], table)
    shifted = _ShiftedReleasePredictor(world["root"], 3)  # another version: computed
    moved = summaries.speed_range_maps(ds, shifted, size=size)
    assert shifted.calls > 0 and not np.array_equal(moved[0], pred)
    assert np.array_equal(moved[1], gt)
    assert summaries.speed_range_maps(ds, predictor, size=(9, 16))[0].shape[1:] == (9, 16)


def test_attention_data_is_cached_by_every_argument(world, monkeypatch):
    ds = world["dataset"]
    labels = SegmentationSource("oracle", ds.root)
    first = attention.collect(ds, size=(18, 32), frame_step=5, segmentation=labels)
    assert len(first.frames) > 0 and first.class_counts.sum() > 0
    computed = []
    real = attention._collect
    monkeypatch.setattr(attention, "_collect",
                        lambda *a, **k: computed.append(1) or real(*a, **k))
    again = attention.collect(ds, size=(18, 32), frame_step=5, segmentation=labels)
    assert computed == []
    pd.testing.assert_frame_equal(again.frames, first.frames)
    assert np.array_equal(again.bin_maps, first.bin_maps)
    assert np.array_equal(again.class_counts, first.class_counts)
    assert all(np.array_equal(again.run_maps[n], first.run_maps[n]) for n in first.run_maps)
    other = attention.collect(ds, size=(18, 32), frame_step=10, segmentation=labels)
    assert computed == [1] and len(other.frames) < len(first.frames)
    attention.collect(ds, size=(18, 32), frame_step=5)  # without labels: another entry
    assert computed == [1, 1]


def test_the_semantic_pass_is_cached_by_predictor_and_segmentation(world):
    ds = world["dataset"]
    labels = SegmentationSource("oracle", ds.root)
    predictor = _ShiftedReleasePredictor(world["root"], 0)
    first = semantics.semantic_pass(ds, predictor, labels, size=(18, 32))
    assert predictor.calls > 0 and first.frames > 0 and first.prediction.sum() > 0
    predictor.calls = 0
    again = semantics.semantic_pass(ds, predictor, labels, size=(18, 32))
    assert predictor.calls == 0 and again.frames == first.frames
    assert np.array_equal(again.prediction, first.prediction)
    assert np.array_equal(again.true_gaze, first.true_gaze)
    pd.testing.assert_frame_equal(again.drivers, first.drivers)
    semantics.semantic_pass(ds, predictor, labels, size=(18, 32), frame_step=2)
    assert predictor.calls > 0  # another frame step: computed


def test_paired_kept_resolution_is_cached_by_the_clips_and_predictors(world):
    ds = world["dataset"]
    calls = []

    def centre(run, frame):
        calls.append(frame)
        m = np.zeros((27, 48), np.float32)
        m[10:17, 20:28] = 1
        return m

    predictors = {stimuli.GROUND_TRUTH: stimuli.ground_truth_predictor(),
                  stimuli.CENTRAL_BASELINE: protocol.FunctionPredictor("centre", centre, "1")}
    manifest = pd.DataFrame({"clip_id": ["a", "b"], "run": [38, 38], "start": [15, 22],
                             "frames": [10, 10]})
    first = stimuli.paired_kept_resolution(ds, manifest, predictors, size=(27, 48), step=5)
    assert calls and list(first.columns) == list(predictors)
    assert first.notna().all().all()
    calls.clear()
    again = stimuli.paired_kept_resolution(ds, manifest, predictors, size=(27, 48), step=5)
    assert calls == []
    pd.testing.assert_frame_equal(again, first)
    longer = manifest.assign(frames=[12, 10])
    stimuli.paired_kept_resolution(ds, longer, predictors, size=(27, 48), step=5)
    assert calls  # other clips: computed
