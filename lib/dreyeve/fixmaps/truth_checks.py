"""The fixation-map pipeline checked against the synthetic world's truth.

The truth is read through :mod:`dreyeve.data.truth` (the real release has none): per gaze sample
the true roof-frame point, the true glasses point, the written measurement and the 3-D point;
per frame the true roof camera. Errors are in pixels of the roof video. The drift tables need no
truth and run on real data too.
"""

from __future__ import annotations

import sys
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import pandas as pd

from .. import data
from ..data import subsequence_mask
from ..data.truth import load_run_truth, truth_dir
from ..evaluation import metrics
from ..study import cache
from ..study.parallel import map_jobs
from ..study.pickle_codec import PICKLE_CODEC
from . import drifts, homography, pipeline


def projection_errors(dataset: data.Dataset, number: int,
                      params: pipeline.GazeParams = pipeline.GazeParams()) -> pd.DataFrame:
    """Per gaze sample with a true point: the pipeline's projection into its own roof frame
    against the truth.

    Columns: ``frame, registered, error_px`` (the true glasses point through the estimated
    homography: the registration's own error) and ``error_measured_px`` (the written,
    noisy sample: what the fixation maps actually use).
    """
    run = dataset.run(number)
    reg = pipeline.registration_for(run, params)
    truth = load_run_truth(dataset.root, number)
    ok = np.isfinite(truth.etg_xy).all(axis=1) & np.isfinite(truth.roof_xy).all(axis=1)
    frames = truth.frame_gar[ok]
    H = reg.H_etg2roof[frames]
    est_true = homography.apply(H, truth.etg_xy[ok])
    est_written = homography.apply(H, truth.written_xy[ok])
    target = truth.roof_xy[ok]
    return pd.DataFrame({
        "run": number,
        "frame": frames,
        "registered": np.isfinite(H[:, 0, 0]),
        "error_px": np.linalg.norm(est_true - target, axis=1),
        "error_measured_px": np.linalg.norm(est_written - target, axis=1),
    })


def registration_error_table(errors: pd.DataFrame, design: pd.DataFrame,
                             failed: pd.DataFrame) -> pd.DataFrame:
    """Rows ``overall`` and one per landscape and per light; columns ``median_px``,
    ``p95_px`` (over registered samples) and ``failed_share`` (garmin frames whose ETG -> roof
    registration failed).

    Args:
        errors: concatenated :func:`projection_errors` tables.
        design: ``Dataset.design_table()``.
        failed: one row per garmin frame: ``run``, ``failed`` (bool).
    """
    cond = design.set_index("run")[["landscape", "time_of_day"]]
    e = errors[errors["registered"]].join(cond, on="run")
    f = failed.join(cond, on="run")
    rows = {"overall": _stats(e, f)}
    for column in ("landscape", "time_of_day"):
        for value in sorted(cond[column].unique()):
            rows[f"{column}={value}"] = _stats(e[e[column] == value], f[f[column] == value])
    table = pd.DataFrame(rows).T
    table.index.name = "group"
    return table


def _stats(e: pd.DataFrame, f: pd.DataFrame) -> dict[str, float]:
    err = e["error_px"].to_numpy()
    meas = e["error_measured_px"].to_numpy()
    meas = meas[np.isfinite(meas)]  # samples the tracker lost have no written position
    return {
        "median_px": float(np.median(err)) if err.size else np.nan,
        "p95_px": float(np.percentile(err, 95)) if err.size else np.nan,
        "median_measured_px": float(np.median(meas)) if meas.size else np.nan,
        "p95_measured_px": float(np.percentile(meas, 95)) if meas.size else np.nan,
        "failed_share": float(f["failed"].mean()) if len(f) else np.nan,
        "samples": int(err.size),
    }


