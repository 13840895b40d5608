"""The fixation-map pipeline measured against the synthetic world's truth (``_truth/``).

Only validation reads the truth folder (the real release has none). Per run it holds
``frames.npz`` (roof and glasses cameras, true homographies, vanishing point, episodes) and
``gaze.npz`` (per gaze sample: the true roof-frame point ``roof_xy``, the true glasses point
``etg_xy``, the written measurement ``written_xy``, the 3-D point ``world``); see
:mod:`dreyeve.synth` for the full format.

Errors are in pixels of the roof video (the working resolution of the dataset).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from . import data, drifts, gaze, metrics, registration

TRUTH_DIR = "_truth"


@dataclass
class RunTruth:
    """The parts of a run's truth the validation uses."""

    frame_gar: np.ndarray  # (S,) garmin frame of each sample
    etg_xy: np.ndarray  # (S, 2) true gaze point in glasses pixels (NaN: blink / lost)
    written_xy: np.ndarray  # (S, 2) what etg_samples.txt holds (with measurement error)
    roof_xy: np.ndarray  # (S, 2) true gaze point in its own roof frame
    world: np.ndarray  # (S, 3) 3-D gaze point
    roof_K: np.ndarray  # (3, 3)
    roof_R: np.ndarray  # (N, 3, 3) world -> camera rotation per garmin frame
    roof_C: np.ndarray  # (N, 3) camera centre per garmin frame
    H_roof_next: np.ndarray  # (N, 3, 3) best-fit true roof t -> t+1 homography

    def project_into(self, samples: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """True position of the samples' 3-D points as seen by the roof camera of ``frames``."""
        P = self.world[samples]
        R, C = self.roof_R[frames], self.roof_C[frames]
        cam = np.einsum("nij,nj->ni", R, P - C)
        with np.errstate(invalid="ignore", divide="ignore"):
            uv = cam @ self.roof_K.T
            out = uv[:, :2] / uv[:, 2:3]
        out[cam[:, 2] <= 0] = np.nan
        return out


def truth_available(dataset: data.Dataset) -> bool:
    return (dataset.root / TRUTH_DIR).is_dir()


def load_truth(dataset: data.Dataset, number: int) -> RunTruth:
    from .synth import truth

    f = truth.load_frames(dataset.root, number)
    with np.load(truth.truth_dir(dataset.root, number) / "gaze.npz") as g:
        return RunTruth(frame_gar=g["frame_gar"], etg_xy=g["etg_xy"].astype(np.float64),
                        written_xy=g["written_xy"].astype(np.float64),
                        roof_xy=g["roof_xy"].astype(np.float64), world=g["world"],
                        roof_K=f["roof_K"], roof_R=f["roof_R"], roof_C=f["roof_C"],
                        H_roof_next=f["H_roof_next"])


def projection_errors(dataset: data.Dataset, number: int,
                      params: gaze.GazeParams = gaze.GazeParams()) -> pd.DataFrame:
    """Per gaze sample with a true point: the pipeline's projection into its own roof frame
    against the truth.

    Columns: ``frame, registered, error_px`` (the true glasses point through the estimated
    homography: the registration's own error) and ``error_measured_px`` (the written,
    noisy sample: what the fixation maps actually use).
    """
    run = dataset.run(number)
    reg = gaze.registration_for(run, params)
    truth = load_truth(dataset, number)
    ok = np.isfinite(truth.etg_xy).all(axis=1) & np.isfinite(truth.roof_xy).all(axis=1)
    frames = truth.frame_gar[ok]
    H = reg.H_etg2roof[frames]
    est_true = registration.apply(H, truth.etg_xy[ok])
    est_written = registration.apply(H, truth.written_xy[ok])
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
                         params: gaze.GazeParams = gaze.GazeParams()) -> pd.DataFrame:
    """The ways of getting roof(t+i) -> roof(t) homographies, against the truth.

    The run is registered with every pair estimated directly (``roof_homographies="direct"``,
    cached separately); from those estimates the three modes of
    :func:`dreyeve.gaze.run_window_homographies` are formed: ``composed`` (consecutive chain),
    ``direct`` and ``binary``. For target frames t (every ``every``-th) and offsets i (both
    signs), the true gaze points of frame t+i (their true roof positions) are moved into frame t
    and compared with the true positions of the same 3-D points in frame t.

    Returns:
        Rows ``run, t, offset, method, error_px`` (NaN where a homography is missing).
    """
    from dataclasses import replace

    direct_params = replace(params, roof_homographies="direct")
    run = dataset.run(number)
    reg = gaze.registration_for(run, direct_params)
    truth = load_truth(dataset, number)
    hw = direct_params.half_window
    windows = {mode: gaze.run_window_homographies(reg, hw, mode)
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
                err = np.linalg.norm(registration.apply(W[i + hw, t], start) - target, axis=1)
                rows.extend({"run": number, "t": t, "offset": i, "method": mode,
                             "error_px": float(v)} for v in err)
    return pd.DataFrame(rows)


def maps_vs_oracle(dataset: data.Dataset, number: int, *, step: int = 5,
                   params: gaze.GazeParams = gaze.GazeParams()) -> pd.DataFrame:
    """CC and KLD (original definitions) between the pipeline's maps and the release's
    (oracle) maps, every ``step``-th frame, at the release maps' resolution."""
    run = dataset.run(number)
    frames = np.arange(0, run.n_frames, step)
    ours = gaze.fixation_maps(run, frames, params=params)
    oracle = np.stack([m for _, m in run.saliency_frames(0, None, step)]).astype(np.float32)
    has = ours.reshape(len(frames), -1).any(axis=1) & oracle.reshape(len(frames), -1).any(axis=1)
    out = pd.DataFrame({"run": number, "frame": frames, "cc": np.nan, "kld": np.nan})
    if has.any():
        out.loc[has, "cc"] = metrics.cc(oracle[has], ours[has])
        out.loc[has, "kld"] = metrics.kld(oracle[has], ours[has])
    return out


def drift_agreement(dataset: data.Dataset, number: int, *,
                    params: gaze.GazeParams = gaze.GazeParams(),
                    types: tuple[str, ...] = ("k", "i", "e")) -> dict[str, object]:
    """Drifts detected on the pipeline's maps of a run, against the run's annotated episodes."""
    run = dataset.run(number)
    maps = gaze.fixation_maps(run, params=params)
    cc = drifts.cc_to_mean(maps)
    detected = drifts.detect(cc)
    annotated = drifts.annotated_mask(run.subsequences(), run.n_frames, types)
    return {"run": number, "cc": cc, "detected": detected, "annotated": annotated,
            **drifts.agreement(detected, annotated)}


_AGREEMENT = ("precision", "recall", "detected_share", "annotated_share")


def drift_results(dataset: data.Dataset, runs: list[int] | None = None, *,
                  params: gaze.GazeParams = gaze.GazeParams()) -> list[dict[str, object]]:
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


def validate(dataset: data.Dataset, runs: list[int] | None = None, *,
             params: gaze.GazeParams = gaze.GazeParams(), map_step: int = 5,
             transfer_runs: int = 4, progress: bool = True) -> dict[str, pd.DataFrame]:
    """Every validation table of the pipeline over ``runs`` (default: all present).

    Returns:
        ``errors`` (per sample), ``registration_error`` (the issue's table), ``transfer``
        (roof homography modes, on ``transfer_runs`` runs spread over landscapes), ``maps`` (per evaluated frame CC/KLD against the oracle),
        ``pipeline_vs_oracle`` (per split means), ``drift`` (per run) and
        ``drift_detection`` (pooled precision / recall).
    """
    from tqdm.auto import tqdm

    runs = list(runs) if runs is not None else list(dataset.runs)
    design = dataset.design_table().set_index("run")
    by_landscape = design.loc[runs].groupby("landscape").head(
        max(1, -(-transfer_runs // 3))).index.tolist()[:transfer_runs]
    if by_landscape:  # the comparison's all-pairs registrations, in parallel, cached
        from dataclasses import replace

        gaze.register_dataset(dataset, by_landscape, replace(params, roof_homographies="direct"),
                              progress=progress)
    errors, failed, transfer, maps, drift_results = [], [], [], [], []
    for number in tqdm(runs, desc="validating", disable=not progress):
        reg = gaze.registration_for(dataset.run(number), params)
        errors.append(projection_errors(dataset, number, params))
        failed.append(pd.DataFrame({"run": number, "failed": ~reg.etg_ok}))
        if number in by_landscape and reg.n_frames > params.window + 5:
            transfer.append(roof_transfer_errors(dataset, number, params=params))
        maps.append(maps_vs_oracle(dataset, number, step=map_step, params=params))
        drift_results.append(drift_agreement(dataset, number, params=params))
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
                          params: gaze.GazeParams = gaze.GazeParams()) -> pd.DataFrame:
    """ETG -> roof registration on every ``step``-th frame of ``runs`` with the original
    settings and with CLAHE equalisation before SIFT: failed share and median inliers."""
    from dataclasses import replace

    rows = []
    for number in runs:
        run = dataset.run(number)
        index = run.etg_indices()
        frames = range(0, run.n_frames, step)
        pairs = [(run.etg_frame(int(index[t])), run.garmin_frame(t)) for t in frames]
        for equalise in (False, True):
            rp = replace(params.registration, equalise=equalise)
            est = [registration.register(registration.detect(g, rp), registration.detect(r, rp),
                                         rp) for g, r in pairs]
            rows.append({"run": number, "time_of_day": run.design.time_of_day,
                         "equalise": equalise,
                         "failed_share": float(np.mean([not e.ok for e in est])),
                         "inliers_median": float(np.median([e.inliers for e in est]))})
    return pd.DataFrame(rows).pivot_table(index=["run", "time_of_day"], columns="equalise",
                                          values=["failed_share", "inliers_median"])
