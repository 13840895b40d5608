"""Test-time refinement (Sec. 4.3.3, Fig. 4.18): render the predicted family's medoid at the
predicted pose and descend the alignment error between the rendered and the observed silhouette.

The thesis leaves the objective, the optimiser and what is optimised unspecified. Here (our
choices, each a setting of :class:`RefineSettings`):

* what moves: six pose parameters, by default **object-centred** (``parameters="object"``): a
  rotation ``w`` (axis-angle, radians) of the object about its own centre in the camera's axes,
  and the object centre's place in the camera frame as image-plane coordinates ``(u, v)``
  (normalised: x / depth, y / depth) and the log of its depth. A camera pose ``[R t]`` with the
  object at the origin is ``R_c = R^T``, ``t_c = -R^T t`` in camera axes; refinement sets
  ``R_c = exp([w]) R_c0`` and ``t_c = depth (u, v, -1)``. Each parameter then moves the rendered
  silhouette in one way (turn in place, slide, grow), where the camera's own ZYX angles and
  position (``parameters="camera"``, the first version) swing the object across the image with
  every angle and need the position to undo it;
* the read-out compared with the mask: the raw output ``g`` through the frozen nano-CNN
  (:class:`.nets.NanoCNN`, ``post``; zero trainable parameters during refinement) or, without
  one, the parameter-free :func:`.rasterizer.squash`;
* the objective: the mean squared error between the read-out and the observed mask
  (area-averaged to the render resolution), both blurred by a Gaussian whose width falls
  linearly from ``blur_px`` to ``blur_final_px`` over the steps (coarse to fine);
* the optimiser: Adam on the six parameters for ``steps`` steps. Adam's update is per element,
  so a batch is refined exactly as each example would be alone;
* ``safeguard``: the pose returned is the one of lowest **unblurred** alignment error among the
  steps (step 0, the encoder's, included), a standard guard against a descent that drifts; the
  trajectory itself is kept whole (Fig. 4.19(c) draws it).

The encoder is not touched.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .data import resized
from .rasterizer import render, scaled_K, squash, widest_triangles

PARAMETERISATIONS: tuple[str, ...] = ("object", "camera")


@dataclass(frozen=True)
class RefineSettings:
    """Attributes:
        steps: optimisation steps (thesis 30).
        resolution: side of the rendered and compared silhouettes, pixels.
        triangles: the widest triangles of the mesh drawn (thesis 1000).
        learning_rate: Adam's step (radians; normalised image units; log depth).
        tau: the squash's scale when there is no nano-CNN (:func:`.rasterizer.squash`).
        parameters: :data:`PARAMETERISATIONS` (module docstring).
        rotation_step: ``parameters="object"`` only: multiplies the rotation's step (the
            object's turn ``w`` is ``rotation_step`` times its Adam parameter), so that the
            slide and the depth can move further than the turn.
        translation_unit: ``parameters="camera"`` only: scene units per translation parameter.
        blur_px: standard deviation (pixels of the render) of the Gaussian applied to both
            silhouettes before they are compared at the first step (0: the plain comparison).
        blur_final_px: the blur at the last step (linear in between).
        smooth_px: 0: the thesis's renderer (Eq. 4.14). Above 0: the smooth variant of
            :func:`.rasterizer.raster_tiles` with this sigma (px), **not the thesis's**, for
            comparison (no post-processing then).
        safeguard: return the step of lowest unblurred alignment error (module docstring).
        batch: examples refined together.
    """

    steps: int = 30
    resolution: int = 64
    triangles: int = 1000
    learning_rate: float = 0.01
    tau: float = 0.5
    parameters: str = "object"
    rotation_step: float = 1.0
    translation_unit: float = 10.0
    blur_px: float = 0.0
    blur_final_px: float = 0.0
    smooth_px: float = 0.0
    safeguard: bool = True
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


def read_out(raw, s: RefineSettings, post=None):
    """The soft silhouette compared with the mask: ``raw`` ``(B, H, W)`` through the frozen
    nano-CNN ``post`` when given, else :func:`.rasterizer.squash` (the smooth variant's output
    as it is)."""
    if s.smooth_px > 0:
        return raw
    if post is not None:
        return post(raw[:, None])[:, 0]
    return squash(raw, s.tau)


def _skew(w):
    import torch

    z = torch.zeros_like(w[..., 0])
    return torch.stack([torch.stack([z, -w[..., 2], w[..., 1]], -1),
                        torch.stack([w[..., 2], z, -w[..., 0]], -1),
                        torch.stack([-w[..., 1], w[..., 0], z], -1)], -2)


class _ObjectPose:
    """The object-centred parameters (module docstring) around starting poses."""

    def __init__(self, rot0, t0, rotation_step: float = 1.0):
        import torch

        self.rotation_step = rotation_step
        self.rc0 = rot0.transpose(-1, -2)                       # R_c0 = R0^T
        tc0 = -(self.rc0 @ t0[..., None])[..., 0]               # object centre, camera axes
        depth = (-tc0[..., 2]).clamp_min(1e-3)
        uv = tc0[..., :2] / depth[..., None]
        self.params = torch.cat([torch.zeros_like(tc0), uv, depth.log()[..., None]], -1)
        self.params.requires_grad_(True)

    def pose(self):
        import torch

        w = self.params[..., :3] * self.rotation_step
        uv, logd = self.params[..., 3:5], self.params[..., 5]
        rc = torch.linalg.matrix_exp(_skew(w)) @ self.rc0
        d = logd.exp()
        tc = torch.cat([uv * d[..., None], -d[..., None]], -1)
        rot = rc.transpose(-1, -2)
        t = -(rot @ tc[..., None])[..., 0]
        return torch.cat([rot, t[..., None]], -1)


class _CameraPose:
    """The camera's own ZYX angles and position (``parameters="camera"``)."""

    def __init__(self, angles, translations, unit: float):
        import torch

        self.unit = unit
        self.params = torch.cat([angles, translations / unit], -1).detach().requires_grad_(True)

    def pose(self):
        from .geometry import pose_matrix

        return pose_matrix(self.params[..., :3], self.params[..., 3:] * self.unit)


