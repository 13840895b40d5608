"""A params profile's stimulus set (the keys notebook 10 declares, :data:`PROFILE_KEYS`), a
stimulus folder made without a dataset (:func:`demo_stimuli`) and one frame foveated with each
source (:func:`source_examples`, thesis Fig. 3.25)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

from ... import data
from ..codec import foveate_map
from ..fixations import top_fixations
from ..resmap import clip_kept_resolution, kept_resolution, resolution_map
from ..validate import check_choice, check_shape
from .selection import balanced_sources
from .settings import StimulusSettings
from .sources import map_or_none
from .stimulus_set import StimulusSet, make_stimuli, read_manifest, write_manifest
from .webm import encode_webm

# --------------------------------------------------------------------------------------------
# a profile's stimulus set

#: Predictors that may stand for the model's maps (the ``prediction`` clips) until a trained
#: model is plugged in: the evaluation's baselines (:func:`~dreyeve.evaluation.protocol.
#: baseline_predictors`), by name.
PREDICTION_STAND_INS = ("mean_train_gt", "gaussian")
#: The trained model as the prediction source: notebook 07's multi-branch model, whose predictor
#: the caller passes in (notebook 10: :func:`dreyeve.experiments.load_models`).
MODEL_PREDICTION = "multi_branch"
#: The central baseline's predictor: the mean training map.
CENTRAL_PREDICTOR = "mean_train_gt"


def settings_from_params(params: dict) -> StimulusSettings:
    """The :class:`StimulusSettings` of a params profile (the keys notebook 10 declares)."""
    return StimulusSettings(
        clips=int(params["stimulus_clips"]), clip_frames=int(params["stimulus_clip_frames"]),
        frame_size=(int(params["stimulus_height"]), int(params["stimulus_width"])),
        codec=str(params["stimulus_codec"]), map_step=int(params["stimulus_map_step"]),
        seed=int(params["seed"]))


def profile_predictors(dataset: data.Dataset, params: dict, *, model=None,
                       progress: bool = True) -> tuple[object, object]:
    """(prediction, central) predictors of a params profile: ``stimulus_prediction`` names the
    source of the prediction clips, the trained model (:data:`MODEL_PREDICTION`: ``model``, its
    predictor, which the caller passes in) or a stand-in for it (:data:`PREDICTION_STAND_INS`);
    the central baseline is the mean training map (``mean_map_step``, ``gaussian_sigma_frac`` as
    notebook 03 uses them).

    Raises:
        ValueError: ``stimulus_prediction`` is the model and ``model`` is None.
    """
    from ...evaluation.protocol import baseline_predictors

    name = str(params["stimulus_prediction"])
    check_choice(name, (*PREDICTION_STAND_INS, MODEL_PREDICTION), "stimulus_prediction")
    if name == MODEL_PREDICTION and model is None:
        raise ValueError(f"stimulus_prediction {name!r} needs the model's predictor (model=...)")
    predictors, _ = baseline_predictors(dataset, sigma_frac=float(params["gaussian_sigma_frac"]),
                                        mean_map_step=int(params["mean_map_step"]),
                                        progress=progress)
    if name == MODEL_PREDICTION:
        return model, predictors[CENTRAL_PREDICTOR]
    return predictors[name], predictors[CENTRAL_PREDICTOR]


def profile_stimulus_set(dataset: data.Dataset, params: dict, *, model=None,
                         progress: bool = True, workers: int | None = None) -> StimulusSet:
    """The stimulus set a params profile describes (made when missing, cached); ``model``: the
    trained model's predictor when ``stimulus_prediction`` names it (:func:`profile_predictors`)."""
    prediction, central = profile_predictors(dataset, params, model=model, progress=progress)
    return make_stimuli(dataset, settings_from_params(params), prediction=prediction,
                        central=central, workers=workers if workers is not None
                        else int(params.get("workers", 0)), progress=progress)