def roof_transfer_errors(dataset: data.Dataset, number: int, *, offsets=(1, 2, 4, 6, 8, 12),
                         every: int = 5,
                         params: pipeline.GazeParams = pipeline.GazeParams()) -> pd.DataFrame:
    """The ways of getting roof(t+i) -> roof(t) homographies, against the truth.

    The run is registered with every pair estimated directly (``roof_homographies="direct"``,
    cached separately); from those estimates the three modes of
    :func:`dreyeve.pipeline.run_window_homographies` are formed: ``composed`` (consecutive chain),
    ``direct`` and ``binary``. For target frames t (every ``every``-th) and offsets i (both
    signs), the true gaze points of frame t+i (their true roof positions) are moved into frame t
    and compared with the true positions of the same 3-D points in frame t.

    Returns:
        Rows ``run, t, offset, method, error_px`` (NaN where a homography is missing).
    """
    direct_params = replace(params, roof_homographies="direct")
    run = dataset.run(number)
    reg = pipeline.registration_for(run, direct_params)
    truth = load_run_truth(dataset.root, number)
    hw = direct_params.half_window
    windows = {mode: pipeline.run_window_homographies(reg, hw, mode)
               for mode in ("composed", "direct", "binary")}
    valid = np.isfinite(truth.roof_xy).all(axis=1)
    rows = []
    for t in range(hw, reg.n_frames - hw, every):
        for i in [o * s for o in offsets if o <= hw for s in (1, -1)]:
            samples = np.flatnonzero(valid & (truth.frame_gar == t + i))
            if samples.size == 0:
                continue
            target = truth.project_into(samples, np.full(samples.size, t))
            start = truth.roof_xy[samples]
            for mode, W in windows.items():
                err = np.linalg.norm(homography.apply(W[i + hw, t], start) - target, axis=1)
                rows.extend({"run": number, "t": t, "offset": i, "method": mode,
                             "error_px": float(v)} for v in err)
    return pd.DataFrame(rows)


def transfer_comparison(errors: pd.DataFrame) -> pd.DataFrame:
    """Median error (px) of each roof-homography mode (columns) by |offset| (rows), from
    :func:`roof_transfer_errors` rows."""
    e = errors.assign(abs_offset=errors["offset"].abs())
    return e.groupby(["method", "abs_offset"])["error_px"].median().unstack(0)


def maps_vs_oracle(dataset: data.Dataset, number: int, *, step: int = 5,
                   params: pipeline.GazeParams = pipeline.GazeParams()) -> pd.DataFrame:
    """CC and KLD (original definitions) between the pipeline's maps and the release's
    (oracle) maps, every ``step``-th frame, at the release maps' resolution."""
    run = dataset.run(number)
    frames = np.arange(0, run.n_frames, step)
    ours = pipeline.fixation_maps(run, frames, params=params)
    oracle = np.stack([m for _, m in run.saliency_frames(0, None, step)]).astype(np.float32)
    has = ours.reshape(len(frames), -1).any(axis=1) & oracle.reshape(len(frames), -1).any(axis=1)
    out = pd.DataFrame({"run": number, "frame": frames, "cc": np.nan, "kld": np.nan})
    if has.any():
        out.loc[has, "cc"] = metrics.cc(oracle[has], ours[has])
        out.loc[has, "kld"] = metrics.kld(oracle[has], ours[has])
    return out


def drift_agreement(dataset: data.Dataset, number: int, *,
                    params: pipeline.GazeParams = pipeline.GazeParams(),
                    types: tuple[str, ...] = drifts.DRIFT_TYPES) -> dict[str, object]:
    """Drifts detected on the pipeline's maps of a run, against the run's annotated episodes."""
    run = dataset.run(number)
    maps = pipeline.fixation_maps(run, params=params)
    cc = drifts.cc_to_mean(maps)
    detected = drifts.detect(cc)
    annotated = subsequence_mask(run.subsequences(), run.n_frames, types)
    return {"run": number, "cc": cc, "detected": detected, "annotated": annotated,
            **drifts.agreement(detected, annotated)}


_AGREEMENT = ("precision", "recall", "detected_share", "annotated_share")


def drift_results(dataset: data.Dataset, runs: list[int] | None = None, *,
                  params: pipeline.GazeParams = pipeline.GazeParams()) -> list[dict[str, object]]:
    """:func:`drift_agreement` of every run (default: all present); needs no truth."""
    return [drift_agreement(dataset, r, params=params)
            for r in (runs if runs is not None else dataset.runs)]


