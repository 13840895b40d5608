"""The driver-attention models (dreyeve.models): the paper preset's shapes and sizes, the
original's Keras / Theano weights against an independent convolution, and a training that
resumes after SIGKILL (and under two DDP processes) exactly where it stopped."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from scipy import signal as scipy_signal

from dreyeve import data, models, synth, training
from dreyeve.models import keras_weights, layers
from dreyeve.preprocess import clips
from dreyeve.study import atomic
from dreyeve.training import loop, store

from conftest import private_data

#: Two runs (train 2, test 38) of 40 frames at a tenth of the roof resolution.
WORLD = dict(runs=[2, 38], frames_per_run=40, scale=0.1, seed=0)
CLIP_SPEC = clips.ClipSpec(full_size=32, precrop_size=32, stream_size=16, statistics_step=10,
                           segmentation_source="oracle", modalities=("rgb",))
#: A branch small enough for a few hundred steps a minute on one core.
TINY_BRANCH = {"builder": "branch", "modality": "rgb", "preset": "paper", "width": 0.0625}


def _batch(preset: models.Preset, *, batch: int = 1, modalities=models.BRANCHES,
           seed: int = 0) -> dict[str, torch.Tensor]:
    """Random inputs of the loader's shapes at the preset's sizes."""
    g = torch.Generator().manual_seed(seed)
    s, f, t = preset.stream_size, preset.full_size, preset.clip_length
    out = {}
    for m in modalities:
        c = models.MODALITY_CHANNELS[m]
        out[f"{m}_resized"] = torch.randn(batch, c, t, s, s, generator=g)
        out[f"{m}_cropped"] = torch.randn(batch, c, t, s, s, generator=g)
        out[f"{m}_last"] = torch.randn(batch, c, 1, f, f, generator=g)
    for name, side in (("resized", s), ("cropped", s), ("full", f)):
        target = torch.rand(batch, 1, side, side, generator=g)
        out[f"target_{name}"] = target / target.sum(dim=(-2, -1), keepdim=True)
    return out


# --------------------------------------------------------------------------------------------
# the paper preset


@pytest.mark.slow
def test_paper_multibranch_runs_one_448_clip_with_the_thesis_shapes():
    model = models.create_multibranch(preset="paper").eval()
    count = models.parameter_count(model)
    per_branch = {m: models.parameter_count(b) for m, b in model.branches.items()}
    print(f"paper multi-branch: {count:,} parameters; per branch {per_branch}")
    # C3D conv1..conv4b, 3x3x3 kernels at widths 64..512 on 3 channels: 13,499,136 weights and
    # biases; two 1-channel heads (4,609 each) and REFINE (7,041) make a branch; the seg
    # branch reads 19 channels.
    encoder = model.branches["rgb"].coarse.encoder
    assert models.parameter_count(encoder) == 13_499_136
    assert per_branch["rgb"] == 13_499_136 + 2 * 4_609 + 7_041
    assert count == 40_578_441
    assert per_branch["seg"] - per_branch["rgb"] == 16 * 64 * 27 + 16 * 32 * 9
    assert per_branch["rgb"] == per_branch["flow"]
    batch = _batch(model.preset)
    assert batch["rgb_resized"].shape == (1, 3, 16, 112, 112)
    assert batch["seg_last"].shape == (1, 19, 1, 448, 448)
    with torch.inference_mode():
        features = encoder(batch["rgb_resized"])
        out = model(batch, crop=True)
        prediction = model.predict(batch)
    assert features.shape == (1, 512, 14, 14)
    assert out["full"].shape == (1, 1, 448, 448)
    assert out["crop"].shape == (1, 1, 112, 112)
    assert (out["full"] >= 0).all() and (out["crop"] >= 0).all()
    assert prediction.shape == (1, 448, 448)
    assert prediction.sum().item() == pytest.approx(1.0, abs=1e-4)


@pytest.mark.slow
def test_paper_coarse_fine_shapes_and_both_modes():
    model = models.create_coarse_fine(preset="paper").eval()
    print(f"paper COARSE+FINE: {models.parameter_count(model):,} parameters")
    batch = _batch(model.preset, modalities=("rgb",))
    with torch.inference_mode():
        encoded = model.coarse.encoder(batch["rgb_resized"])
        out = model(batch, crop=True)
    assert encoded.shape == (1, 512, 7, 7)  # Fig. 3.11's 512 x 1 x 7 x 7, time collapsed
    assert out["full"].shape == (1, 1, 448, 448) and out["crop"].shape == (1, 1, 112, 112)
    coarse = models.create_coarse_fine(mode="coarse", preset="paper").eval()
    with torch.inference_mode():
        assert coarse(batch)["full"].shape == (1, 1, 112, 112)
    assert models.parameter_count(coarse) < models.parameter_count(model)


def test_presets_differ_only_by_parameters():
    small = models.get_preset("paper", width=0.125, resolution=0.25)
    assert small.encoder_widths == (8, 16, 32, 32, 64, 64)
    assert (small.stream_size, small.full_size, small.clip_length) == (32, 112, 16)
    model = models.create_branch(modality="flow", preset="paper", width=0.125, resolution=0.25)
    with torch.inference_mode():
        out = model(_batch(small, modalities=("flow",), batch=2), crop=True)
    assert out["full"].shape == (2, 1, 112, 112) and out["crop"].shape == (2, 1, 32, 32)
    fast = models.create_multibranch(preset="fast", width=0.125, resolution=0.25).eval()
    assert fast.preset.frames_seen == 8
    with torch.inference_mode():
        assert fast.predict(_batch(fast.preset, batch=2)).shape == (2, 112, 112)
    with pytest.raises(ValueError, match="unknown model preset"):
        models.get_preset("huge")
    with pytest.raises(ValueError, match="subset"):
        fast(_batch(fast.preset), branches=["depth"])


def test_fast_dense_doubles_the_coarse_cells_with_the_same_weights():
    """``fast_dense`` is ``fast`` with pool3 pooling time only: the same parameters (names and
    shapes), the branch encoder's output twice as many cells a side (Sec. 3.2's encoder
    unchanged), every output at its size; pool3
    of the thesis's stride is (2, 2, 2), of stride 4 (2, 1, 1), and other strides are refused."""
    from dreyeve.models.coarse_fine import create_coarse_fine

    dense = models.get_preset("fast_dense", width=0.125, resolution=0.25)
    fast = models.get_preset("fast", width=0.125, resolution=0.25)
    assert (dense.encoder_stride, fast.encoder_stride, dense.stream_size) == (4, 8, 32)
    batch = _batch(dense, modalities=("rgb",), batch=2)
    shapes = {}
    for name in ("fast", "fast_dense"):
        torch.manual_seed(0)
        branch = models.create_branch(modality="rgb", preset=name, width=0.125,
                                      resolution=0.25).eval()
        cf = create_coarse_fine(preset=name, width=0.125, resolution=0.25).eval()
        with torch.inference_mode():
            out = branch(batch, crop=True)
            assert out["full"].shape == (2, 1, 112, 112) and out["crop"].shape == (2, 1, 32, 32)
            assert cf(batch, crop=True)["full"].shape == (2, 1, 112, 112)
            assert cf.coarse(batch["rgb_resized"]).shape == (2, 1, 32, 32)
            shapes[name] = ({k: v.shape for k, v in branch.named_parameters()},
                            {k: v.shape for k, v in cf.named_parameters()},
                            tuple(branch.features(batch).shape),
                            tuple(cf.coarse.encoder(batch["rgb_resized"][:, :, 1::2]).shape))
    assert shapes["fast"][:2] == shapes["fast_dense"][:2]
    assert shapes["fast"][2][-2:] == (4, 4) and shapes["fast_dense"][2][-2:] == (8, 8)
    # Sec. 3.2's encoder keeps the thesis's stride under fast_dense (SEC_3_2_ENCODER_STRIDE)
    assert shapes["fast"][3][-2:] == (2, 2) and shapes["fast_dense"][3][-2:] == (2, 2)
    assert layers.C3DEncoder(in_channels=3, widths=(1,) * 6, frames=8).pool3.kernel_size \
        == (2, 2, 2)
    assert layers.C3DEncoder(in_channels=3, widths=(1,) * 6, frames=8,
                             spatial_stride=4).pool3.kernel_size == (2, 1, 1)
    with pytest.raises(ValueError, match="spatial stride"):
        layers.C3DEncoder(in_channels=3, widths=(1,) * 6, frames=8, spatial_stride=2)


