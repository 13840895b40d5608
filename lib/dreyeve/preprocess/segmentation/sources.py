"""The sources (``oracle``, ``degraded``, ``files``, ``model``) and :func:`segmentation_source`,
which picks one by name.
"""

from __future__ import annotations

import hashlib
import os
import sys
from collections.abc import Callable, Sequence
from functools import cached_property
from pathlib import Path

import numpy as np

from ... import data
from ...data import truth
from ...data.layout import TRUTH_DIR
from ...study.atomic import file_sha256
from ...study.cache import code_version
from ..working import working_size
from .arrays import (
    _check_size,
    _frame_list,
    one_hot_resized,
    resize_labels,
    resize_probabilities,
    run_number,
    sample_labels,
    scores_to_probabilities,
)
from .degradation import Degradation, degrade
from .files import _files_fingerprint, probability_file_path, read_probability_file
from .interface import (
    _EXPORTED_PROGRAM_SUFFIX,
    _N_CLASSES,
    RENAMED_KINDS,
    SCORE_MODES,
    SEGMENTATION_DIR,
    SOURCE_KINDS,
    ProbabilitySource,
    RunLike,
)


class _Source:
    """Shared parts: labels as the argmax of the probabilities."""

    name = ""

    def probabilities(self, run: RunLike, frames: Sequence[int],
                      size: tuple[int, int]) -> np.ndarray:
        raise NotImplementedError

    def labels(self, run: RunLike, frames: Sequence[int], size: tuple[int, int]) -> np.ndarray:
        """(N, H, W) uint8: argmax over the classes of :meth:`probabilities` at ``size``."""
        return np.argmax(self.probabilities(run, frames, size), axis=1).astype(np.uint8)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name})"


def _missing_truth_error(root: Path, kind: str) -> data.DatasetMissingError:
    return data.DatasetMissingError(
        f"{root / TRUTH_DIR}: not found, so {root} is not the synthetic world; the {kind!r} "
        f"segmentation source reads the world's truth labels. On real data give per-frame "
        f"probability files ('files': {root / SEGMENTATION_DIR}/NN/FFFFFF.npz) or a segmenter "
        f"('model': a callable or a torch model file).")


class OracleSource(_Source):
    """The synthetic world's truth labels as one-hot probabilities (``oracle``).

    :meth:`labels` are the truth resized by nearest neighbour (exact); :meth:`probabilities`
    are the one-hot maps resized per class, so they are soft where a resized pixel straddles a
    boundary. The run's labels are read once and kept while the same run is asked for.
    """

    name = "oracle"

    def __init__(self, dataset_root: str | os.PathLike[str]):
        self.root = Path(dataset_root)
        if not truth.truth_available(self.root):
            raise _missing_truth_error(self.root, self.name)
        self._run: int | None = None
        self._labels: np.ndarray | None = None

    @cached_property
    def version(self) -> str:
        files = list((self.root / TRUTH_DIR).glob("[0-9][0-9]/labels.npz"))
        return f"{self.name}:{code_version(__name__)}:{_files_fingerprint(files, self.root)}"

    def truth_labels(self, run: RunLike, frames: Sequence[int]) -> np.ndarray:
        """(N, H, W) uint8 truth train ids of ``frames`` at the world's roof resolution."""
        number = run_number(run)
        if self._run != number:
            path = truth.truth_dir(self.root, number) / "labels.npz"
            if not path.is_file():
                raise data.DatasetMissingError(f"{path}: truth labels of run {number:02d} not "
                                               f"found")
            labels = truth.load_labels(self.root, number)
            if labels.ndim != 3 or (labels.size and int(labels.max()) >= _N_CLASSES):
                raise data.DatasetFormatError(
                    path, f"expected (N, H, W) train ids 0..18, found shape {labels.shape}, "
                    f"max {int(labels.max()) if labels.size else None}")
            self._run, self._labels = number, labels
        assert self._labels is not None
        frames = _frame_list(frames)
        beyond = [f for f in frames if f >= len(self._labels)]
        if beyond:
            raise data.DatasetFormatError(
                truth.truth_dir(self.root, number) / "labels.npz",
                f"frames {beyond} requested but the truth of run {number:02d} holds "
                f"{len(self._labels)} frames")
        return self._labels[frames]

    def probabilities(self, run: RunLike, frames: Sequence[int],
                      size: tuple[int, int]) -> np.ndarray:
        """(N, 19, H, W) float32 one-hot truth, resized per class to ``size``."""
        size = _check_size(size)
        labels = self.truth_labels(run, frames)
        out = np.empty((len(labels), _N_CLASSES, *size), np.float32)
        for i, frame_labels in enumerate(labels):
            out[i] = one_hot_resized(frame_labels, size)
        return out

    def labels(self, run: RunLike, frames: Sequence[int], size: tuple[int, int]) -> np.ndarray:
        """(N, H, W) uint8 truth labels resized to ``size`` by nearest neighbour."""
        size = _check_size(size)
        labels = self.truth_labels(run, frames)
        out = np.empty((len(labels), *size), np.uint8)
        for i, frame_labels in enumerate(labels):
            out[i] = resize_labels(frame_labels, size)
        return out


