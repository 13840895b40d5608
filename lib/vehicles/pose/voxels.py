"""A voxel silhouette renderer in the manner of the Perspective Transformer Network (Yan et al.
[217], Fig. 4.19's baseline): **our own re-implementation**, not their code.

The model becomes a ``side^3`` occupancy grid (32 in the thesis's comparison) over the cube of
half-side ``half`` (scene units) centred at the origin: a voxel is occupied when a point sampled
on the mesh surface falls in it (points spaced at most half a voxel apart on every triangle), so
the grid holds the surface shell, whose projection is the solid's silhouette. Rendering, as PTN
does: every pixel's ray from the camera centre is sampled at ``depth_samples`` points evenly
spaced through the cube's bounding sphere, the grid is read there by trilinear interpolation
(``torch.nn.functional.grid_sample``) and the pixel takes the maximum along its ray (a
differentiable ray-max; the interpolation makes it differentiable in the pose). The cost is
``O(B H W D)`` whatever the mesh; the fidelity is bounded by the grid, not the image.
"""

from __future__ import annotations

import numpy as np
import torch

from ..scenes.camera import BLENDER_TO_IMAGE


def occupancy(triangles: np.ndarray, side: int = 32, half: float = 3.2) -> np.ndarray:
    """``(side, side, side)`` float32 occupancy, indexed ``[z, y, x]`` (grid_sample's order),
    of the surface of ``triangles`` ``(T, 3, 3)`` inside the cube ``[-half, half]^3``."""
    tri = np.asarray(triangles, dtype=np.float64)
    voxel = 2 * half / side
    longest = np.max(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=-1), axis=1)
    grid = np.zeros((side, side, side), np.float32)
    for n in np.unique(np.maximum(1, np.ceil(2 * longest / voxel)).astype(int)):
        rows = tri[np.ceil(2 * np.maximum(longest, 1e-12) / voxel).clip(1).astype(int) == n]
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = i + j <= n
        bary = np.stack([i[keep], j[keep], n - i[keep] - j[keep]], -1) / n     # (P, 3)
        pts = np.einsum("pk,tkd->tpd", bary, rows).reshape(-1, 3)
        idx = np.floor((pts + half) / voxel).astype(int)
        idx = idx[np.all((idx >= 0) & (idx < side), axis=1)]
        grid[idx[:, 2], idx[:, 1], idx[:, 0]] = 1.0
    return grid


def render(grid: torch.Tensor, poses: torch.Tensor, K: torch.Tensor, height: int, width: int,
           *, half: float = 3.2, depth_samples: int = 64) -> torch.Tensor:
    """The ray-max silhouette ``(B, H, W)`` in [0, 1] of ``grid`` ``(side, side, side)`` (one
    model) or ``(B, side, side, side)`` seen by ``poses`` ``(B, 3, 4)`` or ``(B, 4, 4)``
    (camera-to-world, Blender axes) with calibration ``K`` (module docstring)."""
    b = poses.shape[0]
    dev, dt = poses.device, poses.dtype
    rot, t = poses[:, :3, :3], poses[:, :3, 3]
    v, u = torch.meshgrid(torch.arange(height, device=dev, dtype=dt) + 0.5,
                          torch.arange(width, device=dev, dtype=dt) + 0.5, indexing="ij")
    pix = torch.stack([u, v, torch.ones_like(u)], -1).reshape(-1, 3)           # (P, 3)
    rays_img = pix @ torch.linalg.inv(K.to(dt)).T                              # image axes
    flip = torch.tensor(np.diag(BLENDER_TO_IMAGE), device=dev, dtype=dt)
    rays = (rays_img * flip) @ rot.transpose(1, 2)                             # (B, P, 3) world
    rays = rays / rays.norm(dim=-1, keepdim=True)
    radius = half * np.sqrt(3.0)
    centre = t.norm(dim=-1)                                                     # (B,)
    steps = torch.linspace(-1.0, 1.0, depth_samples, device=dev, dtype=dt)
    dist = (centre[:, None] + radius * steps[None]).clamp_min(1e-3)            # (B, D)
    pts = t[:, None, None] + rays[:, :, None] * dist[:, None, :, None]          # (B, P, D, 3)
    coords = (pts / half).reshape(b, height, width, depth_samples, 3)
    vol = grid if grid.dim() == 4 else grid[None].expand(b, *grid.shape)
    # grid_sample's 5-D grid is (B, D_out, H_out, W_out, 3) with (x, y, z) last
    samples = torch.nn.functional.grid_sample(vol[:, None].to(dt), coords, mode="bilinear",
                                              padding_mode="zeros", align_corners=False)
    return samples[:, 0].amax(-1)                                              # (B, H, W)
