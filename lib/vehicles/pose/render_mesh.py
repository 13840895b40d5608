"""Render meshes: each model's triangles simplified for the differentiable renderer.

Sec. 4.3.4 draws only the 1000 widest triangles of a mesh; on the thesis's ShapeNet CAD meshes
those cover 68-80 % of the surface, on this world's procedural meshes (6-7 k evenly sized
triangles) only about half of it, which leaves holes in the rendered silhouette and caps the IoU
even at the true pose (notebook 12, Fig. 4.21). A **render mesh** is the model's surface
simplified by quadric edge collapse (VTK's ``vtkQuadricDecimation`` through pyvista, after merging
the triangle soup's coincident vertices) to about ``target`` triangles, so that the widest
``target`` of it cover (nearly) all of its area. It is a surrogate drawn by the renderer only: the
world's meshes, masks and metrics' truth are untouched. Cached per model by the triangles' digest,
the target and this room's code.
"""

from __future__ import annotations

import numpy as np

from .rasterizer import triangle_areas


def simplified(triangles: np.ndarray, target: int) -> np.ndarray:
    """``(T, 3, 3)`` triangles -> ``(T', 3, 3)`` with ``T'`` close to ``target`` (unchanged when
    ``T <= target`` or ``target <= 0``): quadric decimation of the merged surface."""
    import pyvista as pv

    tri = np.asarray(triangles, dtype=np.float64)
    if target <= 0 or len(tri) <= target:
        return tri
    faces = np.hstack([np.full((len(tri), 1), 3), np.arange(len(tri) * 3).reshape(-1, 3)])
    surface = pv.PolyData(tri.reshape(-1, 3), faces.ravel()).clean(tolerance=1e-9)
    reduction = 1.0 - target / max(1, surface.n_cells)
    if reduction <= 0:
        out = surface
    else:
        out = surface.decimate(reduction).triangulate()
    cells = np.asarray(out.faces).reshape(-1, 4)[:, 1:]
    kept = np.asarray(out.points, dtype=np.float64)[cells]
    return kept[triangle_areas(kept) > 0]


def render_mesh(triangles: np.ndarray, target: int) -> np.ndarray:
    """:func:`simplified`, cached (module docstring)."""
    from dreyeve.study.cache import array_digest, cached_array, make_key

    from . import code_version

    if target <= 0 or len(triangles) <= target:
        return np.asarray(triangles, dtype=np.float64)
    key = make_key(code=code_version(), target=int(target),
                   triangles=array_digest(np.asarray(triangles, np.float64)))
    return cached_array("pose/render_mesh", key, lambda: simplified(triangles, target),
                        shape=(None, 3, 3), finite=True)


def area_share(kept: np.ndarray, full: np.ndarray) -> float:
    """The share of ``full``'s 3-D area that ``kept`` covers."""
    return float(triangle_areas(kept).sum() / max(1e-12, triangle_areas(full).sum()))
