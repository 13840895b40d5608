"""Sec. 4.1's traffic cameras: static cameras over roads at several locations, a fleet of
vehicles driving through every location and distractors seen at one only, written in the MOT
challenge layout.

Each location is a straight road along x (two lanes each way, 3.5 m wide: traffic towards +x on
y < 0, towards -x on y > 0), with its own ground colour and light (the illumination changes of
Fig. 4.1). Its cameras stand beside the road, ``camera_height`` metres up, looking obliquely at
it. An identity is a model of the object world with a colour of its own (the same model in two
colours is two identities, the hard negatives of re-identification); it crosses a location once,
in a lane, at a constant speed, entering at a drawn time.

Files (``<root>/traffic/``)::

    <seq>/img1/<frame:06d>.jpg     frames (seq = L<location>_C<camera>)
    <seq>/seqinfo.ini              MOT sequence header (name, frame rate, length, size)
    <seq>/roi.png                  the region of interest (255 inside): the road's near part
    _truth/traffic/<seq>/gt/gt.txt truth boxes, MOT text: frame,id,left,top,width,height,1,1,vis
    _truth/traffic/identities.csv  id, model, colour, fleet or distractor, locations visited

In ``gt.txt`` frames and pixel coordinates are 1-based, as in MOT; a box is the tight box of the
identity's visible pixels (from the instance image); ``vis`` is the share of its silhouette not
hidden by another vehicle (its pixels over those of the vehicle rendered alone).
"""

from __future__ import annotations

import dataclasses
import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from dreyeve.study.atomic import atomic_write_bytes, atomic_write_text

from ..meshes.model import FAMILIES
from ..meshes.world import ModelSettings, make_model
from .camera import Intrinsics, look_at
from .formats import FormatError
from .render import Instance, Lighting, Renderer

LANES_Y: tuple[float, ...] = (-5.25, -1.75, 1.75, 5.25)
#: Metres of road drawn either side of a location's centre, and where vehicles enter and leave.
ROAD_HALF_LENGTH = 60.0
#: The ROI keeps the road within this distance (m) of the location's centre along x.
ROI_HALF_LENGTH = 25.0


@dataclass(frozen=True)
class TrafficSettings:
    """Sec. 4.1's synthetic stand-in (scaled down; thesis: 15 videos at 4 locations, 1080p).

    Attributes:
        models: the object world's models the identities are drawn from.
        locations: locations (thesis 4).
        cameras_per_location: static cameras at each location.
        fleet: identities that drive through every location.
        distractors_per_location: identities seen at one location only.
        frames: frames per camera.
        fps: frame rate (thesis 30).
        width, height, focal_px: the cameras' image size and focal length, pixels.
        camera_height: metres above the road.
        seed: seed of identities, schedules and light.
    """

    models: ModelSettings = dataclasses.field(default_factory=lambda: ModelSettings(per_family=4))
    locations: int = 4
    cameras_per_location: int = 2
    fleet: int = 6
    distractors_per_location: int = 3
    frames: int = 60
    fps: float = 10.0
    width: int = 320
    height: int = 180
    focal_px: float = 260.0
    camera_height: float = 9.0
    seed: int = 0


@dataclass(frozen=True)
class Crossing:
    """One identity crossing one location: lane y (m), direction (+1: towards +x), speed (m/s),
    and the time (s) it enters at x = -direction * ROAD_HALF_LENGTH."""

    identity: int
    location: int
    lane_y: float
    direction: int
    speed: float
    enter_s: float

    def x_at(self, t: float) -> float:
        return -self.direction * ROAD_HALF_LENGTH + self.direction * self.speed * (t -
                                                                                     self.enter_s)


def identities(settings: TrafficSettings) -> pd.DataFrame:
    """One row per identity: ``id`` (1-based), ``model_id``, ``colour`` (RGB 0..1), ``fleet``."""
    rng = np.random.default_rng([settings.seed, 41])
    n_models = len(FAMILIES) * settings.models.per_family
    total = settings.fleet + settings.locations * settings.distractors_per_location
    rows = []
    for k in range(total):
        rows.append({"id": k + 1, "model_id": int(rng.integers(n_models)),
                     "colour": tuple(float(c) for c in rng.uniform(0.05, 0.95, 3)),
                     "fleet": k < settings.fleet})
    return pd.DataFrame(rows)


