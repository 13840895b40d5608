"""Test-time refinement (Sec. 4.3.3, Fig. 4.18): render the predicted family's medoid at the
predicted pose and descend the alignment error between the rendered and the observed silhouette.

The thesis leaves the objective, the optimiser and what is optimised unspecified; here
(the reference's labelled choice) the six pose parameters themselves (the ZYX angles and the
translation, in units of ``translation_unit`` so that one step size suits both) are optimised
by Adam on the mean squared error between :func:`.rasterizer.squash` of the rendered output and
the observed mask, area-averaged to the render resolution. Adam's update is per element, so a
batch of examples is refined exactly as each would be alone. The encoder is not touched.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .data import resized
from .rasterizer import render, scaled_K, squash, widest_triangles


@dataclass(frozen=True)
class RefineSettings:
    """Attributes:
        steps: optimisation steps (thesis 30).
        resolution: side of the rendered and compared silhouettes, pixels.
        triangles: the widest triangles of the medoid that are drawn (thesis 1000).
        learning_rate: Adam's step (radians, translation units).
        tau: the squash's scale (:func:`.rasterizer.squash`).
        translation_unit: scene units per translation parameter.
        blur_px: standard deviation (pixels of the render) of a Gaussian applied to both
            silhouettes before they are compared (0: the plain comparison). It averages out
            the pixel-grid pattern each triangle's F_norm leaves inside the silhouette, whose
            gradient otherwise outweighs that of the silhouette's outline.
        blur_final_px: the blur at the last step (linear in between).
        smooth_px: 0: the thesis's renderer (Eq. 4.14, squashed). Above 0: the smooth
            variant of :func:`.rasterizer.raster_tiles` with this sigma (px), **not the
            thesis's**, for comparison.
        batch: examples refined together.
    """

    steps: int = 30
    resolution: int = 64
    triangles: int = 1000
    learning_rate: float = 0.02
    tau: float = 0.5
    translation_unit: float = 10.0
    blur_px: float = 0.0
    blur_final_px: float = 0.0
    smooth_px: float = 0.0
    batch: int = 32


def blurred(images, sigma: float):
    """``(B, H, W)`` images convolved with a normalised Gaussian of ``sigma`` px (zero
    padding); unchanged when ``sigma`` is under 0.1."""
    import torch

    if sigma < 0.1:
        return images
    radius = max(1, int(np.ceil(3 * sigma)))
    x = torch.arange(-radius, radius + 1, dtype=images.dtype, device=images.device)
    k = torch.exp(-x ** 2 / (2 * sigma ** 2))
    k = k / k.sum()
    out = torch.nn.functional.conv2d(images[:, None], k.view(1, 1, 1, -1), padding=(0, radius))
    out = torch.nn.functional.conv2d(out, k.view(1, 1, -1, 1), padding=(radius, 0))
    return out[:, 0]


def padded_meshes(meshes: dict[int, np.ndarray], n: int) -> dict[int, np.ndarray]:
    """Each mesh's ``n`` widest triangles, padded with zero (empty) triangles to a common
    count."""
    kept = {k: widest_triangles(v, n) for k, v in meshes.items()}
    size = max(len(v) for v in kept.values())
    return {k: np.concatenate([v, np.zeros((size - len(v), 3, 3))]) for k, v in kept.items()}


def refine(meshes: np.ndarray, angles: np.ndarray, translations: np.ndarray, masks: np.ndarray,
           K: np.ndarray, s: RefineSettings, *, device=None, progress: bool = True
           ) -> dict[str, np.ndarray]:
    """Refine ``N`` poses.

    Args:
        meshes: ``(N, T, 3, 3)`` the triangles drawn for each example (already subsampled).
        angles, translations: ``(N, 3)`` the starting ZYX angles (radians) and translations.
        masks: ``(N, S, S)`` observed silhouettes (bool).
        K: ``(3, 3)`` calibration of the masks' camera (S px).
    Returns:
        ``angles`` and ``translations`` ``(N, steps + 1, 3)`` at every step (step 0: the
        start) and ``loss`` ``(N, steps + 1)`` (the loss before each step; the last is the
        final pose's).
    """
    import torch

    from dreyeve.study.progress import progress_bar

    from .geometry import pose_matrix

    dev = device or torch.device("cpu")
    n, size = len(masks), masks.shape[-1]
    k = torch.tensor(scaled_K(K, s.resolution / size), dtype=torch.float32, device=dev)
    target_all = resized(masks, s.resolution)
    out_a = np.zeros((n, s.steps + 1, 3))
    out_t = np.zeros((n, s.steps + 1, 3))
    out_l = np.zeros((n, s.steps + 1))
    chunks = range(0, n, s.batch)
    for i in progress_bar(chunks, desc="refine", enabled=progress, leave=False):
        rows = slice(i, i + s.batch)
        tri = torch.tensor(meshes[rows], dtype=torch.float32, device=dev)
        target = torch.tensor(target_all[rows], device=dev)
        a = torch.tensor(angles[rows], dtype=torch.float32, device=dev, requires_grad=True)
        u = torch.tensor(translations[rows] / s.translation_unit, dtype=torch.float32,
                         device=dev, requires_grad=True)
        opt = torch.optim.Adam([a, u], lr=s.learning_rate)
        for step in range(s.steps + 1):
            out_a[rows, step] = a.detach().cpu().numpy()
            out_t[rows, step] = u.detach().cpu().numpy() * s.translation_unit
            pose = pose_matrix(a, u * s.translation_unit)
            raw = render(tri, pose, k, s.resolution, s.resolution, sigma=s.smooth_px)
            soft = raw if s.smooth_px > 0 else squash(raw, s.tau)
            frac = step / max(1, s.steps)
            sigma = s.blur_px * (1 - frac) + s.blur_final_px * frac
            loss = ((blurred(soft, sigma) - blurred(target, sigma)) ** 2).mean(dim=(1, 2))
            out_l[rows, step] = loss.detach().cpu().numpy()
            if step == s.steps:
                break
            opt.zero_grad()
            loss.sum().backward()
            opt.step()
    return {"angles": out_a, "translations": out_t, "loss": out_l}


def silhouettes(meshes: np.ndarray, angles: np.ndarray, translations: np.ndarray, K: np.ndarray,
                size: int, *, device=None, batch: int = 64) -> np.ndarray:
    """``(N, size, size)`` bool: the renderer's in/out test (``g > 0``) of each example's
    triangles at its pose, for a camera ``K`` of ``size`` px (the metrics' silhouette)."""
    import torch

    from .geometry import pose_matrix
    from .rasterizer import hard_mask

    dev = device or torch.device("cpu")
    out = []
    k = torch.tensor(K, dtype=torch.float32, device=dev)
    with torch.no_grad():
        for i in range(0, len(angles), batch):
            pose = pose_matrix(torch.tensor(angles[i:i + batch], dtype=torch.float32, device=dev),
                               torch.tensor(translations[i:i + batch], dtype=torch.float32,
                                            device=dev))
            tri = torch.tensor(meshes[i:i + batch], dtype=torch.float32, device=dev)
            out.append(hard_mask(render(tri, pose, k, size, size)).cpu().numpy())
    return np.concatenate(out) if out else np.zeros((0, size, size), bool)


def refined(meshes: np.ndarray, angles: np.ndarray, translations: np.ndarray, masks: np.ndarray,
            K: np.ndarray, s: RefineSettings, *, device=None, progress: bool = True
            ) -> dict[str, np.ndarray]:
    """:func:`refine`, cached by its inputs, the settings and this room's code; the arrays
    are stacked as one ``(N, steps + 1, 7)`` entry (angles, translation, loss)."""
    import dataclasses

    from dreyeve.study.cache import array_digest, cached_array, make_key

    from . import code_version

    key = make_key(code=code_version(), settings=dataclasses.asdict(s),
                   meshes=array_digest(np.asarray(meshes, np.float64)),
                   angles=array_digest(np.asarray(angles, np.float64)),
                   translations=array_digest(np.asarray(translations, np.float64)),
                   masks=array_digest(np.asarray(masks, np.uint8)),
                   K=array_digest(np.asarray(K, np.float64)))

    def compute() -> np.ndarray:
        out = refine(meshes, angles, translations, masks, K, s, device=device,
                     progress=progress)
        return np.concatenate([out["angles"], out["translations"], out["loss"][..., None]], -1)

    arr = cached_array("pose/refined", key, compute, shape=(len(masks), s.steps + 1, 7),
                       finite=True)
    return {"angles": arr[..., :3], "translations": arr[..., 3:6], "loss": arr[..., 6]}