def test_branch_subsets_sum_the_branch_outputs():
    model = models.create_multibranch(preset="paper", width=0.0625, resolution=0.25).eval()
    batch = _batch(model.preset, seed=3)
    with torch.inference_mode():
        single = {m: model.branches[m](batch, crop=False)["full"] for m in models.BRANCHES}
        pair = model(batch, crop=False, branches=["rgb", "seg"])["full"]
    torch.testing.assert_close(pair, torch.relu(single["rgb"] + single["seg"]))
    assert [models.combination_name(c) for c in models.branch_combinations()] == [
        "I", "F", "S", "I+F", "I+S", "F+S", "I+F+S"]


def test_kld_loss_is_zero_for_the_target_and_positive_otherwise():
    g = torch.Generator().manual_seed(1)
    target = torch.rand(2, 1, 8, 8, generator=g)
    assert models.kld_loss(target * 3.0, target).item() == pytest.approx(0.0, abs=1e-5)
    assert models.kld_loss(torch.ones(2, 1, 8, 8), target).item() > 0.01
    empty = torch.zeros(1, 1, 8, 8)  # a crop without fixations adds nothing
    assert models.kld_loss(torch.rand(1, 1, 8, 8, generator=g), empty).item() == 0.0


# --------------------------------------------------------------------------------------------
# the original's weights


