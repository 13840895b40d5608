"""The ci run's numbers checked against the synthetic world's truth and against what the world is
built to make stable (issue 31, part 2): each test says in its docstring where its tolerance
comes from. The statements tables' rows that the run can decide must hold; the others are
counted and reported (their ``reason`` says why they are open), never skipped in silence.

The tables come from the session's ci run (``conftest.ci_reports``); the truth from the world it
ran on (``_truth/`` under the ci profile's dataset root, :mod:`dreyeve.data.truth`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from dreyeve import data, paths
from dreyeve.data import truth
from dreyeve.fixmaps import drifts
from dreyeve.study import profiles

pytestmark = pytest.mark.notebooks

CI = profiles.load_profile("ci")
RUNS = list(CI["synthetic_runs"])
FRAMES_PER_RUN = int(CI["synthetic_frames_per_run"])


def _table(out: Path, name: str, index_col: int | None = 0) -> pd.DataFrame:
    return pd.read_csv(out / "tables" / f"{name}.csv", index_col=index_col)


def _world_root() -> Path:
    return paths.REPO_ROOT / CI["dataset_root"]


def _meta(run: int) -> dict:
    return json.loads((_world_root() / "_truth" / f"{run:02d}" / "meta.json").read_text())


def _sigma_px() -> float:
    """The Eq. 3.1 Gaussian's sigma (px) at the roof video's working resolution."""
    return float(_meta(RUNS[0])["sigma_px"])


# ------------------------------------------------------------------------------ 00: the design


def test_design_and_run_statistics_are_the_worlds(ci_reports):
    """Exact: the world writes the thesis's 74-run design (Tables 3.3, 3.4) and the profile's
    frame count; the glasses run at 30 fps against the roof's 25 (96 frames for 80) and the
    gaze at 60 Hz."""
    out, _ = ci_reports
    design = _table(out, "tab_3_3_3_4_design")
    assert sorted(design.index) == sorted(RUNS) and design["matches_thesis"].all()
    stats = _table(out, "run_statistics")
    assert (stats["garmin_frames"] == FRAMES_PER_RUN).all()
    assert (stats["etg_frames"] == round(FRAMES_PER_RUN * data.ETG_FPS / data.GARMIN_FPS)).all()
    assert (stats["gaze_hz"] == data.GAZE_HZ).all()
    summary = _table(out, "tab_3_1_summary")
    assert int(summary.at["videos", "this_dataset"]) == len(RUNS)
    assert int(summary.at["frames", "this_dataset"]) == len(RUNS) * FRAMES_PER_RUN


def test_annotated_frames_are_the_worlds_episodes(ci_reports):
    """Exact: the annotated sub-sequences are the driver model's episodes
    (``_truth/NN/meta.json``, 0-based inclusive frames), counted by type."""
    out, _ = ci_reports
    counts = {t: 0 for t in data.SUBSEQUENCE_TYPES}
    for run in RUNS:
        for start, end, kind in _meta(run)["episodes"]:
            counts[kind] += end - start + 1
    table = _table(out, "annotated_share")
    for kind, frames in counts.items():
        assert int(table.at[kind, "frames"]) == frames, kind
    assert int(table.at["total", "frames"]) == sum(counts.values())
    assert table.at["total", "share"] == pytest.approx(sum(counts.values())
                                                       / (len(RUNS) * FRAMES_PER_RUN))


# --------------------------------------------------------------------------- 02: fixation maps


def test_registration_error_per_group(ci_reports):
    """Every group's median registration error (px of the roof video) below half the Eq. 3.1
    sigma and its 95th percentile below two sigmas: a displacement d costs a map's Gaussian a
    CC of exp(-d^2 / (4 sigma^2)), 6% at sigma / 2 and 63% at 2 sigma, so beyond those the
    pipeline's maps would no longer be the release's. The world renders the roof scene in every
    glasses frame, so at most one frame per run may fail to register."""
    out, _ = ci_reports
    sigma = _sigma_px()
    table = _table(out, "registration_error")
    assert {"overall", "landscape=Downtown", "time_of_day=Night"} <= set(table.index)
    assert (table["median_px"] < sigma / 2).all(), table["median_px"]
    assert (table["p95_px"] < 2 * sigma).all(), table["p95_px"]
    assert (table["failed_share"] <= 1 / FRAMES_PER_RUN).all(), table["failed_share"]
    assert (table["samples"] > 0).all()


def test_roof_homography_modes(ci_reports):
    """At offset 1 the three modes use the same single pair (equal to float precision); a chain
    of k estimated homographies accumulates k errors, so the composed mode's error grows with
    the offset and is never below the direct or the binary one (which compose at most
    log2(k) + 1 estimates). The single-pair error is below half the Eq. 3.1 sigma (the
    registration test's bound)."""
    out, _ = ci_reports
    table = _table(out, "roof_homography_comparison")
    first = table.loc[1]
    assert first["binary"] == pytest.approx(first["composed"]) == pytest.approx(first["direct"])
    assert first["composed"] < _sigma_px() / 2
    assert table["composed"].is_monotonic_increasing
    assert (table["composed"] >= table[["binary", "direct"]].min(axis=1) - 1e-9).all()
    assert (table.loc[table.index >= 4, "composed"] > table.loc[table.index >= 4, "binary"]).all()


def test_pipeline_maps_match_the_oracle_within_the_registration_error(ci_reports):
    """The pipeline's maps against the release's (oracle) maps: every sample displaced by the
    95th percentile of the measured error would leave a CC of exp(-p95^2 / (4 sigma^2)) (two
    equal Gaussians d apart); the mean CC must be above that. It stays below 1: the glasses'
    written samples carry the tracker's measurement error (a median above zero). KLD >= 0."""
    out, _ = ci_reports
    sigma = _sigma_px()
    errors = _table(out, "registration_error")
    p95 = float(errors.at["overall", "p95_measured_px"])
    assert errors.at["overall", "median_measured_px"] > 0
    table = _table(out, "pipeline_vs_oracle")
    floor = math.exp(-p95 ** 2 / (4 * sigma ** 2))
    assert ((table["cc_mean"] > floor) & (table["cc_mean"] < 1)).all(), (floor, table)
    assert (table["kld_mean"] > 0).all()


def test_drift_detection_counts_the_worlds_drifts(ci_reports):
    """Exact: the annotated share of the drift table is the share of frames in the world's
    episodes of the drift types (:data:`dreyeve.fixmaps.drifts.DRIFT_TYPES`); detected and
    annotated shares are shares."""
    out, _ = ci_reports
    frames = sum(end - start + 1 for run in RUNS for start, end, kind in _meta(run)["episodes"]
                 if kind in drifts.DRIFT_TYPES)
    table = _table(out, "drift_detection")
    assert table.at["all runs", "annotated_share"] == pytest.approx(
        frames / (len(RUNS) * FRAMES_PER_RUN))
    assert 0 <= table.at["all runs", "detected_share"] <= 1


# ------------------------------------------------------------------------------ 03: baselines


def test_the_mean_map_beats_the_centred_gaussian(ci_reports):
    """The world's drivers look at a road anchor near the vanishing point with a scatter of
    1.6-2.4 degrees and their own biases (``synth.driver.driver_params``); a centred Gaussian of
    a quarter of each side spreads far wider, the mean training map has the drivers' spread. So
    the mean map's CC and KLD beat the Gaussian's with disjoint 95% intervals (bootstrap over
    the test runs) in CC; in KLD on the point estimates. IG(B, B) is 0."""
    out, _ = ci_reports
    for name in ("tab_3_6_baselines", "tab_3_8_baselines"):
        t = _table(out, name)
        m, g = t.loc["mean_train_gt"], t.loc["gaussian"]
        assert m["cc_lo"] > g["cc_hi"], name
        assert m["kld"] < g["kld"], name
        assert m["ig"] == pytest.approx(0.0, abs=1e-6)


def test_kld_by_condition_covers_the_test_runs(ci_reports):
    """Exact: each of landscape, time of day and weather splits the same test frames, and the
    runs behind a value are the test runs of that value in the design."""
    out, _ = ci_reports
    table = _table(out, "kld_by_condition_mean_baseline", index_col=None)
    totals = table.groupby("condition")["frames"].sum()
    assert totals.nunique() == 1, totals
    design = _table(out, "tab_3_3_3_4_design")
    test = design[design["split"] == "test"]
    for row in table.itertuples():
        assert row.runs == int((test[row.condition] == row.value).sum()), row


# ---------------------------------------------------------------------- 04: attention analysis


def test_vanishing_point_rows_against_the_world(ci_reports):
    """The estimated vanishing point's row against the world's (``_truth/NN/frames.npz``
    ``vp``, the ego lane 150 m ahead): within two Eq. 3.1 sigmas at the analysis size (the
    estimate is read off frames and maps blurred at that scale; the horizon's row moves only by
    the camera's pitch vibration of 0.1-0.18 degrees). The columns, not the rows, move with the
    road's curvature, so they are not bounded here."""
    out, _ = ci_reports
    table = _table(out, "vanishing_point_validation")
    scale = float(CI["analysis_width"]) / _meta(RUNS[0])["roof_size"][1]
    error_y = (table["vp_y"] - table["vp_true_y"]).abs()
    assert sorted(table.index) == sorted(RUNS)
    assert (error_y < 2 * _sigma_px() * scale).all(), error_y


def test_trajectory_shares_are_the_worlds_labels(ci_reports):
    """Table 3.5 against the world's own labels (``_truth/NN/frames.npz`` ``trajectory``, the
    same rule on the exact speed and course): the written speed and course are rounded, which
    may move a label boundary by a frame at each end of an event, so two frames per run; the
    shares sum to 100."""
    out, _ = ci_reports
    table = _table(out, "tab_3_5_trajectory")
    design = _table(out, "tab_3_3_3_4_design")
    for landscape, row in table.iterrows():
        runs = design.index[design["landscape"] == landscape]
        labels = np.concatenate([truth.load_frames(_world_root(), r)["trajectory"] for r in runs])
        assert int(row["runs"]) == len(runs) and int(row["frames"]) == labels.size
        tolerance = 100.0 * 2 * len(runs) / labels.size
        for label in ("still", "straight", "curving"):
            assert row[label] == pytest.approx(100.0 * np.mean(labels == label), abs=tolerance)
        assert row[["still", "straight", "curving"]].sum() == pytest.approx(100.0)


# ------------------------------------------------------------------------- 05: model inputs


def test_flow_error_against_the_true_motion(ci_reports):
    """Each group's median end-point error below a quarter of the world's median true motion
    (``_truth/NN/flow.npz`` on its exact pixels, 4-9 px per frame at this scale): an estimate
    off by more than a quarter of the motion gives the flow branch mostly noise. The profile's
    DIS preset is within 10% of the best estimator (as notebook 05 asserts)."""
    out, _ = ci_reports
    magnitudes = []
    for run in RUNS:
        fields = np.load(_world_root() / "_truth" / f"{run:02d}" / "flow.npz")
        flow, valid = fields["flow"].astype(np.float32), fields["valid"]
        magnitudes.extend(float(np.median(np.linalg.norm(flow[k], axis=-1)[valid[k]]))
                          for k in range(flow.shape[0]))
    motion = float(np.median(magnitudes))
    table = _table(out, "flow_error")
    assert int(table.at["overall", "frames"]) == len(magnitudes)
    assert (table["epe_median_px"] < motion / 4).all(), (motion, table["epe_median_px"])
    methods = _table(out, "flow_methods", index_col=None)
    chosen = methods[(methods["method"] == CI["flow_method"])
                     & (methods["dis_preset"].fillna("") == CI["dis_preset"])]
    assert float(chosen["epe_median_px"].iloc[0]) <= 1.1 * methods["epe_median_px"].min()


def test_clip_cache_sizes_follow_the_profiles(ci_reports):
    """Exact: 8-bit RGB (3 bytes) and 8-bit targets (1 byte) per pixel of the full-size frame
    and of the stream, over every frame of the world."""
    out, _ = ci_reports
    table = _table(out, "clip_cache_sizes")
    full, stream = int(CI["clip_full_size"]), int(CI["clip_stream_size"])
    assert table.at["ci", "rgb_kib_per_frame"] == pytest.approx(3 * (full ** 2 + stream ** 2)
                                                                / 1024)
    assert table.at["ci", "target_kib_per_frame"] == pytest.approx((full ** 2 + stream ** 2)
                                                                   / 1024)
    assert int(table.at["ci", "frames"]) == len(RUNS) * FRAMES_PER_RUN


# ------------------------------------------------------------------------- 06-09: the models


def test_models_trained_and_said_so(ci_reports):
    """ci trains a few steps: every model validated twice improved its validation loss (the
    sanity the notebooks assert), none stopped early, so none counts as converged, and every
    statement about a model's quality says so instead of deciding it."""
    from dreyeve import experiments

    out, _ = ci_reports
    for name in ("sec_3_2", "sec_3_3", "competitors"):
        curves = _table(out, f"learning_curves_{name}", index_col=None)
        falls = experiments.validation_loss_falls(curves)
        assert len(falls) and falls.all(), (name, falls)
        summary = _table(out, f"training_{name}")
        if not summary["stopped_early"].any():
            statements = _table(out, {"sec_3_2": "sec_3_2_statements",
                                      "sec_3_3": "sec_3_3_statements",
                                      "competitors": "competitors_and_ablation_statements"}[name],
                                index_col=None)
            assert not statements["decidable"].any(), name
            assert statements["reason"].str.contains("not converged|overlap|without").all()


def test_bottom_up_stand_ins_are_below_the_mean_map(ci_reports):
    """The world's drivers never look at image saliency (their targets are the road anchor,
    objects by class, scenery and off-centre road points): every bottom-up stand-in's 95%
    interval of CC lies below the mean training map's."""
    from dreyeve.competitors.bottom_up import STAND_INS

    out, _ = ci_reports
    table = _table(out, "tab_3_8")
    for name in STAND_INS:
        assert table.at[name, "cc_hi"] < table.at["mean_train_gt", "cc_lo"], name


def test_the_ceiling_beats_the_mean_map(ci_reports):
    """The expected map is the driver model's own density (its mean over other draws of the
    same driver's gaze): it must beat the mean training map in CC and KLD, in CC with disjoint
    95% intervals (bootstrap over the test runs: on every test run the driver's own density
    correlates better with its gaze than the other runs' average does); the gap shares are 1 at
    the ceiling and 0 at the baseline by definition."""
    out, _ = ci_reports
    gap = _table(out, "gap_to_ceiling")
    assert gap.at["expected_map", "cc_lo"] > gap.at["mean_train_gt", "cc_hi"]
    assert gap.at["expected_map", "kld"] < gap.at["mean_train_gt", "kld"]
    assert gap.at["expected_map", "cc_gap_share"] == pytest.approx(1.0)
    assert gap.at["mean_train_gt", "cc_gap_share"] == pytest.approx(0.0)


# ---------------------------------------------------------------------------- the statements

#: Rows the ci world decides (its data resolve them), by table: the rest may be open on ci.
DECIDED_ON_CI = {
    "baseline_statements": ["the mean training map correlates better with the ground truth "
                            "than a centred Gaussian (Table 3.8, CC)"],
    "sec_3_1_3_statements": ["gaze is attracted to the vanishing point (Fig. 3.6)",
                             "car is a true focus of attention (Fig. 3.9)"],
}

#: Claims the worlds are built NOT to satisfy, with the construction that settles them the
#: other way: a decidable row here must not hold (a finding about the world, pinned).
REFUTED_BY_THE_WORLD = {
    # the vehicle world's road is an exact plane seen by a level pinhole camera, so a
    # homography of the bottom corners is exact up to the box's height
    "birdseye_statements": ["MLP beats homography on IoU (l.1140, Table 4.2)"],
}

#: Statements of a method's merit on a world built with no notion of which method should win
#: (Chapter 4's systems): a decidable row there is a finding about the method, printed with its
#: verdict, not a property of the world to assert. Chapter 3's worlds are built to the thesis's
#: findings (drivers, scenes, gaze), so their decidable rows must hold.
FINDINGS_TABLES = frozenset({"birdseye_statements", "novelview_statements", "pose_statements",
                             "reid_statements"})


def test_decidable_statements_hold_and_the_open_ones_are_counted(ci_reports, capsys):
    """Every ``*_statements.csv``: a ``decidable`` column (bool) and a ``reason`` that is empty
    exactly where the row is decidable; every decidable row of a table the world is built to
    satisfy holds; a row the world refutes by construction (:data:`REFUTED_BY_THE_WORLD`) does
    not; the rows of :data:`FINDINGS_TABLES` are printed with their verdicts; the rows the ci
    world is known to settle are decidable; the open ones are counted and printed per table."""
    out, _ = ci_reports
    tables = sorted((out / "tables").glob("*_statements.csv"))
    assert len(tables) >= 7
    report = []
    for path in tables:
        table = pd.read_csv(path, keep_default_na=False)
        assert {"claim", "thesis", "ours", "holds", "decidable", "reason"} <= set(table.columns)
        decidable = table["decidable"].astype(str).str.lower() == "true"
        holds = table["holds"].astype(str).str.lower() == "true"
        assert ((table["reason"] == "") == decidable).all(), path.name
        refuted = table["claim"].isin(REFUTED_BY_THE_WORLD.get(path.stem, []))
        wrong = table.loc[decidable & holds & refuted, "claim"].tolist()
        assert not wrong, f"{path.name}: holds although the world refutes it: {wrong}"
        for claim in DECIDED_ON_CI.get(path.stem, []):
            assert decidable[table["claim"] == claim].all(), (path.name, claim)
        if path.stem in FINDINGS_TABLES:
            verdicts = [f"{'holds' if h else 'fails'}: {c}"
                        for c, h in zip(table.loc[decidable, "claim"], holds[decidable],
                                        strict=True)]
            report.append(f"{path.stem}: {int(decidable.sum())} decided (findings: "
                          f"{'; '.join(verdicts) or 'none'}), {int((~decidable).sum())} not "
                          "decidable on ci")
            continue
        failing = table.loc[decidable & ~holds & ~refuted, "claim"].tolist()
        assert not failing, f"{path.name}: decidable and does not hold: {failing}"
        report.append(f"{path.stem}: {int(decidable.sum())} decidable "
                      f"({int((decidable & refuted).sum())} of them refuted by the world, the "
                      f"rest hold), {int((~decidable).sum())} not decidable on ci")
    with capsys.disabled():
        print("\nci statements:\n  " + "\n  ".join(report))
