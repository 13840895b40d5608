"""Family medoids by HOG of two standard views (thesis Sec. 4.3.3, after Tatarchenko et al.).

Every model is rendered, standardised to the pose world (major dimension 6, centred), from the
front (azimuth 0) and from the left side (azimuth 90), both at elevation 0, in one uniform grey
under fixed light, so that the descriptors see shape and shading and not paint. Each view's HOG
(:func:`hog`, with :data:`HOG_PARAMS`) is concatenated; the medoid of a family is the model with the least mean L2 distance
to the others of its family (ties: the lowest id).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..meshes.build import standardised
from ..meshes.model import VehicleModel
from .camera import Intrinsics, viewpoint_pose
from .render import Instance, Lighting, Renderer

#: HOG parameters (pixels): window = the image, 16 px blocks moved by 8 px, 8 px cells, 9 bins.
HOG_PARAMS: dict[str, int] = {"window": 64, "block": 16, "stride": 8, "cell": 8, "bins": 9}
#: Camera distance of the standard views (pose-world units) and the share of the image the
#: major dimension spans.
STANDARD_DISTANCE = 30.0
STANDARD_FILL = 0.9
STANDARD_LIGHT = Lighting(sun_azimuth_deg=30.0, sun_elevation_deg=45.0, sun_intensity=1.0,
                          ambient=0.35)
GREY = np.array([170, 170, 170], dtype=np.uint8)


@dataclass(frozen=True)
class StandardViews:
    """A model's two standard views (``size`` x ``size``).

    Attributes:
        front, side: uint8 (S, S) grey shaded renders.
        front_mask, side_mask: bool (S, S) silhouettes.
    """

    front: np.ndarray
    side: np.ndarray
    front_mask: np.ndarray
    side_mask: np.ndarray


def standard_intrinsics(size: int) -> Intrinsics:
    return Intrinsics.centred(size, size, STANDARD_FILL * size * STANDARD_DISTANCE / 6.0)


def standard_views(model: VehicleModel, renderer: Renderer) -> StandardViews:
    """Render the two standard views with ``renderer`` (square, any size)."""
    vertices, _ = standardised(model)
    renderer.set_scene([Instance(vertices, model.faces, np.tile(GREY, (len(model.faces), 1)), 1)])
    intr = standard_intrinsics(renderer.width)
    out = {}
    for name, azimuth in (("front", 0.0), ("side", 90.0)):
        r = renderer.render(viewpoint_pose(azimuth, 0.0, STANDARD_DISTANCE), intr, STANDARD_LIGHT)
        out[name] = np.asarray(r.rgb.mean(axis=2), dtype=np.uint8)
        out[f"{name}_mask"] = r.silhouette
    return StandardViews(**out)


def hog(image: np.ndarray) -> np.ndarray:
    """HOG descriptor (D,) float32 of a square uint8 image resized to the HOG window.

    Dalal and Triggs's layout: centred [-1, 0, 1] gradients, unsigned orientations in ``bins``
    bins over 0..180 degrees, each pixel voting its magnitude into its two nearest bins; cells of
    ``cell`` px; blocks of ``block`` px moved by ``stride`` px, each L2-Hys normalised (L2, clip
    at 0.2, L2 again). OpenCV 5's headless wheel no longer ships ``HOGDescriptor`` and
    scikit-image is not among the locked packages, so it is computed here.
    """
    import cv2

    p = HOG_PARAMS
    win, cell, bins = p["window"], p["cell"], p["bins"]
    img = np.asarray(image, dtype=np.float32)
    if img.shape != (win, win):
        img = cv2.resize(img, (win, win), interpolation=cv2.INTER_AREA)
    gx = np.zeros_like(img)
    gy = np.zeros_like(img)
    gx[:, 1:-1] = img[:, 2:] - img[:, :-2]
    gy[1:-1, :] = img[2:, :] - img[:-2, :]
    magnitude = np.hypot(gx, gy)
    angle = np.degrees(np.arctan2(gy, gx)) % 180.0
    position = angle / (180.0 / bins) - 0.5
    low = np.floor(position).astype(int)
    share_high = position - low
    n_cells = win // cell
    hist = np.zeros((n_cells, n_cells, bins), dtype=np.float64)
    rows, cols = np.indices(img.shape)
    cell_r, cell_c = rows // cell, cols // cell
    for b, weight in ((low % bins, 1.0 - share_high), ((low + 1) % bins, share_high)):
        np.add.at(hist, (cell_r, cell_c, b), magnitude * weight)
    per_block = p["block"] // cell
    step = p["stride"] // cell
    blocks = []
    for r in range(0, n_cells - per_block + 1, step):
        for c in range(0, n_cells - per_block + 1, step):
            v = hist[r:r + per_block, c:c + per_block].ravel()
            v = v / np.sqrt(np.sum(v ** 2) + 1e-6)
            v = np.minimum(v, 0.2)
            blocks.append(v / np.sqrt(np.sum(v ** 2) + 1e-6))
    return np.concatenate(blocks).astype(np.float32)


def view_descriptor(views: StandardViews) -> np.ndarray:
    """The two views' HOG, concatenated, (2 D,) float32."""
    return np.concatenate([hog(views.front), hog(views.side)])


def medoid_index(descriptors: np.ndarray) -> int:
    """Index of the row of ``descriptors`` (N, D) with the least mean L2 distance to the rows."""
    d = np.asarray(descriptors, dtype=np.float64)
    sq = np.sum(d ** 2, axis=1)
    dist = np.sqrt(np.maximum(sq[:, None] + sq[None, :] - 2 * d @ d.T, 0.0))
    return int(np.argmin(dist.mean(axis=1)))