def _write_keras_h5(path: Path, layers_: dict[str, dict[str, np.ndarray]]) -> None:
    """A Keras 1 ``save_weights`` file: root attribute ``layer_names``, per layer group the
    attribute ``weight_names`` and one dataset per weight."""
    with h5py.File(path, "w") as handle:
        handle.attrs["layer_names"] = [name.encode() for name in layers_]
        for name, weights in layers_.items():
            group = handle.create_group(name)
            group.attrs["weight_names"] = [w.encode() for w in weights]
            for w, value in weights.items():
                group.create_dataset(w, data=value)


def _theano_conv(x: np.ndarray, kernel: np.ndarray, bias: np.ndarray) -> np.ndarray:
    """What Theano's (flipping) convolution computes with a Keras 'th' kernel (out, in, *k) and
    'same' padding: sum over input channels of true N-d convolutions, plus the bias; computed
    with scipy.signal.convolve, independently of torch."""
    out = np.zeros((kernel.shape[0], *x.shape[1:]), np.float64)
    for o in range(kernel.shape[0]):
        for i in range(kernel.shape[1]):
            out[o] += scipy_signal.convolve(x[i].astype(np.float64),
                                            kernel[o, i].astype(np.float64), mode="same")
        out[o] += bias[o]
    return out


def test_keras_theano_weights_give_the_theano_convolution(tmp_path):
    model = models.create_branch(modality="rgb", preset="paper", width=0.0625).eval()
    rng = np.random.default_rng(0)
    enc = model.coarse.encoder
    layers_: dict[str, dict[str, np.ndarray]] = {}
    coarse_weights = {}
    for name in layers.C3D_LAYER_NAMES:  # inside the branch's nested COARSE model
        conv = getattr(enc, name)
        out_c, in_c = conv.weight.shape[:2]
        coarse_weights[f"{name}_W"] = rng.normal(size=(out_c, in_c, 3, 3, 3)).astype(np.float32)
        coarse_weights[f"{name}_b"] = rng.normal(size=out_c).astype(np.float32)
    layers_["image_coarse_model"] = coarse_weights
    refine = [m for m in model.refine.body if isinstance(m, torch.nn.Conv2d)] + [model.refine.out]
    for i, conv in enumerate(refine, start=1):
        out_c, in_c = conv.weight.shape[:2]
        layers_[f"image_refine_conv{i}"] = {
            f"image_refine_conv{i}_W": rng.normal(size=(out_c, in_c, 3, 3)).astype(np.float32),
            f"image_refine_conv{i}_b": rng.normal(size=out_c).astype(np.float32)}
    in_c = model.crop_head.weight.shape[1]
    layers_["convolution2d_7"] = {"convolution2d_7_W": rng.normal(size=(1, in_c, 3, 3)).astype(
        np.float32), "convolution2d_7_b": np.array([0.5], np.float32)}
    layers_["image_crop_final_conv"] = {
        "image_crop_final_conv_W": rng.normal(size=(1, in_c, 3, 3)).astype(np.float32),
        "image_crop_final_conv_b": np.array([0.25], np.float32)}
    layers_["merge_1"] = {}  # layers without weights are listed too
    path = tmp_path / "dreyeve_branch.h5"
    _write_keras_h5(path, layers_)

    report = models.load_keras_weights(model, path, strict=True)
    assert not report.missing and not report.unused
    assert len(report.loaded) == 2 * (6 + 4 + 2)

    # conv1 (3-D) and refine conv2 (2-D) against scipy's true convolution of the file's kernels
    x3 = rng.normal(size=(3, 6, 9, 10)).astype(np.float32)
    with torch.no_grad():
        ours3 = enc.conv1(torch.from_numpy(x3)[None])[0].numpy()
    ref3 = _theano_conv(x3, coarse_weights["conv1_W"], coarse_weights["conv1_b"])
    np.testing.assert_allclose(ours3, ref3, rtol=1e-4, atol=1e-4)
    in2 = refine[1].weight.shape[1]
    x2 = rng.normal(size=(in2, 11, 7)).astype(np.float32)
    with torch.no_grad():
        ours2 = refine[1](torch.from_numpy(x2)[None])[0].numpy()
    ref2 = _theano_conv(x2, layers_["image_refine_conv2"]["image_refine_conv2_W"],
                        layers_["image_refine_conv2"]["image_refine_conv2_b"])
    np.testing.assert_allclose(ours2, ref2, rtol=1e-4, atol=1e-4)
    # a kernel that is not symmetric really is flipped: the unflipped one disagrees
    wrong = enc.conv1.weight.detach().flip(dims=(2, 3, 4))
    with torch.no_grad():
        unflipped = torch.nn.functional.conv3d(torch.from_numpy(x3)[None], wrong,
                                               enc.conv1.bias, padding=1)[0].numpy()
    assert np.abs(unflipped - ref3).max() > 1.0
    # the TensorFlow layout is transposed, not flipped
    w = coarse_weights["conv2_W"]
    tf_kernel = w.transpose(2, 3, 4, 1, 0)
    np.testing.assert_array_equal(keras_weights.torch_kernel(tf_kernel, "tensorflow"), w)


