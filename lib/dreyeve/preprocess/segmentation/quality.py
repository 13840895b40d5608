"""A source's labels against the truth: confusion matrix, per-class IoU, mIoU.
"""

from __future__ import annotations

import sys

import numpy as np
import pandas as pd

from ... import data
from ...data import CITYSCAPES_CLASSES
from ...study import cache
from .interface import _N_CLASSES, ProbabilitySource
from .sources import segmentation_source


def confusion_matrix(pred_labels: np.ndarray, true_labels: np.ndarray) -> pd.DataFrame:
    """(19, 19) int64 pixel counts, rows the true class (index ``truth``), columns the predicted
    one (``predicted``), both labelled with the class names in train-id order.

    ``pred_labels`` and ``true_labels``: train ids of one shape, (H, W) or (N, H, W). Pixels
    whose true label is not a train id (the Cityscapes ignore label 255) are left out.
    """
    pred = np.asarray(pred_labels).reshape(-1)
    true = np.asarray(true_labels).reshape(-1)
    if np.shape(pred_labels) != np.shape(true_labels):
        raise ValueError(f"prediction {np.shape(pred_labels)} and truth {np.shape(true_labels)} "
                         f"differ in shape")
    keep = (true >= 0) & (true < _N_CLASSES)
    pred, true = pred[keep].astype(np.int64), true[keep].astype(np.int64)
    if pred.size and (pred.min() < 0 or pred.max() >= _N_CLASSES):
        raise ValueError("predicted labels outside the train ids 0..18")
    counts = np.bincount(true * _N_CLASSES + pred, minlength=_N_CLASSES ** 2)
    names = list(CITYSCAPES_CLASSES)
    return pd.DataFrame(counts.reshape(_N_CLASSES, _N_CLASSES).astype(np.int64),
                        index=pd.Index(names, name="truth"),
                        columns=pd.Index(names, name="predicted"))


def iou_from_confusion(confusion: pd.DataFrame | np.ndarray) -> pd.Series:
    """Per-class intersection over union of a (19, 19) confusion matrix (rows truth, columns
    prediction), indexed by class name; NaN for classes absent from both."""
    confusion = np.asarray(confusion, dtype=np.float64)
    hits = np.diag(confusion)
    union = confusion.sum(axis=0) + confusion.sum(axis=1) - hits
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = np.where(union > 0, hits / union, np.nan)
    return pd.Series(iou, index=list(CITYSCAPES_CLASSES), name="iou")


def miou(pred_labels: np.ndarray, true_labels: np.ndarray) -> tuple[float, pd.Series]:
    """Mean intersection over union of predicted against true train ids.

    IoU per class over all pixels together (the Cityscapes benchmark's accumulation); the mean
    runs over the classes present in the truth or the prediction.

    Returns:
        (mIoU, per-class IoU Series indexed by class name, NaN for absent classes).
    """
    per_class = iou_from_confusion(confusion_matrix(pred_labels, true_labels))
    return float(per_class.mean(skipna=True)), per_class



def quality_against_truth(dataset: data.Dataset, source: ProbabilitySource, *,
                          step: int = 25) -> tuple[float, pd.Series, pd.DataFrame, int]:
    """A source's labels against the synthetic world's truth on every ``step``-th frame of every
    run, at the roof video's resolution. The confusion matrix is cached under
    ``data/cache/segmentation/quality/``, keyed by the dataset's identity, the source's
    :attr:`~ProbabilitySource.version` and the oracle's (they cover the truth labels), ``step``
    and this module's code.

    Returns:
        mIoU, per-class IoU (:func:`miou`), the confusion matrix (:func:`confusion_matrix`) and
        the number of frames compared.
    """
    truth_source = segmentation_source("oracle", dataset.root)
    key = cache.make_key(code=(sys.modules[__name__],), dataset=dataset.identity()["sha256"],
                         runs=[int(n) for n in dataset.runs], source=source.version,
                         truth=truth_source.version, step=int(step))

    def compute() -> pd.DataFrame:
        predicted, true = [], []
        for number in dataset.runs:
            run = dataset.run(number)
            video = run.video(data.GARMIN_VIDEO)
            frames = list(range(0, run.n_frames, step))
            predicted.append(source.labels(number, frames, (video.height, video.width)))
            true.append(truth_source.labels(number, frames, (video.height, video.width)))
        predicted, true = np.concatenate(predicted), np.concatenate(true)
        # the frame count travels as a column beside the matrix (every row holds it)
        return confusion_matrix(predicted, true).assign(frames=len(true))

    table = cache.cached_table("segmentation/quality", key, compute, columns=["frames"])
    confusion = table.drop(columns=["frames"])
    confusion.columns.name = "predicted"
    per_class = iou_from_confusion(confusion)
    return float(per_class.mean(skipna=True)), per_class, confusion, int(table["frames"].iloc[0])
