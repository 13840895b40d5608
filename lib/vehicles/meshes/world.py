"""The world's set of models: how many per family, drawn deterministically from a seed."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .build import Tessellation, build_model
from .families import PALETTE, TEXTURED_SHARE, sample_params
from .model import FAMILIES, VehicleModel


@dataclass(frozen=True)
class ModelSettings:
    """What decides the models (part of the world's cache key).

    Attributes:
        per_family: models per family (sedan, SUV, cargo alike).
        seed: seed of every draw (proportions, colours, tessellation).
        tessellation: how finely each model is triangulated.
    """

    per_family: int = 40
    seed: int = 0
    tessellation: Tessellation = field(default_factory=Tessellation)


def make_model(settings: ModelSettings, family: str, index: int) -> VehicleModel:
    """Model ``index`` of ``family`` (its id is ``family_index * per_family + index``); the same
    for the same settings whatever else is drawn."""
    family_index = FAMILIES.index(family)
    rng = np.random.default_rng([settings.seed, family_index, index])
    params = sample_params(family, rng)
    body = int(rng.integers(len(PALETTE)))
    stripe = (body + 1 + int(rng.integers(len(PALETTE) - 1))) % len(PALETTE)
    low, high = settings.tessellation.stations
    return build_model(family_index * settings.per_family + index, family, params,
                       colour=np.array(PALETTE[body]), stripe_colour=np.array(PALETTE[stripe]),
                       textured=bool(rng.uniform() < TEXTURED_SHARE),
                       tess=settings.tessellation, n_stations=int(rng.integers(low, high + 1)))


def make_models(settings: ModelSettings) -> list[VehicleModel]:
    """Every model of the world, ordered by id (family by family)."""
    return [make_model(settings, family, i) for family in FAMILIES
            for i in range(settings.per_family)]
