"""The experiments of thesis Chapter 3 on the trained models: what notebooks 06-09 report about
them (:mod:`.summaries`: learning curves, Table 3.6, statements, example frames, speed ranges,
inference rate), the ablation of Table 3.9 (:mod:`.ablation`), the model analysis of notebook 09
(:mod:`.model_analysis`), their figures (:mod:`.plots`), and loading an earlier notebook's
trained models by the notebook's name (:mod:`.notebook_models`: :func:`load_models`)."""

from . import ablation, model_analysis, notebook_models, plots, summaries
from .notebook_models import (
    MODEL_KEYS,
    NotebookModels,
    clip_spec,
    comparison_convergence,
    comparison_predictors,
    load_models,
    notebook_parameters,
    train_competitors,
    train_config,
)
from .summaries import (
    SPEED_ERROR_THRESHOLD,
    convergence,
    efficiency_row,
    example_rows,
    example_test_frames,
    inference_rate,
    learning_curves,
    mean_sd_table,
    model_statements,
    speed_range_maps,
    table_3_6,
    training_summary,
    validation_loss_falls,
)

__all__ = ["MODEL_KEYS", "SPEED_ERROR_THRESHOLD", "NotebookModels", "ablation", "clip_spec",
           "comparison_convergence", "comparison_predictors", "convergence", "efficiency_row", "example_rows", "example_test_frames",
           "inference_rate", "learning_curves", "load_models", "mean_sd_table",
           "model_analysis", "model_statements", "notebook_models", "notebook_parameters",
           "plots", "speed_range_maps", "summaries", "table_3_6", "train_competitors",
           "train_config", "training_summary", "validation_loss_falls"]
