"""The driver-attention networks of thesis Secs. 3.2-3.3 in plain torch: layers, presets,
keyword-only builders, losses and the original Keras weights. Training them (the fit loop, the
cache-or-train store, the recipes) and predicting with them live in :mod:`dreyeve.training`."""

from .builders import BUILDERS, build_model, parameter_count
from .coarse_fine import COARSE_FINE_MODES, CoarseFine, create_coarse_fine
from .keras_weights import load_keras_weights
from .layers import UPSAMPLING_MODES, BilinearUpsampling, C3DEncoder, Refine, set_upsampling
from .losses import kld_loss, mse_loss
from .multibranch import (
    BRANCHES,
    Branch,
    Coarse,
    MultiBranch,
    branch_combinations,
    combination_name,
    create_branch,
    create_coarse,
    create_multibranch,
)
from .presets import MODALITY_CHANNELS, PRESETS, Preset, get_preset

__all__ = [
    "BRANCHES", "BUILDERS", "COARSE_FINE_MODES", "MODALITY_CHANNELS", "PRESETS",
    "UPSAMPLING_MODES", "BilinearUpsampling", "Branch", "C3DEncoder", "Coarse", "CoarseFine", "MultiBranch", "Preset", "Refine",
    "branch_combinations", "build_model", "combination_name", "create_branch", "create_coarse",
    "create_coarse_fine", "create_multibranch", "get_preset", "kld_loss", "load_keras_weights",
    "mse_loss", "parameter_count", "set_upsampling",
]