def drift_run_table(results: list[dict[str, object]]) -> pd.DataFrame:
    """Per run agreement of :func:`drift_agreement` results."""
    return pd.DataFrame([{k: r[k] for k in ("run", *_AGREEMENT)} for r in results]).set_index("run")


def drift_detection_table(results: list[dict[str, object]]) -> pd.DataFrame:
    """Agreement pooled over the frames of all runs of :func:`drift_agreement` results."""
    pooled = drifts.agreement(np.concatenate([r["detected"] for r in results]),
                              np.concatenate([r["annotated"] for r in results]))
    return pd.DataFrame([pooled], index=pd.Index(["all runs"], name="scope"))


#: Cached per-run validations (:func:`_validate_run`): a tuple of tables, pickled.
_VALIDATION_CODEC = PICKLE_CODEC


def _validation_key(dataset: data.Dataset, number: int, params: pipeline.GazeParams,
                    map_step: int, with_transfer: bool) -> str:
    """Cache key of one run's validation: the run's input files (as its registration's key
    has them), every file of its truth folder (name, size, modification time), the settings
    and this module's code (which covers the pipeline's)."""
    run = dataset.run(number)
    folder = truth_dir(dataset.root, number)
    files = sorted(f"{p.name}:{p.stat().st_size}:{p.stat().st_mtime_ns}"
                   for p in folder.iterdir() if p.is_file()) if folder.is_dir() else []
    return cache.make_key(code=(sys.modules[__name__],), run=int(number),
                          registration=pipeline.registration_key(run, params), truth=files,
                          params=asdict(params), map_step=int(map_step),
                          with_transfer=bool(with_transfer))


def _validation_path(dataset: data.Dataset, number: int, params: pipeline.GazeParams,
                     map_step: int, with_transfer: bool) -> Path:
    return cache.entry_file("gaze/validation",
                            _validation_key(dataset, number, params, map_step, with_transfer),
                            _VALIDATION_CODEC)


def _validate_run(root: str, number: int, params: pipeline.GazeParams, map_step: int,
                  with_transfer: bool) -> tuple[int, tuple]:
    """The per-run parts of :func:`validate` (one task of the parallel backend), cached under
    ``data/cache/gaze/validation/`` (:func:`_validation_key`)."""
    dataset = data.open_dataset(root)
    try:
        def compute() -> tuple:
            reg = pipeline.registration_for(dataset.run(number), params)
            transfer = (roof_transfer_errors(dataset, number, params=params)
                        if with_transfer and reg.n_frames > params.window + 5 else None)
            return (projection_errors(dataset, number, params),
                    pd.DataFrame({"run": number, "failed": ~reg.etg_ok}), transfer,
                    maps_vs_oracle(dataset, number, step=map_step, params=params),
                    drift_agreement(dataset, number, params=params))

        key = _validation_key(dataset, number, params, map_step, with_transfer)
        return number, cache.cached_value("gaze/validation", key, compute,
                                          codec=_VALIDATION_CODEC, check=_validation_check)
    finally:
        dataset.close()


def _validation_check(value) -> str | None:
    if not (isinstance(value, tuple) and len(value) == 5):
        return "is not the five parts of a run's validation"
    return None