def refine(meshes: np.ndarray, angles: np.ndarray, translations: np.ndarray, masks: np.ndarray,
           K: np.ndarray, s: RefineSettings, *, post=None, device=None, progress: bool = True
           ) -> dict[str, np.ndarray]:
    """Refine ``N`` poses.

    Args:
        meshes: ``(N, T, 3, 3)`` the triangles drawn for each example (already subsampled).
        angles, translations: ``(N, 3)`` the starting ZYX angles (radians) and translations.
        masks: ``(N, S, S)`` observed silhouettes (bool).
        K: ``(3, 3)`` calibration of the masks' camera (S px).
        post: the frozen nano-CNN (:class:`.nets.NanoCNN`) or None (:func:`read_out`).
    Returns:
        ``angles`` and ``translations`` ``(N, steps + 1, 3)`` at every step (step 0: the
        start), ``loss`` ``(N, steps + 1)`` (the blurred objective before each step; the last
        is the final pose's), ``align`` ``(N, steps + 1)`` (the unblurred alignment error) and
        ``best`` ``(N,)`` the step :func:`chosen` returns.
    """
    import torch

    from dreyeve.study.progress import progress_bar

    from .geometry import angles_zyx, euler_zyx

    if s.parameters not in PARAMETERISATIONS:
        raise ValueError(f"parameters must be one of {PARAMETERISATIONS}, not {s.parameters!r}")
    dev = device or torch.device("cpu")
    if post is not None:
        post = post.to(dev).eval()
        for p in post.parameters():
            p.requires_grad_(False)
    n, size = len(masks), masks.shape[-1]
    k = torch.tensor(scaled_K(K, s.resolution / size), dtype=torch.float32, device=dev)
    target_all = resized(masks, s.resolution)
    out_a = np.zeros((n, s.steps + 1, 3))
    out_t = np.zeros((n, s.steps + 1, 3))
    out_l = np.zeros((n, s.steps + 1))
    out_e = np.zeros((n, s.steps + 1))
    chunks = range(0, n, s.batch)
    for i in progress_bar(chunks, desc="refine", enabled=progress, leave=False):
        rows = slice(i, i + s.batch)
        tri = torch.tensor(meshes[rows], dtype=torch.float32, device=dev)
        target = torch.tensor(target_all[rows], device=dev)
        a0 = torch.tensor(angles[rows], dtype=torch.float32, device=dev)
        t0 = torch.tensor(translations[rows], dtype=torch.float32, device=dev)
        if s.parameters == "object":
            par = _ObjectPose(euler_zyx(a0), t0, s.rotation_step)
        else:
            par = _CameraPose(a0, t0, s.translation_unit)
        opt = torch.optim.Adam([par.params], lr=s.learning_rate)
        for step in range(s.steps + 1):
            pose = par.pose()
            p = pose.detach().cpu().double().numpy()
            out_a[rows, step] = angles_zyx(p[:, :, :3])
            out_t[rows, step] = p[:, :, 3]
            raw = render(tri, pose, k, s.resolution, s.resolution, sigma=s.smooth_px)
            soft = read_out(raw, s, post)
            frac = step / max(1, s.steps)
            sigma = s.blur_px * (1 - frac) + s.blur_final_px * frac
            loss = ((blurred(soft, sigma) - blurred(target, sigma)) ** 2).mean(dim=(1, 2))
            out_l[rows, step] = loss.detach().cpu().numpy()
            out_e[rows, step] = ((soft.detach() - target) ** 2).mean(dim=(1, 2)).cpu().numpy()
            if step == s.steps:
                break
            opt.zero_grad()
            loss.sum().backward()
            opt.step()
    best = chosen(out_e, s)
    return {"angles": out_a, "translations": out_t, "loss": out_l, "align": out_e,
            "best": best}


