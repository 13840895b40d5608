"""The geometric half of Warp and Learn (Sec. 4.4.2): planar patches from 2-D keypoints, the
appearance prior, the visibility model, and the symmetry-aware homographies that carry each
patch from a source view to a destination view (and back, for the self-supervised training).

Conventions: images ``(S, S, C)``, pixel coordinates ``(u, v)`` continuous (pixel (r, c)
covers ``c <= u < c + 1``, as :mod:`vehicles.scenes.camera`); keypoints ``(12, 2)`` in
:data:`vehicles.meshes.KEYPOINT_NAMES` order; a *view* of a CAD is ``(azimuth, elevation,
distance factor)`` in degrees and multiples of the CAD's length, its camera on a sphere around
the CAD's bounding-box centre (the turntable rig's, :class:`vehicles.scenes.rigs.TurntableRig`).

* Patches (Eq. 4.16): each plane of :data:`vehicles.meshes.PLANES` rasterised by
  ``cv2.fillPoly`` over its keypoints **in the listed order** (the original code's rule; for
  the convex faces of the world it equals the convex hull).
* Visibility (the original code's tables, with the thesis's z-buffer, l.1447): a plane is
  visible from a view when it faces the camera and its area, counted over the pixels where the
  CAD's render shows it (not hidden by another part), exceeds :data:`VISIBLE_SHARE` of its
  largest projected area over a grid of views at the same distance.
* Warping (Eq. 4.19): one least-squares homography per plane (``cv2.findHomography``, method 0)
  from its source to its destination keypoints, applied by ``cv2.warpPerspective``.
* Symmetry: a plane visible in the source but hidden in the destination is carried onto its
  mirror plane (:data:`vehicles.meshes.PLANE_MIRROR`) when that one is visible there, each
  keypoint to its mirror (:data:`vehicles.meshes.KEYPOINT_MIRROR`); hidden in the source, or
  with neither side visible in the destination, it is dropped.
* Dewarping (Eq. 4.20): the warped patch brought back by the inverse homography.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from ..meshes.model import KEYPOINT_MIRROR, PLANE_MIRROR, PLANES, plane_indices
from ..scenes.camera import Intrinsics, project, viewpoint_pose

#: The planes, in the order of the network's input channels.
PLANE_NAMES: tuple[str, ...] = tuple(PLANES)
#: A plane is visible when its projected area exceeds this share of its largest (original code).
VISIBLE_SHARE: float = 0.15
#: Side of the appearance prior's crop as a share of the image side (thesis l.1465: 10%).
CROP_SHARE: float = 0.10
#: Views of the visibility tables' grid (degrees): azimuth and elevation steps.
TABLE_AZ_STEP, TABLE_EL_STEP = 10.0, 10.0


def plane_masks(keypoints: np.ndarray, size: int) -> np.ndarray:
    """``(P, S, S)`` bool: each plane of :data:`PLANE_NAMES` filled over its keypoints in
    drawing order (``cv2.fillPoly``)."""
    out = np.zeros((len(PLANE_NAMES), size, size), np.uint8)
    for p, name in enumerate(PLANE_NAMES):
        pts = np.asarray(keypoints, np.float64)[plane_indices(name)]
        if not np.all(np.isfinite(pts)):
            continue
        poly = np.round((pts - 0.5) * 16).astype(np.int32)  # pixel centres, 4 fractional bits
        cv2.fillPoly(out[p], [poly], 1, lineType=cv2.LINE_8, shift=4)
    return out.astype(bool)


def central_crop(image: np.ndarray, share: float = CROP_SHARE) -> np.ndarray:
    """The appearance prior (l.1465): the central square of side ``share`` of the image, resized
    back to the image's size (nearest neighbour keeps it blocky, bilinear would too little)."""
    s = image.shape[0]
    side = max(1, int(round(share * s)))
    lo = (s - side) // 2
    crop = image[lo:lo + side, lo:lo + side]
    return cv2.resize(crop, (image.shape[1], s), interpolation=cv2.INTER_LINEAR)


