"""The camera rig: roof camera, driver's eye / glasses camera and the car interior.

Car frame: origin on the ground below the roof camera, x right, y forward, z up (metres).
The roof camera sits 1.65 m up, pitched down by 2 deg plus road vibration; the driver's eye
(left-hand drive) 0.37 m left, 0.6 m behind and 1.20 m above the ground. The glasses camera
is at the eye, oriented by the head pose.
"""

from __future__ import annotations

import numpy as np

from ..data import ETG_SIZE, GARMIN_SIZE
from .motion import Motion
from .render import Camera, car_rotation, intrinsics

ROOF_FULL = GARMIN_SIZE  # (height, width) at scale 1
ETG_FULL = ETG_SIZE
ROOF_HFOV = 80.0
ETG_HFOV = 60.0
ROOF_HEIGHT = 1.65
ROOF_PITCH_DEG = -2.0
EYE_OFFSET = np.array([-0.37, -0.6, 1.20])  # car frame: right, forward, up
ETG_PITCH_DEG = -4.0  # the glasses' scene camera looks slightly down relative to the head


def sizes(scale: float) -> tuple[tuple[int, int], tuple[int, int]]:
    """(roof (H, W), glasses (H, W)) image sizes at a resolution scale (1.0 = real)."""
    def sz(full):
        return (max(16, int(round(full[0] * scale / 2)) * 2), max(16, int(round(full[1] * scale / 2)) * 2))
    return sz(ROOF_FULL), sz(ETG_FULL)


def car_pose(motion: Motion, t):
    """World (x, y) and course (rad) of the car at time(s) ``t`` plus camera pitch jitter (deg)."""
    s, d, c, p = motion.at(t)
    x, y, _ = motion.road.pose(s, d)
    return x, y, c, p


def car_to_world(x, y, course, offset) -> np.ndarray:
    """World position of a car-frame offset (right, forward, up) for the car at (x, y, course)."""
    fwd = np.array([np.sin(course), np.cos(course), 0.0])
    right = np.array([np.cos(course), -np.sin(course), 0.0])
    return np.array([x, y, 0.0]) + offset[0] * right + offset[1] * fwd + np.array([0, 0, offset[2]])


def roof_camera(motion: Motion, t: float, size: tuple[int, int]) -> Camera:
    x, y, c, p = car_pose(motion, float(t))
    R = car_rotation(float(c), pitch=np.deg2rad(ROOF_PITCH_DEG + float(p)))
    return Camera(intrinsics(size, ROOF_HFOV), R, np.array([float(x), float(y), ROOF_HEIGHT]), size)


def eye_position(motion: Motion, t: float) -> np.ndarray:
    x, y, c, _ = car_pose(motion, float(t))
    return car_to_world(float(x), float(y), float(c), EYE_OFFSET)


def etg_camera(motion: Motion, t: float, head_yaw: float, head_pitch: float, head_roll: float,
               size: tuple[int, int]) -> Camera:
    """Glasses camera at time ``t`` for a head pose (radians, relative to the car's forward axis)."""
    x, y, c, _ = car_pose(motion, float(t))
    R = car_rotation(float(c), yaw=head_yaw, pitch=head_pitch + np.deg2rad(ETG_PITCH_DEG), roll=head_roll)
    C = car_to_world(float(x), float(y), float(c), EYE_OFFSET + np.array([0, 0.05, 0.03]))
    K = intrinsics(size, ETG_HFOV)
    return Camera(K, R, C, size)


# Interior quads in car coordinates relative to the eye: (right, forward, up) corners TL TR BR BL.
_INTERIOR = (
    # dashboard top surface seen from above, and its front edge
    dict(corners=((-1.2, 1.15, -0.30), (1.6, 1.15, -0.30), (1.6, 0.55, -0.42), (-1.2, 0.55, -0.42)),
         tex="interior", color=(0.16, 0.16, 0.17), size=(2.8, 0.6)),
    # roof lining above the windscreen
    dict(corners=((-1.2, 0.2, 0.30), (1.6, 0.2, 0.30), (1.6, 0.75, 0.22), (-1.2, 0.75, 0.22)),
         tex="interior", color=(0.45, 0.44, 0.42), size=(2.8, 0.55)),
    # left A-pillar
    dict(corners=((-0.58, 0.78, 0.24), (-0.44, 0.80, 0.24), (-0.44, 1.12, -0.30), (-0.62, 1.10, -0.30)),
         tex="interior", color=(0.25, 0.25, 0.26), size=(0.15, 0.6)),
    # right A-pillar
    dict(corners=((1.22, 0.80, 0.24), (1.36, 0.78, 0.24), (1.42, 1.10, -0.30), (1.24, 1.12, -0.30)),
         tex="interior", color=(0.25, 0.25, 0.26), size=(0.15, 0.6)),
    # rear-view mirror
    dict(corners=((0.28, 0.62, 0.17), (0.56, 0.62, 0.17), (0.56, 0.64, 0.09), (0.28, 0.64, 0.09)),
         tex="interior", color=(0.12, 0.12, 0.13), size=(0.28, 0.08)),
)


def interior_quads(motion: Motion, t: float) -> list[dict]:
    """The car interior as world-space quads at time ``t`` (drawn in the glasses view only)."""
    x, y, c, _ = car_pose(motion, float(t))
    out = []
    for q in _INTERIOR:
        corners = np.array([car_to_world(float(x), float(y), float(c), EYE_OFFSET + np.array(p)) for p in q["corners"]])
        out.append(dict(q, corners=corners, cls=255))
    return out
