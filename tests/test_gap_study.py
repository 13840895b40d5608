"""The gap study of notebook 07 (dreyeve.experiments.model_analysis.gap): subset means and gap
shares worked by hand, the ceiling through grids, the variants' validation."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from dreyeve.experiments.model_analysis import gap


def _table(cc, kld, acting, runs):
    return pd.DataFrame({"run": runs, "frame": range(len(runs)), "acting": acting,
                         "cc": cc, "kld": kld, "ig": np.zeros(len(runs))})


def test_subset_scores_by_hand():
    acting = [True, False, True, False]
    runs = [1, 1, 2, 2]
    per_frame = {
        "mean_train_gt": _table([0.2, 0.6, 0.4, 0.6], [2.0, 1.0, 2.0, 1.0], acting, runs),
        "expected_map": _table([0.8, 0.8, 0.8, 0.8], [0.5, 0.5, 0.5, 0.5], acting, runs),
        "model": _table([0.5, 0.7, 0.7, 0.7], [1.0, 0.75, 1.5, 0.75], acting, runs),
    }
    out = gap.subset_scores(per_frame)
    # acting: the mean within each run, then over runs (one frame per run here)
    assert out.loc[("mean_train_gt", "acting"), "cc"] == pytest.approx(0.3)
    assert out.loc[("model", "test"), "cc"] == pytest.approx(0.65)
    assert out.loc[("model", "acting"), "frames"] == 2
    # CC gap on acting frames: mean 0.3, ceiling 0.8, model 0.6 -> 0.6 of the gap
    assert out.loc[("model", "acting"), "cc_gap_share"] == pytest.approx(0.6)
    # KLD gap (lower is better) not acting: mean 1.0, ceiling 0.5, model 0.75 -> half
    assert out.loc[("model", "not_acting"), "kld_gap_share"] == pytest.approx(0.5)
    assert out.loc[("expected_map", "test"), "cc_gap_share"] == pytest.approx(1.0)
    assert out.loc[("mean_train_gt", "test"), "kld_gap_share"] == pytest.approx(0.0)


def test_subset_scores_needs_its_references():
    table = _table([0.1], [1.0], [False], [1])
    with pytest.raises(KeyError, match="expected_map"):
        gap.subset_scores({"mean_train_gt": table, "model": table})


class _Fixed:
    name, version = "fixed", "v1"

    def __init__(self, m):
        self.m = m

    def predict(self, run, frame):
        return self.m


def test_ceiling_through_grids():
    rng = np.random.default_rng(0)
    m = rng.random((12, 20)).astype(np.float32)
    same = gap.CeilingThrough(_Fixed(m), 12, 20).predict(None, 0)
    np.testing.assert_allclose(same, m, atol=1e-6)  # a grid as fine as the map keeps it
    flat = gap.CeilingThrough(_Fixed(m), 1).predict(None, 0)
    np.testing.assert_allclose(flat, np.full_like(m, m.mean()), rtol=1e-5)
    coarse = gap.CeilingThrough(_Fixed(m), 3, 5)
    assert coarse.name == "fixed_through_3x5" and coarse.predict(None, 0).shape == m.shape
    assert gap.CeilingThrough(_Fixed(m), 4).version != coarse.version
    with pytest.raises(ValueError, match="at least one cell"):
        gap.CeilingThrough(_Fixed(m), 0)


def test_variants_are_checked():
    v = gap.Variant.from_dict({"name": "wider", "changes": {"model_width": 0.25}})
    params = {"model_width": 0.125, "clip_stream_size": 32, "model_preset": "paper"}
    assert gap.variant_parameters(params, v)["model_width"] == 0.25
    assert params["model_width"] == 0.125  # the notebook's own parameters stay
    with pytest.raises(ValueError, match="may set"):
        gap.Variant.from_dict({"name": "x", "width": 2})
    with pytest.raises(ValueError, match="not a parameter a variant may change"):
        gap.variant_parameters(params, gap.Variant("x", changes={"seed": 3}))
    with pytest.raises(ValueError, match="is a str"):
        gap.variant_parameters(params, gap.Variant("x", changes={"clip_stream_size": "48"}))