class DegradedSource(_Source):
    """The truth degraded like a real network's output (``degraded``, :func:`degrade`), then
    resized per class to the asked size.

    ``working_scale`` 0 (the default): the degradation runs at the truth's (the roof's)
    resolution. Otherwise it runs on the truth labels shrunk by nearest neighbour (sampled at
    the output pixels' centres, :func:`sample_labels`) to the working resolution of the asked size (:func:`dreyeve.preprocess.working.working_size`;
    the roof's resolution still when the size asks for it, as the paper's clips do); the clip
    caches pass their spec's (:data:`dreyeve.preprocess.working.WORKING_SCALE`). The
    degradation's lengths and areas scale with the labels' height, so a smaller working
    resolution degrades the same scene alike, not identically.
    """

    name = "degraded"

    def __init__(self, dataset_root: str | os.PathLike[str],
                 settings: Degradation = Degradation(), *, working_scale: int = 0):
        self.root = Path(dataset_root)
        if not truth.truth_available(self.root):
            raise _missing_truth_error(self.root, self.name)
        if isinstance(working_scale, bool) or int(working_scale) != working_scale or \
                working_scale < 0:
            raise ValueError(f"working_scale must be a non-negative integer, got "
                             f"{working_scale!r}")
        self.oracle = OracleSource(self.root)
        self.settings = settings
        self.working_scale = int(working_scale)

    @cached_property
    def version(self) -> str:
        return (f"{self.name}:{self.settings.digest()}:working{self.working_scale}:"
                f"{self.oracle.version}")

    def probabilities(self, run: RunLike, frames: Sequence[int],
                      size: tuple[int, int]) -> np.ndarray:
        """(N, 19, H, W) float32 degraded probabilities at ``size``."""
        size = _check_size(size)
        number = run_number(run)
        frames = _frame_list(frames)
        labels = self.oracle.truth_labels(number, frames)
        working = working_size(labels.shape[1:], size, self.working_scale)
        out = np.empty((len(frames), _N_CLASSES, *size), np.float32)
        for i, (frame, frame_labels) in enumerate(zip(frames, labels, strict=True)):
            out[i] = resize_probabilities(
                degrade(sample_labels(frame_labels, working), self.settings, run=number,
                        frame=frame), size)
        return out


class FileSource(_Source):
    """Per-frame probability files under ``directory`` (``files``; layout: module docstring)."""

    name = "files"

    def __init__(self, directory: str | os.PathLike[str], scores: str = "auto"):
        self.directory = Path(directory)
        if scores not in SCORE_MODES:
            raise ValueError(f"scores mode {scores!r} is not one of {', '.join(SCORE_MODES)}")
        self.scores = scores
        if not self.directory.is_dir():
            raise data.DatasetMissingError(
                f"{self.directory}: segmentation folder not found; the 'files' source reads "
                f"{self.directory}/NN/FFFFFF.npz, one (19, H, W) array per garmin frame. Write "
                f"them there or pass another directory, or use 'model' (a segmenter), or "
                f"'oracle' / 'degraded' on the synthetic world.")

    @cached_property
    def version(self) -> str:
        files = list(self.directory.glob("[0-9][0-9]/*.npz"))
        return (f"{self.name}:{code_version(__name__)}:{self.scores}:"
                f"{_files_fingerprint(files, self.directory)}")

    def path(self, run: RunLike, frame: int) -> Path:
        """The file of garmin ``frame`` of ``run``."""
        return probability_file_path(self.directory, run_number(run), frame)

    def probabilities(self, run: RunLike, frames: Sequence[int],
                      size: tuple[int, int]) -> np.ndarray:
        """(N, 19, H, W) float32 probabilities read from the files, resized to ``size``."""
        size = _check_size(size)
        frames = _frame_list(frames)
        out = np.empty((len(frames), _N_CLASSES, *size), np.float32)
        for i, frame in enumerate(frames):
            path = self.path(run, frame)
            scores = read_probability_file(path)
            try:
                probabilities = scores_to_probabilities(scores, self.scores, str(path))
            except ValueError as exc:
                raise data.DatasetFormatError(path, str(exc).removeprefix(f"{path}: ")) from None
            out[i] = resize_probabilities(probabilities, size)
        return out


