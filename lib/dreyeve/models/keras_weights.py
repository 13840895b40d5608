"""The released Keras 1 / Theano weights of the original DR(eye)VE model (and of C3D trained on
Sports-1M) loaded into this package's ``paper`` preset.

File layout read (Keras 1 ``save_weights``): an HDF5 file whose root (or ``model_weights``
group, for files written by ``model.save``) lists ``layer_names``; each layer's group lists its
``weight_names`` (``conv1_W``, ``conv1_b``, in TensorFlow-era files ``conv1_W:0``), nested models
(a branch's COARSE) holding their layers' weights in their own group. Layer names of the
original: ``conv1, conv2, conv3a, conv3b, conv4a, conv4b`` (C3D, inside ``<branch>_coarse_model``),
an unnamed ``convolution2d_N`` 1-channel convolution after COARSE on the resized clip,
``<branch>_crop_final_conv`` on the cropped clip and ``<branch>_refine_conv1..4``; branches are
named ``image``, ``optical_flow`` and ``segmentation`` (:data:`KERAS_BRANCH_NAMES`).

Kernels: Theano (``th`` dim ordering) stores Convolution3D kernels as (out, in, t, h, w) and
Convolution2D as (out, in, h, w), and Theano's convolution flips them (a true convolution), while
torch correlates: every kernel is therefore reversed along its time and space axes
(``kernel_layout="theano"``). Files written with the TensorFlow backend hold (t, h, w, in, out)
kernels that correlate: they are transposed, not flipped (``kernel_layout="tensorflow"``).

Upsampling: the original's ``BilinearUpsampling`` layers (x8 after C3D, x4 before REFINE) call
Theano's ``bilinear_upsampling``, which samples elsewhere than torch's ``align_corners=False``
(:func:`dreyeve.models.layers.theano_upsample`); a file holding the DR(eye)VE network's own
layers therefore switches the model's upsampling layers to ``"theano"``, and the mode travels
with the weights (a buffer of each layer). C3D's Sports-1M file sets only the encoder and leaves
the mode alone: the layers after it are trained here, in whatever mode the model has.

All or nothing: a load that raises leaves the model untouched; a file that sets nothing is an
error unless ``strict=False``.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from .layers import C3D_LAYER_NAMES, set_upsampling, upsampling_modes

#: The original's branch names, by this package's modality.
KERAS_BRANCH_NAMES = {"rgb": "image", "flow": "optical_flow", "seg": "segmentation"}
KERNEL_LAYOUTS = ("theano", "tensorflow")


@dataclass
class KerasWeights:
    """What :func:`load_keras_weights` did: parameters loaded (torch names), weights of the
    file left unused (file paths) and parameters of the model the file did not set."""

    loaded: list[str] = field(default_factory=list)
    unused: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    #: the model's upsampling mode after the load ("theano", "torch"; "" without such layers)
    upsampling: str = ""


def read_keras_h5(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Every weight of a Keras 1 HDF5 file: ``"group/.../weight_name"`` -> array, in the
    order the file's ``layer_names`` and ``weight_names`` list them."""
    import h5py

    path = Path(path)
    out: dict[str, np.ndarray] = {}

    def names(attrs, key: str) -> list[str]:
        return [n.decode() if isinstance(n, bytes) else str(n) for n in attrs.get(key, [])]

    def walk(group, prefix: str) -> None:
        listed = names(group.attrs, "weight_names")
        for weight in listed:
            out[f"{prefix}{weight}"] = np.asarray(group[weight])
        for layer in names(group.attrs, "layer_names"):
            walk(group[layer], f"{prefix}{layer}/")
        if not listed and "layer_names" not in group.attrs:
            for key, item in group.items():  # groups without the attributes: plain datasets
                if hasattr(item, "shape"):
                    out[f"{prefix}{key}"] = np.asarray(item)
                else:
                    walk(item, f"{prefix}{key}/")

    try:
        with h5py.File(path, "r") as handle:
            root = handle["model_weights"] if "model_weights" in handle else handle
            walk(root, "")
    except OSError as exc:
        raise ValueError(f"{path}: not a readable HDF5 weights file ({exc})") from exc
    if not out:
        raise ValueError(f"{path}: no weights found (expected Keras 1 layer groups)")
    return out


_WEIGHT = re.compile(r"^(?P<layer>.+?)_(?P<kind>W|b)(?::\d+)?$")


