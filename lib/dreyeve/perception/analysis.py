"""Analysis of the perceptual experiment's answers (thesis Secs. 3.4.1 and 3.4.4; shared
reference, section 7), read from the questionnaire's export.

Conventions: "human" is the positive class of the "human driver?" question. An answer is a
true positive (TP) when it says human for a ground-truth clip, a false positive (FP) when it
says human for a machine map (prediction or central baseline), a false negative (FN) when it
says machine for a ground-truth clip and a true negative (TN) otherwise. Subsets: ``overall``
(every answer), ``acting`` (clips containing acting frames) and ``non_acting``. Variances are
population variances (``ddof=0``) of per-driver means.

Beyond the thesis: a cumulative-logit (proportional-odds) regression of the safety score on
map source and acting with their interaction (statsmodels ``OrderedModel``; ground truth and
non-acting are the reference), a logistic regression of the "human" answer on source and safety,
and a Kruskal-Wallis test of the sources on per-participant mean scores.
"""

from __future__ import annotations

import os
from typing import IO

import numpy as np
import pandas as pd
from scipy import stats

from ..foveation.stimuli import CENTRAL_BASELINE, GROUND_TRUTH, PREDICTION, SOURCES

#: Columns an answers export must have.
EXPORT_COLUMNS = ("participant", "trial", "clip_id", "source", "acting", "driver", "safety",
                  "human")
#: The four outcomes of the "human driver?" answer, human positive.
OUTCOMES = ("TP", "TN", "FP", "FN")
#: Subsets of the clips the safety distributions are shown for (thesis Fig. 3.28).
SUBSETS = ("overall", "acting", "non_acting")
#: The safety scores of the questionnaire.
SCORES = (1, 2, 3, 4, 5)
#: Terms of the ordinal regression (and of :meth:`~dreyeve.perception.simulate.ResponseModel.
#: safety_effects`).
ORDINAL_TERMS = (PREDICTION, CENTRAL_BASELINE, "acting", f"{PREDICTION}:acting",
                 f"{CENTRAL_BASELINE}:acting")
HUMAN_TERMS = ("intercept", PREDICTION, CENTRAL_BASELINE, "safety")

_BOOLS = {"true": True, "false": False, "1": True, "0": False}


class ExportError(ValueError):
    """An answers export that cannot be analysed; the message names the file and line."""


def read_export(source: str | os.PathLike[str] | IO[str], *, name: str | None = None
                ) -> pd.DataFrame:
    """An answers export (the questionnaire's ``/admin/export.csv``), checked.

    Returns:
        One row per answer with at least :data:`EXPORT_COLUMNS`: ``safety`` int 1-5, ``human``
        and ``acting`` bool, ``source`` one of the three sources.
    Raises:
        ExportError: naming the file and line of the first bad value.
    """
    label = name or str(source)
    table = pd.read_csv(source, dtype=str, keep_default_na=False)
    missing = [c for c in EXPORT_COLUMNS if c not in table.columns]
    if missing:
        raise ExportError(f"{label}: missing columns {missing}")
    out = table.copy()
    for i, row in enumerate(table.itertuples(index=False)):
        line = i + 2
        row = row._asdict()
        if row["source"] not in SOURCES:
            raise ExportError(f"{label}: line {line}: unknown source {row['source']!r}")
        if row["safety"] not in {str(s) for s in SCORES}:
            raise ExportError(f"{label}: line {line}: safety {row['safety']!r} is not 1-5")
        for column in ("human", "acting"):
            if row[column].lower() not in _BOOLS:
                raise ExportError(f"{label}: line {line}: {column} {row[column]!r} is not "
                                  f"True/False")
        for column in ("participant", "trial"):
            if not row[column].isdigit():
                raise ExportError(f"{label}: line {line}: {column} {row[column]!r} is not a "
                                  f"non-negative integer")
    for column in ("human", "acting"):
        out[column] = out[column].str.lower().map(_BOOLS).astype(bool)
    for column in ("participant", "trial", "safety"):
        out[column] = out[column].astype(int)
    if "kept_resolution" in out:
        out["kept_resolution"] = pd.to_numeric(out["kept_resolution"], errors="coerce")
    if out.duplicated(["participant", "trial"]).any():
        i = int(np.flatnonzero(out.duplicated(["participant", "trial"]).to_numpy())[0])
        raise ExportError(f"{label}: line {i + 2}: participant {out['participant'][i]} answers "
                          f"trial {out['trial'][i]} twice")
    return out