def schedule(settings: TrafficSettings, ids: pd.DataFrame) -> list[Crossing]:
    """Every crossing: fleet identities at every location, distractors at one each."""
    rng = np.random.default_rng([settings.seed, 43])
    duration = settings.frames / settings.fps
    out = []
    distractors = ids.loc[~ids["fleet"], "id"].tolist()
    for location in range(settings.locations):
        visitors = ids.loc[ids["fleet"], "id"].tolist() + distractors[
            location * settings.distractors_per_location:
            (location + 1) * settings.distractors_per_location]
        for identity in visitors:
            lane = int(rng.integers(len(LANES_Y)))
            direction = 1 if LANES_Y[lane] < 0 else -1
            speed = float(rng.uniform(8.0, 14.0))
            # enter so that the vehicle is mid-road at a random time of the clip
            middle = float(rng.uniform(0.15, 0.85)) * duration
            out.append(Crossing(identity, location, LANES_Y[lane], direction, speed,
                                middle - ROAD_HALF_LENGTH / speed))
    return out


def camera_poses(settings: TrafficSettings, location: int) -> list[np.ndarray]:
    """The location's cameras: beside the road, alternately on either side, looking at it."""
    rng = np.random.default_rng([settings.seed, 47, location])
    poses = []
    for c in range(settings.cameras_per_location):
        side = -1.0 if c % 2 == 0 else 1.0
        position = np.array([float(rng.uniform(-30, -15)) * side, side * float(rng.uniform(
            10, 14)), settings.camera_height])
        target = np.array([float(rng.uniform(-3, 3)), 0.0, 0.0])
        poses.append(look_at(position, target))
    return poses


def _road(location_rng: np.random.Generator) -> list[Instance]:
    """Ground and lane markings (instance number 0: drawn in RGB only)."""
    ground_rgb = np.round(np.array([0.30, 0.32, 0.30]) * location_rng.uniform(0.7, 1.3) * 255)
    size = 4 * ROAD_HALF_LENGTH

    def quad(x0, x1, y0, y1, z, rgb):
        v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], dtype=float)
        f = np.array([[0, 1, 2], [0, 2, 3]])
        return Instance(v, f, np.tile(np.clip(rgb, 0, 255).astype(np.uint8), (2, 1)), 0)

    parts = [quad(-size, size, -size, size, -0.02, ground_rgb),
             quad(-size, size, -7.0, 7.0, -0.015, np.array([60, 60, 64]))]
    for y in (-3.5, 3.5):  # dashed lane lines
        for x in np.arange(-ROAD_HALF_LENGTH, ROAD_HALF_LENGTH, 6.0):
            parts.append(quad(x, x + 3.0, y - 0.08, y + 0.08, -0.01, np.array([230, 230, 230])))
    parts.append(quad(-size, size, -0.12, 0.12, -0.01, np.array([230, 200, 40])))
    # one instance for all of it: fewer actors to draw
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts[:-1]])
    return [Instance(np.concatenate([p.vertices for p in parts]),
                     np.concatenate([p.faces + o for p, o in zip(parts, offsets, strict=True)]),
                     np.concatenate([p.face_rgb for p in parts]), 0)]


def roi_mask(settings: TrafficSettings, pose: np.ndarray) -> np.ndarray:
    """uint8 (H, W), 255 on the road within ``ROI_HALF_LENGTH`` of the centre: each pixel's
    ray (through its centre) meets the ground in front of the camera inside the rectangle
    ``|x| <= ROI_HALF_LENGTH, |y| <= 7`` (exact also where part of the rectangle lies behind
    the camera, which projecting its corners is not)."""
    from .camera import BLENDER_TO_IMAGE

    intr = Intrinsics.centred(settings.width, settings.height, settings.focal_px)
    r, c = np.mgrid[0:settings.height, 0:settings.width]
    pixels = np.stack([c + 0.5, r + 0.5, np.ones_like(c, dtype=float)], axis=-1)
    rays = pixels @ np.linalg.inv(intr.K).T @ BLENDER_TO_IMAGE @ np.asarray(pose)[:3, :3].T
    origin = np.asarray(pose)[:3, 3]
    down = rays[..., 2] < -1e-12
    t = np.where(down, -origin[2] / np.where(down, rays[..., 2], -1.0), np.inf)
    x = origin[0] + t * rays[..., 0]
    y = origin[1] + t * rays[..., 1]
    inside = down & (np.abs(x) <= ROI_HALF_LENGTH) & (np.abs(y) <= 7.0)
    return np.where(inside, 255, 0).astype(np.uint8)