def _is_torch_module(segmenter: object) -> bool:
    """Whether ``segmenter`` is a loaded torch module (checked without importing torch)."""
    torch = sys.modules.get("torch")
    return torch is not None and isinstance(segmenter, torch.nn.Module)


def _state_digest(module) -> str:
    """Short hash of a torch module's parameters and buffers (names, shapes, values)."""
    digest = hashlib.sha256()
    for name, tensor in sorted(module.state_dict().items()):
        values = tensor.detach().cpu()
        digest.update(f"{name}{tuple(values.shape)}{values.dtype}".encode())
        digest.update(values.double().numpy().tobytes())  # float64 holds every dtype's values
    return digest.hexdigest()[:16]


class ModelSource(_Source):
    """A user-supplied segmenter run on the roof frames (``model``).

    ``segmenter``: a callable ``rgb (H, W, 3) uint8 -> (19, h, w)`` (or (1, 19, h, w)) scores;
    or a torch model: the path of a TorchScript module (``torch.jit.save``; read by
    ``torch.jit.load``), of a ``.pt2`` program (``torch.export.save``), or a loaded
    ``torch.nn.Module`` (moved to the device in place). A torch model receives a float32
    tensor (1, 3, H, W) of RGB values in [0, 1] and returns scores (1, 19, h, w); it runs on the
    GPU when present (``device="auto"``), else on the CPU. ``input_size``: (height, width) the
    frames are read at, None for the video's own size. ``scores``: see the module docstring.
    ``version``: names a callable's behaviour in :attr:`version` (default its qualified name);
    a model file is identified by the SHA-256 of its bytes, a loaded module by that of its
    parameters and buffers.
    """

    name = "model"

    def __init__(self, segmenter: Callable[[np.ndarray], np.ndarray] | str | os.PathLike[str],
                 *, input_size: tuple[int, int] | None = None, scores: str = "auto",
                 device: str = "auto", version: str | None = None):
        if scores not in SCORE_MODES:
            raise ValueError(f"scores mode {scores!r} is not one of {', '.join(SCORE_MODES)}")
        self.scores, self.device = scores, device
        self.input_size = None if input_size is None else _check_size(input_size)
        self._path: Path | None = None
        self._module = None
        self._module_ready = False
        self._callable: Callable[[np.ndarray], np.ndarray] | None = None
        if isinstance(segmenter, str | os.PathLike):
            self._path = Path(segmenter)
            if not self._path.is_file():
                raise FileNotFoundError(f"{self._path}: segmenter file not found (the 'model' "
                                        f"source needs a file saved by torch.jit.save or "
                                        f"torch.export.save, or a callable)")
            self.described = f"torch model {self._path.name}"
        elif _is_torch_module(segmenter):
            self._module = segmenter
            self.described = version or f"torch module {type(segmenter).__qualname__}"
        elif callable(segmenter):
            self._callable = segmenter
            qualname = getattr(segmenter, "__qualname__", type(segmenter).__qualname__)
            self.described = version or f"{getattr(segmenter, '__module__', '')}.{qualname}"
        else:
            raise TypeError(f"segmenter must be a callable or the path of a torch model file, "
                            f"got {type(segmenter).__name__}")

    @cached_property
    def version(self) -> str:
        if self._path is not None:
            identity = "torch-" + file_sha256(self._path)[:16]
        elif self._module is not None:
            identity = f"{self.described}-{_state_digest(self._module)}"
        else:
            identity = self.described
        return (f"{self.name}:{code_version(__name__)}:{identity}:{self.input_size}:"
                f"{self.scores}")

    def _torch_module(self):
        """torch and the model, loaded (or moved) onto ``self.device`` at the first call."""
        import torch  # only this source needs torch

        if self._module_ready:
            return torch, self._module
        if self.device == "auto":
            self.device = "cuda" if torch.cuda.is_available() else "cpu"
        if self._path is None:
            self._module = self._module.to(self.device).eval()
        elif self._path.suffix == _EXPORTED_PROGRAM_SUFFIX:
            from torch.export.passes import move_to_device_pass

            program = move_to_device_pass(torch.export.load(str(self._path)), self.device)
            self._module = program.module()  # an exported graph is already in inference form
        else:
            self._module = torch.jit.load(str(self._path), map_location=self.device).eval()
        self._module_ready = True
        return torch, self._module

    def scores_of(self, rgb: np.ndarray) -> np.ndarray:
        """The segmenter's raw output for one (H, W, 3) uint8 RGB frame, as a float32 array."""
        if self._callable is not None:
            return np.asarray(self._callable(rgb), dtype=np.float32)
        torch, module = self._torch_module()
        tensor = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1)[None]
        tensor = tensor.to(device=self.device, dtype=torch.float32) / 255.0
        with torch.inference_mode():
            output = module(tensor)
        return output.detach().float().cpu().numpy()

    def probabilities(self, run: RunLike, frames: Sequence[int],
                      size: tuple[int, int]) -> np.ndarray:
        """(N, 19, H, W) float32 probabilities of the segmenter on the roof frames of ``run``
        (a :class:`dreyeve.data.Run`: this source reads the video), resized to ``size``."""
        if not isinstance(run, data.Run):
            raise TypeError("the 'model' source reads the roof video: pass a dreyeve.data.Run, "
                            f"not {type(run).__name__}")
        size = _check_size(size)
        frames = _frame_list(frames)
        out = np.empty((len(frames), _N_CLASSES, *size), np.float32)
        for i, frame in enumerate(frames):
            scores = self.scores_of(run.garmin_frame(frame, self.input_size))
            if scores.ndim == 4 and scores.shape[0] == 1:
                scores = scores[0]
            where = f"{self.described} on frame {frame} of run {run.number:02d}"
            if scores.ndim != 3 or scores.shape[0] != _N_CLASSES or 0 in scores.shape:
                raise ValueError(f"{where}: output of shape {scores.shape}, expected (19, h, w) "
                                 f"or (1, 19, h, w) class scores")
            out[i] = resize_probabilities(scores_to_probabilities(scores, self.scores, where),
                                          size)
        return out