def demo_stimuli(folder: str | os.PathLike[str], *, clips: int = 12, frames: int = 10,
                 size: tuple[int, int] = (90, 160), fps: float = data.GARMIN_FPS,
                 codec: str = "vp8", seed: int = 0) -> StimulusSet:
    """A stimulus folder made without a dataset, to try the questionnaire (and test it): clips
    of a drifting pattern foveated at one moving fixation, with a manifest whose sources and
    acting halves are balanced (as :func:`select_clips` balances them) and whose runs, drivers
    and conditions are placeholders (test runs 38.., drivers D1..D8). Not a stimulus of the
    experiment."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    h, w = check_shape(size, "size")
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    rows = []
    halves = {True: balanced_sources(clips // 2, rng),
              False: balanced_sources(clips - clips // 2, rng)}
    for i in range(clips):
        acting = i % 2 == 0
        source = halves[acting].pop()
        phase = rng.uniform(0, 2 * np.pi)
        kept, images = [], []
        for f in range(frames):
            t = phase + f / fps
            base = 110 + 70 * np.sin(xx / w * 12.566 + 3 * t) * np.cos(yy / h * 6.283 - t)
            image = np.clip(np.stack([base, 220 - base, 0.5 * base + 60], axis=-1), 0, 255
                            ).astype(np.uint8)
            fix = np.array([[int(w / 2 + w / 4 * np.cos(t)), int(h / 2 + h / 4 * np.sin(t))]])
            r = resolution_map((h, w), fix)
            kept.append(kept_resolution(r))
            images.append(foveate_map(image, r))
        clip_id = f"c{i:04d}"
        video = encode_webm(out / f"{clip_id}.webm", images, fps=fps, codec=codec)
        rows.append({"clip_id": clip_id, "run": 38 + i % 37, "start": 0, "frames": frames,
                     "source": source, "acting": acting, "acting_frames": frames if acting else 0,
                     "driver": data.DRIVERS[i % len(data.DRIVERS)], "landscape": "Downtown",
                     "time_of_day": "Morning", "weather": "Sunny",
                     "kept_resolution": clip_kept_resolution(kept), "held_frames": 0,
                     "file": video.name, "bytes": video.stat().st_size})
    write_manifest(out, pd.DataFrame(rows))
    return StimulusSet(out, read_manifest(out))


def source_examples(dataset: data.Dataset, run: int, frame: int, predictors: dict, *,
                    size: tuple[int, int], settings: StimulusSettings | None = None
                    ) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """One frame foveated with each source's map, as a stimulus clip would show it (thesis
    Fig. 3.25).

    Args:
        predictors: source -> Predictor (e.g. the three of a stimulus set).
        size: (height, width) of the stimuli.
    Returns:
        source -> (map resized to ``size``, its fixations, the foveated frame). A predictor
        without a map of ``frame`` (a model predicting only the protocol's samples) shows its
        latest earlier map, as the clips hold it.
    """
    s = settings or StimulusSettings(frame_size=size)
    r = dataset.run(run)
    image = r.garmin_frame(frame, size)
    out = {}
    for source, predictor in predictors.items():
        m = None
        for earlier in range(frame, -1, -1):
            m = map_or_none(predictor, r, earlier, size)
            if m is not None:
                break
        if m is None:
            raise LookupError(f"{source}: no map of run {run:02d} at or before frame {frame}")
        fix = top_fixations(m, s.fixations)
        out[source] = (m, fix, foveate_map(image, resolution_map(size, fix), levels=s.levels,
                                           expand=s.expand, blending=s.blending))
    return out


#: The params keys a stimulus set is made from (:func:`settings_from_params`,
#: :func:`profile_predictors`), all declared by notebook 10.
PROFILE_KEYS = ("stimulus_clips", "stimulus_clip_frames", "stimulus_height", "stimulus_width",
                "stimulus_codec", "stimulus_map_step", "stimulus_prediction", "seed",
                "gaussian_sigma_frac", "mean_map_step", "workers")