def test_keras_weights_of_the_wrong_shape_name_the_file_and_layer(tmp_path):
    model = models.create_branch(modality="rgb", preset="paper", width=0.0625)
    path = tmp_path / "c3d_sports1m.h5"
    _write_keras_h5(path, {"conv1": {"conv1_W": np.zeros((64, 3, 3, 3, 3), np.float32),
                                     "conv1_b": np.zeros(64, np.float32)}})
    with pytest.raises(ValueError, match=r"c3d_sports1m\.h5.*conv1_W"):
        models.load_keras_weights(model, path)
    paper = models.create_coarse(preset="paper")
    report = models.load_keras_weights(paper, path)  # C3D's file: the encoder's first layer
    assert report.loaded == ["conv1/conv1_W", "conv1/conv1_b"]
    assert "encoder.conv2.weight" in report.missing
    with pytest.raises(ValueError, match="not a readable HDF5"):
        (tmp_path / "broken.h5").write_bytes(b"not hdf5")
        models.load_keras_weights(paper, tmp_path / "broken.h5")


def test_every_tensor_of_a_three_branch_keras_file_lands_in_its_own_module(tmp_path):
    """A three-branch file laid out as the original's (each branch's C3D in a nested
    ``<branch>_coarse_model``, its crop head and refine layers named after the branch, its
    coarse head an unnamed ``convolution2d_N`` at the root, N counting up in build order image,
    optical_flow, segmentation): every tensor holds its own constant, and every parameter of
    the model must hold the constant of the tensor the layout names for it. Pins the coarse
    head versus the crop head, the order of the numbered heads (9 < 10 < 11 numerically, not as
    strings) and the branch of each layer; constants make the check independent of the kernel
    flip, which the test above pins."""
    model = models.create_multibranch(preset="paper", width=0.0625)
    keras_names = {"rgb": "image", "flow": "optical_flow", "seg": "segmentation"}
    head_numbers = {"image": 9, "optical_flow": 10, "segmentation": 11}
    params = dict(model.named_parameters())
    layers_: dict[str, dict[str, np.ndarray]] = {}
    expected: dict[str, float] = {}  # torch parameter -> the constant its file tensor holds
    tag = iter(range(1, 10_000))

    def tensor(torch_name: str) -> np.ndarray:
        value = float(next(tag))
        expected[torch_name] = value
        return np.full(tuple(params[torch_name].shape), value, np.float32)

    def layer(torch_module: str, keras_layer: str) -> dict[str, np.ndarray]:
        return {f"{keras_layer}_W": tensor(f"{torch_module}.weight"),
                f"{keras_layer}_b": tensor(f"{torch_module}.bias")}

    heads = {}
    for modality in ("rgb", "flow", "seg"):
        keras, own = keras_names[modality], f"branches.{modality}"
        coarse: dict[str, np.ndarray] = {}
        for name in layers.C3D_LAYER_NAMES:
            coarse.update(layer(f"{own}.coarse.encoder.{name}", name))
        layers_[f"{keras}_coarse_model"] = coarse
        number = head_numbers[keras]
        heads[f"convolution2d_{number}"] = layer(f"{own}.coarse.head", f"convolution2d_{number}")
        layers_[f"{keras}_crop_final_conv"] = layer(f"{own}.crop_head", f"{keras}_crop_final_conv")
        for i, torch_module in enumerate(("refine.body.0", "refine.body.2", "refine.body.4",
                                          "refine.out"), start=1):
            layers_[f"{keras}_refine_conv{i}"] = layer(f"{own}.{torch_module}",
                                                       f"{keras}_refine_conv{i}")
    # the numbered heads listed out of order, as a file's layer list need not sort them
    for name in ("convolution2d_11", "convolution2d_9", "convolution2d_10"):
        layers_[name] = heads[name]
    layers_["merge_1"] = {}
    assert set(expected) == set(params)  # the layout above names every parameter once
    path = tmp_path / "dreyeve_multibranch.h5"
    _write_keras_h5(path, layers_)

    report = models.load_keras_weights(model, path, strict=True)
    assert not report.missing and not report.unused
    assert len(report.loaded) == len(params) == 3 * 2 * (6 + 2 + 4)
    wrong = {name: sorted(set(p.detach().flatten().tolist()))
             for name, p in model.named_parameters()
             if not torch.all(p.detach() == expected[name])}
    assert wrong == {}, f"parameters holding another tensor's values: {wrong}"


