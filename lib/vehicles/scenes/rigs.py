"""Object-centred camera rigs (thesis Secs. 4.3.3 and 4.4.3).

* :class:`GridRig` (Sec. 4.3.3, Fig. 4.17): the model at the origin in the pose world's units
  (major dimension 6, bounding-box centre at the origin, :func:`vehicles.meshes.standardised`);
  cameras on a ``cells x cells`` grid at height ``camera_height``, each looking at a target on a
  ``targets x targets`` ground grid, so that the object appears translated in the image. The grid
  extents are not given by the thesis: the rig's defaults are the reference's labelled choice
  (cameras over +-15 units, cells nearer than ``min_distance`` to the origin skipped, targets 1
  unit apart). Intrinsics: the original renderer's (128 px, f = 140 px).
* :class:`TurntableRig` (Sec. 4.4, Table 4.5): cameras on spheres around the model's
  bounding-box centre (metric world), at the 12 evaluation azimuths 0, 30, ..., 330 degrees
  (Pascal convention: 0 the front, 90 the left side), a few elevations, and distances that are
  multiples of the model's length, with a long focal length.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import Intrinsics, look_at, viewpoint_pose

#: Table 4.5's azimuths (degrees).
TABLE_4_5_AZIMUTHS: tuple[float, ...] = tuple(float(a) for a in range(0, 360, 30))


@dataclass(frozen=True)
class GridRig:
    """Sec. 4.3.3's collection rig (see the module docstring); lengths in pose-world units.

    Attributes:
        cells: camera grid cells per side (thesis q_x = q_y = 10).
        extent: cameras span ``-extent..+extent`` on x and y.
        min_distance: grid cells nearer than this to the origin hold no camera.
        camera_height: camera height (thesis k = 1.5).
        targets: target grid points per side (thesis e_x = e_y = 3).
        target_spacing: distance between neighbouring targets.
        image_size: square image side, pixels.
        focal_px: focal length, pixels (the original's 140 at 128 px).
        views_per_model: (camera, target) pairs drawn per model, without repetition.
    """

    cells: int = 10
    extent: float = 15.0
    min_distance: float = 6.0
    camera_height: float = 1.5
    targets: int = 3
    target_spacing: float = 1.0
    image_size: int = 128
    focal_px: float = 140.0
    views_per_model: int = 12

    @property
    def intrinsics(self) -> Intrinsics:
        return Intrinsics.centred(self.image_size, self.image_size, self.focal_px)

    def camera_positions(self) -> np.ndarray:
        """(C, 3) grid cameras that are at least ``min_distance`` from the origin."""
        ticks = np.linspace(-self.extent, self.extent, self.cells)
        xx, yy = np.meshgrid(ticks, ticks, indexing="ij")
        xy = np.stack([xx.ravel(), yy.ravel()], axis=1)
        xy = xy[np.hypot(xy[:, 0], xy[:, 1]) >= self.min_distance]
        return np.column_stack([xy, np.full(len(xy), self.camera_height)])

    def target_positions(self) -> np.ndarray:
        """(T, 3) ground targets around the origin."""
        ticks = (np.arange(self.targets) - (self.targets - 1) / 2) * self.target_spacing
        xx, yy = np.meshgrid(ticks, ticks, indexing="ij")
        return np.column_stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)])

    def poses(self, rng: np.random.Generator) -> list[np.ndarray]:
        """``views_per_model`` camera poses (4x4, Blender convention), distinct pairs."""
        cams, targets = self.camera_positions(), self.target_positions()
        pairs = len(cams) * len(targets)
        chosen = rng.choice(pairs, size=min(self.views_per_model, pairs), replace=False)
        return [look_at(cams[i // len(targets)], targets[i % len(targets)]) for i in chosen]


@dataclass(frozen=True)
class TurntableRig:
    """Sphere cameras around a model (see the module docstring); metric world.

    Attributes:
        azimuths_deg: azimuths (Table 4.5's twelve by default).
        elevations_deg: elevations.
        distance_factors: camera distances as multiples of the model's length.
        image_size: square image side, pixels (the thesis's 128).
        focal_px: focal length, pixels.
    """

    azimuths_deg: tuple[float, ...] = TABLE_4_5_AZIMUTHS
    elevations_deg: tuple[float, ...] = (10.0, 30.0)
    distance_factors: tuple[float, ...] = (3.0,)
    image_size: int = 128
    focal_px: float = 300.0

    @property
    def intrinsics(self) -> Intrinsics:
        return Intrinsics.centred(self.image_size, self.image_size, self.focal_px)

    def views(self, length: float, centre: np.ndarray) -> list[tuple[float, float, float,
                                                                     np.ndarray]]:
        """(azimuth, elevation, distance, pose) of every view of a model ``length`` long whose
        bounding-box centre is ``centre``."""
        out = []
        for factor in self.distance_factors:
            for el in self.elevations_deg:
                for az in self.azimuths_deg:
                    distance = factor * length
                    out.append((az, el, distance, viewpoint_pose(az, el, distance, centre)))
        return out
