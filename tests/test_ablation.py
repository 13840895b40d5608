"""The ablation of Table 3.9 (dreyeve.models.ablation) and the model analyses of notebook 09
(dreyeve.models.analysis): the ablation rows are the model with branches disabled, gains and
statements follow their rules on hand-made tables, the action rule and the SVM on features with
a known answer, the semantic bars, the per-driver check and the gap to the ceiling by hand."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import torch

from dreyeve import data, models, thesis
from dreyeve.analysis import attention
from dreyeve.evaluation import protocol
from dreyeve.models import ablation, analysis
from dreyeve.models.store import TrainedModel
from dreyeve.preprocess import clips

from conftest import private_data, tiny_world_with_private_data

COLUMNS = ("cc", "kld", "ig", "cc_acting", "kld_acting", "ig_acting")


def _table(values: dict[str, tuple[float, ...]]) -> pd.DataFrame:
    return pd.DataFrame.from_dict(values, orient="index", columns=list(COLUMNS))


# --------------------------------------------------------------------------------------------
# Table 3.9


def test_rows_are_the_thesis_s_and_gains_are_signed_by_hand():
    assert ablation.ABLATION_ROWS == tuple(thesis.TABLE_3_9.index)
    t = _table({"I": (0.5, 1.5, 0.0, 0.4, 1.9, 0.4), "I+F": (0.6, 1.2, 0.1, 0.5, 1.5, 0.5)})
    assert ablation.gain(t, "kld", "I+F", "I") == pytest.approx(0.3)  # lower KLD: positive
    assert ablation.gain(t, "cc", "I+F", "I") == pytest.approx(0.1)
    assert ablation.gain(t, "ig", "I", "I+F") == pytest.approx(-0.1)
    # the thesis's own table: I+F improves on I by 0.016 in KLD on the test frames
    assert ablation.gain(thesis.TABLE_3_9, "kld", "I+F", "I") == pytest.approx(0.016)


def _ablation_table(kld: dict[str, float], kld_acting: dict[str, float]) -> pd.DataFrame:
    rows = {}
    for r in ablation.ABLATION_ROWS:
        rows[r] = (1.0 / kld[r], kld[r], -kld[r], 1.0 / kld_acting[r], kld_acting[r],
                   -kld_acting[r])
    return _table(rows)


def test_ablation_statements_follow_their_rules():
    thesis_like = thesis.TABLE_3_9[list(COLUMNS)]
    got = ablation.ablation_statements(thesis_like)
    assert got["holds"].all(), got  # the thesis's table satisfies every claim made about it
    bad = _ablation_table({"I": 2.0, "F": 1.5, "S": 1.8, "I+F": 2.1, "I+S": 2.0, "F+S": 1.6,
                           "I+F+S": 1.0},
                          {"I": 2.0, "F": 1.5, "S": 1.8, "I+F": 2.1, "I+S": 2.0, "F+S": 1.6,
                           "I+F+S": 1.0})
    got = ablation.ablation_statements(bad).set_index("claim")["holds"]
    assert not got.iloc[0]  # F beats I here
    assert not got.iloc[1] and not got.iloc[2]  # I+F worse than I
    assert not got.iloc[4]  # S adds more than motion
    variants = {"degraded": bad, "oracle": bad.assign(kld=bad["kld"] - np.where(
        bad.index == "I+F+S", 0.5, 0.0))}
    comparison = ablation.segmentation_comparison(variants)
    assert comparison.at[("oracle", "kld"), "gain_S_over_IF"] == pytest.approx(1.6)
    assert comparison.at[("degraded", "kld"), "gain_S_over_IF"] == pytest.approx(1.1)
    last = ablation.ablation_statements(bad, comparison).iloc[-1]
    assert "oracle" in last["claim"] and bool(last["holds"])


@pytest.fixture(scope="module")
def world(_pristine_tiny_world, tmp_path_factory):
    with tiny_world_with_private_data(_pristine_tiny_world,
                                      tmp_path_factory.mktemp("ablation")) as world:
        yield world


def test_ablation_rows_are_the_model_with_branches_disabled(world):
    ds = world["dataset"]
    spec = clips.ClipSpec(full_size=32, precrop_size=32, stream_size=16, statistics_step=10,
                          segmentation_source="oracle")
    torch.manual_seed(0)
    model = models.create_multibranch(preset="paper", width=0.0625).eval()
    trained = TrainedModel(name="multibranch", model=model, key="untrained-test",
                           history=pd.DataFrame(), summary={}, settings={}, spec=spec,
                           folder=world["data_dir"])
    with private_data(world["data_dir"]):
        _, mean_map = protocol.baseline_predictors(ds, progress=False)
        tables = ablation.evaluate_ablation(ds, trained, baseline_map=mean_map, batch_size=8)
        assert list(tables) == list(ablation.ABLATION_ROWS)
        full = models.ModelPredictor(name="multi_branch", model=model, dataset_root=ds.root,
                                     spec=spec, version="untrained-test")
        np.testing.assert_allclose(tables["I+F+S"]["cc"], protocol.evaluate(
            ds, full, baseline_map=mean_map, use_cache=False, progress=False)["cc"])
        # I+F+S summed from the shared branch outputs: the model's own prediction
        summed = ablation.evaluate_ablation(ds, trained, baseline_map=mean_map, batch_size=8,
                                            rows=("I+F+S",), prefix="summed:",
                                            full_from_branches=True)
        np.testing.assert_allclose(summed["I+F+S"][["cc", "kld", "ig"]],
                                   tables["I+F+S"][["cc", "kld", "ig"]], rtol=1e-5, atol=1e-6)
        # the rows share one forward pass per branch: each equals the model run on its subset
        for combo in models.branch_combinations(models.BRANCHES)[:-1]:
            subset = models.ModelPredictor(name="subset", model=model, dataset_root=ds.root,
                                           spec=spec, version="untrained-test", branches=combo)
            row = tables[models.combination_name(combo)]
            np.testing.assert_allclose(row[["cc", "kld", "ig"]], protocol.evaluate(
                ds, subset, baseline_map=mean_map, use_cache=False,
                progress=False)[["cc", "kld", "ig"]], rtol=1e-5, atol=1e-6)
        image = models.ModelPredictor(name="I", model=model, dataset_root=ds.root, spec=spec,
                                      version="untrained-test", branches=("rgb",))
        frame = int(tables["I"]["frame"].iloc[0])
        sample = clips.ClipDataset(ds, "test", spec, augment=False)
        batch = {k: v[None] if torch.is_tensor(v) else v
                 for k, v in sample.clip(38, frame, crop=spec.centre_crop, mirror=False).items()}
        with torch.inference_mode():
            own = model.branches["rgb"](batch, crop=False)["full"]
        expected = (torch.relu(own) / (torch.relu(own).sum() + 1e-7))[0, 0].numpy()
        np.testing.assert_allclose(image.predict(ds.run(38), frame), expected, atol=1e-6)
        table = ablation.table_3_9(tables, n_boot=20, seed=0)
    assert list(table.index) == list(ablation.ABLATION_ROWS)
    assert table.at["I+F", "kld_thesis"] == pytest.approx(1.399)
    assert ((table["cc_lo"] <= table["cc"] + 1e-9) & (table["cc"] <= table["cc_hi"] + 1e-9)).all()


# --------------------------------------------------------------------------------------------
# Fig. 3.24: actions and the SVM


def test_the_action_rule():
    assert analysis.clip_action(["still"] * 9 + ["straight"] * 7, 0.0) == "STILL"
    assert analysis.clip_action(["curving"] * 10 + ["straight"] * 6, 12.0) == "RIGHT"
    assert analysis.clip_action(["curving"] * 10 + ["straight"] * 6, -12.0) == "LEFT"
    assert analysis.clip_action(["straight"] * 10 + ["curving"] * 6, 40.0) == "STRAIGHT"


def _clips(n_per: int, runs: int) -> pd.DataFrame:
    rows = [{"run": r, "frame": 15 + 5 * i, "action": a}
            for a in analysis.ACTIONS for r in range(runs) for i in range(n_per)]
    return pd.DataFrame(rows)


def test_the_svm_reads_separable_actions_and_not_noise():
    rng = np.random.default_rng(0)
    clips_ = _clips(6, 4)
    codes = clips_["action"].map({a: i for i, a in enumerate(analysis.ACTIONS)}).to_numpy()
    features = np.eye(4)[codes] * 3 + rng.normal(0, 0.3, (len(clips_), 4))
    features = np.hstack([features, rng.normal(0, 1, (len(clips_), 20))])
    good = analysis.action_svm(features, clips_, folds=4)
    assert good.accuracy > 0.95 and good.binomial_p < 1e-6 and good.folds == 4
    np.testing.assert_allclose(good.confusion.sum(axis=1), 1.0)
    assert list(good.confusion.index) == list(analysis.ACTIONS)
    noise = analysis.action_svm(rng.normal(0, 1, features.shape), clips_, folds=4)
    assert noise.accuracy < 0.5 and noise.binomial_p > 0.01
    assert noise.chance == pytest.approx(0.25)
    one_run = analysis.action_svm(features, clips_.assign(run=0))
    assert math.isnan(one_run.accuracy) and one_run.notes


def test_balanced_clips_keep_the_same_count_of_every_action():
    table = pd.concat([_clips(10, 1)[lambda t: t["action"] != "STILL"],
                       _clips(5, 1)[lambda t: t["action"] == "STILL"],
                       pd.DataFrame([{"run": 9, "frame": 15, "action": "LEFT"}])])
    chosen = analysis.balanced_clips(table, max_per_action=100)
    assert chosen["action"].value_counts().to_dict() == {a: 5 for a in analysis.ACTIONS}
    few = analysis.balanced_clips(table[table["action"] != "STILL"].head(12), max_per_action=3,
                                  min_per_action=3)  # 10 STRAIGHT, 2 LEFT: LEFT is left out
    assert few["action"].value_counts().to_dict() == {"STRAIGHT": 3}


# --------------------------------------------------------------------------------------------
# Fig. 3.23 and the per-driver check


def test_semantic_bars_average_the_thresholds_and_rank_by_kendall():
    n = len(data.CITYSCAPES_CLASSES)
    gt = np.zeros((len(attention.THRESHOLDS), n), np.int64)
    gt[:, 0], gt[:, 13], gt[:, 11] = 60, 30, 10  # road, car, person
    gt[-1] = 0  # an empty level is left out of the mean
    pred = gt.copy()
    pred[:-1, 13], pred[:-1, 11] = 20, 20
    sp = analysis.SemanticPass(pred, gt, np.bincount([0, 0, 0, 13, 13, 11], minlength=n),
                               pd.DataFrame(), frames=1)
    bars, taus = analysis.semantic_histograms(sp)
    assert bars.at["road", "ground_truth"] == pytest.approx(0.6)
    assert bars.at["car", "prediction"] == pytest.approx(0.2)
    assert bars["true_gaze"].sum() == pytest.approx(1.0)
    assert taus.at["prediction vs ground_truth", "thesis"] == thesis.SEMANTIC_KENDALL_TAU
    assert taus.at["ground_truth vs true_gaze", "kendall_tau"] == pytest.approx(1.0)
    assert 0 < taus.at["prediction vs ground_truth", "kendall_tau"] < 1


def test_driver_preferences_recover_a_known_ranking():
    rows = []
    for d, share in zip(("D1", "D2", "D3", "D4"), (0.1, 0.2, 0.3, 0.4), strict=True):
        for source, scale in (("true_gaze", 1.0), ("ground_truth", 0.9), ("prediction", 0.5)):
            rows.append({"driver": d, "source": source, "n": 10,
                         **{g: share * scale for g in analysis.CLASS_GROUPS}})
    sp = analysis.SemanticPass(None, None, None, pd.DataFrame(rows), frames=4)
    wide, summary = analysis.driver_preferences(sp)
    assert summary.at["vehicles", "tau_prediction_vs_truth"] == pytest.approx(1.0)
    assert summary.at["vehicles", "sign_agreement"] == pytest.approx(1.0)
    assert wide.loc[("D1", "road"), "prediction_deviation"] == pytest.approx(0.05 - 0.125)


# --------------------------------------------------------------------------------------------
# the ceiling


def test_gap_to_ceiling_by_hand():
    t = pd.DataFrame({"cc": [0.5, 0.8, 0.6, 0.4], "kld": [2.0, 1.0, 1.5, 2.5]},
                     index=["mean_train_gt", "expected_map", "model", "worse"])
    gap = analysis.gap_to_ceiling(t)
    assert gap.at["model", "cc_gap_share"] == pytest.approx(1 / 3)
    assert gap.at["model", "kld_gap_share"] == pytest.approx(0.5)
    assert gap.at["expected_map", "kld_gap_share"] == pytest.approx(1.0)
    assert gap.at["worse", "cc_gap_share"] < 0
    flipped = analysis.gap_to_ceiling(t.rename(index={"worse": "expected_map",
                                                      "expected_map": "worse"}))
    assert flipped["cc_gap_share"].isna().all()  # the "ceiling" is below the baseline


def test_truth_statements_check_that_the_ceiling_is_one():
    taus = pd.DataFrame({"kendall_tau": [0.6], "p_value": [0.01]},
                        index=["prediction vs true_gaze"])
    drivers = pd.DataFrame({"tau_prediction_vs_truth": [0.5], "drivers": [8],
                            "tau_ground_truth_vs_truth": [0.4]}, index=["vehicles"])
    t = pd.DataFrame({"cc": [0.5, 0.8, 0.6], "kld": [2.0, 1.0, 1.5]},
                     index=["mean_train_gt", "expected_map", "multi_branch"])
    rows = analysis.truth_statements(taus, drivers, analysis.gap_to_ceiling(t))
    assert rows["holds"].tolist() == [True, True, True, True]
    assert "CC 33%, KLD 50%" in rows["ours"].iloc[-1]
    above = t.copy()
    above.loc["multi_branch", "cc"] = 0.9  # a model above the "ceiling": it is not one
    rows = analysis.truth_statements(taus, drivers, analysis.gap_to_ceiling(above))
    assert rows["holds"].tolist()[2] is False
