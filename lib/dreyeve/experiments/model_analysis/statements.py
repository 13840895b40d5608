"""The statements of notebook 09: the claims of thesis Secs. 3.3.3-3.3.4 about the model
analysis (:func:`analysis_statements`) and the truth checks only a synthetic world allows
(:func:`truth_statements`)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from ... import thesis
from ...analysis import attention
from .actions import ActionSVM
from .conditions import condition_value

# --------------------------------------------------------------------------------------------
# the statements of notebook 09


def analysis_statements(*, conditions: pd.DataFrame, model: str, baseline: str,
                        speed: pd.DataFrame | None, taus: pd.DataFrame | None,
                        svm: ActionSVM | None) -> pd.DataFrame:
    """Secs. 3.3.3's model-analysis claims against this run's numbers.

    Rules: highway easier than downtown: ``model``'s mean KLD lower on Highway than Downtown;
    evening more reliable: lower on Evening than Morning and Night; rainy easier: lower on Rainy
    than Cloudy and Sunny, for ``model`` and for the mean baseline (the thesis's measurement);
    spread shrinks with speed: Kendall's tau of the prediction's det(Sigma) against the speed
    range negative and the fastest non-empty range below the slowest; Kendall 0.51: tau of the
    predicted vs the ground-truth bars positive with p < 0.05; SVM 90%: accuracy above chance
    (one-sided binomial p < 0.01) - its value beside the thesis's.

    Returns: DataFrame ``claim, thesis, ours, holds``.
    """
    rows = []

    def kld(m: str, c: str, v: str) -> float:
        return condition_value(conditions, m, c, v)

    hw, dt = kld(model, "landscape", "Highway"), kld(model, "landscape", "Downtown")
    rows.append(("attention is easier to predict on the highway than downtown (Fig. 3.21)",
                 "lower KLD on Highway", f"KLD Highway {hw:.3f} vs Downtown {dt:.3f}",
                 bool(hw < dt)))
    ev = kld(model, "time_of_day", "Evening")
    mo, ni = kld(model, "time_of_day", "Morning"), kld(model, "time_of_day", "Night")
    rows.append(("the model is more reliable in the evening than in the morning or at night "
                 "(Fig. 3.21)", "lowest KLD in the Evening",
                 f"KLD Evening {ev:.3f}, Morning {mo:.3f}, Night {ni:.3f}",
                 bool(ev < mo and ev < ni)))
    for who, label in ((model, "the model"), (baseline, "the mean baseline")):
        ra, cl, su = (kld(who, "weather", w) for w in ("Rainy", "Cloudy", "Sunny"))
        ref = thesis.KLD_BY_WEATHER
        rows.append((f"rainy weather is easier to model ({label}, KLD by weather, Sec. 3.3.3)",
                     f"mean baseline: Rainy {ref['Rainy']:.2f} < Cloudy {ref['Cloudy']:.2f} < "
                     f"Sunny {ref['Sunny']:.2f}",
                     f"Rainy {ra:.3f}, Cloudy {cl:.3f}, Sunny {su:.3f}",
                     bool(ra < cl and ra < su)))
    if speed is not None:
        shown, holds = attention.spread_shrinks_with_speed(speed["det_sigma_prediction"])
        rows.append(("the predicted map's spread shrinks as speed grows (Fig. 3.22)",
                     "det(Sigma) decreases with speed", shown, holds))
    if taus is not None and len(taus):
        tau, p = taus["kendall_tau"].iloc[0], taus["p_value"].iloc[0]
        rows.append(("predicted and ground-truth maps agree on the classes' relative importance "
                     "(Kendall tau, Fig. 3.23)", f"tau {thesis.SEMANTIC_KENDALL_TAU:.2f}",
                     f"tau {tau:.2f} (p {p:.3g})", bool(tau > 0 and p < 0.05)))
    if svm is not None:
        rows.append(("a linear SVM tells the driving actions apart from the network's "
                     "activations (Fig. 3.24)", f"accuracy {thesis.ACTION_SVM_ACCURACY:.0%}",
                     f"accuracy {svm.accuracy:.1%} over {len(svm.confusion)} actions (chance "
                     f"{svm.chance:.0%}, binomial p {svm.binomial_p:.2g})",
                     bool(np.isfinite(svm.accuracy) and svm.binomial_p < 0.01)))
    return pd.DataFrame(rows, columns=["claim", "thesis", "ours", "holds"])


def truth_statements(taus: pd.DataFrame, drivers: pd.DataFrame,
                     gap: pd.DataFrame | None = None, *, model: str = "multi_branch",
                     ceiling: str = "expected_map") -> pd.DataFrame:
    """The synthetic world's truth checks as statements (no thesis counterpart): the predicted
    classes rank like those under the true gaze (tau > 0, p < 0.05); the model ranks the drivers
    by their vehicle preference like the truth (tau > 0 across drivers); the ceiling (the
    driver model's expected map) beats every other row of ``gap`` in CC and KLD; the model
    closes part of the gap to it (CC and KLD gap share above 0)."""
    rows = []
    key = "prediction vs true_gaze"
    if key in taus.index:
        tau, p = taus.at[key, "kendall_tau"], taus.at[key, "p_value"]
        rows.append(("the predicted maps rank the classes like the true gaze does (truth check)",
                     "-", f"tau {tau:.2f} (p {p:.3g})", bool(tau > 0 and p < 0.05)))
    if "vehicles" in drivers.index:
        r = drivers.loc["vehicles"]
        rows.append(("the model ranks the drivers by their preference for vehicles like the "
                     "truth (truth check)", "-",
                     f"tau {r['tau_prediction_vs_truth']:.2f} across {int(r['drivers'])} drivers "
                     f"(ground truth maps: {r['tau_ground_truth_vs_truth']:.2f})",
                     bool(r["tau_prediction_vs_truth"] > 0)))
    if gap is not None and ceiling in gap.index:
        others = gap.drop(index=[ceiling])
        best_cc, best_kld = others["cc"].idxmax(), others["kld"].idxmin()
        top = gap.loc[ceiling]
        rows.append(("the driver model's expected map beats every predictor (truth check: it is "
                     "a ceiling)", "-",
                     f"CC {top['cc']:.3f} vs best {best_cc} {others.at[best_cc, 'cc']:.3f}; KLD "
                     f"{top['kld']:.3f} vs best {best_kld} {others.at[best_kld, 'kld']:.3f}",
                     bool(top["cc"] > others["cc"].max() and top["kld"] < others["kld"].min())))
    if gap is not None and model in gap.index:
        def share(v: float) -> str:
            return f"{v:.0%}" if np.isfinite(v) else "undefined (the ceiling does not beat the " \
                "mean baseline)"

        cc, kl = gap.at[model, "cc_gap_share"], gap.at[model, "kld_gap_share"]
        rows.append(("the multi-branch model closes part of the gap between the mean baseline "
                     "and the ceiling (truth check)", "-",
                     f"CC {share(cc)}, KLD {share(kl)} of the gap",
                     bool(np.isfinite(cc) and np.isfinite(kl) and cc > 0 and kl > 0)))
    return pd.DataFrame(rows, columns=["claim", "thesis", "ours", "holds"])
