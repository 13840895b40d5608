"""Fig. 4.20 / Fig. 4.17(b): several objects' poses, each predicted from its own mask, put in
one reference frame, and the scene drawn again from a new viewpoint with each object replaced
by its predicted family's medoid.

Construction (ours; the thesis shows pictures only). Each test image ``i`` has a true camera
pose ``P_i`` in its object's frame (the object at the origin). A scene is made of ``k`` such
images by moving each object onto a common ground plane so that all the cameras share one centre
``c0`` (height 1.5, the rig's) and the objects fan out at the azimuths ``azimuths_deg`` around
it: the object is placed by ``M_i = [Rz(psi_i) | c0 - Rz(psi_i) c_i]`` (a turn about the vertical
and a shift on the ground, ``c_i`` the camera centre of ``P_i``), so that ``M_i P_i`` is a camera
at ``c0`` seeing exactly image ``i``. From a predicted pose ``Q_i`` the object's place becomes
``M_i P_i Q_i^-1``: the camera is where it is, and the object is put where the prediction says
it is seen from there. Both scenes are drawn by pyvista off-screen (:mod:`vehicles.scenes.render`).
"""

from __future__ import annotations

import numpy as np


def _rz(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def placements(poses: np.ndarray, azimuths_deg: list[float], height: float = 1.5
               ) -> np.ndarray:
    """``(k, 4, 4)`` the object-to-scene transforms ``M_i`` (module docstring) of the true
    camera poses ``poses`` ``(k, 4, 4)``, one azimuth (degrees, about +x) each."""
    out = []
    c0 = np.array([0.0, 0.0, height])
    for pose, az in zip(poses, azimuths_deg, strict=True):
        c = pose[:3, 3]
        psi = np.radians(az) - np.arctan2(-c[1], -c[0])
        m = np.eye(4)
        m[:3, :3] = _rz(psi)
        m[:3, 3] = c0 - _rz(psi) @ np.array([c[0], c[1], height])
        out.append(m)
    return np.stack(out)


def predicted_placements(m: np.ndarray, poses: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """``(k, 4, 4)`` ``M_i P_i Q_i^-1`` for predicted camera poses ``Q_i`` ``(k, 3|4, 4)``."""
    q = np.zeros((len(predicted), 4, 4))
    q[:, :3] = np.asarray(predicted)[:, :3]
    q[:, 3, 3] = 1.0
    return m @ poses @ np.linalg.inv(q)


def draw(meshes: list[np.ndarray], transforms: np.ndarray, colours: list[tuple[int, int, int]],
         viewpoint: np.ndarray, target: np.ndarray, *, size: int = 256,
         focal_px: float | None = None) -> np.ndarray:
    """``(size, size, 3)`` uint8: the triangle meshes ``(T_i, 3, 3)`` placed by ``transforms``
    ``(k, 4, 4)``, one flat colour each, seen from ``viewpoint`` looking at ``target``."""
    from vehicles.scenes.camera import Intrinsics, look_at
    from vehicles.scenes.render import Instance, Renderer

    instances = []
    for i, (tri, tr, rgb) in enumerate(zip(meshes, transforms, colours, strict=True)):
        pts = np.asarray(tri, np.float64).reshape(-1, 3) @ tr[:3, :3].T + tr[:3, 3]
        faces = np.arange(len(pts)).reshape(-1, 3)
        instances.append(Instance(pts, faces, np.tile(np.array(rgb, np.uint8), (len(faces), 1)),
                                  i + 1))
    intr = Intrinsics.centred(size, size, focal_px or 1.2 * size)
    with Renderer(size, size, background=(1.0, 1.0, 1.0)) as r:
        r.set_scene(instances)
        out = r.render(look_at(viewpoint, target), intr, near=0.1, far=200.0, normals=False)
    return out.rgb