def write_mot(path: str | Path, rows: list[tuple]) -> Path:
    """MOT text truth: one line ``frame,id,left,top,width,height,conf,class,visibility`` per
    row (1-based frame and pixels)."""
    out = io.StringIO()
    for frame, ident, left, top, w, h, conf, cls, vis in rows:
        out.write(f"{frame},{ident},{left},{top},{w},{h},{conf},{cls},{vis:.4f}\n")
    return atomic_write_text(path, out.getvalue())


MOT_COLUMNS = ("frame", "id", "left", "top", "width", "height", "conf", "class", "visibility")


def read_mot(path: str | Path) -> pd.DataFrame:
    """A MOT text file (``frame,id,left,top,width,height[,conf[,class[,visibility]]]``...).

    Checks: 6 to 10 comma-separated numbers per line, integer frame >= 1 and id, positive box
    size, visibility in [0, 1], no (frame, id) twice.
    Raises:
        FormatError: naming the file and the line of the first problem.
    """
    path = Path(path)
    rows = []
    seen: dict[tuple[int, int], int] = {}
    for lineno, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip():
            continue
        fields = [f.strip() for f in line.split(",")]
        if not 6 <= len(fields) <= 10:
            raise FormatError(path, lineno, f"{len(fields)} fields, expected 6 to 10 "
                              "(frame,id,left,top,width,height,...)")
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise FormatError(path, lineno, f"not a number in {line!r}") from None
        if not all(np.isfinite(values)):
            raise FormatError(path, lineno, "non-finite value")
        frame, ident = values[0], values[1]
        if frame != int(frame) or frame < 1 or ident != int(ident):
            raise FormatError(path, lineno, "frame must be an integer >= 1 and id an integer")
        if values[4] <= 0 or values[5] <= 0:
            raise FormatError(path, lineno, "box width and height must be positive")
        values += [1.0, -1.0, 1.0][len(values) - 6:] if len(values) < 9 else []
        if not 0.0 <= values[8] <= 1.0:
            raise FormatError(path, lineno, "visibility must lie in [0, 1]")
        key = (int(frame), int(ident))
        if key in seen:
            raise FormatError(path, lineno, f"frame {key[0]}, id {key[1]} already on line "
                              f"{seen[key]}")
        seen[key] = lineno
        rows.append(values[:9])
    table = pd.DataFrame(rows, columns=list(MOT_COLUMNS))
    return table.astype({"frame": int, "id": int})


def _boxes(instance: np.ndarray, alone: dict[int, int]) -> list[tuple]:
    rows = []
    for number in np.unique(instance):
        if number == 0:
            continue
        r, c = np.nonzero(instance == number)
        vis = min(1.0, len(r) / max(alone.get(int(number), len(r)), 1))
        rows.append((int(number), int(c.min()) + 1, int(r.min()) + 1,
                     int(c.max() - c.min() + 1), int(r.max() - r.min() + 1), vis))
    return rows


