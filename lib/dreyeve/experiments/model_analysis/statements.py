"""The statements of notebook 09: the claims of thesis Secs. 3.3.3-3.3.4 about the model
analysis (:func:`analysis_statements`) and the truth checks only a synthetic world allows
(:func:`truth_statements`)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from ... import thesis
from ...analysis import attention
from ...study import statements
from .actions import ActionSVM
from .conditions import condition_value

# --------------------------------------------------------------------------------------------
# the statements of notebook 09


#: Test runs each compared condition value needs for a Fig. 3.21 comparison to be decided: with
#: one, a condition's mean is one run's, and the comparison is between runs (their drivers,
#: their places, their events), not between conditions.
MIN_CONDITION_RUNS = 2
#: Significance level of the SVM rule (one-sided binomial test against chance).
SVM_ALPHA = 0.01


def _condition_runs(conditions: pd.DataFrame, model: str, condition: str,
                    values: tuple[str, ...]) -> tuple[bool, str]:
    if "runs" not in conditions.columns:
        return False, "the runs behind each condition are not known"
    decisions = []
    for v in values:
        hit = conditions[(conditions["model"] == model) & (conditions["condition"] == condition)
                         & (conditions["value"] == v)]
        runs = int(hit["runs"].iloc[0]) if len(hit) else 0
        decisions.append(statements.count_decides(runs, MIN_CONDITION_RUNS,
                                                  f"test runs of {condition} {v}"))
    return statements.all_decide(decisions)


def _significant(p: float, alpha: float, what: str) -> tuple[bool, str]:
    if np.isfinite(p) and p < alpha:
        return statements.DECIDED
    return False, f"{what} not significant (p = {p:.2g} >= {alpha})"


def analysis_statements(*, conditions: pd.DataFrame, model: str, baseline: str,
                        speed: pd.DataFrame | None, taus: pd.DataFrame | None,
                        svm: ActionSVM | None,
                        converged: tuple[bool, str] | None = None) -> pd.DataFrame:
    """Secs. 3.3.3's model-analysis claims against this run's numbers.

    Rules: highway easier than downtown: ``model``'s mean KLD lower on Highway than Downtown;
    evening more reliable: lower on Evening than Morning and Night; rainy easier: lower on Rainy
    than Cloudy and Sunny, for ``model`` and for the mean baseline (the thesis's measurement);
    spread shrinks with speed: Kendall's tau of the prediction's det(Sigma) against the speed
    range negative and the fastest non-empty range below the slowest; Kendall 0.51: tau of the
    predicted vs the ground-truth bars positive with p < 0.05; SVM 90%: accuracy above chance
    (one-sided binomial p < 0.01) - its value beside the thesis's.

    Decidable (:mod:`dreyeve.study.statements`) where ``model`` has converged (``converged``:
    its decision, as :func:`dreyeve.experiments.summaries.convergence` gives it; None: not
    known; the baseline needs none) and: a condition comparison where every compared value has
    :data:`MIN_CONDITION_RUNS` test runs; the spread where its tau is significant at 5%; the
    Kendall 0.51 claim where p < 0.05; the SVM where p < :data:`SVM_ALPHA` (a test that does
    not reject leaves the claim open, it does not refute it).

    Returns: DataFrame ``claim, thesis, ours, holds, decidable, reason``.
    """
    trained = converged if converged is not None else (
        False, f"whether {model} converged is not known")
    rows = []

    def kld(m: str, c: str, v: str) -> float:
        return condition_value(conditions, m, c, v)

    def runs_of(m: str, c: str, *values: str) -> tuple[bool, str]:
        return _condition_runs(conditions, m, c, values)

    hw, dt = kld(model, "landscape", "Highway"), kld(model, "landscape", "Downtown")
    rows.append(("attention is easier to predict on the highway than downtown (Fig. 3.21)",
                 "lower KLD on Highway", f"KLD Highway {hw:.3f} vs Downtown {dt:.3f}",
                 bool(hw < dt),
                 statements.all_decide([trained,
                                        runs_of(model, "landscape", "Highway", "Downtown")])))
    ev = kld(model, "time_of_day", "Evening")
    mo, ni = kld(model, "time_of_day", "Morning"), kld(model, "time_of_day", "Night")
    rows.append(("the model is more reliable in the evening than in the morning or at night "
                 "(Fig. 3.21)", "lowest KLD in the Evening",
                 f"KLD Evening {ev:.3f}, Morning {mo:.3f}, Night {ni:.3f}",
                 bool(ev < mo and ev < ni),
                 statements.all_decide([trained, runs_of(model, "time_of_day", "Evening",
                                                         "Morning", "Night")])))
    for who, label in ((model, "the model"), (baseline, "the mean baseline")):
        ra, cl, su = (kld(who, "weather", w) for w in ("Rainy", "Cloudy", "Sunny"))
        ref = thesis.KLD_BY_WEATHER
        needs = [trained] if who == model else []
        rows.append((f"rainy weather is easier to model ({label}, KLD by weather, Sec. 3.3.3)",
                     f"mean baseline: Rainy {ref['Rainy']:.2f} < Cloudy {ref['Cloudy']:.2f} < "
                     f"Sunny {ref['Sunny']:.2f}",
                     f"Rainy {ra:.3f}, Cloudy {cl:.3f}, Sunny {su:.3f}",
                     bool(ra < cl and ra < su),
                     statements.all_decide([*needs, runs_of(who, "weather", "Rainy", "Cloudy",
                                                            "Sunny")])))
    if speed is not None:
        shown, holds = attention.spread_shrinks_with_speed(speed["det_sigma_prediction"])
        rows.append(("the predicted map's spread shrinks as speed grows (Fig. 3.22)",
                     "det(Sigma) decreases with speed", shown, holds,
                     statements.all_decide([trained, statements.trend_decides(
                         speed["det_sigma_prediction"], "speed ranges with frames")])))
    if taus is not None and len(taus):
        tau, p = taus["kendall_tau"].iloc[0], taus["p_value"].iloc[0]
        rows.append(("predicted and ground-truth maps agree on the classes' relative importance "
                     "(Kendall tau, Fig. 3.23)", f"tau {thesis.SEMANTIC_KENDALL_TAU:.2f}",
                     f"tau {tau:.2f} (p {p:.3g})", bool(tau > 0 and p < 0.05),
                     statements.all_decide([trained, _significant(p, 0.05, "Kendall's tau")])))
    if svm is not None:
        rows.append(("a linear SVM tells the driving actions apart from the network's "
                     "activations (Fig. 3.24)", f"accuracy {thesis.ACTION_SVM_ACCURACY:.0%}",
                     f"accuracy {svm.accuracy:.1%} over {len(svm.confusion)} actions (chance "
                     f"{svm.chance:.0%}, binomial p {svm.binomial_p:.2g})",
                     bool(np.isfinite(svm.accuracy) and svm.binomial_p < SVM_ALPHA),
                     statements.all_decide([trained, _significant(
                         svm.binomial_p, SVM_ALPHA, "the accuracy above chance")])))
    return statements.statements_table(rows)


#: Drivers below which a Kendall's tau across drivers cannot reach p < 0.05 however they rank
#: (with four, a perfect ranking has p = 0.083).
MIN_RANKED_DRIVERS = 5


def truth_statements(taus: pd.DataFrame, drivers: pd.DataFrame,
                     gap: pd.DataFrame | None = None, *, model: str = "multi_branch",
                     ceiling: str = "expected_map", baseline: str = "mean_train_gt",
                     converged: tuple[bool, str] | None = None) -> pd.DataFrame:
    """The synthetic world's truth checks as statements (no thesis counterpart): the predicted
    classes rank like those under the true gaze (tau > 0, p < 0.05); the model ranks the drivers
    by their vehicle preference like the truth (tau > 0 across drivers); the ceiling (the
    driver model's expected map) beats every other row of ``gap`` in CC and KLD; the model
    closes part of the gap to it (CC and KLD gap share above 0).

    Decidable (:mod:`dreyeve.study.statements`): the claims about ``model`` where it has
    converged (``converged``, None: not known) and the class ranking's p < 0.05, the drivers'
    count reaches :data:`MIN_RANKED_DRIVERS`, the model's and the baseline's 95% intervals are
    disjoint in CC and KLD; the ceiling's where its intervals and the best other row's are
    disjoint in CC and KLD (without intervals in ``gap``: not decided).
    """
    trained = converged if converged is not None else (
        False, f"whether {model} converged is not known")
    rows = []
    key = "prediction vs true_gaze"
    if key in taus.index:
        tau, p = taus.at[key, "kendall_tau"], taus.at[key, "p_value"]
        rows.append(("the predicted maps rank the classes like the true gaze does (truth check)",
                     "-", f"tau {tau:.2f} (p {p:.3g})", bool(tau > 0 and p < 0.05),
                     statements.all_decide([trained, _significant(p, 0.05, "Kendall's tau")])))
    if "vehicles" in drivers.index:
        r = drivers.loc["vehicles"]
        rows.append(("the model ranks the drivers by their preference for vehicles like the "
                     "truth (truth check)", "-",
                     f"tau {r['tau_prediction_vs_truth']:.2f} across {int(r['drivers'])} drivers "
                     f"(ground truth maps: {r['tau_ground_truth_vs_truth']:.2f})",
                     bool(r["tau_prediction_vs_truth"] > 0),
                     statements.all_decide([trained, statements.count_decides(
                         int(r["drivers"]), MIN_RANKED_DRIVERS, "test drivers")])))
    if gap is not None and ceiling in gap.index:
        others = gap.drop(index=[ceiling])
        best_cc, best_kld = others["cc"].idxmax(), others["kld"].idxmin()
        top = gap.loc[ceiling]
        rows.append(("the driver model's expected map beats every predictor (truth check: it is "
                     "a ceiling)", "-",
                     f"CC {top['cc']:.3f} vs best {best_cc} {others.at[best_cc, 'cc']:.3f}; KLD "
                     f"{top['kld']:.3f} vs best {best_kld} {others.at[best_kld, 'kld']:.3f}",
                     bool(top["cc"] > others["cc"].max() and top["kld"] < others["kld"].min()),
                     statements.all_decide([
                         statements.intervals_decide(
                             statements.table_interval(gap, ceiling, "cc"),
                             statements.table_interval(gap, best_cc, "cc"),
                             f"{ceiling} vs {best_cc} in cc"),
                         statements.intervals_decide(
                             statements.table_interval(gap, ceiling, "kld"),
                             statements.table_interval(gap, best_kld, "kld"),
                             f"{ceiling} vs {best_kld} in kld")])))
    if gap is not None and model in gap.index:
        def share(v: float) -> str:
            return f"{v:.0%}" if np.isfinite(v) else "undefined (the ceiling does not beat the " \
                "mean baseline)"

        cc, kl = gap.at[model, "cc_gap_share"], gap.at[model, "kld_gap_share"]
        apart = [statements.intervals_decide(statements.table_interval(gap, model, c),
                                             statements.table_interval(gap, baseline, c),
                                             f"{model} vs {baseline} in {c}")
                 for c in ("cc", "kld")] if baseline in gap.index else [
            (False, f"no {baseline} row")]
        rows.append(("the multi-branch model closes part of the gap between the mean baseline "
                     "and the ceiling (truth check)", "-",
                     f"CC {share(cc)}, KLD {share(kl)} of the gap",
                     bool(np.isfinite(cc) and np.isfinite(kl) and cc > 0 and kl > 0),
                     statements.all_decide([trained, *apart])))
    return statements.statements_table(rows)
