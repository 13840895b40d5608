"""The differentiable rasterizer of Eqs. 4.13-4.14, in plain torch.

For every projected triangle ``(v0, v1, v2)`` and pixel centre ``p`` (pixel ``(r, c)`` has its
centre at ``(c + 0.5, r + 0.5)``, :mod:`vehicles.scenes.camera`'s convention), with edges
``e0 = v1 - v0``, ``e1 = v2 - v1``, ``e2 = v0 - v2`` and ``cross(a, b) = a_x b_y - a_y b_x``:

* the three edge determinants ``d_j = cross(e_j, v_j - p)``, multiplied by the triangle's
  orientation ``N = cross(e0, e2)`` so that the inside is positive for either winding, and
  divided by ``N^2`` (each ``d_j N / N^2`` is then a barycentric coordinate, in [0, 1] inside):
  the division is one positive constant per triangle, which F_norm's min-max cancels, so it
  changes no output; it keeps the product's magnitude in float32's range at 256 px;
* their clamped product ``s = prod_j max(d_j N / N^2, 0)`` (Eq. 4.14), positive only inside;
* F_norm per triangle over the image: ``tanh((s - min s) / (max s - min s + eps))``;
* the output ``g(u, v)``: the sum over the ``N`` widest triangles (3-D area, Sec. 4.3.4).

``g`` grows with the number of triangles over a pixel (front and back faces both count: there
is no depth test), the raw output of Fig. 4.22. Two parameter-free read-outs of it are used:
:func:`hard_mask` (``g > 0``, the union of the kept triangles' interiors: the silhouette scored
by the metrics) and :func:`squash` (``tanh(g / tau)``, a parameter-free soft silhouette: the
alternative to the frozen nano-CNN of :mod:`.nets` / :mod:`.post` that the refinement compares
with the observed mask by default). Nothing here learns: the renderer has zero parameters.

Cost: :func:`raster_raw` tests every pixel against every triangle (the original's way),
``O(B T H W)`` per intermediate. :func:`raster_tiles` computes the same output on the pixels of
the ``tile x tile`` tiles (:data:`TILE`) each triangle's bounding box touches only (``s`` is 0 elsewhere) and
takes F_norm's minimum as 0, which it is whenever a triangle leaves one pixel of the image
uncovered; the tests check both agree. :func:`render` uses the tiles and splits the batch into
chunks.
"""

from __future__ import annotations

import numpy as np
import torch

from .geometry import project

#: Added to F_norm's denominator (a triangle covering no pixel stays 0).
EPS = 1e-8
#: Elements (poses x triangles x pixels) per chunk of :func:`render`.
CHUNK_ELEMENTS = 24_000_000
#: Side (px) of the tiles of :func:`raster_tiles`: the triangles of a 1000-triangle mesh cover a
#: few pixels each at 32-128 px, so small tiles waste the fewest pixels (2 was 1.5-4x faster
#: than 8 per forward + backward there: benchmarks/bench_rasterizer.py --tile).
TILE = 2


def triangle_areas(triangles: np.ndarray) -> np.ndarray:
    """``(T, 3, 3)`` -> ``(T,)`` 3-D areas."""
    t = np.asarray(triangles, dtype=np.float64)
    return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)


def widest_triangles(triangles: np.ndarray, n: int) -> np.ndarray:
    """The ``n`` triangles of largest 3-D area (all of them when fewer; ``n <= 0``: all), in
    the mesh's order."""
    triangles = np.asarray(triangles)
    if n <= 0 or n >= len(triangles):
        return triangles
    keep = np.sort(np.argsort(-triangle_areas(triangles), kind="stable")[:n])
    return triangles[keep]


def pixel_centres(height: int, width: int, *, device=None, dtype=torch.float32) -> torch.Tensor:
    """``(H W, 2)`` pixel centres ``(u, v)``, row-major."""
    v, u = torch.meshgrid(torch.arange(height, device=device, dtype=dtype) + 0.5,
                          torch.arange(width, device=device, dtype=dtype) + 0.5, indexing="ij")
    return torch.stack([u.reshape(-1), v.reshape(-1)], -1)


