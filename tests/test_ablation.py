"""The ablation of Table 3.9 (dreyeve.experiments.ablation) and the model analyses of notebook 09
(dreyeve.experiments.model_analysis): the ablation rows are the model with branches disabled, gains and
statements follow their rules on hand-made tables, the action rule and the SVM on features with
a known answer, the semantic bars, the per-driver check and the gap to the ceiling by hand."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import torch

from dreyeve import data, experiments, models, thesis, training
from dreyeve.analysis import attention
from dreyeve.evaluation import protocol
from dreyeve.experiments import ablation, model_analysis
from dreyeve.preprocess import clips
from dreyeve.training.store import TrainedModel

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


@pytest.mark.slow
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
        full = training.ModelPredictor(name="multi_branch", model=model, dataset_root=ds.root,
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
            subset = training.ModelPredictor(name="subset", model=model, dataset_root=ds.root,
                                           spec=spec, version="untrained-test", branches=combo)
            row = tables[models.combination_name(combo)]
            np.testing.assert_allclose(row[["cc", "kld", "ig"]], protocol.evaluate(
                ds, subset, baseline_map=mean_map, use_cache=False,
                progress=False)[["cc", "kld", "ig"]], rtol=1e-5, atol=1e-6)
        image = training.ModelPredictor(name="I", model=model, dataset_root=ds.root, spec=spec,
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


@pytest.mark.slow
def test_clip_features_are_cached_by_the_weights(world, monkeypatch):
    ds = world["dataset"]
    spec = clips.ClipSpec(full_size=32, precrop_size=32, stream_size=16, statistics_step=10,
                          segmentation_source="oracle")
    torch.manual_seed(0)
    model = models.create_multibranch(preset="paper", width=0.0625).eval()
    samples = [(38, 15), (38, 20), (38, 25)]
    with private_data(world["data_dir"]):
        first = model_analysis.clip_features(model, ds, spec, samples, batch_size=2)
        assert first.shape[0] == 3 and first.dtype == np.float32
        calls = []
        real = type(model).features
        monkeypatch.setattr(type(model), "features",
                            lambda self, batch: calls.append(1) or real(self, batch))
        again = model_analysis.clip_features(model, ds, spec, samples, batch_size=3)
        assert calls == [] and np.array_equal(again, first)  # served; batch size not in the key
        with torch.no_grad():
            next(model.parameters()).add_(0.5)  # other weights: computed again
        moved = model_analysis.clip_features(model, ds, spec, samples, batch_size=2)
        assert calls and not np.array_equal(moved, first)
        assert model_analysis.clip_features(model, ds, spec, samples[:2]).shape[0] == 2


def test_the_action_rule():
    assert model_analysis.clip_action(["still"] * 9 + ["straight"] * 7, 0.0) == "STILL"
    assert model_analysis.clip_action(["curving"] * 10 + ["straight"] * 6, 12.0) == "RIGHT"
    assert model_analysis.clip_action(["curving"] * 10 + ["straight"] * 6, -12.0) == "LEFT"
    assert model_analysis.clip_action(["straight"] * 10 + ["curving"] * 6, 40.0) == "STRAIGHT"


def _clips(n_per: int, runs: int) -> pd.DataFrame:
    rows = [{"run": r, "frame": 15 + 5 * i, "action": a}
            for a in model_analysis.ACTIONS for r in range(runs) for i in range(n_per)]
    return pd.DataFrame(rows)


def test_the_svm_reads_separable_actions_and_not_noise(tmp_path, monkeypatch):
    rng = np.random.default_rng(0)
    clips_ = _clips(6, 4)
    codes = clips_["action"].map({a: i for i, a in enumerate(model_analysis.ACTIONS)}).to_numpy()
    features = np.eye(4)[codes] * 3 + rng.normal(0, 0.3, (len(clips_), 4))
    features = np.hstack([features, rng.normal(0, 1, (len(clips_), 20))])
    with private_data(tmp_path / "data"):
        good = model_analysis.action_svm(features, clips_, folds=4)
        assert good.accuracy > 0.95 and good.binomial_p < 1e-6 and good.folds == 4
        np.testing.assert_allclose(good.confusion.sum(axis=1), 1.0)
        assert list(good.confusion.index) == list(model_analysis.ACTIONS)
        noise = model_analysis.action_svm(rng.normal(0, 1, features.shape), clips_, folds=4)
        assert noise.accuracy < 0.5 and noise.binomial_p > 0.01
        assert noise.chance == pytest.approx(0.25)
        one_run = model_analysis.action_svm(features, clips_.assign(run=0))
        assert math.isnan(one_run.accuracy) and one_run.notes
        # the fits are read back for the same features and labels, and made for others
        from sklearn.svm import LinearSVC

        fits = []
        real_fit = LinearSVC.fit
        monkeypatch.setattr(LinearSVC, "fit",
                            lambda self, *a, **k: fits.append(1) or real_fit(self, *a, **k))
        again = model_analysis.action_svm(features, clips_, folds=4)
        assert fits == [] and again.accuracy == good.accuracy
        pd.testing.assert_frame_equal(again.predictions, good.predictions)
        model_analysis.action_svm(features * 2, clips_, folds=4)
        assert fits


def test_balanced_clips_keep_the_same_count_of_every_action():
    table = pd.concat([_clips(10, 1)[lambda t: t["action"] != "STILL"],
                       _clips(5, 1)[lambda t: t["action"] == "STILL"],
                       pd.DataFrame([{"run": 9, "frame": 15, "action": "LEFT"}])])
    chosen = model_analysis.balanced_clips(table, max_per_action=100)
    assert chosen["action"].value_counts().to_dict() == {a: 5 for a in model_analysis.ACTIONS}
    few = model_analysis.balanced_clips(table[table["action"] != "STILL"].head(12), max_per_action=3,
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
    sp = model_analysis.SemanticPass(pred, gt, np.bincount([0, 0, 0, 13, 13, 11], minlength=n),
                               pd.DataFrame(), frames=1)
    bars, taus = model_analysis.semantic_histograms(sp)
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
                         **{g: share * scale for g in model_analysis.CLASS_GROUPS}})
    sp = model_analysis.SemanticPass(None, None, None, pd.DataFrame(rows), frames=4)
    wide, summary = model_analysis.driver_preferences(sp)
    assert summary.at["vehicles", "tau_prediction_vs_truth"] == pytest.approx(1.0)
    assert summary.at["vehicles", "sign_agreement"] == pytest.approx(1.0)
    assert wide.loc[("D1", "road"), "prediction_deviation"] == pytest.approx(0.05 - 0.125)


# --------------------------------------------------------------------------------------------
# the ceiling


def test_gap_to_ceiling_by_hand():
    t = pd.DataFrame({"cc": [0.5, 0.8, 0.6, 0.4], "kld": [2.0, 1.0, 1.5, 2.5]},
                     index=["mean_train_gt", "expected_map", "model", "worse"])
    gap = model_analysis.gap_to_ceiling(t)
    assert gap.at["model", "cc_gap_share"] == pytest.approx(1 / 3)
    assert gap.at["model", "kld_gap_share"] == pytest.approx(0.5)
    assert gap.at["expected_map", "kld_gap_share"] == pytest.approx(1.0)
    assert gap.at["worse", "cc_gap_share"] < 0
    flipped = model_analysis.gap_to_ceiling(t.rename(index={"worse": "expected_map",
                                                      "expected_map": "worse"}))
    assert flipped["cc_gap_share"].isna().all()  # the "ceiling" is below the baseline


def test_truth_statements_check_that_the_ceiling_is_one():
    taus = pd.DataFrame({"kendall_tau": [0.6], "p_value": [0.01]},
                        index=["prediction vs true_gaze"])
    drivers = pd.DataFrame({"tau_prediction_vs_truth": [0.5], "drivers": [8],
                            "tau_ground_truth_vs_truth": [0.4]}, index=["vehicles"])
    t = pd.DataFrame({"cc": [0.5, 0.8, 0.6], "kld": [2.0, 1.0, 1.5]},
                     index=["mean_train_gt", "expected_map", "multi_branch"])
    rows = model_analysis.truth_statements(taus, drivers, model_analysis.gap_to_ceiling(t))
    assert rows["holds"].tolist() == [True, True, True, True]
    assert "CC 33%, KLD 50%" in rows["ours"].iloc[-1]
    above = t.copy()
    above.loc["multi_branch", "cc"] = 0.9  # a model above the "ceiling": it is not one
    rows = model_analysis.truth_statements(taus, drivers, model_analysis.gap_to_ceiling(above))
    assert rows["holds"].tolist()[2] is False


# --------------------------------------------------------------------------------------------
# an earlier notebook's models, loaded by the notebook's name (dreyeve.experiments.notebook_models)

#: Parameters the training cells pass that do not decide a model the loader serves: progress
#: bars, and notebook 07's fast preset (its efficiency table only; not loaded by others).
NOT_LOADED = {"progress", "fast_width", "fast_preset"}
#: The calls that train a notebook's models.
TRAINING_CALLS = {"train_coarse_fine", "train_multibranch", "train_competitors"}


class _Recording(dict):
    """A mapping that remembers which keys were read."""

    def __init__(self, *args):
        super().__init__(*args)
        self.read: set[str] = set()

    def __getitem__(self, key):
        self.read.add(key)
        return super().__getitem__(key)


def _trained_parameters(notebook: str) -> set[str]:
    """The parameters of ``notebook`` its training reads: names in the arguments of its
    training calls, and the keys its clip spec and configs read from ``globals()``."""
    import ast

    import nbformat

    from dreyeve import paths
    from dreyeve.experiments import notebook_models
    from dreyeve.study import runner

    path = paths.NOTEBOOKS_DIR / f"{notebook}.ipynb"
    declared = runner.declared_parameters(path)
    values = _Recording(notebook_models.notebook_parameters(notebook, "default"))
    used: set[str] = set()
    for cell in nbformat.read(path, as_version=4).cells:
        if cell.cell_type != "code":
            continue
        for node in ast.walk(ast.parse(cell.source)):
            if not isinstance(node, ast.Call) or not isinstance(node.func, ast.Attribute):
                continue
            if node.func.attr in TRAINING_CALLS:
                used |= {n.id for arg in [*node.args, *(k.value for k in node.keywords)]
                         for n in ast.walk(arg) if isinstance(n, ast.Name)}
            elif node.func.attr == "clip_spec":
                notebook_models.clip_spec(values)
            elif node.func.attr == "train_config":
                stage = [a.value for a in node.args[1:] if isinstance(a, ast.Constant)]
                notebook_models.train_config(values, *stage)
    return ((used | values.read) & set(declared)) - NOT_LOADED


@pytest.mark.parametrize("notebook", ["06_coarse_fine", "07_multibranch",
                                      "08_competitors_and_ablation"])
def test_the_loader_carries_every_parameter_a_notebook_trains_with(notebook):
    """A parameter a training notebook trains its models with (and so a part of their cache
    key) that the loader did not carry would make a later notebook train a model of its own
    instead of loading the notebook's: keras_weights once was such a key."""
    trained = _trained_parameters(notebook)
    assert trained, notebook
    assert trained <= set(experiments.MODEL_KEYS[notebook]), trained - set(
        experiments.MODEL_KEYS[notebook])
    if notebook != "08_competitors_and_ablation":
        assert "keras_weights" in trained


