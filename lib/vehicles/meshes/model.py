"""A vehicle model: its mesh and the semantic annotations every Chapter 4 system reads.

Keypoints follow the Pascal3D+ car convention in the order of the Warp and Learn code
(``datasets/interop.py``, thesis Sec. 4.4.7); the five planar faces (left, right, roof, front,
back) are the keypoint polygons of that code's ``pascal_texture_planes``, listed in its order
(the order in which ``cv2.fillPoly`` draws them).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

FAMILIES: tuple[str, ...] = ("sedan", "suv", "cargo")

#: The 12 car keypoints, Pascal3D+ names, in the order of the original code.
KEYPOINT_NAMES: tuple[str, ...] = (
    "left_front_wheel", "right_front_wheel",
    "left_back_wheel", "right_back_wheel",
    "upper_left_windshield", "upper_right_windshield",
    "upper_left_rearwindow", "upper_right_rearwindow",
    "left_front_light", "right_front_light",
    "left_back_trunk", "right_back_trunk",
)

#: Index of each keypoint's mirror image under y -> -y (left <-> right).
KEYPOINT_MIRROR: tuple[int, ...] = tuple(
    KEYPOINT_NAMES.index(n.replace("left", "#").replace("right", "left").replace("#", "right"))
    for n in KEYPOINT_NAMES)

#: Planar faces as keypoint polygons (names in drawing order).
PLANES: dict[str, tuple[str, ...]] = {
    "left": ("left_back_trunk", "left_back_wheel", "left_front_wheel", "left_front_light",
             "upper_left_windshield", "upper_left_rearwindow"),
    "right": ("right_back_trunk", "right_back_wheel", "right_front_wheel", "right_front_light",
              "upper_right_windshield", "upper_right_rearwindow"),
    "roof": ("upper_left_windshield", "upper_right_windshield", "upper_right_rearwindow",
             "upper_left_rearwindow"),
    "front": ("left_front_light", "right_front_light", "upper_right_windshield",
              "upper_left_windshield"),
    "back": ("left_back_trunk", "right_back_trunk", "upper_right_rearwindow",
             "upper_left_rearwindow"),
}
#: Each plane's mirror image (the symmetric warping of Sec. 4.4.2 sends left <-> right).
PLANE_MIRROR: dict[str, str] = {"left": "right", "right": "left", "roof": "roof",
                                "front": "front", "back": "back"}

#: Surface parts, the value of :attr:`VehicleModel.face_part`.
PARTS: tuple[str, ...] = ("body", "window", "tire", "rim", "head_light", "tail_light", "stripe")


def plane_indices(plane: str) -> list[int]:
    """Keypoint indices of a plane's polygon, in drawing order."""
    return [KEYPOINT_NAMES.index(n) for n in PLANES[plane]]


@dataclass(frozen=True)
class VehicleModel:
    """One procedural vehicle.

    Attributes:
        model_id: index of the model in the world (0..N-1).
        family: one of :data:`FAMILIES`.
        vertices: (V, 3) float64, metres, vehicle frame (x forward, y left, z up, ground z = 0).
        faces: (F, 3) int64, counter-clockwise seen from outside.
        face_part: (F,) int8, index into :data:`PARTS`.
        keypoints: (12, 3) float64, metres, in :data:`KEYPOINT_NAMES` order.
        colour: (3,) float in [0, 1], the body's RGB.
        stripe_colour: (3,) float in [0, 1], the decals' RGB (used when ``textured``).
        textured: the model carries stripes on its sides and roof (Table 4.6's split).
        params: the proportions it was built from (metres), by name.
    """

    model_id: int
    family: str
    vertices: np.ndarray
    faces: np.ndarray
    face_part: np.ndarray
    keypoints: np.ndarray
    colour: np.ndarray
    stripe_colour: np.ndarray
    textured: bool
    params: dict[str, float] = field(default_factory=dict)

    @property
    def family_id(self) -> int:
        return FAMILIES.index(self.family)

    @property
    def n_triangles(self) -> int:
        return len(self.faces)

    @property
    def extent(self) -> np.ndarray:
        """(3,) length, width, height of the bounding box, metres."""
        return self.vertices.max(axis=0) - self.vertices.min(axis=0)

    def triangles(self) -> np.ndarray:
        """(F, 3, 3) the corners of every face (the renderer's ``T x 3 x 3`` input)."""
        return self.vertices[self.faces]

    def face_colours(self) -> np.ndarray:
        """(F, 3) uint8 RGB of every face, from its part and the model's colours."""
        palette = np.array([
            self.colour,                      # body
            (0.08, 0.10, 0.13),               # window
            (0.05, 0.05, 0.05),               # tire
            (0.62, 0.62, 0.64),               # rim
            (1.00, 0.97, 0.80),               # head light
            (0.75, 0.05, 0.05),               # tail light
            self.stripe_colour if self.textured else self.colour,  # stripe
        ])
        return np.round(palette[self.face_part] * 255).astype(np.uint8)

    def plane_points(self, plane: str) -> np.ndarray:
        """(K, 3) the keypoints of a planar face, in drawing order."""
        return self.keypoints[plane_indices(plane)]