def _edge_terms(v2d: torch.Tensor, pix: torch.Tensor) -> torch.Tensor:
    """``(B, T, 3, 2)`` projected triangles, ``(P, 2)`` pixels -> ``(3, B, T, P)``
    orientation-corrected, normalised edge determinants (module docstring)."""
    v0, v1, v2 = v2d.unbind(-2)
    verts = (v0, v1, v2)
    edges = (v1 - v0, v2 - v1, v0 - v2)
    orient = edges[0][..., 0] * edges[2][..., 1] - edges[0][..., 1] * edges[2][..., 0]
    scale = orient / (orient * orient + EPS)            # N / N^2, (B, T)
    px, py = pix[:, 0], pix[:, 1]
    out = []
    for e, v in zip(edges, verts, strict=True):
        # cross(e, v - p) = e_x (v_y - p_y) - e_y (v_x - p_x): affine in p
        const = (e[..., 0] * v[..., 1] - e[..., 1] * v[..., 0]) * scale
        cx, cy = e[..., 1] * scale, -e[..., 0] * scale
        out.append(const[..., None] + cx[..., None] * px + cy[..., None] * py)
    return torch.stack(out)


def raster_raw(v2d: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Eq. 4.14 for projected triangles ``(B, T, 3, 2)`` (pixels) -> ``(B, H, W)`` the sum
    over triangles of F_norm of the clamped determinant product."""
    pix = pixel_centres(height, width, device=v2d.device, dtype=v2d.dtype)
    d = _edge_terms(v2d, pix).clamp_min(0)
    s = d[0] * d[1] * d[2]                               # (B, T, P)
    lo = s.amin(-1, keepdim=True)
    hi = s.amax(-1, keepdim=True)
    g = torch.tanh((s - lo) / (hi - lo + EPS)).sum(1)
    return g.reshape(-1, height, width)


def raster_tiles(v2d: torch.Tensor, height: int, width: int, tile: int = TILE,
                 sigma: float = 0.0) -> torch.Tensor:
    """:func:`raster_raw` on the tiles each triangle's bounding box touches (module
    docstring): ``(B, T, 3, 2)`` -> ``(B, H, W)``.

    Args:
        sigma: 0: Eq. 4.14. Above 0: **not the thesis's renderer**, a smooth variant for
            comparison: each triangle's value is ``sigmoid(d / sigma)`` of the pixel's signed
            distance ``d`` (px, positive inside) to the triangle's nearest edge line, and the
            triangles are combined as a probabilistic union ``1 - prod(1 - value)``; values
            in [0, 1], continuous in the pose, no per-triangle normalisation.
    """
    b, t = v2d.shape[:2]
    dev, dt = v2d.device, v2d.dtype
    ntx, nty = -(-width // tile), -(-height // tile)
    flat = v2d.reshape(b * t, 3, 2)
    margin = 4.0 * sigma
    with torch.no_grad():
        lo = torch.floor((flat.amin(1) - 0.5 - margin) / tile).long()
        hi = torch.floor((flat.amax(1) - 0.5 + margin) / tile).long()
        inside = (hi[:, 0] >= 0) & (lo[:, 0] < ntx) & (hi[:, 1] >= 0) & (lo[:, 1] < nty)
        x0, y0 = lo[:, 0].clamp(0, ntx - 1), lo[:, 1].clamp(0, nty - 1)
        x1, y1 = hi[:, 0].clamp(0, ntx - 1), hi[:, 1].clamp(0, nty - 1)
        w = x1 - x0 + 1
        counts = torch.where(inside, w * (y1 - y0 + 1), torch.zeros_like(w))
        tri = torch.repeat_interleave(torch.arange(b * t, device=dev), counts)
        start = torch.cumsum(counts, 0) - counts
        off = torch.arange(len(tri), device=dev) - start[tri]
        tx, ty = x0[tri] + off % w[tri], y0[tri] + off // w[tri]
        ly, lx = torch.meshgrid(torch.arange(tile, device=dev), torch.arange(tile, device=dev),
                                indexing="ij")
        col = tx[:, None] * tile + lx.reshape(-1)            # (M, tile^2)
        row = ty[:, None] * tile + ly.reshape(-1)
        valid = (col < width) & (row < height)
        target = (tri // t)[:, None] * (height * width) + row * width + col
    px, py = col.to(dt) + 0.5, row.to(dt) + 0.5
    v0, v1, v2 = flat.unbind(1)
    edges = (v1 - v0, v2 - v1, v0 - v2)
    orient = edges[0][:, 0] * edges[2][:, 1] - edges[0][:, 1] * edges[2][:, 0]
    scale = orient / (orient * orient + EPS)
    if sigma > 0:
        sign = torch.sign(orient)[tri, None]
        dist = None
        for e, v in zip(edges, (v0, v1, v2), strict=True):
            length = torch.sqrt(e[:, 0] ** 2 + e[:, 1] ** 2 + EPS)[tri, None]
            d = sign * (e[:, 0][tri, None] * (v[:, 1][tri, None] - py)
                        - e[:, 1][tri, None] * (v[:, 0][tri, None] - px)) / length
            dist = d if dist is None else torch.minimum(dist, d)
        value = torch.sigmoid(dist / sigma).clamp(max=1 - 1e-6) * valid.to(dt)
        logs = torch.zeros(b * height * width, device=dev, dtype=dt)
        logs = logs.index_add(0, target[valid], torch.log1p(-value[valid]))
        return (1 - torch.exp(logs)).reshape(b, height, width)
    s = valid.to(dt)
    for e, v in zip(edges, (v0, v1, v2), strict=True):
        const = ((e[:, 0] * v[:, 1] - e[:, 1] * v[:, 0]) * scale)[tri, None]
        cx, cy = (e[:, 1] * scale)[tri, None], (-e[:, 0] * scale)[tri, None]
        s = s * (const + cx * px + cy * py).clamp_min(0)
    peak = torch.zeros(b * t, device=dev, dtype=dt).scatter_reduce(
        0, tri, s.amax(1), reduce="amax", include_self=True)
    value = torch.tanh(s / (peak[tri, None] + EPS))
    out = torch.zeros(b * height * width, device=dev, dtype=dt)
    out = out.index_add(0, target[valid], value[valid])
    return out.reshape(b, height, width)


def render(triangles: torch.Tensor, poses: torch.Tensor, K: torch.Tensor, height: int,
           width: int, *, dense: bool = False, sigma: float = 0.0, tile: int = TILE,
           chunk_elements: int = CHUNK_ELEMENTS) -> torch.Tensor:
    """The raw soft silhouette ``g`` ``(B, H, W)`` of ``triangles`` ``(T, 3, 3)`` (one mesh for
    every pose) or ``(B, T, 3, 3)`` (one per pose; pad with zero triangles, which draw nothing)
    seen by ``poses`` ``(B, 3, 4)`` or ``(B, 4, 4)`` with calibration ``K`` for an image of
    ``height x width`` pixels. Differentiable in the poses and the triangles.

    Args:
        dense: every pixel against every triangle (:func:`raster_raw`) instead of the tiles.
        sigma: the smooth variant of :func:`raster_tiles` (not the thesis's renderer).
        tile: the tiles' side (px), :data:`TILE`.
    """
    b = poses.shape[0]
    t = triangles.shape[-3]
    per = max(1, chunk_elements // max(1, t * height * width)) if dense else 64
    outs = []
    for i in range(0, b, per):
        tri = triangles if triangles.dim() == 3 else triangles[i:i + per]
        pts = tri.reshape(*tri.shape[:-3], t * 3, 3)
        v2d = project(pts, poses[i:i + per], K).reshape(-1, t, 3, 2)
        outs.append(raster_raw(v2d, height, width) if dense
                    else raster_tiles(v2d, height, width, tile=tile, sigma=sigma))
    return torch.cat(outs) if outs else poses.new_zeros((0, height, width))


def hard_mask(raw: torch.Tensor) -> torch.Tensor:
    """The renderer's in/out test as a silhouette: ``raw > 0`` (bool, same shape)."""
    return raw > 0


def squash(raw: torch.Tensor, tau: float) -> torch.Tensor:
    """``tanh(raw / tau)``: the raw output pushed towards 1 wherever triangles cover a pixel
    (parameter-free post-processing, the module docstring)."""
    return torch.tanh(raw / tau)


def scaled_K(K: np.ndarray, factor: float) -> np.ndarray:
    """The calibration of the same camera for an image ``factor`` times as large per side."""
    out = np.array(K, dtype=np.float64)
    out[:2] *= factor
    return out


def hard_silhouette(triangles: np.ndarray, pose: np.ndarray, K: np.ndarray, height: int,
                    width: int) -> np.ndarray:
    """``(H, W)`` bool: pixels whose centre is inside any projected triangle (all triangles, no
    softness): the reference the soft renderer's ``g > 0`` is tested against."""
    with torch.no_grad():
        raw = render(torch.as_tensor(np.asarray(triangles), dtype=torch.float64),
                     torch.as_tensor(np.asarray(pose)[None], dtype=torch.float64),
                     torch.as_tensor(np.asarray(K), dtype=torch.float64), height, width)
    return hard_mask(raw[0]).numpy()