def _perturbed(value):
    alternatives = {"dis": "farneback", "medium": "fast", "degraded": "oracle", "paper": "fast",
                    "": "c3d_sports1m.h5", "07_multibranch": "06_coarse_fine"}
    if isinstance(value, str):
        return alternatives[value]
    return value * 2 if value else 1


def test_every_carried_parameter_reaches_the_recipes(monkeypatch):
    """Each key of notebook 07 the loader carries changes what the recipes are asked to train
    (and so the cache key), keras_weights included; the same values give the same calls."""
    from dreyeve.experiments import notebook_models
    from dreyeve.training import recipes

    calls: list[str] = []

    def recorded(name, **kwargs):
        kwargs.pop("progress", None)
        init = kwargs.pop("init", None)
        kwargs["init"] = sorted(init) if isinstance(init, dict) else init
        calls.append(f"{name}: {sorted((k, repr(v)) for k, v in kwargs.items() if k != 'dataset')}")
        return TrainedModel(name=name, model=None, key=str(len(calls)), history=None,
                            summary={}, settings=kwargs["settings"], spec=kwargs["spec"],
                            folder=None)

    monkeypatch.setattr(recipes, "train_model", recorded)
    base = notebook_models.notebook_parameters("07_multibranch", "ci")

    def calls_for(params) -> list[str]:
        calls.clear()
        experiments.load_models("07_multibranch", profile="ci", dataset=None, params=params)
        return list(calls)

    reference = calls_for(base)
    assert len(reference) == 5  # three branches, the multi-branch model, the Sec. 3.2 model
    assert calls_for(dict(base)) == reference
    for key in experiments.MODEL_KEYS["07_multibranch"]:
        value = base["clip_stream_size"] if key == "clip_precrop_size" else _perturbed(base[key])
        changed = calls_for({**base, key: value})  # sizes kept stream <= precrop <= full
        assert changed != reference, f"{key} does not reach the recipes"
    with_weights = calls_for({**base, "keras_weights": "c3d_sports1m.h5"})
    assert sum("c3d_sports1m.h5" in c for c in with_weights) == 3  # RGB, flow, Sec. 3.2
    with pytest.raises(KeyError, match="keras_weights"):
        experiments.load_models("07_multibranch", profile="ci", dataset=None,
                                params={k: v for k, v in base.items() if k != "keras_weights"})


@pytest.mark.parametrize("profile", ["default", "ci"])
def test_notebook_parameters_are_the_runner_s(profile):
    """The loader resolves a notebook's parameters as the runner plans them (the profile and
    its per-notebook overrides, restricted to what the notebook declares, defaults beside)."""
    from dreyeve.experiments import notebook_models
    from dreyeve.study import runner

    notebooks = runner.discover_notebooks()
    plans = {p.name: p for p in runner.plan_run(profile, notebooks, all_notebooks=notebooks)}
    for notebook in notebook_models.RECIPES:
        resolved = notebook_models.notebook_parameters(notebook, profile)
        assert set(resolved) == set(plans[notebook].declared)
        assert {k: resolved[k] for k in plans[notebook].parameters} == plans[notebook].parameters
    with pytest.raises(KeyError, match="no recipe"):
        experiments.load_models("09_model_analysis", profile=profile, dataset=None)