def render_sequence(settings: TrafficSettings, location: int, camera: int, root: Path,
                    ids: pd.DataFrame, crossings: list[Crossing]) -> dict[str, Any]:
    """Render one camera's frames and write its sequence files (module docstring)."""
    import cv2

    seq = f"L{location + 1}_C{camera + 1}"
    pose = camera_poses(settings, location)[camera]
    intr = Intrinsics.centred(settings.width, settings.height, settings.focal_px)
    light = Lighting.draw(np.random.default_rng([settings.seed, 53, location]))
    road = _road(np.random.default_rng([settings.seed, 59, location]))
    here = [c for c in crossings if c.location == location]
    models = {int(m): make_model(settings.models, FAMILIES[int(m) // settings.models.per_family],
                                 int(m) % settings.models.per_family)
              for m in ids.loc[ids["id"].isin([c.identity for c in here]), "model_id"]}
    by_id = ids.set_index("id")
    gt: list[tuple] = []
    cars = []
    for c in here:
        model = models[int(by_id.loc[c.identity, "model_id"])]
        coloured = dataclasses.replace(model, colour=np.array(by_id.loc[c.identity, "colour"]))
        cars.append(Instance(model.vertices, model.faces, coloured.face_colours(), c.identity))
    with Renderer(settings.width, settings.height, background=(0.55, 0.7, 0.9)) as renderer:
        renderer.set_scene(road + cars)  # index 0: the road; 1..: the crossings, in order
        for f in range(settings.frames):
            t = f / settings.fps
            on_road = []
            for k, c in enumerate(here, start=1):
                renderer.place(k, (c.x_at(t), c.lane_y, 0.0), 0.0 if c.direction > 0 else 180.0)
                if abs(c.x_at(t)) < ROAD_HALF_LENGTH:
                    on_road.append(k)
            renderer.hide(set(range(1, len(here) + 1)) - set(on_road))
            out = renderer.render(pose, intr, light, near=0.5, far=400.0, normals=False)
            ok, buf = cv2.imencode(".jpg", out.rgb[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 92])
            atomic_write_bytes(root / "traffic" / seq / "img1" / f"{f + 1:06d}.jpg", buf.tobytes())
            alone: dict[int, int] = {}
            present = set(np.unique(out.instance).tolist())
            if len(on_road) > 1:  # visibility: pixels over those of the vehicle rendered alone
                everyone = set(range(len(here) + 1))
                for k in on_road:
                    if here[k - 1].identity in present:
                        renderer.hide(everyone - {k})
                        alone[here[k - 1].identity] = int(renderer.render(
                            pose, intr, light, near=0.5, far=400.0, normals=False
                        ).silhouette.sum())
            for number, left, top, w, h, vis in _boxes(out.instance, alone):
                gt.append((f + 1, number, left, top, w, h, 1, 1, vis))
    write_mot(root / "_truth" / "traffic" / seq / "gt" / "gt.txt", gt)
    ok, buf = cv2.imencode(".png", roi_mask(settings, pose))
    atomic_write_bytes(root / "traffic" / seq / "roi.png", buf.tobytes())
    atomic_write_text(root / "traffic" / seq / "seqinfo.ini",
                      f"[Sequence]\nname={seq}\nimDir=img1\nframeRate={settings.fps:g}\n"
                      f"seqLength={settings.frames}\nimWidth={settings.width}\n"
                      f"imHeight={settings.height}\nimExt=.jpg\n")
    return {"sequence": seq, "boxes": len(gt), "identities": sorted({g[1] for g in gt})}


def build_traffic(settings: TrafficSettings, root: Path, *, workers: int | None = 1
                  ) -> pd.DataFrame:
    """Every sequence of every location under ``root``, one job per sequence on the parallel
    backend (``workers``: None or 0 one per core, 1 this process); each sequence's files are
    written atomically. Returns the identities with the locations each was seen at."""
    from dreyeve.study.parallel import map_jobs

    ids = identities(settings)
    crossings = schedule(settings, ids)
    seen: dict[int, set[int]] = {int(i): set() for i in ids["id"]}
    jobs = [(settings, location, camera, root, ids, crossings)
            for location in range(settings.locations)
            for camera in range(settings.cameras_per_location)]
    for info in map_jobs(render_sequence, jobs, workers=workers, desc="traffic sequences",
                         progress=False):
        location = int(info["sequence"].split("_")[0][1:]) - 1
        for ident in info["identities"]:
            seen[ident].add(location + 1)
    table = ids.copy()
    table["colour"] = table["colour"].map(lambda c: "#" + "".join(f"{round(v * 255):02x}"
                                                                  for v in c))
    table["locations_seen"] = table["id"].map(lambda i: " ".join(map(str, sorted(seen[i]))))
    atomic_write_text(root / "_truth" / "traffic" / "identities.csv",
                      table.to_csv(index=False, lineterminator="\n"))
    return table
