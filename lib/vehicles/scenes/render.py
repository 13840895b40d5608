"""Off-screen rendering through pyvista (VTK): RGB and the aligned truth images.

One :class:`Renderer` holds one off-screen window of a fixed size. Its scene is a list of
:class:`Instance` (a mesh placed in the world, with its face colours and an instance number);
each :meth:`Renderer.render` draws the scene from one camera in three passes over the same
geometry:

* **RGB**: the face colours, lit by one directional "sun" and an ambient term
  (:class:`Lighting`, drawn per sample), on a flat background;
* **instances**: every face coloured by its instance number (24-bit, lighting off, no
  anti-aliasing), decoded to an integer image (0: background); the depth buffer of this pass gives
  the **depth** image (metres along the optical axis, NaN on the background);
* **normals**: every face coloured by its world normal ``(n + 1) / 2``, decoded and turned into
  the camera frame (x right, y down, z forward), zero on the background.

Keypoint visibility is the z-buffer test of :func:`keypoint_visibility`.

Headless: :func:`configure_headless` (run on import) picks VTK's EGL window when no X display is
set, so a bare machine with Mesa's EGL (Debian ``libegl1``) renders without an X server, and it
sends VTK's log to stderr only from errors up, so that the "bad X server connection" warning VTK
prints while probing for a display never reaches a report.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from .camera import BLENDER_TO_IMAGE, Intrinsics, project


def configure_headless() -> None:
    """Choose EGL when there is no display and keep VTK's warnings off stderr (idempotent)."""
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import vtk

    vtk.vtkObject.GlobalWarningDisplayOff()
    vtk.vtkLogger.SetStderrVerbosity(vtk.vtkLogger.VERBOSITY_ERROR)


configure_headless()


def import_pyvista():
    """pyvista, imported without the ``TqdmWarning`` its download helper (pooch, through
    ``tqdm.auto``) prints in a kernel that has no ipywidgets."""
    import warnings

    with warnings.catch_warnings():
        try:
            from tqdm import TqdmWarning
        except ImportError:  # pragma: no cover - tqdm is locked
            TqdmWarning = Warning  # noqa: N806
        warnings.simplefilter("ignore", TqdmWarning)
        import pyvista
    return pyvista


@dataclass(frozen=True)
class Lighting:
    """Light of one RGB sample.

    Attributes:
        sun_azimuth_deg, sun_elevation_deg: direction the sun shines from (world frame).
        sun_intensity: the directional light's intensity (0..1.5).
        ambient: share of each face's colour lit regardless of direction (0..1).
    """

    sun_azimuth_deg: float = 45.0
    sun_elevation_deg: float = 50.0
    sun_intensity: float = 1.0
    ambient: float = 0.35

    @classmethod
    def draw(cls, rng: np.random.Generator) -> Lighting:
        """A random daylight: sun anywhere above 15 degrees, intensity and ambient varied."""
        return cls(float(rng.uniform(0, 360)), float(rng.uniform(15, 80)),
                   float(rng.uniform(0.6, 1.2)), float(rng.uniform(0.2, 0.5)))

    def direction(self) -> np.ndarray:
        """(3,) unit vector from the scene towards the sun."""
        a, e = np.radians(self.sun_azimuth_deg), np.radians(self.sun_elevation_deg)
        return np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


