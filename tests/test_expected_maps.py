"""The ceiling of notebook 09: the synthetic driver model's expected maps, drawn by
dreyeve.synth.expected, read by dreyeve.data.truth and served by
dreyeve.experiments.model_analysis.ExpectedMapPredictor. Draw 0 is the release's own gaze; the
mean of other draws is written once, redrawn when its settings or the world change, refused when
stale, and scores through the harness as the writer measured it."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from dreyeve import synth
from dreyeve.data import truth
from dreyeve.evaluation import protocol
from dreyeve.experiments import model_analysis
from dreyeve.synth.driver import gaze_stream

from conftest import tiny_world_with_private_data

RUN = 38  # the tiny world's test run (40 frames)


@pytest.fixture
def world(_pristine_tiny_world, tmp_path):
    with tiny_world_with_private_data(_pristine_tiny_world, tmp_path) as world:
        yield world


def _resimulate(root, draw: int):
    meta = truth.load_meta(root, RUN)
    motion = synth.simulate_motion(RUN, meta["frames"], meta["seed"])
    return synth.simulate_gaze(synth.build_world(motion, meta["seed"]), meta["seed"],
                               tuple(meta["roof_size"]), draw=draw)


def _sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_draw_zero_is_the_release_s_gaze_and_other_draws_differ(world):
    written = np.load(truth.truth_dir(world["root"], RUN) / "gaze.npz")
    zero, one = _resimulate(world["root"], 0), _resimulate(world["root"], 1)
    np.testing.assert_array_equal(zero.point, written["world"])
    np.testing.assert_array_equal(zero.head.astype(np.float32), written["head"])
    assert zero.episodes == one.episodes  # the annotated episodes are not the gaze's draw
    both = np.isfinite(zero.point).all(1) & np.isfinite(one.point).all(1)
    assert np.abs(zero.point[both] - one.point[both]).max() > 1.0  # metres: other fixations
    assert gaze_stream(0) == "gaze" and gaze_stream(3) != gaze_stream(4)
    with pytest.raises(ValueError):
        gaze_stream(-1)


def test_expected_maps_are_drawn_once_and_redrawn_when_settings_change(world):
    root = world["root"]
    single = synth.write_expected_maps(root, [RUN], draws=2, first_frame=15, step=5, workers=1,
                                       progress=False)
    assert single["computed"].tolist() == [True]
    one_draw = truth.load_expected_maps(root, RUN).convergence[0]  # draw 1 alone vs draw 0
    first = synth.write_expected_maps(root, [RUN], draws=8, first_frame=15, step=5, workers=1,
                                      progress=False)
    assert first["computed"].tolist() == [True]  # other settings: drawn again
    path = truth.expected_maps_path(root, RUN)
    maps = truth.load_expected_maps(root, RUN)
    np.testing.assert_array_equal(maps.frames, np.arange(15, 40, 5))
    h, w = truth.load_meta(root, RUN)["roof_size"]
    assert maps.maps.shape == (5, round(h * 0.5), round(w * 0.5))
    seen = maps.counts > 0
    assert seen.all() and (maps.counts <= 8).all()
    np.testing.assert_allclose(maps.maps[seen].reshape(seen.sum(), -1).max(1), 1.0)
    assert maps.draws == 8 and maps.is_fresh(root)
    # The mean of eight draws predicts the release's own draw better than one other draw does.
    half, full = maps.convergence
    assert np.nanmean(full[0]) > np.nanmean(one_draw[0]) + 0.05
    assert np.nanmean(full[1]) < np.nanmean(half[1]) < np.nanmean(one_draw[1])

    before = _sha(path)
    again = synth.write_expected_maps(root, [RUN], draws=8, first_frame=15, step=5, workers=1,
                                      progress=False)
    assert again["computed"].tolist() == [False] and _sha(path) == before


def test_the_predictor_scores_as_the_writer_measured_and_refuses_stale_maps(world):
    root, ds = world["root"], world["dataset"]
    synth.write_expected_maps(root, [RUN], draws=8, first_frame=15, step=5, workers=1,
                              progress=False)
    predictor = model_analysis.ExpectedMapPredictor(str(root), (RUN,))
    table = protocol.evaluate(ds, predictor, baseline_map=np.ones((8, 8)),
                              protocol=protocol.Protocol(runs=(RUN,)), metrics=("cc", "kld"),
                              use_cache=False, progress=False)
    written = truth.load_expected_maps(root, RUN).convergence[1]
    # The harness's ground truth is the release's 8-bit video at full size; the writer's the
    # exact draw 0 at the maps' size: close, not equal.
    assert table["cc"].mean() == pytest.approx(np.nanmean(written[0]), abs=0.05)
    mean_map = protocol.ConstantPredictor("flat", np.ones((8, 8), np.float32))
    flat = protocol.evaluate(ds, mean_map, baseline_map=np.ones((8, 8)),
                             protocol=protocol.Protocol(runs=(RUN,)), metrics=("cc", "kld"),
                             use_cache=False, progress=False)
    assert table["kld"].mean() < flat["kld"].mean()

    with pytest.raises(KeyError, match="no expected map"):
        predictor.predict(ds.run(RUN), 16)
    with pytest.raises(FileNotFoundError, match="02.npz"):
        model_analysis.ExpectedMapPredictor(str(root), (2,))
    gaze_file = truth.truth_dir(root, RUN) / "gaze.npz"
    gaze_file.write_bytes(gaze_file.read_bytes() + b"\0")  # the world changed since
    with pytest.raises(ValueError, match="another version"):
        model_analysis.ExpectedMapPredictor(str(root), (RUN,))
    assert synth.write_expected_maps(root, [RUN], draws=8, first_frame=15, step=5, workers=1,
                                     progress=False)["computed"].tolist() == [True]