# --------------------------------------------------------------------------------------------
# training: resumable, deterministic, distributed


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """A 2-run synthetic world with its RGB clip caches, in a private data folder."""
    base = tmp_path_factory.mktemp("models")
    root = base / "world"
    synth.generate(root, workers=1, progress=False, **WORLD)
    with private_data(base / "data"):
        dataset = data.open_dataset(root)
        clips.build_caches(dataset, CLIP_SPEC, workers=1)
        yield {"root": root, "dataset": dataset, "data_dir": base / "data"}


def _job(world, workdir: Path, *, steps: int, epochs: int, batch_size: int = 4,
         **extra) -> Path:
    spec = json.loads(json.dumps(CLIP_SPEC.as_dict()))
    config = training.TrainConfig(batch_size=batch_size, steps_per_epoch=steps, epochs=epochs,
                                  checkpoint_every=2, val_samples=8, val_batch_size=4,
                                  threads=1, early_stopping_patience=10)
    job = {"dataset": str(world["root"]), "clips": spec, "model": TINY_BRANCH,
           "train": config.as_dict(), "workdir": str(workdir),
           "output": str(workdir / "weights.pt"), **extra}
    workdir.mkdir(parents=True, exist_ok=True)
    path = workdir / "job.json"
    path.write_text(json.dumps(job))
    return path