def validate(dataset: data.Dataset, runs: list[int] | None = None, *,
             params: pipeline.GazeParams = pipeline.GazeParams(), map_step: int = 5,
             transfer_runs: int = 4, progress: bool = True) -> dict[str, pd.DataFrame]:
    """Every validation table of the pipeline over ``runs`` (default: all present).

    Returns:
        ``errors`` (per sample), ``registration_error`` (median / p95 px by group),
        ``transfer`` (roof homography modes, on ``transfer_runs`` runs spread over
        landscapes), ``maps`` (per evaluated frame CC/KLD against the oracle),
        ``pipeline_vs_oracle`` (per split means), ``drift`` (per run) and
        ``drift_detection`` (pooled precision / recall).
    """
    runs = list(runs) if runs is not None else list(dataset.runs)
    design = dataset.design_table().set_index("run")
    by_landscape = design.loc[runs].groupby("landscape").head(
        max(1, -(-transfer_runs // 3))).index.tolist()[:transfer_runs]
    if by_landscape:  # the comparison's all-pairs registrations, in parallel, cached
        pipeline.register_dataset(dataset, by_landscape, replace(params, roof_homographies="direct"),
                              progress=progress)
    jobs = [(str(dataset.root), number, params, map_step, number in by_landscape)
            for number in runs]
    # the runs validated before are read here; only the others become tasks of the backend
    done = [job for job in jobs if _validation_path(dataset, *job[1:]).is_file()]
    checked = dict(_validate_run(*job) for job in done)
    checked.update(map_jobs(_validate_run, [job for job in jobs if job not in done],
                            desc="validating", progress=progress))
    errors, failed, transfer, maps, drift_results = [], [], [], [], []
    for number in runs:  # run order, whatever order the tasks finished in
        run_errors, run_failed, run_transfer, run_maps, run_drift = checked[number]
        errors.append(run_errors)
        failed.append(run_failed)
        if run_transfer is not None:
            transfer.append(run_transfer)
        maps.append(run_maps)
        drift_results.append(run_drift)
    errors_t = pd.concat(errors, ignore_index=True)
    maps_t = pd.concat(maps, ignore_index=True).join(design["split"], on="run")
    by_split = maps_t.groupby("split")[["cc", "kld"]].mean().rename(
        columns={"cc": "cc_mean", "kld": "kld_mean"})
    by_split.loc["all"] = maps_t[["cc", "kld"]].mean().to_numpy()
    return {
        "errors": errors_t,
        "registration_error": registration_error_table(errors_t, design.reset_index(),
                                                       pd.concat(failed, ignore_index=True)),
        "transfer": pd.concat(transfer, ignore_index=True) if transfer else pd.DataFrame(
            columns=["run", "t", "offset", "method", "error_px"]),
        "maps": maps_t,
        "pipeline_vs_oracle": by_split,
        "drift": drift_run_table(drift_results),
        "drift_detection": drift_detection_table(drift_results),
    }


def equalisation_ablation(dataset: data.Dataset, runs: list[int], *, step: int = 5,
                          params: pipeline.GazeParams = pipeline.GazeParams()) -> pd.DataFrame:
    """ETG -> roof registration on every ``step``-th frame of ``runs`` with the original
    settings and with CLAHE equalisation before SIFT: failed share and median inliers. Cached
    under ``data/cache/gaze/equalisation/`` (key: each run's input files as its registration's
    key has them, ``step``, the settings, this module's code)."""
    key = cache.make_key(code=(sys.modules[__name__],), step=int(step), params=asdict(params),
                         runs=[pipeline.registration_key(dataset.run(n), params) for n in runs])
    return cache.cached_table("gaze/equalisation", key,
                              lambda: _equalisation_ablation(dataset, runs, step=step,
                                                             params=params))


def _equalisation_ablation(dataset: data.Dataset, runs: list[int], *, step: int,
                           params: pipeline.GazeParams) -> pd.DataFrame:
    """:func:`equalisation_ablation`, computed."""
    rows = []
    for number in runs:
        run = dataset.run(number)
        index = run.etg_indices()
        frames = range(0, run.n_frames, step)
        pairs = [(run.etg_frame(int(index[t])), run.garmin_frame(t)) for t in frames]
        for equalise in (False, True):
            rp = replace(params.registration, equalise=equalise)
            est = [homography.register(homography.detect(g, rp), homography.detect(r, rp),
                                         rp) for g, r in pairs]
            rows.append({"run": number, "time_of_day": run.design.time_of_day,
                         "equalise": equalise,
                         "failed_share": float(np.mean([not e.ok for e in est])),
                         "inliers_median": float(np.median([e.inliers for e in est]))})
    return pd.DataFrame(rows).pivot_table(index=["run", "time_of_day"], columns="equalise",
                                          values=["failed_share", "inliers_median"])
