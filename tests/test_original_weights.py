"""The original network's own maps: Theano's bilinear upsampling (hand-computed values for
ratios 2, 3, 4, 8), the mode travelling with the weights, and the Keras 1 loader on the full
three-branch layout of the original DreyeveNet (every tensor's destination, flips and
transposes), all or nothing, and an error when a file sets nothing."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
import torch.nn.functional as F

from dreyeve import models
from dreyeve.models import layers

# --------------------------------------------------------------------------------------------
# Theano's bilinear_upsampling
#
# Derivation (theano.tensor.nnet.abstract_conv.bilinear_upsampling, ratio r): the input is padded
# with one replicated row/column on each side (g[0] = x[0], g[i] = x[i - 1], g[n + 1] = x[n - 1])
# and each axis goes through conv2d_grad_wrt_inputs with the kernel k = (1, 2, .., r, .., 2, 1) / r
# (2r - 1 taps, symmetric, so the flip is moot), stride r, padding p = 2r - (r - 1) // 2 - 1. The
# gradient of a strided convolution scatters g[i] onto outputs o = i r + t - p with weight k[t];
# k peaks at t = r - 1, so g[i] peaks at o = i r + r - 1 - p, i.e. x[j] = g[j + 1] peaks at
# o = r j + (r - 1) // 2, and falls linearly to 0 one source step (r outputs) away: output o is
# x linearly interpolated at (o - (r - 1) // 2) / r, the edge values repeated beyond the ends.
#   r = 2: peaks at 0, 2, 4, ...: out = x0, (x0+x1)/2, x1, (x1+x2)/2, ..., x[n-1], x[n-1].
#   r = 3: peaks at 1, 4, ...:    out = x0, x0, x0 + (x1-x0)/3, x0 + 2(x1-x0)/3, x1, x1 (n = 2).
#   r = 4: peaks at 1, 5, ...:    o = 0 samples -1/4 -> x0 (clamped); o = 2 -> x0 + (x1-x0)/4 ...
#   r = 8: peaks at 3, 11, ...:   o = 0..3 -> x0; o = 4 -> x0 + (x1-x0)/8; ...; o = 11..15 -> x1.
# torch's align_corners=False samples at (o + 0.5) / r - 0.5 instead: x[j] peaks at
# r j + (r - 1) / 2, half an output pixel later for every even r.

#: (ratio, input row, the hand-computed output row); inputs are one row, so every output row
#: equals it (rows and columns follow the same rule, checked below on a 2-D input).
HAND_ROWS = [
    (2, [0.0, 4.0, 8.0], [0, 2, 4, 6, 8, 8]),
    (3, [0.0, 9.0], [0, 0, 3, 6, 9, 9]),
    (4, [0.0, 8.0], [0, 0, 2, 4, 6, 8, 8, 8]),
    (8, [0.0, 16.0], [0, 0, 0, 0, 2, 4, 6, 8, 10, 12, 14, 16, 16, 16, 16, 16]),
]


@pytest.mark.parametrize(("ratio", "row", "expected"), HAND_ROWS)
def test_theano_upsampling_gives_the_hand_computed_rows(ratio, row, expected):
    x = torch.tensor(row).reshape(1, 1, 1, -1)
    out = layers.theano_upsample(x, ratio)
    assert out.shape == (1, 1, ratio, ratio * len(row))
    expected = torch.tensor(expected, dtype=torch.float32).expand(ratio, -1)
    torch.testing.assert_close(out[0, 0], expected, rtol=0, atol=1e-6)
    # the same values down a column
    column = layers.theano_upsample(x.transpose(-1, -2), ratio)[0, 0]
    torch.testing.assert_close(column, expected.T, rtol=0, atol=1e-6)


def test_theano_upsampling_of_a_2x2_block_by_2_and_against_torch():
    """x = [[0, 4], [8, 12]]: rows -> [0, 2, 4, 4] and [8, 10, 12, 12]; then columns: row 0 as
    is, row 1 the mean of the two, rows 2 and 3 the second (the even ratio repeats the last)."""
    x = torch.tensor([[0.0, 4.0], [8.0, 12.0]]).reshape(1, 1, 2, 2)
    expected = torch.tensor([[0, 2, 4, 4], [4, 6, 8, 8], [8, 10, 12, 12], [8, 10, 12, 12]],
                            dtype=torch.float32)
    torch.testing.assert_close(layers.upsample_to(x, (4, 4), "theano")[0, 0], expected,
                               rtol=0, atol=1e-6)
    # torch's align_corners=False samples at -1/4, 1/4, 3/4, 5/4: [0, 1, 3, 4] along a row
    torch_rows = layers.upsample_to(x, (4, 4), "torch")[0, 0, 0]
    torch.testing.assert_close(torch_rows, torch.tensor([0.0, 1.0, 3.0, 4.0]))


@pytest.mark.parametrize("ratios", [(1, 1), (2, 2), (3, 5), (4, 4), (8, 8), (8, 2)])
def test_theano_upsampling_samples_where_the_derivation_says(ratios):
    """Random planes against an independent 1-D interpolation at (o - (r - 1) // 2) / r per
    axis (numpy, clamped to the edges), several channels and a batch at once."""
    g = torch.Generator().manual_seed(sum(ratios))
    x = torch.randn(2, 3, 5, 7, generator=g, dtype=torch.float64)
    out = layers.theano_upsample(x, ratios).numpy()

    def along(a: np.ndarray, r: int, axis: int) -> np.ndarray:
        n = a.shape[axis]
        where = (np.arange(n * r) - (r - 1) // 2) / r
        return np.apply_along_axis(lambda v: np.interp(where, np.arange(n), v), axis, a)

    expected = along(along(x.numpy(), ratios[0], 2), ratios[1], 3)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12)


def test_theano_upsampling_needs_integer_ratios_and_torch_mode_is_unchanged():
    x = torch.randn(1, 2, 3, 3)
    with pytest.raises(ValueError, match="integer ratios"):
        layers.upsample_to(x, (7, 9), "theano")
    with pytest.raises(ValueError, match="upsampling mode"):
        layers.upsample_to(x, (6, 6), "nearest")
    # the default layers compute exactly what the networks computed before the modes existed
    up = layers.BilinearUpsampling(scale=2)
    assert torch.equal(up(x), torch.nn.Upsample(scale_factor=2, mode="bilinear",
                                                align_corners=False)(x))
    assert torch.equal(layers.BilinearUpsampling()(x, (24, 24)),
                       F.interpolate(x, size=(24, 24), mode="bilinear", align_corners=False))


def test_the_upsampling_mode_travels_with_the_weights():
    preset = replace(models.get_preset("paper", width=0.0625), stream_size=32, full_size=64)
    model = models.create_coarse_fine(preset=preset)
    assert layers.upsampling_modes(model) == {"torch"}
    count = layers.set_upsampling(model, "theano")
    assert count == 4 + 1 + 1  # the decoder's four x2, COARSE's last resize, the FINE input's
    fresh = models.create_coarse_fine(preset=preset)
    fresh.load_state_dict(model.state_dict())
    assert layers.upsampling_modes(fresh) == {"theano"}
    # and it changes the maps: a whole network samples its upsampled maps elsewhere
    g = torch.Generator().manual_seed(0)
    batch = {"rgb_resized": torch.randn(1, 3, 16, preset.stream_size, preset.stream_size,
                                        generator=g),
             "rgb_last": torch.randn(1, 3, 1, preset.full_size, preset.full_size, generator=g)}
    torch_model = models.create_coarse_fine(preset=preset)
    torch_model.load_state_dict(model.state_dict())
    layers.set_upsampling(torch_model, "torch")
    with torch.no_grad():
        a = model.eval()(batch, crop=False)["full"]
        b = torch_model.eval()(batch, crop=False)["full"]
    assert a.shape == b.shape and not torch.allclose(a, b)


# --------------------------------------------------------------------------------------------
# the Keras 1 file of the whole DreyeveNet

KERAS = {"rgb": "image", "flow": "optical_flow", "seg": "segmentation"}
#: The unnamed coarse heads, numbered by Keras's global layer counter in build order.
HEAD_NUMBERS = {"image": 1, "optical_flow": 2, "segmentation": 3}
REFINE = ("refine.body.0", "refine.body.2", "refine.body.4", "refine.out")


def _keras_kernel(torch_kernel: np.ndarray, layout: str) -> np.ndarray:
    """The file's form of a torch correlation kernel (out, in, *k): Theano's is flipped in
    every spatial axis, TensorFlow's is (*k, in, out) unflipped. Written without the loader's
    :func:`~dreyeve.models.keras_weights.torch_kernel`."""
    if layout == "theano":
        return torch_kernel[(slice(None), slice(None)) + (slice(None, None, -1),) *
                            (torch_kernel.ndim - 2)].copy()
    return np.moveaxis(np.moveaxis(torch_kernel, 0, -1), 0, -2).copy()


def _dreyevenet_file(path: Path, model: models.MultiBranch, *, layout: str = "theano",
                     offset: float = 1.0, branches=("rgb", "flow", "seg"),
                     break_last: bool = False) -> dict[str, np.ndarray]:
    """Write ``model``'s parameters' shapes as the original's ``DreyeveNet.save_weights``
    (Keras 1) lays them out: root ``layer_names`` (inputs, the three
    ``<branch>_saliency_branch`` models, merges, activations), each branch model one group
    whose ``weight_names`` list, flat, its nested ``<branch>_coarse_model``'s C3D weights
    (``conv1_W`` .. ``conv4b_b``), the unnamed coarse head ``convolution2d_N``, the
    ``<branch>_refine_conv1..4`` and the ``<branch>_crop_final_conv``. Every element of every
    tensor is a distinct number (``offset`` + a running count), so a tensor in the wrong place,
    or flipped the wrong way, cannot pass. ``break_last``: the very last tensor gets a wrong
    shape. Returns the torch parameter name -> the value it must receive."""
    params = {n: p.detach().numpy() for n, p in model.named_parameters()}
    expected: dict[str, np.ndarray] = {}
    count = [offset]

    def tensor(torch_name: str, kind: str) -> np.ndarray:
        shape = params[torch_name].shape
        value = (count[0] + np.arange(int(np.prod(shape)))).reshape(shape).astype(np.float32)
        count[0] += value.size
        expected[torch_name] = value
        return _keras_kernel(value, layout) if kind == "W" else value

    top = ["image_fullframe", "image_resized", "image_cropped", "flow_fullframe",
           "flow_resized", "flow_cropped", "semseg_fullframe", "semseg_resized",
           "semseg_cropped"]
    groups: dict[str, dict[str, np.ndarray]] = {}
    for modality in branches:
        keras, own = KERAS[modality], f"branches.{modality}"
        layers_ = [(f"{own}.coarse.encoder.{name}", name) for name in layers.C3D_LAYER_NAMES]
        layers_.append((f"{own}.coarse.head", f"convolution2d_{HEAD_NUMBERS[keras]}"))
        layers_ += [(f"{own}.{module}", f"{keras}_refine_conv{i}")
                    for i, module in enumerate(REFINE, start=1)]
        layers_.append((f"{own}.crop_head", f"{keras}_crop_final_conv"))
        weights = {}
        for module, layer in layers_:
            for kind, attribute in (("W", "weight"), ("b", "bias")):
                weights[f"{layer}_{kind}"] = tensor(f"{module}.{attribute}", kind)
        groups[f"{keras}_saliency_branch"] = weights
    if break_last:
        last_group = groups[list(groups)[-1]]
        name = list(last_group)[-1]
        last_group[name] = np.zeros(last_group[name].size + 1, np.float32)
    with h5py.File(path, "w") as handle:
        names = top + list(groups) + ["merge_fine_prediction", "prediction_fine",
                                      "merge_crop_prediction", "prediction_crop"]
        handle.attrs["layer_names"] = [n.encode() for n in names]
        for name in names:
            group = handle.create_group(name)
            weights = groups.get(name, {})
            group.attrs["weight_names"] = [w.encode() for w in weights]
            for w, value in weights.items():
                group.create_dataset(w, data=value)
    return expected


def _state(model: torch.nn.Module) -> dict[str, bytes]:
    return {n: t.detach().numpy().tobytes() for n, t in model.state_dict().items()}


@pytest.mark.parametrize("layout", ["theano", "tensorflow"])
def test_every_tensor_of_the_dreyevenet_file_reaches_its_parameter(tmp_path, layout):
    model = models.create_multibranch(preset="paper", width=0.0625)
    path = tmp_path / "dreyevenet.h5"
    expected = _dreyevenet_file(path, model, layout=layout)
    assert set(expected) == {n for n, _ in model.named_parameters()}

    report = models.load_keras_weights(model, path, kernel_layout=layout, strict=True)
    assert not report.missing and not report.unused
    assert len(report.loaded) == len(expected) == 3 * 2 * (6 + 1 + 4 + 1)
    wrong = [name for name, p in model.named_parameters()
             if not np.array_equal(p.detach().numpy(), expected[name])]
    assert wrong == [], f"parameters not holding their own tensor: {wrong}"
    # the original's weights bring the original's upsampling
    assert report.upsampling == "theano"
    assert layers.upsampling_modes(model) == {"theano"}


def test_one_branch_takes_its_own_branch_of_the_dreyevenet_file(tmp_path):
    """Loading the whole file into the RGB branch sets exactly that branch's parameters from
    the ``image_saliency_branch`` group: the flow and segmentation encoders' tensors (also
    named conv1 .. conv4b) are left unused, not written over the RGB encoder."""
    path = tmp_path / "dreyevenet.h5"
    whole = models.create_multibranch(preset="paper", width=0.0625)
    expected = _dreyevenet_file(path, whole)
    branch = models.create_branch(modality="rgb", preset="paper", width=0.0625)
    report = models.load_keras_weights(branch, path, strict=True)
    assert {n.split("/")[0] for n in report.unused} == {"optical_flow_saliency_branch",
                                                        "segmentation_saliency_branch"}
    assert {n.split("/")[0] for n in report.loaded} == {"image_saliency_branch"}
    for name, p in branch.named_parameters():
        np.testing.assert_array_equal(p.detach().numpy(), expected[f"branches.rgb.{name}"])


@pytest.mark.parametrize("target", ["multibranch", "branch"])
def test_a_failed_load_leaves_every_parameter_as_it_was(tmp_path, target):
    """The file's last tensor has the wrong shape: the load raises after every other tensor
    was read and checked, and the model is bit for bit the model before, its upsampling mode
    included."""
    path = tmp_path / "broken_dreyevenet.h5"
    reference = models.create_multibranch(preset="paper", width=0.0625)
    branches = ("rgb", "flow", "seg") if target == "multibranch" else ("rgb",)
    _dreyevenet_file(path, reference, branches=branches, break_last=True)
    model = reference if target == "multibranch" else \
        models.create_branch(modality="rgb", preset="paper", width=0.0625)
    before = _state(model)
    with pytest.raises(ValueError, match=r"broken_dreyevenet\.h5.*crop_final_conv_b"):
        models.load_keras_weights(model, path)
    assert _state(model) == before
    assert layers.upsampling_modes(model) == {"torch"}


def test_a_file_that_sets_nothing_is_an_error_unless_not_strict(tmp_path):
    """A C3D Sports-1M file (root layers conv1 .. conv4b, no branch) given to the multi-branch
    model, whose encoders live in named branches: nothing to set."""
    path = tmp_path / "c3d_sports1m.h5"
    model = models.create_multibranch(preset="paper", width=0.0625)
    encoder = model.branches["rgb"].coarse.encoder
    with h5py.File(path, "w") as handle:
        handle.attrs["layer_names"] = [n.encode() for n in layers.C3D_LAYER_NAMES]
        for name in layers.C3D_LAYER_NAMES:
            conv = getattr(encoder, name)
            group = handle.create_group(name)
            group.attrs["weight_names"] = [f"{name}_W".encode(), f"{name}_b".encode()]
            group.create_dataset(f"{name}_W", data=conv.weight.detach().numpy())
            group.create_dataset(f"{name}_b", data=conv.bias.detach().numpy())
    before = _state(model)
    with pytest.raises(ValueError, match=r"c3d_sports1m\.h5: sets none of the MultiBranch's "
                                         r"parameters; expected .*image/conv1"):
        models.load_keras_weights(model, path)
    report = models.load_keras_weights(model, path, strict=False)  # the old behaviour
    assert report.loaded == [] and len(report.unused) == 12
    assert _state(model) == before
    # the same file initialises one branch's encoder, and leaves its upsampling alone
    branch = models.create_branch(modality="rgb", preset="paper", width=0.0625)
    report = models.load_keras_weights(branch, path)
    assert len(report.loaded) == 12 and report.upsampling == "torch"
