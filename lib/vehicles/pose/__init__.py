"""Sec. 4.3: 6-DoF vehicle pose from a silhouette, refined through a differentiable rasterizer.

Modules, in the order the study uses them:

* :mod:`.geometry`: the ZYX Euler composition (Eq. 4.11's consistent [R t]), angles back from a
  rotation, the projection of Eq. 4.13 (``K [R t]^-1``) in torch.
* :mod:`.rasterizer`: Eq. 4.14's soft rasterizer (three edge determinants per triangle, their
  clamped product, F_norm, the sum over the N widest triangles), batched over poses, on any
  torch device; its hard in/out test; the parameter-free squash the refinement compares.
* :mod:`.render_mesh`: each model's surface simplified (quadric decimation) for the renderer.
* :mod:`.voxels`: a voxel ray-max renderer in the manner of PTN (Fig. 4.19's baseline; ours).
* :mod:`.metrics`: Eq. 4.15's geodesic distance, Acc at pi/6, silhouette IoU, translation error.
* :mod:`.data`: the grid rig's masks and poses from notebook 11's world (and extra views of the
  training models), the family medoids' triangles.
* :mod:`.nets`: the encoder of Fig. 4.15 and the nano-CNN of Sec. 4.3.4.
* :mod:`.post`: the nano-CNN's fit (apart, once; then frozen).
* :mod:`.train`: the encoder's fit (Eqs. 4.11-4.12) and its cached predictions.
* :mod:`.refine`: test-time refinement of the predicted pose (Sec. 4.3.3).
* :mod:`.evaluate`: Tables 4.3-4.4 with bootstrap intervals, the statements.
* :mod:`.scene`: Fig. 4.20's scene put back together from predicted poses.
* :mod:`.plots`: the figures.

Conventions: a pose is the 4x4 camera-to-world matrix of :mod:`vehicles.scenes.camera`
(Blender axes: the camera looks along its -z); the object sits at the origin in the pose world's
units (major dimension 6); angles in radians in code, degrees in tables.
"""

from __future__ import annotations

from .. import code_version as _room_version


def code_version() -> str:
    """Short hash of this room's source and of the rooms below it (figures excepted): the code
    part of every cache key of this room."""
    return _room_version("pose")
