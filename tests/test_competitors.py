"""The competitors of thesis Table 3.8 (dreyeve.competitors.mlnet, .rmdn, .bottom_up): shapes, what
each network may and may not see, the mixture density against its moments, the bottom-up cues
on scenes with a known answer, the RMDN check against the mean map, and a cached training that
is served again."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from dreyeve import models, training
from dreyeve.analysis import attention
from dreyeve.competitors import bottom_up, mlnet, rmdn
from dreyeve.evaluation import metrics, protocol
from dreyeve.preprocess import clips

from conftest import private_data, tiny_world_with_private_data

SPEC = clips.ClipSpec(full_size=32, precrop_size=32, stream_size=16, statistics_step=10,
                      segmentation_source="oracle", modalities=("rgb",))


def _batch(*, batch: int = 2, steps: int = 3, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    s, f = SPEC.stream_size, SPEC.full_size
    target = torch.rand(batch, 1, f, f, generator=g)
    target = target / target.sum(dim=(-2, -1), keepdim=True)
    return {"rgb_last": torch.randn(batch, 3, 1, f, f, generator=g),
            "rgb_resized": torch.randn(batch, 3, 16, s, s, generator=g),
            "rgb_sequence": torch.randn(batch, steps, 3, 16, s, s, generator=g),
            "target_full": target, "target_sequence": target[:, None].repeat(1, steps, 1, 1, 1)}


# --------------------------------------------------------------------------------------------
# MLNet-like


def test_mlnet_maps_one_frame_to_a_normalised_map_and_ignores_the_other_frames():
    torch.manual_seed(0)
    net = mlnet.create_mlnet(width=0.125).eval()
    batch = _batch()
    out = net(batch)["full"]
    assert out.shape == (2, 1, SPEC.full_size, SPEC.full_size)
    pred = net.predict(batch)
    torch.testing.assert_close(pred.sum(dim=(-2, -1)), torch.ones(2))
    other = dict(batch, rgb_resized=batch["rgb_resized"] + 10)  # the clip's other frames
    torch.testing.assert_close(net.predict(other), pred)
    changed = dict(batch, rgb_last=batch["rgb_last"].flip(-1))
    assert not torch.allclose(net.predict(changed), pred)
    with pytest.raises(ValueError, match="multiples of 8"):
        net({"rgb_last": torch.zeros(1, 3, 1, 20, 20)})


def test_mlnet_loss_by_hand():
    y = torch.tensor([[[[0.0, 1.0], [2.0, 4.0]]]])
    prior = torch.ones(1, 1, 2, 2)
    assert float(mlnet.mlnet_loss(y * 3, y, prior)) == pytest.approx(0.0, abs=1e-7)
    p = torch.tensor([[[[4.0, 0.0], [0.0, 0.0]]]])  # normalised: 1 at the first pixel
    yn = np.array([0.0, 0.25, 0.5, 1.0])
    expected = np.mean((np.array([1.0, 0, 0, 0]) - yn) ** 2 / (mlnet.MLNET_ALPHA - yn))
    assert float(mlnet.mlnet_loss(p, y, prior)) == pytest.approx(expected, rel=1e-6)
    shifted = float(mlnet.mlnet_loss(y, y, prior * 0.5))
    assert shifted == pytest.approx(mlnet.MLNET_PRIOR_WEIGHT * 0.25, rel=1e-6)
    target = (y / y.sum()).expand(1, 1, 2, 2)
    for kind, expected_loss in (("kld", float(models.kld_loss(y, target))), ("mlnet", 0.0)):
        net = mlnet.create_mlnet(width=0.125, prior_size=2, loss=kind)
        value = net.loss({"full": y}, {"target_full": target})
        assert float(value.detach()) == pytest.approx(expected_loss, abs=1e-6), kind
    with pytest.raises(ValueError, match="loss"):
        mlnet.create_mlnet(loss="mse")


# --------------------------------------------------------------------------------------------
# RMDN-like


def test_one_mixture_component_has_the_moments_it_was_given():
    size, components = 64, 2
    mean, sd, rho = (0.3, 0.6), (0.08, 0.12), 0.4
    params = torch.zeros(6 * components)
    # component 0 holds all the weight
    params[0], params[1] = 30.0, -30.0
    params[2] = math.log(mean[0] / (1 - mean[0]))
    params[4] = math.log(mean[1] / (1 - mean[1]))
    params[6], params[8] = math.log(sd[0]), math.log(sd[1])
    params[10] = math.atanh(rho / rmdn.MAX_RHO)
    density = rmdn.mixture_maps(params[None], size, components)[0].numpy()
    assert density.sum() == pytest.approx(1.0, abs=1e-5)
    mu, cov = attention.map_moments(density)
    np.testing.assert_allclose(mu, np.array(mean) * size - 0.5, atol=0.05)
    sx, sy = sd[0] * size, sd[1] * size
    np.testing.assert_allclose(cov, [[sx ** 2, rho * sx * sy], [rho * sx * sy, sy ** 2]],
                               rtol=0.03)


def test_rmdn_reads_the_whole_sequence_and_predicts_normalised_maps():
    torch.manual_seed(0)
    net = rmdn.create_rmdn(preset="paper", width=0.0625, full_size=SPEC.full_size).eval()
    batch = _batch(steps=3)
    out = net(batch)
    assert out["sequence"].shape == (2, 3, 1, SPEC.full_size, SPEC.full_size)
    pred = net.predict(batch)
    torch.testing.assert_close(pred.sum(dim=(-2, -1)), torch.ones(2))
    earlier = batch["rgb_sequence"].clone()
    earlier[:, 0] = torch.randn_like(earlier[:, 0]) * 50  # only the first, oldest clip
    assert not torch.allclose(net.predict(dict(batch, rgb_sequence=earlier)), pred)
    loss = net.loss(out, batch)
    assert torch.isfinite(loss) and float(loss.detach()) > 0


def test_sequence_ends_are_clamped_to_the_first_full_clip():
    class Stub:
        spec = SPEC
        samples = [(38, 20)]

        def __len__(self):
            return 1

    seq = rmdn.SequenceClips(Stub(), steps=3, stride=5)
    assert seq.ends(20) == [15, 15, 20]
    assert seq.ends(40) == [30, 35, 40]
    with pytest.raises(ValueError):
        rmdn.SequenceClips(Stub(), steps=0, stride=5)


# --------------------------------------------------------------------------------------------
# bottom-up stand-ins


def test_spectral_residual_finds_the_odd_patch():
    rng = np.random.default_rng(0)
    frame = np.full((90, 160), 120, np.uint8) + rng.integers(0, 6, (90, 160)).astype(np.uint8)
    frame[60:66, 30:40] = 255  # a small bright patch on a flat background
    sal = bottom_up.spectral_residual(frame)
    assert sal.shape == bottom_up.working_size(frame.shape, bottom_up.SR_WIDTH)
    assert sal.sum() == pytest.approx(1.0, abs=1e-5)
    x, y = attention.peak_xy(sal, blur_px=0)
    scale = bottom_up.SR_WIDTH / 160
    assert abs(x - 35 * scale) <= 4 and abs(y - 63 * scale) <= 4


def _planar_flow(h: int, w: int, coef) -> np.ndarray:
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    x = (xs - (w - 1) / 2) / ((w - 1) / 2)
    y = (ys - (h - 1) / 2) / ((h - 1) / 2)
    a = coef
    u = a[0] + a[1] * x + a[2] * y + a[6] * x * x + a[7] * x * y
    v = a[3] + a[4] * x + a[5] * y + a[6] * x * y + a[7] * y * y
    return np.stack([u, v], axis=-1)


def test_the_camera_s_planar_flow_leaves_no_residual_and_a_mover_stands_out():
    h, w = 72, 128
    flow = _planar_flow(h, w, [0.5, 2.0, -0.3, 0.2, 0.1, 1.5, 0.4, -0.6])
    np.testing.assert_allclose(bottom_up.planar_flow_residual(flow), 0, atol=1e-6)
    moving = flow.copy()
    moving[30:40, 90:102] += (6.0, -2.0)  # an object moving against the camera's flow
    residual = bottom_up.planar_flow_residual(moving)
    assert residual[30:40, 90:102].mean() > 10 * np.median(residual)
    contrast = bottom_up.motion_contrast(moving)
    assert contrast.sum() == pytest.approx(1.0, abs=1e-5)
    x, y = attention.peak_xy(contrast, blur_px=0)
    assert 88 <= x <= 104 and 28 <= y <= 42


def test_unknown_stand_in_is_refused():
    with pytest.raises(ValueError, match="unknown bottom-up"):
        bottom_up.BottomUpPredictor(kind="itti")
    assert set(bottom_up.STAND_INS.values()) == {"mathe_2015", "wang_2015", "wang_2018"}


# --------------------------------------------------------------------------------------------
# on a tiny synthetic world: the RMDN check and the cached training


@pytest.fixture(scope="module")
def world(_pristine_tiny_world, tmp_path_factory):
    with tiny_world_with_private_data(_pristine_tiny_world,
                                      tmp_path_factory.mktemp("competitors")) as world:
        yield world


def test_kld_to_the_mean_is_the_harness_kld_with_the_mean_in_the_ground_truth_s_place(world):
    ds = world["dataset"]
    with private_data(world["data_dir"]):
        predictors, mean_map = protocol.baseline_predictors(ds, progress=False)
        per_frame = protocol.evaluate_many(ds, predictors, baseline_map=mean_map,
                                           progress=False)
        table = rmdn.kld_to_reference(per_frame)
    frames = len(per_frame["gaussian"])
    assert (table["frames"] == frames).all()
    assert table.at["mean_train_gt", "kld_to_mean"] == pytest.approx(
        float(metrics.kld(mean_map, mean_map)), abs=1e-9)
    expected = float(metrics.kld(mean_map, protocol.resize_map(
        predictors["gaussian"].saliency, mean_map.shape)))
    assert table.at["gaussian", "kld_to_mean"] == pytest.approx(expected, rel=1e-9)
    assert table.at["gaussian", "kld_to_ground_truth"] == pytest.approx(
        per_frame["gaussian"]["kld"].mean())
    assert bool(table.at["mean_train_gt", "closer_to_mean"])


@pytest.mark.slow
def test_competitors_train_cache_and_predict(world, monkeypatch):
    config = training.TrainConfig(batch_size=2, steps_per_epoch=3, epochs=1, val_samples=4,
                               val_batch_size=2, threads=1, checkpoint_every=2)
    ds = world["dataset"]
    with private_data(world["data_dir"]):
        first = rmdn.train_rmdn(ds, SPEC, preset="paper", width=0.0625, config=config, steps=2,
                                stride=5, input_scale=1 / 128, progress=False)
        net = mlnet.train_mlnet(ds, SPEC, width=0.0625, config=config, progress=False)
        assert (first.folder / "weights.pt").is_file() and first.summary["steps"] == 3

        def no_training(*args, **kwargs):
            raise AssertionError("trained again although the weights are cached")

        monkeypatch.setattr("dreyeve.training.store.fit", no_training)
        again = rmdn.train_rmdn(ds, SPEC, preset="paper", width=0.0625, config=config, steps=2,
                                stride=5, input_scale=1 / 128, progress=False)
        assert again.key == first.key and again.key != net.key
        for name, value in first.model.state_dict().items():
            assert torch.equal(value, again.model.state_dict()[name])
        predictor = rmdn.rmdn_predictor(again, ds, batch_size=4)
        cached = predictor.predict_run(38)  # each clip encoded once, then gathered per sequence
        test = clips.ClipDataset(ds, "test", again.spec, runs=[38], augment=False)
        sequences = rmdn.SequenceClips(test, steps=2, stride=5)
        for index in (0, len(sequences) - 1):
            batch = training.loop.collate(sequences, [index], torch.device("cpu"))
            with torch.inference_mode():
                direct = again.model.predict(batch)[0].numpy()
            np.testing.assert_allclose(cached[sequences.samples[index][1]], direct, atol=1e-6)
        run = ds.run(38)
        frame = clips.split_samples(ds, "test", SPEC)[0][1]
        for predictor in (rmdn.rmdn_predictor(again, ds, batch_size=4),
                          training.ModelPredictor(name="mlnet", model=net.model, dataset_root=ds.root,
                                               spec=net.spec, version=net.key)):
            m = predictor.predict(run, frame)
            assert m.shape == (SPEC.full_size, SPEC.full_size)
            assert m.sum() == pytest.approx(1.0, abs=1e-4) and np.isfinite(m).all()


def test_stand_in_maps_are_cached_and_the_spatiotemporal_one_combines_them(world):
    ds = world["dataset"]
    run = ds.run(38)
    frames = [15, 20]
    with private_data(world["data_dir"]):
        for kind in bottom_up.STAND_INS:
            maps = bottom_up.BottomUpPredictor(kind=kind).maps(run, frames)
            assert sorted(maps) == frames
            assert all(m.sum() == pytest.approx(1.0, abs=1e-5) for m in maps.values())
        sr = bottom_up.cue_maps(run, frames, "spectral_residual", bottom_up.FlowParams())
        mc = bottom_up.cue_maps(run, frames, "motion_contrast", bottom_up.FlowParams())
        np.testing.assert_allclose(sr[0], bottom_up.spectral_residual(run.garmin_frame(15)))
        combined = bottom_up.BottomUpPredictor(kind="spatiotemporal").maps(run, frames)
        np.testing.assert_allclose(combined[20], bottom_up.combine(sr[1], mc[1]))
        assert list((world["data_dir"] / "cache" / "bottom_up").glob("*"))  # stored


def test_cue_maps_are_built_per_run_once_and_then_read_from_the_cache(world):
    ds = world["dataset"]
    few = protocol.Protocol(runs=(38,), first_frame=15, step=40)
    flow = bottom_up.FlowParams(dis_preset="fast")  # settings no other test caches
    with private_data(world["data_dir"]):
        assert bottom_up.build_cue_maps(ds, flow, protocol=few, workers=1) == [38]
        assert bottom_up.build_cue_maps(ds, flow, protocol=few, workers=1) == []  # cached
        run = ds.run(38)
        frames = list(few.frames(run.n_frames))
        served = bottom_up.cue_maps(run, frames, "motion_contrast", flow)
        size = bottom_up.working_size(run.garmin_frame(0).shape[:2], bottom_up.WORK_WIDTH)
        direct = [bottom_up.motion_contrast(v) for v in bottom_up.run_flow(run, size,
                                                                            frames=frames,
                                                                            params=flow)]
        np.testing.assert_array_equal(served, np.stack(direct))
