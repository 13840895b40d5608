"""Cameras: intrinsics, poses, projection, and the Pascal3D+ viewpoint convention.

Conventions (the original pose code's, thesis Sec. 4.3 and ``rastering/utils.py``):

* A camera **pose** is a 4x4 camera-to-world matrix in the Blender convention: the camera looks
  along its own -z axis, its +y axis is the image's up, +x the image's right. The pose datasets
  store this matrix.
* Projection (Eq. 4.13): invert the pose into extrinsics, multiply by diag(1, -1, -1) to reach the
  image convention (x right, y down, z forward), apply K and divide by z.
* Pixel coordinates are continuous: pixel (row r, column c) covers ``c <= u < c + 1``,
  ``r <= v < r + 1``; an image's principal point ``(cx, cy) = (W / 2, H / 2)`` is its centre.
* Viewpoints (Warp and Learn, Sec. 4.4): azimuth 0 looks at the vehicle's front (the camera on
  +x), azimuth 90 at its left side (the camera on +y), elevation above the ground plane, degrees.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Blender camera axes -> image axes (x right, y down, z forward).
BLENDER_TO_IMAGE = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class Intrinsics:
    """A pinhole camera without skew or distortion.

    Attributes:
        width, height: image size, pixels.
        fx, fy: focal lengths, pixels.
        cx, cy: principal point, pixels (continuous coordinates, see the module docstring).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def centred(cls, width: int, height: int, focal_px: float) -> Intrinsics:
        """Square pixels, principal point at the image centre."""
        return cls(int(width), int(height), float(focal_px), float(focal_px), width / 2,
                   height / 2)

    @classmethod
    def blender_default(cls, size: int = 128) -> Intrinsics:
        """The original renderer's camera: 32 mm sensor, 35 mm lens (f = 140 px at 128 px)."""
        return cls.centred(size, size, 35.0 * size / 32.0)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) calibration matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def vertical_fov_deg(self) -> float:
        return float(np.degrees(2 * np.arctan(self.height / 2 / self.fy)))


Z_UP = (0.0, 0.0, 1.0)
ORIGIN = (0.0, 0.0, 0.0)


def look_at(position: np.ndarray, target: np.ndarray, up: tuple[float, float, float] = Z_UP
            ) -> np.ndarray:
    """The (4, 4) Blender-convention pose of a camera at ``position`` looking at ``target``."""
    position = np.asarray(position, dtype=np.float64)
    forward = np.asarray(target, dtype=np.float64) - position
    forward /= np.linalg.norm(forward)
    up = np.asarray(up, dtype=np.float64)
    if abs(np.dot(forward, up)) > 1 - 1e-9:  # looking straight down or up: any horizontal up
        up = np.array([1.0, 0.0, 0.0])
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = right, true_up, -forward, position
    return pose


def extrinsics(pose: np.ndarray) -> np.ndarray:
    """(3, 4) world -> image-convention camera coordinates (x right, y down, z forward)."""
    world_to_cam = np.linalg.inv(np.asarray(pose, dtype=np.float64))
    return BLENDER_TO_IMAGE @ world_to_cam[:3]


def project(points: np.ndarray, pose: np.ndarray, intr: Intrinsics
            ) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (N, 2) ``(u, v)`` and depths (N,) (metres along the optical axis) of
    world points (N, 3)."""
    pts = np.asarray(points, dtype=np.float64)
    cam = pts @ extrinsics(pose)[:, :3].T + extrinsics(pose)[:, 3]
    z = cam[:, 2]
    uv = (cam @ intr.K.T)[:, :2] / np.where(np.abs(z) < 1e-12, 1e-12, z)[:, None]
    return uv, z


def viewpoint_pose(azimuth_deg: float, elevation_deg: float, distance: float,
                   target: np.ndarray | tuple[float, float, float] = ORIGIN
                   ) -> np.ndarray:
    """Pose of a camera on a sphere around ``target`` (Pascal convention, module docstring)."""
    a, e = np.radians(azimuth_deg), np.radians(elevation_deg)
    offset = distance * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    return look_at(np.asarray(target, dtype=np.float64) + offset, target)


def viewpoint_of(pose: np.ndarray, target: np.ndarray | tuple[float, float, float] = ORIGIN
                 ) -> tuple[float, float, float]:
    """(azimuth deg in [0, 360), elevation deg, distance) of a camera pose around ``target``."""
    offset = np.asarray(pose)[:3, 3] - np.asarray(target, dtype=np.float64)
    distance = float(np.linalg.norm(offset))
    azimuth = float(np.degrees(np.arctan2(offset[1], offset[0])) % 360.0)
    elevation = float(np.degrees(np.arcsin(offset[2] / distance)))
    return azimuth, elevation, distance