# --------------------------------------------------------------------------------------------
# the CAD's views and visibility


def cad_frame(keypoints_3d: np.ndarray, vertices: np.ndarray) -> tuple[float, np.ndarray]:
    """(length in metres, (3,) bounding-box centre) of a CAD: what its views are placed by."""
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    return float(hi[0] - lo[0]), (lo + hi) / 2


def view_pose(view: tuple[float, float, float], length: float, centre: np.ndarray) -> np.ndarray:
    """(4, 4) camera pose of ``view`` (azimuth, elevation, distance factor) of a CAD."""
    az, el, factor = view
    return viewpoint_pose(az, el, factor * length, centre)


def project_keypoints(keypoints_3d: np.ndarray, view: tuple[float, float, float], length: float,
                      centre: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Eq. 4.18: ``(12, 2)`` pixel coordinates of the CAD's 3-D keypoints from ``view``."""
    uv, _ = project(keypoints_3d, view_pose(view, length, centre), intr)
    return uv


def polygon_area(points: np.ndarray) -> float:
    """Signed shoelace area (pixels^2) of a polygon ``(K, 2)``; positive when it runs clockwise
    in the image (v down), i.e. counter-clockwise as seen by a viewer with y up."""
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _plane_normal(points: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Unit normal of a 3-D polygon (Newell's method), pointing away from ``centre``."""
    n = np.zeros(3)
    for a, b in zip(points, np.roll(points, -1, axis=0), strict=True):
        n += np.array([(a[1] - b[1]) * (a[2] + b[2]), (a[2] - b[2]) * (a[0] + b[0]),
                       (a[0] - b[0]) * (a[1] + b[1])])
    n /= max(np.linalg.norm(n), 1e-12)
    return n if np.dot(n, points.mean(axis=0) - centre) >= 0 else -n


def projected_areas(keypoints_3d: np.ndarray, view: tuple[float, float, float], length: float,
                    centre: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """``(P,)`` projected area (pixels^2) of every plane from ``view``; 0 for a plane that turns
    its back to the camera."""
    pose = view_pose(view, length, centre)
    uv, _ = project(keypoints_3d, pose, intr)
    out = np.zeros(len(PLANE_NAMES))
    for p, name in enumerate(PLANE_NAMES):
        idx = plane_indices(name)
        pts3 = keypoints_3d[idx]
        normal = _plane_normal(pts3, centre)
        if np.dot(normal, pose[:3, 3] - pts3.mean(axis=0)) > 0:
            out[p] = abs(polygon_area(uv[idx]))
    return out


@lru_cache(maxsize=256)
def _max_areas(kp_bytes: bytes, length: float, centre: tuple[float, ...], factor: float,
               intr: Intrinsics) -> np.ndarray:
    kp = np.frombuffer(kp_bytes, np.float64).reshape(-1, 3)
    best = np.zeros(len(PLANE_NAMES))
    for el in np.arange(0.0, 90.0 + 1e-9, TABLE_EL_STEP):
        for az in np.arange(0.0, 360.0, TABLE_AZ_STEP):
            best = np.maximum(best, projected_areas(kp, (az, el, factor), length,
                                                    np.array(centre), intr))
    return best


def unoccluded_areas(keypoints_3d: np.ndarray, view: tuple[float, float, float], length: float,
                     centre: np.ndarray, intr: Intrinsics, depth: np.ndarray,
                     tolerance: float = 0.03) -> np.ndarray:
    """``(P,)`` pixels of every plane's polygon where the rendered surface is the plane: the
    depth of the pixel ray's intersection with the plane within ``tolerance`` (a share of the
    CAD's length) of the z-buffer ``depth`` ``(S, S)`` (metres along the optical axis, NaN on
    the background); 0 for a plane that turns its back to the camera."""
    from ..scenes.camera import extrinsics

    pose = view_pose(view, length, centre)
    ext = extrinsics(pose)
    uv, _ = project(keypoints_3d, pose, intr)
    s = depth.shape[0]
    masks = plane_masks(uv, s)
    cols, rows = np.meshgrid(np.arange(s) + 0.5, np.arange(s) + 0.5)
    rays = np.stack([(cols - intr.cx) / intr.fx, (rows - intr.cy) / intr.fy, np.ones_like(cols)],
                    axis=-1)
    out = np.zeros(len(PLANE_NAMES))
    for p, name in enumerate(PLANE_NAMES):
        pts3 = keypoints_3d[plane_indices(name)]
        normal = _plane_normal(pts3, centre)
        if np.dot(normal, pose[:3, 3] - pts3.mean(axis=0)) <= 0 or not masks[p].any():
            continue
        n_c = ext[:, :3] @ normal
        p_c = ext[:, :3] @ pts3.mean(axis=0) + ext[:, 3]
        denom = rays[masks[p]] @ n_c
        t = np.dot(n_c, p_c) / np.where(np.abs(denom) < 1e-12, 1e-12, denom)
        d = depth[masks[p]]
        out[p] = float(np.sum(np.abs(t - d) < tolerance * length))
    return out


def visible_planes(keypoints_3d: np.ndarray, view: tuple[float, float, float], length: float,
                   centre: np.ndarray, intr: Intrinsics, share: float = VISIBLE_SHARE,
                   depth: np.ndarray | None = None) -> np.ndarray:
    """``(P,)`` bool: the visibility model (module docstring). The largest areas come from a
    grid of views (azimuth every 10 degrees, elevation 0-90 every 10) at ``view``'s distance.
    With the CAD's z-buffer ``depth`` at ``view`` (the thesis's ray-cast test), a plane's area
    counts only the pixels where the CAD shows that plane (:func:`unoccluded_areas`); without,
    the whole projected polygon."""
    kp = np.ascontiguousarray(keypoints_3d, np.float64)
    top = _max_areas(kp.tobytes(), float(length), tuple(float(c) for c in centre),
                     float(view[2]), intr)
    if depth is None:
        areas = projected_areas(kp, view, length, centre, intr)
    else:
        areas = unoccluded_areas(kp, view, length, centre, intr, depth)
    return areas > share * np.maximum(top, 1e-12)


# --------------------------------------------------------------------------------------------
# warping


def mirror_points(plane: str) -> list[int]:
    """Keypoint indices of the mirror of ``plane`` matching, one to one, the keypoints of
    ``plane`` in drawing order (left_front_wheel -> right_front_wheel, ...)."""
    return [KEYPOINT_MIRROR[i] for i in plane_indices(plane)]


@dataclass(frozen=True)
class Carry:
    """How one source plane reaches the destination.

    Attributes:
        plane: the source plane.
        target: the plane it lands on (itself, or its mirror), None when dropped.
        homography: (3, 3) source -> destination pixels, None when dropped.
    """

    plane: str
    target: str | None
    homography: np.ndarray | None


def homography(src: np.ndarray, dst: np.ndarray) -> np.ndarray | None:
    """Least-squares homography (``cv2.findHomography``, all points, method 0) from ``src`` to
    ``dst`` ``(K, 2)`` (continuous pixel coordinates), expressed in OpenCV's pixel-centre
    coordinates (``u - 0.5``) so that ``cv2.warpPerspective`` applies it as is; None when
    degenerate (fewer than 4 finite points, or a singular fit)."""
    ok = np.all(np.isfinite(src), axis=1) & np.all(np.isfinite(dst), axis=1)
    if ok.sum() < 4:
        return None
    h, _ = cv2.findHomography(src[ok].astype(np.float64) - 0.5,
                              dst[ok].astype(np.float64) - 0.5, 0)
    if h is None or not np.all(np.isfinite(h)) or abs(np.linalg.det(h)) < 1e-12:
        return None
    return h


def plan_carries(src_kp: np.ndarray, dst_kp: np.ndarray, src_visible: np.ndarray,
                 dst_visible: np.ndarray, *, symmetry: bool = True) -> list[Carry]:
    """The symmetry-aware rule (module docstring) for every plane of :data:`PLANE_NAMES`.

    Args:
        src_kp, dst_kp: ``(12, 2)`` keypoints in the source and destination images.
        src_visible, dst_visible: ``(P,)`` the visibility model's verdicts.
        symmetry: carry a hidden left / right plane onto its visible mirror.
    """
    out = []
    for p, name in enumerate(PLANE_NAMES):
        target, idx_dst = None, None
        if src_visible[p]:
            if dst_visible[p]:
                target, idx_dst = name, plane_indices(name)
            elif symmetry and PLANE_MIRROR[name] != name:
                m = PLANE_NAMES.index(PLANE_MIRROR[name])
                if dst_visible[m]:
                    target, idx_dst = PLANE_MIRROR[name], mirror_points(name)
        h = None
        if target is not None:
            h = homography(src_kp[plane_indices(name)], dst_kp[idx_dst])
            if h is None:
                target = None
        out.append(Carry(name, target, h))
    return out


def warp_patches(image: np.ndarray, src_kp: np.ndarray, carries: list[Carry], size: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 4.19: every carried patch in the destination image.

    Args:
        image: ``(S, S, C)`` float32 source image.
        carries: :func:`plan_carries`' rules.
    Returns:
        patches ``(P, size, size, C)`` float32 (zero outside each patch; indexed by the plane
        they land on) and masks ``(P, size, size)`` bool.
    """
    masks_src = plane_masks(src_kp, image.shape[0])
    c = image.shape[2]
    patches = np.zeros((len(PLANE_NAMES), size, size, c), np.float32)
    masks = np.zeros((len(PLANE_NAMES), size, size), bool)
    for p, carry in enumerate(carries):
        if carry.target is None:
            continue
        q = PLANE_NAMES.index(carry.target)
        src = np.where(masks_src[p][..., None], image, 0).astype(np.float32)
        warped = cv2.warpPerspective(src, carry.homography, (size, size), flags=cv2.INTER_LINEAR,
                                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        m = cv2.warpPerspective(masks_src[p].astype(np.float32), carry.homography, (size, size),
                                flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT) > 0.5
        if warped.ndim == 2:
            warped = warped[..., None]
        keep = m & ~masks[q]
        patches[q][keep] = warped[keep]
        masks[q] |= m
    return patches, masks


def dewarp_patches(image: np.ndarray, src_kp: np.ndarray, carries: list[Carry]
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 4.20: each patch warped by its homography and brought back by the inverse, in the
    source image (each at its own source plane's channel); dropped planes are zero."""
    s = image.shape[0]
    masks_src = plane_masks(src_kp, s)
    c = image.shape[2]
    patches = np.zeros((len(PLANE_NAMES), s, s, c), np.float32)
    masks = np.zeros((len(PLANE_NAMES), s, s), bool)
    for p, carry in enumerate(carries):
        if carry.target is None:
            continue
        src = np.where(masks_src[p][..., None], image, 0).astype(np.float32)
        fwd = cv2.warpPerspective(src, carry.homography, (s, s), flags=cv2.INTER_LINEAR)
        mf = cv2.warpPerspective(masks_src[p].astype(np.float32), carry.homography, (s, s),
                                 flags=cv2.INTER_LINEAR)
        inv = np.linalg.inv(carry.homography)
        back = cv2.warpPerspective(fwd, inv, (s, s), flags=cv2.INTER_LINEAR)
        mb = cv2.warpPerspective(mf, inv, (s, s), flags=cv2.INTER_LINEAR) > 0.5
        if back.ndim == 2:
            back = back[..., None]
        patches[p][mb] = back[mb]
        masks[p] = mb
    return patches, masks


def composite(patches: np.ndarray, masks: np.ndarray, background: np.ndarray) -> np.ndarray:
    """The warped patches alone (the pure-geometry competitor): patches painted in plane order
    over ``background`` ``(S, S, C)``."""
    out = background.astype(np.float32).copy()
    for p in range(len(patches)):
        out[masks[p]] = patches[p][masks[p]]
    return out
