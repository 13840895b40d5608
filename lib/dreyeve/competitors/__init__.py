"""The competitors of thesis Table 3.8, re-implemented at a size that trains here: an
MLNet-like image saliency network (:mod:`.mlnet`), an RMDN-like recurrent mixture density
network (:mod:`.rmdn`), and training-free bottom-up stand-ins for the two published video
saliency models (:mod:`.bottom_up`). The networks train through the one cache-or-train path,
:func:`dreyeve.training.train_model`."""

from . import bottom_up, mlnet, rmdn
from .bottom_up import STAND_INS, BottomUpPredictor, build_cue_maps, stand_in_predictors
from .mlnet import MLNet, create_mlnet, train_mlnet
from .rmdn import RMDN, create_rmdn, kld_to_reference, rmdn_predictor, train_rmdn

__all__ = ["RMDN", "STAND_INS", "BottomUpPredictor", "MLNet", "bottom_up", "build_cue_maps",
           "create_mlnet", "create_rmdn", "kld_to_reference", "mlnet", "rmdn", "rmdn_predictor",
           "stand_in_predictors", "train_mlnet", "train_rmdn"]