def torch_kernel(kernel: np.ndarray, layout: str) -> np.ndarray:
    """A Keras convolution kernel as a torch (out, in, *k) correlation kernel."""
    kernel = np.asarray(kernel, np.float32)
    if layout == "theano":
        spatial = tuple(range(2, kernel.ndim))
        return np.ascontiguousarray(np.flip(kernel, axis=spatial))
    if layout == "tensorflow":
        order = (kernel.ndim - 1, kernel.ndim - 2, *range(kernel.ndim - 2))
        return np.ascontiguousarray(kernel.transpose(order))
    raise ValueError(f"kernel_layout must be one of {', '.join(KERNEL_LAYOUTS)}, got {layout!r}")


def _targets(model: nn.Module, branch_names: Mapping[str, str]) -> dict[tuple[str, str], nn.Module]:
    """(keras branch or "", keras layer) -> the torch convolution it sets."""
    from .coarse_fine import CoarseFine
    from .multibranch import Branch, Coarse, MultiBranch

    targets: dict[tuple[str, str], nn.Module] = {}

    def branch_targets(branch: Branch, keras: str) -> None:
        for name in C3D_LAYER_NAMES:
            targets[(keras, name)] = getattr(branch.coarse.encoder, name)
        targets[(keras, "head")] = branch.coarse.head
        targets[(keras, f"{keras}_crop_final_conv")] = branch.crop_head
        convs = [m for m in branch.refine.body if isinstance(m, nn.Conv2d)] + [branch.refine.out]
        for i, conv in enumerate(convs, start=1):
            targets[(keras, f"{keras}_refine_conv{i}")] = conv

    if isinstance(model, MultiBranch):
        for modality, branch in model.branches.items():
            branch_targets(branch, branch_names[modality])
    elif isinstance(model, Branch):
        branch_targets(model, branch_names[model.modality])
        for name in C3D_LAYER_NAMES:  # a C3D file has no branch prefix
            targets[("", name)] = getattr(model.coarse.encoder, name)
    elif isinstance(model, Coarse | CoarseFine):
        encoder = model.encoder if isinstance(model, Coarse) else model.coarse.encoder
        for name in C3D_LAYER_NAMES:
            targets[("", name)] = getattr(encoder, name)
    else:
        raise TypeError(f"no Keras layer mapping for {type(model).__name__}")
    return targets


def _branch_order(model: nn.Module, branch_names: Mapping[str, str]) -> list[str]:
    """The Keras branch names of ``model``'s branches, in build order."""
    from .multibranch import Branch, MultiBranch

    if isinstance(model, MultiBranch):
        return [branch_names[m] for m in model.branches]
    if isinstance(model, Branch):
        return [branch_names[model.modality]]
    return []


def _locate(path: str, branch_names: Mapping[str, str]) -> tuple[str, str, str] | None:
    """File path of a weight -> (keras branch or "", layer, "W" or "b")."""
    parts = path.split("/")
    match = _WEIGHT.match(parts[-1])
    if not match:
        return None
    layer, kind = match.group("layer"), match.group("kind")
    branch = ""
    for keras in sorted(branch_names.values(), key=len, reverse=True):
        if any(p == keras or p.startswith(f"{keras}_") for p in parts[:-1]) or \
                layer.startswith(f"{keras}_"):
            branch = keras
            break
    if re.fullmatch(r"convolution2d_\d+", layer):
        layer = "head"
    return branch, layer, kind


def _unprefixed_heads(names, branch_names: Mapping[str, str],
                      order: list[str]) -> dict[str, str]:
    """File path -> Keras branch for the ``convolution2d_N`` heads outside any branch group:
    Keras numbers layers in creation order and the original builds its branches in the order
    image, optical_flow, segmentation, so the k-th distinct N belongs to the k-th branch the
    file holds, in that order (a file naming no branch: the model's branches, ``order``)."""
    numbered: dict[int, list[str]] = {}
    in_file: set[str] = set()
    for name in names:
        place = _locate(name, branch_names)
        if place is None:
            continue
        if place[0]:
            in_file.add(place[0])
        elif place[1] == "head":
            number = int(re.findall(r"convolution2d_(\d+)", name)[-1])
            numbered.setdefault(number, []).append(name)
    branches = [b for b in branch_names.values() if b in in_file] or order
    return {name: branch for branch, number in zip(branches, sorted(numbered), strict=False)
            for name in numbered[number]}


