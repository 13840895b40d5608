"""Checks and measures of triangle meshes: closedness, orientation, areas, normals, distances.

A mesh is ``vertices`` (V, 3) float (metres) and ``faces`` (F, 3) int (vertex indices, counter-
clockwise seen from outside: the right-hand normal points out of the solid).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class EdgeReport:
    """What the edge-manifold test found.

    Attributes:
        edges: distinct undirected edges.
        boundary: undirected edges used by one face only (a hole).
        non_manifold: undirected edges used by more than two faces.
        misoriented: undirected edges whose two faces traverse them in the same direction (the
            two faces disagree on which side is out).
        degenerate_faces: faces that repeat a vertex.
    """

    edges: int
    boundary: int
    non_manifold: int
    misoriented: int
    degenerate_faces: int

    @property
    def closed_and_oriented(self) -> bool:
        """Every edge is shared by exactly two faces that traverse it in opposite directions."""
        return not (self.boundary or self.non_manifold or self.misoriented
                    or self.degenerate_faces)


def edge_report(faces: np.ndarray) -> EdgeReport:
    """The edge-manifold test of a triangle list ``faces`` (F, 3).

    Each face contributes its three directed edges (a, b), (b, c), (c, a). A closed, consistently
    oriented surface uses every undirected edge exactly twice, once in each direction.
    Returns:
        :class:`EdgeReport`.
    """
    faces = np.asarray(faces, dtype=np.int64)
    degenerate = int(np.sum((faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2])
                            | (faces[:, 2] == faces[:, 0])))
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    low = np.minimum(directed[:, 0], directed[:, 1])
    high = np.maximum(directed[:, 0], directed[:, 1])
    forward = (directed[:, 0] == low).astype(np.int64)  # 1 when the edge runs low -> high
    undirected = np.stack([low, high], axis=1)
    unique, inverse, counts = np.unique(undirected, axis=0, return_inverse=True,
                                        return_counts=True)
    inverse = inverse.reshape(-1)
    forward_counts = np.bincount(inverse, weights=forward, minlength=len(unique))
    pairs = counts == 2
    misoriented = int(np.sum(pairs & (forward_counts != 1)))
    return EdgeReport(edges=len(unique), boundary=int(np.sum(counts == 1)),
                      non_manifold=int(np.sum(counts > 2)), misoriented=misoriented,
                      degenerate_faces=degenerate)


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area of every face, (F,) in square metres."""
    tri = np.asarray(vertices)[np.asarray(faces)]
    return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit right-hand normal of every face, (F, 3) (outward for an oriented closed mesh)."""
    tri = np.asarray(vertices)[np.asarray(faces)]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Volume enclosed by a closed mesh (cubic metres): positive when its normals point out."""
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    return float(np.sum(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2]))) / 6.0)


def connected_components(n_vertices: int, faces: np.ndarray) -> np.ndarray:
    """Component label of every face (F,) int, faces sharing a vertex being connected."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components as cc

    faces = np.asarray(faces, dtype=np.int64)
    rows = np.concatenate([faces[:, 0], faces[:, 1], faces[:, 2]])
    cols = np.concatenate([faces[:, 1], faces[:, 2], faces[:, 0]])
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_vertices, n_vertices))
    _, vertex_label = cc(graph, directed=False)
    return vertex_label[faces[:, 0]]


def point_triangle_distance(points: np.ndarray, vertices: np.ndarray,
                            faces: np.ndarray) -> np.ndarray:
    """Distance from each point (P, 3) to the nearest point of the surface, (P,) metres.

    Exact (closest point on each triangle, regions of Ericson's *Real-Time Collision
    Detection*, Sec. 5.1.5), vectorised over triangles; O(P * F).
    """
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    out = np.empty(len(points))
    ab, ac = b - a, c - a
    for i, p in enumerate(np.asarray(points, dtype=np.float64)):
        ap = p - a
        d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
        bp = p - b
        d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
        cp = p - c
        d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
        va = d3 * d6 - d5 * d4
        vb = d5 * d2 - d1 * d6
        vc = d1 * d4 - d3 * d2
        denom = va + vb + vc
        denom = np.where(np.abs(denom) < 1e-300, 1e-300, denom)
        v = vb / denom
        w = vc / denom
        closest = a + ab * v[:, None] + ac * w[:, None]  # interior
        # edges
        m_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        t_ab = d1 / np.where(d1 - d3 == 0, 1e-300, d1 - d3)
        m_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        t_ac = d2 / np.where(d2 - d6 == 0, 1e-300, d2 - d6)
        m_bc = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
        t_bc = (d4 - d3) / np.where((d4 - d3) + (d5 - d6) == 0, 1e-300, (d4 - d3) + (d5 - d6))
        closest = np.where(m_ab[:, None], a + ab * t_ab[:, None], closest)
        closest = np.where(m_ac[:, None], a + ac * t_ac[:, None], closest)
        closest = np.where(m_bc[:, None], b + (c - b) * t_bc[:, None], closest)
        # vertices
        closest = np.where(((d1 <= 0) & (d2 <= 0))[:, None], a, closest)
        closest = np.where(((d3 >= 0) & (d4 <= d3))[:, None], b, closest)
        closest = np.where(((d6 >= 0) & (d5 <= d6))[:, None], c, closest)
        out[i] = np.sqrt(np.min(np.sum((closest - p) ** 2, axis=1)))
    return out
