"""Procedural vehicle models and their annotations (the lowest room of :mod:`vehicles`)."""

from .build import Tessellation, build_model, mirror_model, plane_deviation, standardised
from .families import FAMILY_RANGES, sample_params
from .model import (
                    FAMILIES,
                    KEYPOINT_MIRROR,
                    KEYPOINT_NAMES,
                    PARTS,
                    PLANE_MIRROR,
                    PLANES,
                    VehicleModel,
                    plane_indices,
)
from .topology import edge_report, point_triangle_distance, signed_volume
from .world import ModelSettings, make_models

__all__ = [
    "FAMILIES", "FAMILY_RANGES", "KEYPOINT_MIRROR", "KEYPOINT_NAMES", "PARTS", "PLANES",
    "PLANE_MIRROR", "ModelSettings", "Tessellation", "VehicleModel", "build_model",
    "edge_report", "make_models", "mirror_model", "plane_deviation", "plane_indices",
    "point_triangle_distance", "sample_params", "signed_volume", "standardised",
]