def _subset(answers: pd.DataFrame, subset: str) -> pd.DataFrame:
    if subset == "overall":
        return answers
    if subset == "acting":
        return answers[answers["acting"]]
    if subset == "non_acting":
        return answers[~answers["acting"]]
    raise ValueError(f"subset must be one of {SUBSETS}, got {subset!r}")


# --------------------------------------------------------------------------------------------
# "human driver?" (Fig. 3.26)


def outcomes(answers: pd.DataFrame) -> pd.Series:
    """TP / TN / FP / FN of every answer (module docstring)."""
    truth = answers["source"].to_numpy() == GROUND_TRUTH
    said = answers["human"].to_numpy(dtype=bool)
    out = np.where(said, np.where(truth, "TP", "FP"), np.where(truth, "FN", "TN"))
    return pd.Series(out, index=answers.index, name="outcome")


def confusion_matrix(answers: pd.DataFrame) -> pd.DataFrame:
    """Counts of the "human driver?" answers: rows the truth (``human``: ground truth;
    ``machine``: prediction or central baseline), columns the answer (thesis Fig. 3.26)."""
    o = outcomes(answers).value_counts()
    table = pd.DataFrame([[o.get("TP", 0), o.get("FN", 0)], [o.get("FP", 0), o.get("TN", 0)]],
                         index=pd.Index(["human", "machine"], name="truth"),
                         columns=pd.Index(["human", "machine"], name="answer"))
    return table.astype(int)


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a proportion (statsmodels ``proportion_confint``)."""
    from statsmodels.stats.proportion import proportion_confint

    if n <= 0:
        return float("nan"), float("nan")
    low, high = proportion_confint(successes, n, alpha=1 - confidence, method="wilson")
    return float(low), float(high)


def accuracy(answers: pd.DataFrame, confidence: float = 0.95) -> dict[str, float]:
    """Share of correct "human driver?" answers with its Wilson interval.

    Returns:
        ``accuracy, correct, n, low, high`` (and ``confidence``).
    """
    o = outcomes(answers)
    correct = int(o.isin(["TP", "TN"]).sum())
    n = int(len(o))
    low, high = wilson_interval(correct, n, confidence)
    return {"accuracy": correct / n if n else float("nan"), "correct": correct, "n": n,
            "low": low, "high": high, "confidence": confidence}


# --------------------------------------------------------------------------------------------
# safety scores (Figs. 3.28, 3.29)


def safety_distributions(answers: pd.DataFrame) -> pd.DataFrame:
    """Share of each safety score per subset and source (thesis Fig. 3.28).

    Returns:
        One row per ``(subset, source, score)``: ``count``, ``share`` (of the subset's answers
        for that source; NaN where the source has none).
    """
    rows = []
    for subset in SUBSETS:
        part = _subset(answers, subset)
        for source in SOURCES:
            scores = part.loc[part["source"] == source, "safety"]
            n = len(scores)
            counts = scores.value_counts()
            for s in SCORES:
                c = int(counts.get(s, 0))
                rows.append({"subset": subset, "source": source, "score": s, "count": c,
                             "share": c / n if n else float("nan")})
    return pd.DataFrame(rows)


def safety_means(answers: pd.DataFrame) -> pd.DataFrame:
    """Mean safety score per subset and source, with ``n``, ``sd`` and the standard error."""
    rows = []
    for subset in SUBSETS:
        part = _subset(answers, subset)
        for source in SOURCES:
            s = part.loc[part["source"] == source, "safety"].astype(float)
            rows.append({"subset": subset, "source": source, "n": len(s),
                         "mean": s.mean() if len(s) else float("nan"),
                         "sd": s.std(ddof=1) if len(s) > 1 else float("nan"),
                         "sem": s.std(ddof=1) / np.sqrt(len(s)) if len(s) > 1 else float("nan")})
    return pd.DataFrame(rows)


def score_composition(answers: pd.DataFrame) -> pd.DataFrame:
    """For each safety score, the shares of TP, TN, FP and FN among its answers (each score
    normalised to 1; thesis Fig. 3.29), with ``n`` the answers of that score."""
    o = outcomes(answers)
    table = pd.crosstab(answers["safety"], o).reindex(index=list(SCORES), columns=list(OUTCOMES),
                                                      fill_value=0)
    n = table.sum(axis=1)
    shares = table.div(n.replace(0, np.nan), axis=0)
    shares["n"] = n
    shares.index.name = "score"
    return shares


def false_positive_trend(answers: pd.DataFrame) -> dict[str, float]:
    """Kendall's tau between the safety score and being a false positive, over the answers
    for machine maps: positive when "safer" machine clips are taken for human more often
    (the thesis's reading of Fig. 3.29)."""
    machine = answers[answers["source"] != GROUND_TRUTH]
    if machine["safety"].nunique() < 2 or machine["human"].nunique() < 2:
        return {"tau": float("nan"), "p": float("nan"), "n": int(len(machine))}
    res = stats.kendalltau(machine["safety"], machine["human"].astype(int))
    return {"tau": float(res.statistic), "p": float(res.pvalue), "n": int(len(machine))}


# --------------------------------------------------------------------------------------------
# drivers


def driver_variance(answers: pd.DataFrame, *, n_permutations: int = 2000, seed: int = 0
                    ) -> tuple[pd.DataFrame, dict[str, float]]:
    """Variance across drivers of the mean safety score of ground-truth clips (thesis Sec. 3.4.4,
    sigma^2 = 0.09), with a permutation test of "no driver effect" (scores shuffled among the
    ground-truth answers).

    Returns:
        Per driver ``n`` and ``mean``; and ``variance, drivers, answers, p_permutation``.
    """
    gt = answers[answers["source"] == GROUND_TRUTH]
    per = gt.groupby("driver")["safety"].agg(n="size", mean="mean")
    variance = float(per["mean"].var(ddof=0)) if len(per) > 1 else float("nan")
    p = float("nan")
    if len(per) > 1 and n_permutations > 0:
        rng = np.random.default_rng(seed)
        codes = pd.factorize(gt["driver"])[0]
        scores = gt["safety"].to_numpy(dtype=np.float64)
        counts = np.bincount(codes)
        hits = 0
        for _ in range(n_permutations):
            perm = rng.permutation(scores)
            means = np.bincount(codes, weights=perm) / counts
            hits += means.var() >= variance - 1e-12
        p = (1 + hits) / (1 + n_permutations)
    return per, {"variance": variance, "drivers": int(len(per)), "answers": int(len(gt)),
                 "p_permutation": p}


# --------------------------------------------------------------------------------------------
# models the thesis did not fit


def _design(answers: pd.DataFrame, interaction: bool) -> pd.DataFrame:
    x = pd.DataFrame(index=answers.index)
    for source in (PREDICTION, CENTRAL_BASELINE):
        x[source] = (answers["source"] == source).astype(float)
    x["acting"] = answers["acting"].astype(float)
    if interaction:
        for source in (PREDICTION, CENTRAL_BASELINE):
            x[f"{source}:acting"] = x[source] * x["acting"]
    return x


def _coefficient_table(params, se, names, confidence: float) -> pd.DataFrame:
    z = stats.norm.ppf(0.5 + confidence / 2)
    est = np.asarray(params, dtype=np.float64)
    s = np.asarray(se, dtype=np.float64)
    return pd.DataFrame({"estimate": est, "se": s, "low": est - z * s, "high": est + z * s,
                         "p": 2 * stats.norm.sf(np.abs(est / s))},
                        index=pd.Index(list(names), name="term"))


def ordinal_regression(answers: pd.DataFrame, *, interaction: bool = True,
                       confidence: float = 0.95) -> tuple[pd.DataFrame, pd.Series]:
    """Cumulative-logit regression of the safety score on source and acting:
    ``P(score <= j) = F(c_j - x b)``, F the logistic function, so a positive coefficient
    means higher scores.

    Returns:
        The coefficients (``estimate, se, low, high, p`` per term of :data:`ORDINAL_TERMS`, the
        interaction terms only with ``interaction``), and the four cutpoints ``c_1..c_4``.
    """
    from statsmodels.miscmodels.ordinal_model import OrderedModel

    x = _design(answers, interaction)
    y = pd.Categorical(answers["safety"].astype(int), categories=list(SCORES), ordered=True)
    model = OrderedModel(pd.Series(y, index=answers.index), x, distr="logit")
    result = model.fit(method="bfgs", maxiter=2000, disp=False)
    k = x.shape[1]
    table = _coefficient_table(result.params[:k], result.bse[:k], x.columns, confidence)
    cut = model.transform_threshold_params(result.params[k:])[1:-1]
    cutpoints = pd.Series(cut, index=[f"{a}|{b}" for a, b in zip(SCORES, SCORES[1:],
                                                                 strict=False)],
                          name="cutpoint")
    return table, cutpoints


def human_answer_regression(answers: pd.DataFrame, *, confidence: float = 0.95) -> pd.DataFrame:
    """Logistic regression of the "human" answer on source and safety score:
    ``logit P(human) = h_0 + h_source + h_safety (score - 3)``, ground truth the reference.

    Returns:
        ``estimate, se, low, high, p`` per term of :data:`HUMAN_TERMS`.
    """
    import statsmodels.api as sm

    x = pd.DataFrame({"intercept": 1.0}, index=answers.index)
    for source in (PREDICTION, CENTRAL_BASELINE):
        x[source] = (answers["source"] == source).astype(float)
    x["safety"] = answers["safety"].astype(float) - 3.0
    result = sm.Logit(answers["human"].astype(float), x).fit(disp=False, maxiter=200)
    return _coefficient_table(result.params, result.bse, x.columns, confidence)


def participant_source_means(answers: pd.DataFrame) -> pd.DataFrame:
    """Each participant's mean safety score for each source it watched (rows participant,
    source: ``n, mean``)."""
    return answers.groupby(["participant", "source"])["safety"].agg(n="size", mean="mean")


def kruskal_wallis(answers: pd.DataFrame) -> dict[str, float]:
    """Kruskal-Wallis test of the three sources on per-participant mean scores
    (:func:`participant_source_means`).

    Returns:
        ``H``, ``p``, and the number of participant means per source (``n_<source>``).
    """
    means = participant_source_means(answers).reset_index()
    groups = [means.loc[means["source"] == s, "mean"].to_numpy() for s in SOURCES]
    out = {f"n_{s}": int(len(g)) for s, g in zip(SOURCES, groups, strict=True)}
    if sum(len(g) > 0 for g in groups) < 2:
        return {"H": float("nan"), "p": float("nan"), **out}
    res = stats.kruskal(*[g for g in groups if len(g)])
    return {"H": float(res.statistic), "p": float(res.pvalue), **out}


def recovery(estimates: pd.DataFrame, truth: dict[str, float], *,
             confidence: float = 0.99) -> pd.DataFrame:
    """Whether fitted coefficients recover known (simulated) ones.

    Args:
        estimates: a table of :func:`ordinal_regression` or :func:`human_answer_regression`.
        truth: term -> the value the simulation used.
        confidence: level of the interval the true value must lie in.
    Returns:
        Per term: ``simulated, estimate, low, high`` (at ``confidence``), ``within`` (the true
        value inside the interval) and ``sign`` (same sign as the truth, or a zero truth whose
        interval holds 0).
    """
    z = stats.norm.ppf(0.5 + confidence / 2)
    rows = []
    for term, value in truth.items():
        est, se = float(estimates.loc[term, "estimate"]), float(estimates.loc[term, "se"])
        low, high = est - z * se, est + z * se
        sign = (low <= 0 <= high) if value == 0 else (np.sign(est) == np.sign(value))
        rows.append({"term": term, "simulated": value, "estimate": est, "low": low,
                     "high": high, "within": bool(low <= value <= high), "sign": bool(sign)})
    return pd.DataFrame(rows).set_index("term")


# --------------------------------------------------------------------------------------------
# the thesis's statements


def statements(kept_ratio: float, answers: pd.DataFrame | None = None) -> pd.DataFrame:
    """The thesis's Sec. 3.4 statements checked on this run: ``claim, thesis, ours, holds,
    decidable, reason`` (:mod:`dreyeve.study.statements`; every row decided).

    Args:
        kept_ratio: kept resolution of prediction clips over ground-truth clips (stimuli).
        answers: answers of PEOPLE (an export of real participants); None where the answers
            are simulated, whose statements would only restate the response model.
    """
    from .. import thesis as tv

    rows = [{"claim": "prediction clips keep less resolution than ground-truth clips "
                      "(kept-resolution ratio P/G)", "thesis": tv.KEPT_RESOLUTION_RATIO,
             "ours": kept_ratio, "holds": bool(kept_ratio < 1)}]
    if answers is not None:
        acc = accuracy(answers)
        rows.append({"claim": "the 'human driver?' accuracy is close to chance (its 95% "
                              "Wilson interval holds 50%)", "thesis": tv.HUMAN_GUESS_ACCURACY,
                     "ours": acc["accuracy"], "holds": bool(acc["low"] <= 0.5 <= acc["high"])})
        means = safety_means(answers).set_index(["subset", "source"])["mean"]
        for subset in ("overall", "acting"):
            best = means[subset].idxmax()
            rows.append({"claim": f"prediction clips are perceived as safest ({subset})",
                         "thesis": tv.SAFEST_SOURCE[subset], "ours": best,
                         "holds": bool(best == PREDICTION)})
        rows.append({"claim": "acting clips: ground truth perceived safer than the central "
                              "baseline", "thesis": "yes",
                     "ours": float(means["acting", GROUND_TRUTH] - means["acting",
                                                                          CENTRAL_BASELINE]),
                     "holds": bool(means["acting", GROUND_TRUTH]
                                   > means["acting", CENTRAL_BASELINE])})
        _, drivers = driver_variance(answers)
        rows.append({"claim": "no significant difference across drivers (ground-truth clips; "
                              "permutation p > 0.05)", "thesis": tv.DRIVER_SAFETY_VARIANCE,
                     "ours": drivers["variance"], "holds": bool(drivers["p_permutation"] > 0.05)})
        trend = false_positive_trend(answers)
        rows.append({"claim": "false positives rise with the safety score (Kendall tau > 0)",
                     "thesis": "yes", "ours": trend["tau"], "holds": bool(trend["tau"] > 0)})
    table = pd.DataFrame(rows, columns=["claim", "thesis", "ours", "holds"])
    # each row is decided: the kept ratio is a deterministic measurement of every stimulus
    # clip, and the rows on people's answers are themselves tests at their stated level
    return table.assign(decidable=True, reason="")
