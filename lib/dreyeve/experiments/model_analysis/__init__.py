"""What the models learned (thesis Secs. 3.3.3-3.3.4, Table 3.8, Figs. 3.21, 3.23, 3.24) and the
truth checks only a synthetic world allows, one module per figure or table:

* :mod:`.competitor_table`: Table 3.8 and Sec. 3.3.3's claims about it;
* :mod:`.conditions`: Fig. 3.21, the KLD per landscape, time of day and weather;
* :mod:`.semantics`: Fig. 3.23 (classes under the maps) and the per-driver truth check;
* :mod:`.actions`: Fig. 3.24, driving actions from the network's activations (a linear SVM);
* :mod:`.ceiling`: the synthetic driver model's expected map as the ceiling, and the gap to it;
* :mod:`.gap`: notebook 07's gap study (the ceiling on acting frames and through coarse grids,
  the variants tried);
* :mod:`.statements`: the claims of notebook 09.

The expected maps' files are read by :mod:`dreyeve.data.truth` (:func:`~dreyeve.data.truth.
load_expected_maps`)."""

from .actions import (
    ACTIONS,
    MIN_CLIPS_PER_ACTION,
    ActionSVM,
    action_svm,
    balanced_clips,
    clip_action,
    clip_actions,
    clip_features,
)
from .ceiling import ExpectedMapPredictor, gap_to_ceiling
from .competitor_table import TABLE_3_8_ROWS, competitor_statements, table_3_8
from .conditions import condition_value, kld_by_condition
from .semantics import (
    CLASS_GROUPS,
    SemanticPass,
    driver_preferences,
    kendall,
    mean_shares,
    semantic_histograms,
    semantic_pass,
)
from .statements import analysis_statements, truth_statements

__all__ = ["ACTIONS", "CLASS_GROUPS", "MIN_CLIPS_PER_ACTION", "TABLE_3_8_ROWS", "ActionSVM",
           "ExpectedMapPredictor", "SemanticPass", "action_svm", "analysis_statements",
           "balanced_clips", "clip_action", "clip_actions", "clip_features",
           "competitor_statements", "condition_value", "driver_preferences", "gap_to_ceiling",
           "kendall", "kld_by_condition", "mean_shares", "semantic_histograms", "semantic_pass",
           "table_3_8", "truth_statements"]
