"""The data of Sec. 4.4 on the vehicle world: the turntable views at the study's size, the
family CADs, their 2.5-D sketches, and the seeds of the image-completion network.

* Views: every turntable render of the world (``novelview/<split>/``), resized to ``S`` pixels
  (``cv2.INTER_AREA``), with its 12 keypoints (``_truth/keypoints.csv``, all of them: the
  projections of the true model, as the thesis takes ground truth keypoints, l.1405), model,
  family, split and view (azimuth, elevation, distance as a multiple of the model's length).
* CADs: each family's medoid (notebook 11's, outside every split) is its CAD, the stand-in for
  the Pascal3D+ CAD that "best resembles" a car (l.1457); any other model can be chosen for
  shape transfer.
* Sketches (Eq. 4.22): the CAD's surface normals rendered by pyvista from a view
  (:class:`vehicles.scenes.render.Renderer`, camera frame, 0 on the background).
* Seeds (Fig. 4.25): the ICN's 21 input channels, the sketch at the destination, the
  appearance prior (:func:`.geometry.central_crop`) and the five planes' patches, warped to the
  destination (inference) or warped to another view and back (training).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
import pandas as pd

from ..meshes.model import KEYPOINT_NAMES, VehicleModel
from ..scenes.camera import Intrinsics
from ..scenes.render import Instance, Lighting, Renderer
from . import geometry as geo

#: White in the networks' colour space (OpenCV LAB of RGB white, scaled to [-1, 1]).
WHITE_LAB = np.array([255.0, 128.0, 128.0], np.float32) / 127.5 - 1.0


def to_lab(rgb: np.ndarray) -> np.ndarray:
    """uint8 RGB ``(..., S, S, 3)`` -> float32 LAB in [-1, 1] (OpenCV's 8-bit LAB / 127.5 - 1)."""
    flat = np.asarray(rgb, np.uint8).reshape(-1, *rgb.shape[-3:])
    lab = np.stack([cv2.cvtColor(im, cv2.COLOR_RGB2LAB) for im in flat])
    return (lab.astype(np.float32) / 127.5 - 1.0).reshape(rgb.shape)


def from_lab(lab: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_lab`: float LAB in [-1, 1] -> uint8 RGB."""
    flat = np.asarray(lab, np.float32).reshape(-1, *lab.shape[-3:])
    q = np.clip(np.round((flat + 1.0) * 127.5), 0, 255).astype(np.uint8)
    rgb = np.stack([cv2.cvtColor(im, cv2.COLOR_LAB2RGB) for im in q])
    return rgb.reshape(lab.shape)


@dataclass
class Views:
    """Turntable views (module docstring); arrays aligned on the first axis.

    Attributes:
        images: ``(N, S, S, 3)`` uint8 RGB.
        keypoints: ``(N, 12, 2)`` pixels at ``S``.
        model_id, family, split: per view.
        azimuth, elevation: degrees (Pascal convention).
        factor: camera distance over the model's length.
    """

    images: np.ndarray
    keypoints: np.ndarray
    model_id: np.ndarray
    family: np.ndarray
    split: np.ndarray
    azimuth: np.ndarray
    elevation: np.ndarray
    factor: np.ndarray

    def __len__(self) -> int:
        return len(self.images)

    def subset(self, idx: np.ndarray) -> Views:
        return Views(*(getattr(self, f)[idx] for f in self.__dataclass_fields__))

    def view(self, i: int) -> tuple[float, float, float]:
        return float(self.azimuth[i]), float(self.elevation[i]), float(self.factor[i])

    def find(self, model_id: int, azimuth: float, elevation: float) -> int:
        """Index of a model's view (-1 when the world has none)."""
        hit = np.flatnonzero((self.model_id == model_id) & np.isclose(self.azimuth, azimuth)
                             & np.isclose(self.elevation, elevation))
        return int(hit[0]) if len(hit) else -1


def intrinsics(world, size: int) -> Intrinsics:
    """The turntable rig's camera scaled to ``size`` pixels."""
    rig = world.settings.turntable
    return Intrinsics.centred(size, size, rig.focal_px * size / rig.image_size)


def load_views(world, size: int) -> Views:
    """Every turntable view of ``world`` at ``size`` pixels (module docstring)."""
    table = world.turntable_views.reset_index(drop=True)
    rig_size = world.settings.turntable.image_size
    kp = world.keypoints[world.keypoints["rig"] == "novelview"]
    u = kp.pivot(index="image", columns="keypoint", values="u")[list(KEYPOINT_NAMES)]
    v = kp.pivot(index="image", columns="keypoint", values="v")[list(KEYPOINT_NAMES)]
    images = []
    stems = [name.split("/")[-1][:-4] for name in table["image"]]
    for name in table["image"]:
        path = world.root / "novelview" / name
        bgr = cv2.imread(str(path))
        if bgr is None:
            raise FileNotFoundError(f"{path}: turntable image missing or unreadable")
        rgb = bgr[..., ::-1]
        if rgb.shape[0] != size:
            rgb = cv2.resize(rgb, (size, size), interpolation=cv2.INTER_AREA)
        images.append(rgb)
    points = np.stack([u.loc[stems].to_numpy(), v.loc[stems].to_numpy()], axis=-1) \
        * size / rig_size
    lengths = world.models.set_index("model_id")["length_m"]
    families = world.models.set_index("model_id")["family"]
    ids = table["model_id"].to_numpy()
    return Views(images=np.stack(images), keypoints=points.astype(np.float64),
                 model_id=ids, family=families.loc[ids].to_numpy().astype(str),
                 split=table["split"].to_numpy().astype(str),
                 azimuth=table["azimuth"].to_numpy(float),
                 elevation=table["elevation"].to_numpy(float),
                 factor=np.round(table["distance"].to_numpy(float)
                                 / lengths.loc[ids].to_numpy(), 6))


@dataclass(frozen=True)
class Cad:
    """A CAD as the warping sees it.

    Attributes:
        model: the vehicle model.
        length: metres (what its views' distances multiply).
        centre: (3,) its bounding-box centre (what its views look at).
    """

    model: VehicleModel
    length: float
    centre: np.ndarray
    _visible: dict = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def of(cls, model: VehicleModel) -> Cad:
        length, centre = geo.cad_frame(model.keypoints, model.vertices)
        return cls(model, length, centre)

    def keypoints(self, view: tuple[float, float, float], intr: Intrinsics) -> np.ndarray:
        """Eq. 4.18: ``(12, 2)`` its keypoints in ``view``."""
        return geo.project_keypoints(self.model.keypoints, view, self.length, self.centre, intr)

    def visible(self, view: tuple[float, float, float], intr: Intrinsics) -> np.ndarray:
        """``(P,)`` the visibility model's verdict on every plane, with the CAD's z-buffer
        rendered at ``view`` (remembered per view and camera)."""
        key = (tuple(round(float(v), 6) for v in view), intr)
        if key not in self._visible:
            depth = _depth_renderer(intr).depth(self, view)
            self._visible[key] = geo.visible_planes(self.model.keypoints, view, self.length,
                                                    self.centre, intr, depth=depth)
        return self._visible[key]


class _DepthRenderer:
    """One off-screen window per camera for the visibility model's z-buffers."""

    def __init__(self, intr: Intrinsics):
        self.intr = intr
        self.renderer = Renderer(intr.width, intr.height)
        self.current: int | None = None

    def depth(self, cad: Cad, view: tuple[float, float, float]) -> np.ndarray:
        if self.current != cad.model.model_id:
            m = cad.model
            self.renderer.set_scene([Instance(m.vertices, m.faces, m.face_colours(), 1)])
            self.current = m.model_id
        return self.renderer.render(geo.view_pose(view, cad.length, cad.centre), self.intr,
                                    near=0.5, far=500.0, normals=False).depth


_DEPTH: dict[Intrinsics, _DepthRenderer] = {}


def _depth_renderer(intr: Intrinsics) -> _DepthRenderer:
    if intr not in _DEPTH:
        _DEPTH[intr] = _DepthRenderer(intr)
    return _DEPTH[intr]


def family_cads(world) -> dict[str, Cad]:
    """Family -> its medoid as the CAD."""
    return {family: Cad.of(world.model(mid)) for family, mid in world.medoids.items()}


class SketchRenderer:
    """pyvista renders of CADs at ``size`` pixels: the 2.5-D sketch (normals) and, for the
    figures, lit RGB; one model in the scene at a time."""

    def __init__(self, intr: Intrinsics):
        self.intr = intr
        self.renderer = Renderer(intr.width, intr.height, background=(1.0, 1.0, 1.0))
        self._current: int | None = None

    def close(self) -> None:
        self.renderer.close()

    def __enter__(self) -> SketchRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _scene(self, cad: Cad) -> None:
        if self._current != cad.model.model_id:
            m = cad.model
            self.renderer.set_scene([Instance(m.vertices, m.faces, m.face_colours(), 1)])
            self._current = m.model_id

    def sketch(self, cad: Cad, view: tuple[float, float, float]) -> np.ndarray:
        """``(S, S, 3)`` float32 camera-frame normals in [-1, 1], 0 on the background."""
        self._scene(cad)
        out = self.renderer.render(geo.view_pose(view, cad.length, cad.centre), self.intr,
                                   near=0.5, far=500.0)
        return np.where(out.silhouette[..., None], out.normals, 0).astype(np.float32)

    def rgb(self, cad: Cad, view: tuple[float, float, float], light: Lighting | None = None
            ) -> np.ndarray:
        """``(S, S, 3)`` uint8: the model rendered as the world renders it (for figures)."""
        self._scene(cad)
        return self.renderer.render(geo.view_pose(view, cad.length, cad.centre), self.intr,
                                    light or Lighting(), near=0.5, far=500.0, normals=False).rgb


def sketches(cads: dict[str, Cad], requests: pd.DataFrame, intr: Intrinsics) -> np.ndarray:
    """``(N, S, S, 3)`` the sketch of every request (``cad`` or ``family``: a key of ``cads``;
    ``azimuth, elevation, factor``), each distinct one rendered once."""
    which = requests["cad"] if "cad" in requests else requests["family"]
    keys = list(zip(which, requests["azimuth"], requests["elevation"], requests["factor"],
                    strict=True))
    done: dict[tuple, np.ndarray] = {}
    with SketchRenderer(intr) as r:
        for key in sorted(set(keys), key=str):
            done[key] = r.sketch(cads[key[0]], (float(key[1]), float(key[2]), float(key[3])))
    return np.stack([done[k] for k in keys]) if keys else np.zeros(
        (0, intr.height, intr.width, 3), np.float32)


def image_silhouette(images: np.ndarray) -> np.ndarray:
    """bool ``(..., S, S)``: the vehicle in renders on white (any channel under 250)."""
    return np.any(np.asarray(images) < 250, axis=-1)


def retrieve_cads(views: Views, sources: np.ndarray, pool: np.ndarray) -> np.ndarray:
    """For each source view, the model of ``pool`` (view indices) whose view from the same
    viewpoint overlaps the source's silhouette most (IoU): the CAD "that best resembles" the
    input (l.1457), found from the source image alone.

    Returns:
        ``(len(sources),)`` model ids (-1 where the pool has no view from that viewpoint).
    """
    sil = image_silhouette(views.images)
    out = np.full(len(sources), -1)
    for k, i in enumerate(sources):
        same = pool[np.isclose(views.azimuth[pool], views.azimuth[i])
                    & np.isclose(views.elevation[pool], views.elevation[i])
                    & np.isclose(views.factor[pool], views.factor[i])
                    & (views.model_id[pool] != views.model_id[i])]
        if len(same) == 0:
            continue
        inter = (sil[same] & sil[i]).sum(axis=(1, 2))
        union = (sil[same] | sil[i]).sum(axis=(1, 2))
        out[k] = int(views.model_id[same[np.argmax(inter / np.maximum(union, 1))]])
    return out


def silhouette(sketch: np.ndarray) -> np.ndarray:
    """bool ``(..., S, S)``: where a sketch shows the CAD."""
    return np.any(sketch != 0, axis=-1)


@dataclass(frozen=True)
class Ablation:
    """Which seeds the ICN gets (the ablations of Fig. 4.27).

    Attributes:
        sketch: the 2.5-D sketch (else zeros, and the output is not masked by it).
        prior: the appearance prior (else zeros).
        symmetry: carry hidden left / right planes onto their mirror.
        dewarp: train on patches warped to another view and back (else on the source's own).
    """

    sketch: bool = True
    prior: bool = True
    symmetry: bool = True
    dewarp: bool = True


def seed(image_lab: np.ndarray, src_kp: np.ndarray, cad: Cad, src_view: tuple, dst_view: tuple,
         sketch: np.ndarray, intr: Intrinsics, *, dewarp: bool, ablation: Ablation | None = None,
         dst_cad: Cad | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The ICN's input for one example.

    Args:
        image_lab: ``(S, S, 3)`` the source image in LAB [-1, 1].
        src_kp: ``(12, 2)`` its keypoints.
        cad: the CAD whose keypoints and visibility place the destination.
        src_view, dst_view: (azimuth, elevation, factor).
        sketch: ``(S, S, 3)`` the CAD's sketch at the view the output is to show (the
            destination at inference, the source in training).
        dewarp: warp to ``dst_view`` and back into the source (training, Eq. 4.20); else warp
            to ``dst_view`` (inference, Eq. 4.19).
        dst_cad: the CAD of the destination (shape transfer, Fig. 4.35); default ``cad``.
    Returns:
        ``(21, S, S)`` float32 input and ``(P, S, S)`` bool masks of the patches.
    """
    s = image_lab.shape[0]
    ablation = ablation or Ablation()
    dst_cad = dst_cad or cad
    dst_kp = dst_cad.keypoints(dst_view, intr)
    if dewarp and not ablation.dewarp:  # the No-dewarp ablation: the source's own patches
        masks = geo.plane_masks(src_kp, s) & cad.visible(src_view, intr)[:, None, None]
        patches = np.where(masks[..., None], image_lab[None], 0).astype(np.float32)
    else:
        carries = geo.plan_carries(src_kp, dst_kp, cad.visible(src_view, intr),
                                   dst_cad.visible(dst_view, intr), symmetry=ablation.symmetry)
        if dewarp:
            patches, masks = geo.dewarp_patches(image_lab, src_kp, carries)
        else:
            patches, masks = geo.warp_patches(image_lab, src_kp, carries, s)
    prior = geo.central_crop(image_lab) if ablation.prior else np.zeros_like(image_lab)
    sk = sketch if ablation.sketch else np.zeros_like(sketch)
    x = np.concatenate([sk, prior, patches.transpose(0, 3, 1, 2).reshape(-1, s, s)
                        .transpose(1, 2, 0)], axis=2)
    return np.ascontiguousarray(x.transpose(2, 0, 1), np.float32), masks