def _train_command(job: Path, processes: int = 0) -> list[str]:
    if processes:
        return [sys.executable, "-m", "torch.distributed.run", "--standalone",
                f"--nproc_per_node={processes}", "-m", "dreyeve.training", str(job)]
    return [sys.executable, "-m", "dreyeve.training", str(job)]


def _weights(workdir: Path) -> dict:
    return torch.load(workdir / "weights.pt", map_location="cpu", weights_only=False)


@pytest.mark.slow
def test_a_training_killed_with_sigkill_resumes_to_the_same_weights(world, tmp_path):
    steps, epochs = 12, 3
    straight = tmp_path / "straight"
    subprocess.run(_train_command(_job(world, straight, steps=steps, epochs=epochs)), check=True)
    killed = tmp_path / "killed"
    job = _job(world, killed, steps=steps, epochs=epochs)
    process = subprocess.Popen(_train_command(job))
    checkpoint = killed / loop.CHECKPOINT_FILE
    deadline = time.monotonic() + 120
    while not checkpoint.exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert process.returncode == -signal.SIGKILL, "the training ended before it was killed"
    assert not (killed / "weights.pt").exists()
    stopped_at = torch.load(checkpoint, weights_only=False)["step"]
    assert 0 < stopped_at < steps * epochs
    subprocess.run(_train_command(job), check=True)  # resumes from the checkpoint
    a, b = _weights(straight), _weights(killed)
    assert a["state_dict"].keys() == b["state_dict"].keys()
    for name, value in a["state_dict"].items():
        assert torch.equal(value, b["state_dict"][name]), name
    assert a["history"]["loss"] == b["history"]["loss"]
    assert a["summary"]["steps"] == steps * epochs
    losses = np.array(a["history"]["loss"])
    assert losses[-steps:].mean() < losses[:steps].mean()  # it learns


@pytest.mark.slow
def test_two_ddp_processes_follow_one_process_and_resume(world, tmp_path):
    steps, epochs = 6, 2
    one = tmp_path / "one"
    subprocess.run(_train_command(_job(world, one, steps=steps, epochs=epochs), 1), check=True)
    two = tmp_path / "two"
    subprocess.run(_train_command(_job(world, two, steps=steps, epochs=epochs), 2), check=True)
    a, b = _weights(one), _weights(two)
    assert b["summary"]["world_size"] == 2
    # the same global batch of 4 as two local batches of 2: the gradients agree up to float
    # rounding of the split sums, which Adam's normalisation amplifies a little
    np.testing.assert_allclose(b["history"]["loss"], a["history"]["loss"], rtol=1e-3)
    # resumed under DDP: stopped after 5 steps (checkpointed there), then run to the end
    resumed = tmp_path / "resumed"
    job = _job(world, resumed, steps=steps, epochs=epochs, stop_after_steps=5)
    subprocess.run(_train_command(job, 2), check=True)
    assert not (resumed / "weights.pt").exists()
    assert torch.load(resumed / loop.CHECKPOINT_FILE, weights_only=False)["step"] == 5
    spec = json.loads(job.read_text())
    spec.pop("stop_after_steps")
    job.write_text(json.dumps(spec))
    subprocess.run(_train_command(job, 2), check=True)
    c = _weights(resumed)
    assert c["history"]["loss"] == b["history"]["loss"]
    for name, value in b["state_dict"].items():
        torch.testing.assert_close(c["state_dict"][name], value, rtol=0, atol=0)


