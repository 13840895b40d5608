"""The perceptual experiment's analysis (dreyeve.perception.analysis) against hand-computed
values, its models against answers drawn from known effects, and simulated participants
answering the real questionnaire server over HTTP."""

from __future__ import annotations

import io
import math

import numpy as np
import pandas as pd
import pytest

from dreyeve.foveation import stimuli as st
from dreyeve.perception import analysis as an
from dreyeve.perception.simulate import (
    QuestionnaireServer,
    ResponseModel,
    answer_clip,
    run_participants,
)

G, P, C = st.GROUND_TRUTH, st.PREDICTION, st.CENTRAL_BASELINE

#: (participant, source, acting, driver, safety, human) with its outcome, human positive.
SMALL = [
    (0, G, True, "D1", 4, True),    # TP
    (0, G, False, "D1", 2, False),  # FN
    (1, G, False, "D2", 5, True),   # TP
    (1, P, True, "D2", 5, True),    # FP
    (2, P, False, "D1", 3, False),  # TN
    (2, C, True, "D2", 1, False),   # TN
    (3, C, False, "D1", 4, True),   # FP
    (3, P, False, "D2", 2, False),  # TN
]


@pytest.fixture
def small() -> pd.DataFrame:
    t = pd.DataFrame(SMALL, columns=["participant", "source", "acting", "driver", "safety",
                                     "human"])
    t["trial"] = t.groupby("participant").cumcount()
    t["clip_id"] = [f"c{i:04d}" for i in range(len(t))]
    return t


def test_confusion_accuracy_and_wilson_by_hand(small):
    assert list(an.outcomes(small)) == ["TP", "FN", "TP", "FP", "TN", "TN", "FP", "TN"]
    cm = an.confusion_matrix(small)
    assert cm.loc["human"].tolist() == [2, 1] and cm.loc["machine"].tolist() == [2, 3]
    acc = an.accuracy(small)
    z, n, p = 1.959963984540054, 8, 5 / 8
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    assert acc["accuracy"] == 5 / 8 and acc["n"] == 8 and acc["correct"] == 5
    assert acc["low"] == pytest.approx(centre - half) and acc["high"] == pytest.approx(
        centre + half)


def test_distributions_composition_and_drivers_by_hand(small):
    comp = an.score_composition(small)
    assert comp.loc[1, ["TP", "TN", "FP", "FN"]].tolist() == [0, 1, 0, 0]
    assert comp.loc[2, ["TN", "FN"]].tolist() == [0.5, 0.5]
    assert comp.loc[4, ["TP", "FP"]].tolist() == [0.5, 0.5]
    assert comp["n"].tolist() == [1, 2, 1, 2, 2]
    assert np.allclose(comp[list(an.OUTCOMES)].sum(axis=1), 1.0)
    dist = an.safety_distributions(small).set_index(["subset", "source", "score"]).sort_index()
    assert dist.loc[("acting", G, 4), "share"] == 1.0
    assert dist.loc[("overall", P), "count"].tolist() == [0, 1, 1, 0, 1]
    assert dist.loc[("non_acting", C, 4), "share"] == 1.0
    means = an.safety_means(small).set_index(["subset", "source"])
    assert means.loc[("overall", G), "mean"] == pytest.approx(11 / 3)
    per, summary = an.driver_variance(small, n_permutations=200)
    assert per["mean"].to_dict() == {"D1": 3.0, "D2": 5.0}
    assert summary["variance"] == pytest.approx(1.0) and summary["drivers"] == 2
    assert 0 < summary["p_permutation"] <= 1
    cell = an.participant_source_means(small)
    assert cell.loc[(0, G), "mean"] == 3.0 and cell.loc[(0, G), "n"] == 2


def test_read_export_names_the_bad_line(small):
    text = small.to_csv(index=False)
    table = an.read_export(io.StringIO(text), name="answers.csv")
    assert table["human"].dtype == bool and table["safety"].tolist() == small["safety"].tolist()
    lines = text.splitlines()
    for column, value, message in (("safety", "6", "safety '6' is not 1-5"),
                                   ("human", "maybe", "human 'maybe'"),
                                   ("source", "oracle", "unknown source")):
        i = lines[0].split(",").index(column)
        cells = lines[3].split(",")
        cells[i] = value
        bad = "\n".join([*lines[:3], ",".join(cells), *lines[4:]])
        with pytest.raises(an.ExportError, match=f"answers.csv: line 4: {message}"):
            an.read_export(io.StringIO(bad), name="answers.csv")
    dup = "\n".join([*lines, lines[1]])
    with pytest.raises(an.ExportError, match="twice"):
        an.read_export(io.StringIO(dup), name="answers.csv")


