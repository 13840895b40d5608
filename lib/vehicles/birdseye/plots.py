"""Figures of Sec. 4.2: Fig. 4.11 (IoU against distance), Fig. 4.12 (a frontal frame beside the
true and predicted bird's-eye layouts), the filter's precision-recall sweep and the occupancy
map of whole frames. They draw what :mod:`.evaluate` and :mod:`.train` computed."""

from __future__ import annotations

from pathlib import Path

import cv2
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from .pairs import BIRDEYE, FRONTAL

MODEL_COLOURS = {"homo": "tab:orange", "grid": "tab:purple", "mlp": "tab:blue",
                 "sdpn": "tab:red"}
MODEL_NAMES = {"homo": "homography", "grid": "grid", "mlp": "MLP", "sdpn": "SDPN"}


def iou_by_distance(curve: pd.DataFrame):
    """Fig. 4.11: mean IoU per distance bin and model, 95% intervals as bars."""
    fig, ax = plt.subplots(figsize=(5.2, 3.2))
    for k, (model, rows) in enumerate(curve.groupby("model", sort=False)):
        centre = (rows["bin_lo"] + rows["bin_hi"]) / 2 + (k - 1.5) * 0.35
        ax.errorbar(centre, rows["iou"], yerr=[rows["iou"] - rows["iou_lo"],
                                               rows["iou_hi"] - rows["iou"]],
                    marker="o", capsize=2, color=MODEL_COLOURS.get(model),
                    label=MODEL_NAMES.get(model, model))
    ax.set(xlabel="distance of the vehicle (m)", ylabel="mean IoU (bird's-eye)",
           xticks=sorted(set(curve["bin_lo"]) | set(curve["bin_hi"])))
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _image(root: str, name: str) -> np.ndarray:
    return cv2.imread(str(Path(root) / "sva" / "frames" / name))[..., ::-1]


def _boxes(ax, boxes: np.ndarray, shape: tuple[int, ...], colour: str, **style) -> None:
    h, w = shape[:2]
    for x0, y0, x1, y1 in np.asarray(boxes, dtype=float):
        ax.add_patch(plt.Rectangle((x0 * w - 0.5, y0 * h - 0.5), (x1 - x0) * w, (y1 - y0) * h,
                                   fill=False, color=colour, linewidth=1, **style))


def layouts(pairs: pd.DataFrame, predicted: dict[str, pd.DataFrame], frames: list[tuple]):
    """Fig. 4.12: per frame ``(part, run, frame)``, the frontal view with the boxes, then per
    model the bird's-eye frame with the true (green) and predicted boxes."""
    models = list(predicted)
    fig, axes = plt.subplots(len(frames), 1 + len(models),
                             figsize=(2.3 * (1 + len(models)), 1.45 * len(frames)),
                             squeeze=False)
    for row, (part, run, frame) in zip(axes, frames, strict=True):
        sel = (pairs["part"] == part) & (pairs["run"] == run) & (pairs["frame"] == frame)
        rows = pairs[sel]
        front = _image(rows["root"].iloc[0], rows["frontal_image"].iloc[0])
        row[0].imshow(front)
        _boxes(row[0], rows[FRONTAL].to_numpy(), front.shape, "lime")
        top = _image(rows["root"].iloc[0], rows["birdeye_image"].iloc[0])
        for ax, model in zip(row[1:], models, strict=True):
            ax.imshow(top)
            _boxes(ax, rows[BIRDEYE].to_numpy(), top.shape, "lime")
            p = predicted[model].loc[rows.index, ["x_min", "y_min", "x_max", "y_max"]]
            _boxes(ax, p.to_numpy(), top.shape, MODEL_COLOURS.get(model, "red"),
                   linestyle="--")
    for ax, title in zip(axes[0], ["dashboard"] + [MODEL_NAMES.get(m, m) for m in models],
                         strict=True):
        ax.set_title(title, fontsize=8)
    for ax in axes.ravel():
        ax.axis("off")
    fig.tight_layout()
    return fig


def filter_sweep(sweep: pd.DataFrame, chosen: float):
    """The filter's precision and recall (rejections against the truth) as the size rule's
    ratio varies; the chosen ratio marked."""
    fig, ax = plt.subplots(figsize=(4.2, 3.0))
    ax.plot(sweep["recall"], sweep["precision"], marker="o", markersize=3)
    for _, r in sweep.iterrows():
        ax.annotate(f"{r['size_ratio']:.2f}", (r["recall"], r["precision"]), fontsize=6)
    pick = sweep.iloc[(sweep["size_ratio"] - chosen).abs().argmin()]
    ax.plot(pick["recall"], pick["precision"], "r*", markersize=10, label="chosen")
    ax.set(xlabel="recall of the bad boxes", ylabel="precision of the rejections",
           xlim=(0, 1.02), ylim=(0, 1.02))
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def occupancy_maps(pairs: pd.DataFrame, predicted: pd.DataFrame, keep: pd.Series,
                   frames: list[tuple], *, ego_row: float, model: str = "sdpn"):
    """Whole frames mapped at once: the dashboard view, then the occupancy map ``model``
    predicts for every candidate of the frame (filled; hatched where the filter rejects the
    candidate) over the true boxes (green outlines); the ego's place at ``ego_row`` (fraction of
    the height from the top) marked."""
    fig, axes = plt.subplots(len(frames), 2, figsize=(6.0, 1.7 * len(frames)), squeeze=False)
    for (a, b), (part, run, frame) in zip(axes, frames, strict=True):
        sel = (pairs["part"] == part) & (pairs["run"] == run) & (pairs["frame"] == frame)
        rows = pairs[sel]
        front = _image(rows["root"].iloc[0], rows["frontal_image"].iloc[0])
        top = _image(rows["root"].iloc[0], rows["birdeye_image"].iloc[0])
        a.imshow(front)
        _boxes(a, rows[FRONTAL].to_numpy(), front.shape, "lime")
        h, w = top.shape[:2]
        b.imshow(np.full_like(top, 235))
        _boxes(b, rows[BIRDEYE].to_numpy(), top.shape, "green")
        for i in rows.index:
            x0, y0, x1, y1 = predicted.loc[i, ["x_min", "y_min", "x_max", "y_max"]]
            b.add_patch(plt.Rectangle((x0 * w, y0 * h), (x1 - x0) * w, (y1 - y0) * h,
                                      color=MODEL_COLOURS.get(model, "red"), alpha=0.45,
                                      hatch=None if keep.loc[i] else "////"))
        b.plot([w / 2], [h * ego_row], marker="^", color="black")  # the ego
        a.axis("off")
        b.axis("off")
    axes[0, 0].set_title("dashboard", fontsize=8)
    axes[0, 1].set_title(f"occupancy map ({MODEL_NAMES.get(model, model)}) over the truth",
                         fontsize=8)
    fig.tight_layout()
    return fig