def check_kind(kind: str) -> None:
    """Raise ValueError unless ``kind`` is one of :data:`SOURCE_KINDS`; an old name's message
    names the kind that replaced it (:data:`RENAMED_KINDS`)."""
    if kind in RENAMED_KINDS:
        raise ValueError(f"segmentation source {kind!r} is now called "
                         f"{RENAMED_KINDS[kind]!r}: set segmentation_source / segmentation_kind "
                         f"to {RENAMED_KINDS[kind]!r}")
    if kind not in SOURCE_KINDS:
        raise ValueError(f"unknown segmentation source {kind!r}: choose one of "
                         f"{', '.join(SOURCE_KINDS)}")


def segmentation_source(kind: str, dataset_root: str | os.PathLike[str] | None = None,
                        **options) -> ProbabilitySource:
    """The segmentation source ``kind`` (one of :data:`SOURCE_KINDS`).

    Options by kind:
        oracle: none.
        degraded: the fields of :class:`Degradation` (``seed``, ``strength``, ...), or
            ``settings=Degradation(...)``; ``working_scale`` (default 0, the truth's resolution: see
            :class:`DegradedSource`).
        files: ``directory`` (default ``dataset_root / "segmentation"``), ``scores``.
        model: ``segmenter`` (required), ``input_size``, ``scores``, ``device``, ``version``
            (see :class:`ModelSource`).

    Raises:
        DatasetMissingError: the source's data is absent (no truth folder for oracle /
            degraded, no folder for files); the message names the path and the alternatives.
        ValueError / TypeError: an unknown kind or option, or a missing required option.
    """
    check_kind(kind)
    if kind == "model":
        if "segmenter" not in options:
            raise TypeError("the 'model' segmentation source needs segmenter=: a callable "
                            "rgb (H, W, 3) uint8 -> (19, h, w) scores, or the path of a "
                            "TorchScript (torch.jit.save) or .pt2 (torch.export.save) model")
        return ModelSource(options.pop("segmenter"), **options)
    if kind == "files" and options.get("directory"):
        return FileSource(options.pop("directory"), **options)
    if kind == "files":
        options.pop("directory", None)  # an empty directory means the default
    if dataset_root is None or str(dataset_root) == "":
        raise ValueError(f"the {kind!r} segmentation source needs dataset_root")
    root = Path(dataset_root)
    if kind == "files":
        return FileSource(root / SEGMENTATION_DIR, **options)
    if kind == "oracle":
        if options:
            raise TypeError(f"the 'oracle' segmentation source takes no options, got "
                            f"{sorted(options)}")
        return OracleSource(root)
    working_scale = options.pop("working_scale", 0)
    settings = options.pop("settings", None)
    if settings is not None and options:
        raise TypeError("give either settings= or Degradation fields, not both")
    return DegradedSource(root, settings if settings is not None else Degradation(**options),
                          working_scale=working_scale)
