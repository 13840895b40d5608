"""The three families' proportions (thesis Sec. 4.3.3's clusters after Du et al.: sedan, SUV,
cargo), as ranges a model's parameters are drawn from.

A model's side profile is a height field along its length, measured from the front bumper
(``x_f`` in metres, 0 at the front): the front face rises to ``h_front``, the hood to ``h_hood``
at ``hood_len``, the windshield to the cab roof ``h_cab`` at ``hood_len + ws_len``; the cab roof
runs ``cab_roof_len``, a step rises to the roof ``height`` over ``step_len`` (cargo boxes only:
zero for cars and vans), the roof runs ``roof_len``, the rear window falls to the deck ``h_deck``
over ``rw_len`` and the trunk to ``h_back`` at the back. Lengths drawn as fractions are
fractions of ``length``.
"""

from __future__ import annotations

import numpy as np

from .model import FAMILIES

#: Ranges (low, high) per family; names ending in ``_frac`` are fractions of the length.
FAMILY_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "sedan": {
        "length": (4.2, 4.9), "width": (1.72, 1.88), "height": (1.38, 1.50),
        "h_front": (0.70, 0.78), "h_hood": (0.86, 0.94),
        "hood_frac": (0.24, 0.29), "ws_frac": (0.13, 0.17), "roof_frac": (0.22, 0.28),
        "rw_frac": (0.11, 0.15), "h_deck": (0.98, 1.06), "h_back_drop": (0.04, 0.08),
        "wheel_radius": (0.30, 0.33), "tire_width": (0.20, 0.23),
        "front_axle_frac": (0.17, 0.21), "rear_axle_frac": (0.20, 0.25),
        "clearance": (0.14, 0.17),
    },
    "suv": {
        "length": (4.4, 4.9), "width": (1.82, 1.98), "height": (1.65, 1.85),
        "h_front": (0.88, 0.98), "h_hood": (1.00, 1.10),
        "hood_frac": (0.22, 0.26), "ws_frac": (0.11, 0.14), "roof_frac": (0.42, 0.50),
        "rw_frac": (0.05, 0.08), "h_deck": (1.10, 1.22), "h_back_drop": (0.01, 0.04),
        "wheel_radius": (0.35, 0.39), "tire_width": (0.23, 0.26),
        "front_axle_frac": (0.17, 0.20), "rear_axle_frac": (0.18, 0.22),
        "clearance": (0.20, 0.24),
    },
    "cargo": {  # vans, box trucks, ambulance-like boxes
        "length": (5.0, 7.2), "width": (1.95, 2.30), "height": (2.30, 3.00),
        "h_front": (0.95, 1.15), "h_hood": (1.10, 1.30),
        "hood_frac": (0.07, 0.12), "ws_frac": (0.06, 0.10), "roof_frac": (0.0, 0.0),
        "rw_frac": (0.008, 0.015), "h_deck": (0.0, 0.0), "h_back_drop": (0.02, 0.05),
        "wheel_radius": (0.36, 0.45), "tire_width": (0.22, 0.28),
        "front_axle_frac": (0.12, 0.17), "rear_axle_frac": (0.15, 0.22),
        "clearance": (0.20, 0.28),
    },
}
#: Share of cargo models built as a box behind a lower cab (the rest are vans, one roof).
CARGO_BOX_SHARE = 0.5
#: Body colours (RGB in [0, 1]); models draw from it, so colours repeat across models.
PALETTE: tuple[tuple[float, float, float], ...] = (
    (0.85, 0.85, 0.87), (0.10, 0.10, 0.11), (0.55, 0.57, 0.60), (0.70, 0.10, 0.10),
    (0.10, 0.22, 0.55), (0.92, 0.92, 0.88), (0.20, 0.40, 0.25), (0.85, 0.60, 0.10),
    (0.45, 0.30, 0.20), (0.35, 0.60, 0.80),
)
#: Share of models carrying stripes (the "textured" half of Table 4.6's split).
TEXTURED_SHARE = 0.5


def _draw(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    low, high = bounds
    return float(low if high <= low else rng.uniform(low, high))


def sample_params(family: str, rng: np.random.Generator) -> dict[str, float]:
    """One model's proportions (metres), drawn from :data:`FAMILY_RANGES` until they are valid
    (:func:`vehicles.meshes.build.check_params`).

    Returns:
        dict of the profile's lengths and heights (see the module docstring), wheel and axle
        placement (``front_axle``, ``rear_axle``: distances of the axles from the front and the
        back), ``wheel_radius``, ``tire_width`` and ``clearance``.
    """
    from .build import ParameterError, check_params

    if family not in FAMILIES:
        raise ValueError(f"unknown family {family!r}; families are {FAMILIES}")
    ranges = FAMILY_RANGES[family]
    for _ in range(200):
        d = {name: _draw(rng, bounds) for name, bounds in ranges.items()}
        length = d["length"]
        p = {
            "length": length, "width": d["width"], "height": d["height"],
            "h_front": d["h_front"], "h_hood": d["h_hood"],
            "hood_len": d["hood_frac"] * length, "ws_len": d["ws_frac"] * length,
            "wheel_radius": d["wheel_radius"], "tire_width": d["tire_width"],
            "front_axle": d["front_axle_frac"] * length,
            "rear_axle": d["rear_axle_frac"] * length, "clearance": d["clearance"],
        }
        if family == "cargo":
            box = rng.uniform() < CARGO_BOX_SHARE
            p["h_cab"] = float(rng.uniform(1.95, 2.2)) if box else p["height"]
            p["cab_roof_len"] = float(rng.uniform(0.10, 0.14)) * length if box else 0.0
            p["step_len"] = float(rng.uniform(0.01, 0.03)) * length if box else 0.0
            p["rw_len"] = d["rw_frac"] * length
            trunk = 0.01 * length
            p["roof_len"] = length - (p["hood_len"] + p["ws_len"] + p["cab_roof_len"]
                                      + p["step_len"] + p["rw_len"] + trunk)
            p["h_deck"] = p["height"] - 0.04
        else:
            p["h_cab"] = p["height"]
            p["cab_roof_len"] = 0.0
            p["step_len"] = 0.0
            p["roof_len"] = d["roof_frac"] * length
            p["rw_len"] = d["rw_frac"] * length
            p["h_deck"] = d["h_deck"]
        p["h_back"] = p["h_deck"] - d["h_back_drop"]
        try:
            check_params(p)
        except ParameterError:
            continue
        return p
    raise RuntimeError(f"no valid {family} proportions in 200 draws: check FAMILY_RANGES")