def test_train_model_caches_the_weights_and_serves_them_again(world, monkeypatch):
    config = training.TrainConfig(batch_size=4, steps_per_epoch=4, epochs=2, val_samples=8,
                                  val_batch_size=4, threads=1, checkpoint_every=2)
    settings = dict(TINY_BRANCH)
    with private_data(world["data_dir"]):  # the world's caches, a fresh model folder
        first = training.train_model("tiny", dataset=world["dataset"], spec=CLIP_SPEC,
                                   settings=settings, config=config, progress=False)
        assert (first.folder / "weights.pt").is_file()

        def no_training(*args, **kwargs):
            raise AssertionError("trained again although the weights are cached")

        monkeypatch.setattr("dreyeve.training.store.fit", no_training)
        again = training.train_model("tiny", dataset=world["dataset"], spec=CLIP_SPEC,
                                   settings=settings, config=config, progress=False)
        assert again.key == first.key
        for name, value in first.model.state_dict().items():
            assert torch.equal(value, again.model.state_dict()[name])
        other = training.TrainConfig(**{**config.as_dict(), "learning_rate": 2e-4})
        assert store.model_key(world["dataset"], again.spec, settings, other,
                                      None) != first.key
        predictor = training.ModelPredictor(name="tiny", model=again.model,
                                          dataset_root=world["root"], spec=again.spec,
                                          version=again.key, batch_size=4)
        run = world["dataset"].run(38)
        frame = clips.split_samples(world["dataset"], "test", CLIP_SPEC)[0][1]
        prediction = predictor.predict(run, frame)
    assert prediction.shape == (CLIP_SPEC.full_size, CLIP_SPEC.full_size)
    assert prediction.sum() == pytest.approx(1.0, abs=1e-4)


def test_a_run_s_predictions_are_cached_by_weights_and_served_again(world, monkeypatch):
    torch.manual_seed(0)
    model = models.create_branch(modality="rgb", preset="paper", width=0.0625)
    calls = []
    original = training.ModelPredictor.predict_samples

    def counting(self, clips_, indices):
        calls.append(len(indices))
        return original(self, clips_, indices)

    monkeypatch.setattr(training.ModelPredictor, "predict_samples", counting)

    def predictor(version, cache_predictions=True):
        return training.ModelPredictor(name="tiny", model=model, dataset_root=world["root"],
                                     spec=CLIP_SPEC, version=version, batch_size=4,
                                     cache_predictions=cache_predictions)

    with private_data(world["data_dir"]):
        first = predictor("v1").predict_run(38)
        assert len(calls) == 1 and first
        again = predictor("v1").predict_run(38)
        assert len(calls) == 1  # served from data/cache/predictions
        assert sorted(again) == sorted(first)
        for frame, m in first.items():
            np.testing.assert_array_equal(again[frame], m)
        uncached = predictor("v1", cache_predictions=False).predict_run(38)
        assert len(calls) == 2
        for frame, m in first.items():
            np.testing.assert_array_equal(uncached[frame], m)
        predictor("v2").predict_run(38)  # other weights: predicted again
        assert len(calls) == 3
        some = sorted(first)[:2]
        assert sorted(predictor("v1").predict_run(38, frames=some)) == some


def test_checkpoints_are_atomic_and_dead_writers_temporaries_removed(tmp_path):
    """A checkpoint is written through study.atomic (a failed write leaves the old one); a
    later load removes the temporaries of writers that died, never a live writer's."""
    path = tmp_path / "run" / loop.CHECKPOINT_FILE
    loop.save_checkpoint(path, {"step": 3})
    with pytest.raises(RuntimeError), atomic.atomic_path(path) as tmp:
        tmp.write_bytes(b"half a checkpoint")
        raise RuntimeError("killed mid-write")
    assert loop.load_checkpoint(path)["step"] == 3
    ended = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                           capture_output=True, text=True, check=True)
    dead = path.with_name(f"{atomic.temporary_prefix(path, int(ended.stdout))}x1.tmp")
    live = path.with_name(f"{atomic.temporary_prefix(path)}x2.tmp")
    foreign = path.with_name(f".{path.name}.not-a-pid.tmp")
    for leftover in (dead, live, foreign):
        leftover.write_bytes(b"")
    assert atomic.temporary_pid(path, live) == os.getpid()
    assert loop.load_checkpoint(path)["step"] == 3
    assert live.exists() and not dead.exists() and not foreign.exists()
    assert atomic.file_sha256(path) == hashlib.sha256(path.read_bytes()).hexdigest()