@dataclass(frozen=True)
class Instance:
    """A mesh placed in the world.

    Attributes:
        vertices: (V, 3) world coordinates.
        faces: (F, 3) vertex indices, outward.
        face_rgb: (F, 3) uint8 colours of the RGB pass.
        number: instance number written in the instance image (>= 1).
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_rgb: np.ndarray
    number: int


@dataclass(frozen=True)
class RenderOutput:
    """One camera's images, all (H, W[, C]) and aligned pixel for pixel.

    Attributes:
        rgb: uint8 (H, W, 3).
        instance: int32 (H, W), the instance number, 0 on the background.
        depth: float32 (H, W), distance along the optical axis, NaN on the background.
        normals: float32 (H, W, 3), unit surface normal in the camera frame (x right, y down,
            z forward), 0 on the background.
    """

    rgb: np.ndarray
    instance: np.ndarray
    depth: np.ndarray
    normals: np.ndarray

    @property
    def silhouette(self) -> np.ndarray:
        """bool (H, W): any instance."""
        return self.instance > 0


def _number_rgb(number: int) -> np.ndarray:
    return np.array([(number >> 16) & 255, (number >> 8) & 255, number & 255], dtype=np.uint8)


class Renderer:
    """An off-screen pyvista window of ``width`` x ``height`` pixels (see the module docstring).

    Args:
        background: RGB (0..1) of the RGB pass's background.
    """

    def __init__(self, width: int, height: int, *, background: tuple[float, float, float]
                 = (1.0, 1.0, 1.0)):
        pv = import_pyvista()
        self.width, self.height = int(width), int(height)
        self.background = background
        self._pv = pv
        self.plotter = pv.Plotter(off_screen=True, window_size=(self.width, self.height),
                                  lighting="none")
        self.plotter.disable_anti_aliasing()
        self._actors: list[dict[str, object]] = []
        self._hidden = set()
        self._moved = set()
        import vtk

        self._window = self.plotter.ren_win
        self._renderer = self.plotter.renderer
        self._window.SetMultiSamples(0)
        self._light = vtk.vtkLight()
        self._light.SetLightTypeToSceneLight()
        self._light.SetPositional(False)
        self._renderer.AddLight(self._light)
        self._renderer.SetAutomaticLightCreation(False)
        self._pixels = vtk.vtkUnsignedCharArray()
        self._zbuffer = vtk.vtkFloatArray()

    def close(self) -> None:
        self.plotter.close()

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def set_scene(self, instances: list[Instance]) -> None:
        """Replace the scene's meshes."""
        pv = self._pv
        for actors in self._actors:
            for actor in actors.values():
                self.plotter.remove_actor(actor)
        self._actors = []
        self._hidden: set[int] = set()
        self._moved: set[int] = set()
        for inst in instances:
            faces = np.asarray(inst.faces, dtype=np.int64)
            cells = np.column_stack([np.full(len(faces), 3), faces]).ravel()
            verts = np.asarray(inst.vertices, dtype=np.float64)
            mesh = pv.PolyData(verts, cells)
            tri = verts[faces]
            n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
            passes = {
                "rgb": np.asarray(inst.face_rgb, dtype=np.uint8),
                "instance": np.tile(_number_rgb(inst.number), (len(faces), 1)),
                "normals": np.round((n + 1) / 2 * 255).astype(np.uint8),
            }
            actors = {}
            for name, colours in passes.items():
                copy = mesh.copy(deep=False)
                copy.cell_data[name] = colours
                actor = self.plotter.add_mesh(copy, scalars=name, rgb=True, lighting=name == "rgb",
                                              show_scalar_bar=False, smooth_shading=False)
                actor.prop.interpolation = "flat"
                actor.SetVisibility(False)
                actors[name] = actor
            self._actors.append(actors)

    def place(self, index: int, translation: tuple[float, float, float], yaw_deg: float) -> None:
        """Move instance ``index`` of the scene rigidly: its vertices rotated by ``yaw_deg``
        about z, then translated (metres). Cheaper than a new scene for moving vehicles; the
        normal pass then refuses to run (its colours hold the unmoved normals)."""
        for actor in self._actors[index].values():
            actor.SetOrientation(0.0, 0.0, float(yaw_deg))
            actor.SetPosition(*map(float, translation))
        self._moved.add(index)

    def hide(self, indices: set[int] | list[int]) -> None:
        """Leave the instances ``indices`` out of every pass until the next call."""
        self._hidden = set(indices)

    def _show(self, name: str) -> None:
        for i, actors in enumerate(self._actors):
            for key, actor in actors.items():
                actor.SetVisibility(key == name and i not in self._hidden)

    def _camera(self, pose: np.ndarray, intr: Intrinsics, near: float, far: float) -> None:
        if (intr.width, intr.height) != (self.width, self.height):
            raise ValueError(f"intrinsics of {intr.width}x{intr.height} px for a "
                             f"{self.width}x{self.height} px renderer")
        if abs(intr.fx - intr.fy) > 1e-9 * intr.fx:
            raise ValueError("the renderer needs square pixels (fx == fy)")
        cam = self.plotter.camera
        position = pose[:3, 3]
        cam.position = tuple(position)
        cam.focal_point = tuple(position - pose[:3, 2])
        cam.up = tuple(pose[:3, 1])
        cam.view_angle = intr.vertical_fov_deg
        if abs(intr.cx - intr.width / 2) > 1e-9 or abs(intr.cy - intr.height / 2) > 1e-9:
            raise ValueError("the renderer needs the principal point at the image centre")
        cam.clipping_range = (near, far)

    def _grab(self) -> np.ndarray:
        """(H, W, 3) uint8 of the last frame, row 0 at the top."""
        from vtk.util.numpy_support import vtk_to_numpy

        self._window.Render()
        self._window.GetPixelData(0, 0, self.width - 1, self.height - 1, 0, self._pixels, 0)
        image = vtk_to_numpy(self._pixels).reshape(self.height, self.width, 3)
        return image[::-1].copy()

    def _depth(self, near: float, far: float) -> np.ndarray:
        """(H, W) float32 eye depth of the last frame's z-buffer (inf where nothing was drawn)."""
        from vtk.util.numpy_support import vtk_to_numpy

        self._window.GetZbufferData(0, 0, self.width - 1, self.height - 1, self._zbuffer)
        zb = vtk_to_numpy(self._zbuffer).reshape(self.height, self.width)[::-1].astype(np.float64)
        ndc = 2.0 * zb - 1.0
        depth = 2.0 * near * far / (far + near - ndc * (far - near))
        depth[zb >= 1.0] = np.inf
        return depth.astype(np.float32)

    def render(self, pose: np.ndarray, intr: Intrinsics, lighting: Lighting = Lighting(), *,
               near: float = 0.05, far: float = 500.0, normals: bool = True) -> RenderOutput:
        """The scene from a camera (Blender-convention pose, :mod:`.camera`).

        Args:
            normals: run the normal pass (else ``normals`` is all zero).
        """
        pose = np.asarray(pose, dtype=np.float64)
        self._camera(pose, intr, near, far)
        # RGB pass
        self._light.SetPosition(*(lighting.direction() * 1000.0))
        self._light.SetFocalPoint(0.0, 0.0, 0.0)
        self._light.SetIntensity(lighting.sun_intensity)
        for actors in self._actors:
            prop = actors["rgb"].GetProperty()
            prop.SetAmbient(lighting.ambient)
            prop.SetDiffuse(1.0 - lighting.ambient)
            prop.SetSpecular(0.0)
        self._show("rgb")
        self._renderer.SetBackground(*self.background)
        rgb = self._grab()
        # instance pass (+ depth)
        self._show("instance")
        self._renderer.SetBackground(0.0, 0.0, 0.0)
        coded = self._grab().astype(np.int32)
        instance = (coded[..., 0] << 16) | (coded[..., 1] << 8) | coded[..., 2]
        depth = self._depth(near, far)
        depth[instance == 0] = np.nan
        if not normals:
            return RenderOutput(rgb=rgb, instance=instance.astype(np.int32), depth=depth,
                                normals=np.zeros((*instance.shape, 3), dtype=np.float32))
        if self._moved:
            raise ValueError("the normal pass needs unmoved instances (see place())")
        # normals pass
        self._show("normals")
        coded = self._grab().astype(np.float32)
        world = coded / 255.0 * 2.0 - 1.0
        cam_rot = (BLENDER_TO_IMAGE @ pose[:3, :3].T).astype(np.float32)
        normals = world @ cam_rot.T
        normals /= np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-6)
        normals[instance == 0] = 0.0
        return RenderOutput(rgb=rgb, instance=instance.astype(np.int32), depth=depth,
                            normals=normals.astype(np.float32))


def keypoint_visibility(points: np.ndarray, pose: np.ndarray, intr: Intrinsics,
                        depth: np.ndarray, *, tolerance: float = 0.03,
                        window: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Which 3-D points are seen: inside the image, in front of the camera, and not farther
    than the rendered surface (the depth image's minimum over a ``(2 window + 1)^2``
    neighbourhood) by more than ``tolerance`` (scene units) plus one pixel's depth slope.

    Returns:
        uv (N, 2) pixel coordinates and visible (N,) bool.
    """
    uv, z = project(points, pose, intr)
    h, w = depth.shape
    visible = np.zeros(len(points), dtype=bool)
    for i, ((u, v), zi) in enumerate(zip(uv, z, strict=True)):
        c, r = int(np.floor(u)), int(np.floor(v))
        if zi <= 0 or not (0 <= c < w and 0 <= r < h):
            continue
        patch = depth[max(r - window, 0):r + window + 1, max(c - window, 0):c + window + 1]
        if np.all(np.isnan(patch)):
            continue
        surface = np.nanmin(patch)
        visible[i] = zi <= surface + tolerance + zi / intr.fx * (window + 1)
    return uv, visible