def _draw(model: ResponseModel, n: int, seed: int) -> pd.DataFrame:
    """Answers drawn straight from the response model, clips balanced over source x acting."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        clip = {"source": st.SOURCES[i % 3], "acting": (i // 3) % 2 == 0, "driver": "D1"}
        safety, human = answer_clip(model, clip, 0.0, 0.0, rng)
        rows.append({**clip, "participant": i // 5, "trial": i % 5, "safety": safety,
                     "human": human})
    return pd.DataFrame(rows)


@pytest.mark.slow
def test_models_recover_known_effects():
    model = ResponseModel(participant_sd=0.0)
    answers = _draw(model, 6000, seed=1)
    fit, cutpoints = an.ordinal_regression(answers)
    check = an.recovery(fit, model.safety_effects(), confidence=0.999)
    assert check["within"].all() and check["sign"].all(), check
    assert np.allclose(cutpoints, model.cutpoints, atol=0.2)
    human = an.recovery(an.human_answer_regression(answers), model.human_effects(),
                        confidence=0.999)
    assert human["within"].all() and human["sign"].all(), human
    # the sign convention: a positive effect is higher scores
    means = answers[~answers["acting"]].groupby("source")["safety"].mean()
    assert means[P] > means[C] > means[G] and fit.loc[P, "estimate"] > 0
    # the central baseline's acting interaction, negative, ranks it below ground truth there
    acting = answers[answers["acting"]].groupby("source")["safety"].mean()
    assert acting[C] < acting[G] < acting[P]


@pytest.mark.slow
def test_tests_tell_an_effect_from_none():
    strong = _draw(ResponseModel(participant_sd=0.0), 1500, seed=2)
    assert an.kruskal_wallis(strong)["p"] < 1e-3
    null_model = ResponseModel(prediction=0, central_baseline=0, acting=0,
                               central_baseline_acting=0, participant_sd=0.0,
                               human_prediction=0, human_central_baseline=0, human_safety=0)
    null = _draw(null_model, 1500, seed=3)
    assert an.kruskal_wallis(null)["p"] > 1e-3
    fit, _ = an.ordinal_regression(null)
    assert an.recovery(fit, null_model.safety_effects())["sign"].all()  # every CI holds 0
    tau = an.false_positive_trend(strong)
    assert tau["tau"] > 0 and tau["p"] < 1e-3  # safer machine clips taken for human more


@pytest.mark.slow
def test_simulated_participants_answer_through_the_server(tmp_path):
    folder = st.demo_stimuli(tmp_path / "stimuli", clips=12, frames=3).folder
    manifest = st.read_manifest(folder)
    model = ResponseModel()
    exports = []
    for k in range(2):
        db = tmp_path / f"sim{k}.sqlite"
        # the second token starts with "-", as secrets.token_urlsafe's does one time in 64
        token = ("t", "-t")[k]
        with QuestionnaireServer(folder, f"sqlite:///{db}", admin_token=token, seed=5) as server:
            sent = run_participants(server.base_url, manifest, model, 15, seed=7,
                                    concurrency=6, resend_share=0.3, progress=False)
            export = server.export()
        assert len(export) == 75 and len(sent) == 75
        merged = export.merge(sent, on=["participant_id", "trial"], suffixes=("", "_sent"))
        assert len(merged) == 75
        assert (merged["safety"] == merged["safety_sent"]).all()
        assert (merged["human"] == merged["human_sent"]).all()
        assert (merged["clip_id"] == merged["clip_id_sent"]).all()
        assert merged["completed"].astype(str).eq("True").all()
        assert set(export["source"]) == set(st.SOURCES)
        exports.append(export[["participant", "trial", "clip_id", "safety", "human"]])
    # deterministic however the requests interleaved
    pd.testing.assert_frame_equal(exports[0], exports[1])


@pytest.mark.slow
def test_a_simulated_session_is_served_from_the_cache_until_an_input_changes(tmp_path,
                                                                              monkeypatch):
    from dreyeve.perception import simulate

    from conftest import private_data

    folder = st.demo_stimuli(tmp_path / "stimuli", clips=6, frames=2).folder
    manifest = st.read_manifest(folder)
    started = []
    real_server = simulate.QuestionnaireServer

    def counting_server(*args, **kwargs):
        started.append(args)
        return real_server(*args, **kwargs)

    monkeypatch.setattr(simulate, "QuestionnaireServer", counting_server)
    with private_data(tmp_path / "data"):
        def session(model, n=3, concurrency=3):
            return simulate.simulated_answers(folder, manifest, model, n,
                                              database=tmp_path / "db" / "s.sqlite", seed=1,
                                              concurrency=concurrency, progress=False)

        answers, sent = session(ResponseModel())
        assert len(started) == 1 and len(answers) == len(sent) == 15
        again, sent_again = session(ResponseModel(), concurrency=1)  # interleaving: same key
        assert len(started) == 1
        pd.testing.assert_frame_equal(again, answers)
        pd.testing.assert_frame_equal(sent_again, sent)
        session(ResponseModel(prediction=0.1))  # another response model: simulated again
        assert len(started) == 2
        session(ResponseModel(), n=2)
        assert len(started) == 3
        changed = manifest.assign(driver="someone else")
        assert simulate.session_key(changed, ResponseModel(), 3, seed=1, resend_share=0.05) \
            != simulate.session_key(manifest, ResponseModel(), 3, seed=1, resend_share=0.05)
