"""Chapter 4's synthetic vehicle world (thesis Secs. 4.1-4.4), a sibling package of ``dreyeve``.

Rooms, lowest first; a room imports only rooms to its left (and ``dreyeve.paths``,
``dreyeve.study``, ``dreyeve.viz``); ``dreyeve`` never imports ``vehicles``:

* :mod:`vehicles.meshes`: procedural vehicle models (sedan, SUV, cargo) with their semantic
  annotations (12 keypoints, planar faces, symmetry, family, colour), the closedness and
  orientation checks, PLY and keypoint files.
* :mod:`vehicles.scenes`: cameras and rigs, off-screen rendering through pyvista (RGB and
  aligned truth images), the family medoids, the dataset writers and readers, and the world
  builder with its cache.
* :mod:`vehicles.pose` (Sec. 4.3): the differentiable rasterizer, the encoder, test-time
  refinement, Tables 4.3-4.4.
* :mod:`vehicles.birdseye` (Sec. 4.2): the dashboard / bird's-eye pairs, the post-processing
  filter, the homography, grid and MLP baselines, SDPN, Table 4.2's metrics and evaluation.
* :mod:`vehicles.reid` (Sec. 4.1): detection inside each traffic camera's ROI, tracking,
  the tracklets' triplet labels and their errors, the triplet network, the matching across
  locations, mAP / CMC against the world's identities.

Conventions shared by every room: metres; the vehicle frame has x forward (the front of the
vehicle at +x), y to the vehicle's left, z up, the wheels on the ground z = 0 and the body
centred on x = y = 0.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent

#: Rooms in import order (lowest first).
ROOMS: tuple[str, ...] = ("meshes", "scenes")
#: The chapter's systems: each stands on every room of :data:`ROOMS` and on no other system.
SYSTEMS: tuple[str, ...] = ("pose", "birdseye", "reid", "novelview")


def code_version(room: str) -> str:
    """Short hash of the source of ``room`` and of every room below it (and of this file),
    figures (``plots.py``) excepted; a system (:data:`SYSTEMS`) stands on all of :data:`ROOMS`.

    Used in cache keys: an edit anywhere a room may depend on gives a new key.
    """
    if room in ROOMS:
        chain = ROOMS[: ROOMS.index(room) + 1]
    elif room in SYSTEMS:
        chain = (*ROOMS, room)
    else:
        raise ValueError(f"unknown room {room!r}; rooms are {ROOMS + SYSTEMS}")
    digest = hashlib.sha256()
    files = [PACKAGE_DIR / "__init__.py"]
    for name in chain:
        files.extend(p for p in sorted((PACKAGE_DIR / name).rglob("*.py"))
                     if p.name != "plots.py")  # figures never change what a room computes
    for path in files:
        digest.update(str(path.relative_to(PACKAGE_DIR)).encode())
        digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()[:16]