def chosen(align: np.ndarray, s: RefineSettings) -> np.ndarray:
    """``(N,)`` the step whose pose refinement returns: the last, or with ``s.safeguard`` the
    one of lowest alignment error (the first of equals)."""
    align = np.asarray(align)
    if not s.safeguard:
        return np.full(len(align), align.shape[1] - 1, dtype=int)
    return np.argmin(align, axis=1).astype(int)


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
            K: np.ndarray, s: RefineSettings, *, post=None, device=None, progress: bool = True
            ) -> dict[str, np.ndarray]:
    """:func:`refine`, cached by its inputs, the settings (but ``safeguard``, which only picks
    a step of the same trajectory), the nano-CNN's weights and this room's code; the arrays are
    stacked as one ``(N, steps + 1, 8)`` entry (angles, translation, loss, alignment error)."""
    import dataclasses

    from dreyeve.study.cache import array_digest, cached_array, make_key

    from . import code_version

    post_digest = "" if post is None else array_digest(np.concatenate(
        [p.detach().cpu().numpy().ravel() for p in post.parameters()]))
    settings = {k: v for k, v in dataclasses.asdict(s).items() if k != "safeguard"}
    key = make_key(code=code_version(), settings=settings, post=post_digest,
                   meshes=array_digest(np.asarray(meshes, np.float64)),
                   angles=array_digest(np.asarray(angles, np.float64)),
                   translations=array_digest(np.asarray(translations, np.float64)),
                   masks=array_digest(np.asarray(masks, np.uint8)),
                   K=array_digest(np.asarray(K, np.float64)))

    def compute() -> np.ndarray:
        out = refine(meshes, angles, translations, masks, K, s, post=post, device=device,
                     progress=progress)
        return np.concatenate([out["angles"], out["translations"], out["loss"][..., None],
                               out["align"][..., None]], -1)

    arr = cached_array("pose/refined", key, compute, shape=(len(masks), s.steps + 1, 8),
                       finite=True)
    return {"angles": arr[..., :3], "translations": arr[..., 3:6], "loss": arr[..., 6],
            "align": arr[..., 7], "best": chosen(arr[..., 7], s)}