def load_keras_weights(model: nn.Module, path: str | os.PathLike[str], *,
                       kernel_layout: str = "theano",
                       branch_names: Mapping[str, str] = KERAS_BRANCH_NAMES,
                       strict: bool | None = None,
                       upsampling: str | None = None) -> KerasWeights:
    """Load the original's Keras 1 weights (``.h5``) into ``model`` (any preset whose layer
    shapes match the file: ``paper`` for the released files).

    Works on a :class:`~dreyeve.models.MultiBranch` (every branch), a
    :class:`~dreyeve.models.Branch` (its own branch of a multi-branch file, or a one-branch
    file, or C3D's encoder layers), a :class:`~dreyeve.models.Coarse` or the Sec. 3.2
    :class:`~dreyeve.models.CoarseFine` (encoder only: C3D's ``conv1 .. conv4b``, as the
    Sports-1M file ``w_up2_conv4_new.h5`` holds them).

    All or nothing: every tensor is converted and checked against its destination first, and
    the model's parameters are written only once all have passed, so a load that raises
    leaves the model exactly as it was.

    Args:
        strict: None (default): an error when the file sets none of the model's parameters
            (a C3D file given to a multi-branch model, a file of another network); True: also
            an error when any parameter of the model is left unset; False: never an error for
            what the file covers (the report says it).
        upsampling: the mode (:data:`~dreyeve.models.layers.UPSAMPLING_MODES`) the model's
            upsampling layers take after the load; None: "theano" when the file set any layer
            of the original DR(eye)VE network beyond C3D's encoder (its heads and REFINE
            layers were trained through Theano's ``bilinear_upsampling``), the model's own
            mode otherwise (C3D's Sports-1M encoder never saw those layers).

    Raises:
        ValueError: a weight's shape differs from the model's (names the file and the layer),
            or the file sets nothing (unless ``strict`` is False), or ``strict`` and some
            model parameter was not in the file.
    """
    path = Path(path)
    weights = read_keras_h5(path)
    targets = _targets(model, branch_names)
    report = KerasWeights()
    staged: dict[int, tuple[torch.Tensor, torch.Tensor]] = {}  # id(param) -> (param, value)
    beyond_encoder = False
    heads = _unprefixed_heads(weights, branch_names, _branch_order(model, branch_names))
    for name, value in weights.items():
        place = _locate(name, branch_names)
        module = None
        if place is not None:
            branch, layer, kind = place
            branch = heads.get(name, branch)
            module = targets.get((branch, layer))
            if module is None and not branch:  # C3D's unprefixed encoder layers
                module = targets.get(("", layer))
        if module is None:
            report.unused.append(name)
            continue
        conv = module if isinstance(module, nn.Conv2d | nn.Conv3d) else None
        if conv is None:
            raise ValueError(f"{path}: layer {name} maps to a separable block, which the "
                             f"original never had (load into the paper preset)")
        param = conv.weight if kind == "W" else conv.bias
        array = torch_kernel(value, kernel_layout) if kind == "W" else \
            np.asarray(value, np.float32)
        if tuple(array.shape) != tuple(param.shape):
            raise ValueError(f"{path}: weight {name} has shape {tuple(array.shape)} (as torch "
                             f"{'kernel' if kind == 'W' else 'bias'}), the model's "
                             f"{tuple(param.shape)}: is the model built with the matching "
                             f"preset and width 1?")
        if id(param) in staged:
            raise ValueError(f"{path}: weight {name} sets a parameter another weight of the "
                             f"file set already (is the file's layout the original's?)")
        staged[id(param)] = (param, torch.from_numpy(array))
        beyond_encoder |= layer not in C3D_LAYER_NAMES
        report.loaded.append(name)
    report.missing = [n for n, p in model.named_parameters() if id(p) not in staged]
    if not staged and strict is not False:
        expected = sorted({f"{b}/{layer}" if b else layer for b, layer in targets})
        raise ValueError(f"{path}: sets none of the {type(model).__name__}'s parameters; "
                         f"expected weights of the layers {', '.join(expected[:8])}"
                         f"{', ...' if len(expected) > 8 else ''} (the file holds "
                         f"{', '.join(list(weights)[:4])}{', ...' if len(weights) > 4 else ''});"
                         f" strict=False accepts it")
    if strict and report.missing:
        raise ValueError(f"{path}: the file sets no value for {', '.join(report.missing)}")
    with torch.no_grad():  # every check passed: commit
        for param, value in staged.values():
            param.copy_(value)
    mode = upsampling or ("theano" if beyond_encoder else None)
    if mode is not None:
        set_upsampling(model, mode)
    modes = upsampling_modes(model)
    report.upsampling = modes.pop() if len(modes) == 1 else ("mixed" if modes else "")
    return report
