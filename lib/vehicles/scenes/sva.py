"""Sec. 4.2's dashboard and bird's-eye pairs (the SVA dataset's synthetic stand-in).

An ego car drives a straight road along +x (two lanes each way, 3.5 m wide; the ego in the
right-hand inner lane, y = -1.75). Around it, at every frame, other vehicles stand in the lanes,
5-30 m away (distance drawn uniformly, as Fig. 4.9(b) shows), driving the ego's way (yaw 0) or
oncoming (yaw 180), with a share crossing (yaw 90 or 270) at an intersection ahead. Two cameras
see each frame: a **dashboard** pinhole (16:9, ``dash_height`` up, looking ahead) and a
**bird's-eye** camera straight above the ego, looking down, whose frame covers the road from
``bev_behind`` metres behind to ``bev_ahead`` metres ahead (a vehicle 20 m ahead sits near the
top, as in the original sample).

Per entity and frame the truth holds its frontal box and bird's-eye box (tight boxes of its
visible pixels, as fractions of each frame), its distance (m) and yaw (degrees, 0-360, relative
to the ego), its entity and model ids, and the flags the thesis's post-processing acts on:
``in_both`` (Eq. 4.6: seen in both views), ``occluded`` (under ``min_visibility`` of its
dashboard silhouette is visible) and ``truncated`` (its frontal box touches the frame's border).

Files (``<root>/sva/``)::

    frames/<run>_<frame>_f.jpg, _b.jpg   the dashboard and bird's-eye frames
    sva_data.txt                          the original's sample format, one line per entity seen
                                          in both views: frontal image, bird's-eye image,
                                          entity id, model id, distance, yaw, 4 frontal
                                          fractions, 4 bird's-eye fractions (", " separated)
    _truth/sva/entities.csv               every entity of every frame with the flags above
"""

from __future__ import annotations

import dataclasses
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from dreyeve.study.atomic import atomic_write_bytes, atomic_write_text

from ..meshes.model import FAMILIES
from ..meshes.world import ModelSettings, make_model
from .camera import Intrinsics, look_at
from .formats import FormatError
from .render import Instance, Lighting, Renderer
from .traffic import LANES_Y, _road

#: The ego's lateral offset from the road's centre line (its lane: y = -1.75 of the road).
EGO_LANE_OFFSET = 1.75


@dataclass(frozen=True)
class SvaSettings:
    """The pairs' sizes (thesis: 300 runs, 1920x1080 frames; here scaled down).

    Attributes:
        models: the object world's models the entities are drawn from.
        runs, frames_per_run: runs and frames per run.
        entities: (low, high) other vehicles per frame.
        crossing_share: share of entities crossing at an intersection (yaw 90 / 270).
        width, height: both frames' size, pixels (16:9).
        dash_focal_px, dash_height: dashboard focal length (px) and height (m).
        bev_ahead, bev_behind: metres of road the bird's-eye frame covers ahead and behind.
        min_visibility: below this visible share of its silhouette an entity is ``occluded``.
        seed: seed of every draw.
    """

    models: ModelSettings = dataclasses.field(default_factory=lambda: ModelSettings(per_family=4))
    runs: int = 4
    frames_per_run: int = 10
    entities: tuple[int, int] = (3, 7)
    crossing_share: float = 0.1
    width: int = 320
    height: int = 180
    dash_focal_px: float = 240.0
    dash_height: float = 1.3
    bev_ahead: float = 32.0
    bev_behind: float = 8.0
    min_visibility: float = 0.3
    seed: int = 0


def bev_pose_and_intrinsics(s: SvaSettings) -> tuple[np.ndarray, Intrinsics]:
    """The bird's-eye camera: straight down, image up = ego forward (+x), covering
    ``bev_behind..bev_ahead`` along x in its image height."""
    span = s.bev_ahead + s.bev_behind
    height_m = 60.0
    focal = s.height * height_m / span
    centre_x = (s.bev_ahead - s.bev_behind) / 2
    pose = look_at(np.array([centre_x, 0.0, height_m]), np.array([centre_x, 0.0, 0.0]),
                   up=(1.0, 0.0, 0.0))
    return pose, Intrinsics.centred(s.width, s.height, focal)


def dash_pose_and_intrinsics(s: SvaSettings) -> tuple[np.ndarray, Intrinsics]:
    pose = look_at(np.array([0.0, 0.0, s.dash_height]), np.array([30.0, 0.0, 0.8]))
    return pose, Intrinsics.centred(s.width, s.height, s.dash_focal_px)


def _box(instance: np.ndarray, number: int) -> tuple[float, float, float, float] | None:
    r, c = np.nonzero(instance == number)
    if len(r) == 0:
        return None
    h, w = instance.shape
    return (c.min() / w, r.min() / h, (c.max() + 1) / w, (r.max() + 1) / h)


def build_sva(s: SvaSettings, root: Path) -> pd.DataFrame:
    """Render every run (module docstring); returns the truth table (``entities.csv``)."""
    import cv2

    n_models = len(FAMILIES) * s.models.per_family
    per = s.models.per_family
    models = [make_model(s.models, FAMILIES[m // per], m % per) for m in range(n_models)]
    dash_pose, dash_intr = dash_pose_and_intrinsics(s)
    bev_pose, bev_intr = bev_pose_and_intrinsics(s)
    # the road shifted so that the ego (at y = 0) drives in the lane at LANES_Y -1.75
    road = [dataclasses.replace(r, vertices=r.vertices + np.array([0.0, EGO_LANE_OFFSET, 0.0]))
            for r in _road(np.random.default_rng([s.seed, 61]))]
    rows, lines = [], []
    next_entity = 1
    with Renderer(s.width, s.height, background=(0.55, 0.7, 0.9)) as renderer:
        for run in range(s.runs):
            rng = np.random.default_rng([s.seed, 67, run])
            light = Lighting.draw(rng)
            for frame in range(s.frames_per_run):
                n = int(rng.integers(s.entities[0], s.entities[1] + 1))
                placed, scene = [], list(road)
                for _ in range(n):
                    model_id = int(rng.integers(n_models))
                    if rng.uniform() < s.crossing_share:
                        yaw = float(rng.choice([90.0, 270.0]) + rng.normal(0, 3))
                        x = float(rng.uniform(12, 30))
                        y = float(rng.uniform(-6, 6))
                    else:
                        lane = float(rng.choice(LANES_Y))
                        oncoming = lane > 0
                        yaw = (180.0 if oncoming else 0.0) + float(rng.normal(0, 2))
                        d = float(rng.uniform(5, 30))
                        y = lane + EGO_LANE_OFFSET  # lanes relative to the ego
                        sign = 1.0 if rng.uniform() < 0.8 else -1.0  # mostly ahead
                        x = sign * float(np.sqrt(max(d ** 2 - y ** 2, 1.0)))
                    distance = float(np.hypot(x, y))
                    if not 5.0 <= distance <= 30.0 or any(
                            np.hypot(x - p["x"], y - p["y"]) < 6.0 for p in placed):
                        continue
                    colour = rng.uniform(0.05, 0.95, 3)
                    model = dataclasses.replace(models[model_id], colour=colour)
                    placed.append({"entity_id": next_entity, "model_id": model_id, "x": x,
                                   "y": y, "yaw": yaw % 360.0, "distance": distance})
                    scene.append(Instance(model.vertices, model.faces, model.face_colours(),
                                          next_entity))
                    next_entity += 1
                renderer.set_scene(scene)
                for k, p in enumerate(placed, start=1):
                    renderer.place(k, (p["x"], p["y"], 0.0), p["yaw"])
                stem = f"{run:03d}_{frame:04d}"
                views = {}
                for view, (pose, intr) in (("f", (dash_pose, dash_intr)),
                                           ("b", (bev_pose, bev_intr))):
                    renderer.hide(set())
                    out = renderer.render(pose, intr, light, near=0.3, far=300.0, normals=False)
                    views[view] = out.instance
                    ok, buf = cv2.imencode(".jpg", out.rgb[..., ::-1],
                                           [cv2.IMWRITE_JPEG_QUALITY, 92])
                    atomic_write_bytes(root / "sva" / "frames" / f"{stem}_{view}.jpg",
                                       buf.tobytes())
                everyone = set(range(len(placed) + 1))
                for k, p in enumerate(placed, start=1):
                    f_box = _box(views["f"], p["entity_id"])
                    b_box = _box(views["b"], p["entity_id"])
                    visible = int((views["f"] == p["entity_id"]).sum())
                    alone = visible
                    if f_box is not None:
                        renderer.hide(everyone - {k})
                        alone = int(renderer.render(dash_pose, dash_intr, light, near=0.3,
                                                    far=300.0, normals=False).silhouette.sum())
                    row = {"run": run, "frame": frame, **p,
                           "frontal": f_box, "birdeye": b_box,
                           "in_both": f_box is not None and b_box is not None,
                           "visibility": visible / alone if alone else 0.0,
                           "truncated": f_box is not None and (
                               f_box[0] <= 0 or f_box[1] <= 0 or f_box[2] >= 1 or f_box[3] >= 1)}
                    row["occluded"] = row["visibility"] < s.min_visibility
                    rows.append(row)
                    if row["in_both"]:
                        lines.append((f"{stem}_f.jpg", f"{stem}_b.jpg", p["entity_id"],
                                      p["model_id"], p["distance"], p["yaw"], f_box, b_box))
    write_sva(root / "sva" / "sva_data.txt", lines)
    table = pd.DataFrame(rows)
    for name in ("frontal", "birdeye"):
        boxes = table[name].map(lambda b: b if b is not None else (np.nan,) * 4)
        for i, corner in enumerate(("x_min", "y_min", "x_max", "y_max")):
            table[f"{name}_{corner}"] = boxes.map(lambda b, i=i: b[i])
    table = table.drop(columns=["frontal", "birdeye"])
    atomic_write_text(root / "_truth" / "sva" / "entities.csv",
                      table.to_csv(index=False, lineterminator="\n"))
    return table


def write_sva(path: str | Path, lines: list[tuple]) -> Path:
    """The original's ``sample_data.txt`` format (module docstring)."""
    out = io.StringIO()
    for frontal, birdeye, entity, model, distance, yaw, f_box, b_box in lines:
        numbers = ", ".join(f"{v:.6f}" for v in (*f_box, *b_box))
        out.write(f"{frontal}, {birdeye}, {entity}, {model}, {distance:.3f}, {yaw:.3f}, "
                  f"{numbers}\n")
    return atomic_write_text(path, out.getvalue())


SVA_COLUMNS = ("frontal_image", "birdeye_image", "entity_id", "model_id", "distance", "yaw",
               "frontal_x_min", "frontal_y_min", "frontal_x_max", "frontal_y_max",
               "birdeye_x_min", "birdeye_y_min", "birdeye_x_max", "birdeye_y_max")


def read_sva(path: str | Path) -> pd.DataFrame:
    """An SVA list (the original's format, or ours): 14 fields per line.

    Checks: integer ids, finite numbers, yaw in [0, 360], box fractions in [0, 1] with
    min <= max.
    Raises:
        FormatError: naming the file and the line of the first problem.
    """
    path = Path(path)
    rows = []
    for lineno, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip():
            continue
        fields = [f.strip() for f in line.split(",")]
        if len(fields) != len(SVA_COLUMNS):
            raise FormatError(path, lineno, f"{len(fields)} fields, expected {len(SVA_COLUMNS)}")
        try:
            ids = [int(fields[2]), int(fields[3])]
            numbers = [float(f) for f in fields[4:]]
        except ValueError:
            raise FormatError(path, lineno, f"not a number in {line!r}") from None
        if not all(np.isfinite(numbers)):
            raise FormatError(path, lineno, "non-finite value")
        if not 0.0 <= numbers[1] <= 360.0:
            raise FormatError(path, lineno, f"yaw {numbers[1]} outside 0..360 degrees")
        boxes = numbers[2:]
        if not all(0.0 <= v <= 1.0 for v in boxes) or boxes[0] > boxes[2] or \
                boxes[1] > boxes[3] or boxes[4] > boxes[6] or boxes[5] > boxes[7]:
            raise FormatError(path, lineno, "boxes must be fractions in [0, 1] with min <= max")
        rows.append([fields[0], fields[1], *ids, *numbers])
    return pd.DataFrame(rows, columns=list(SVA_COLUMNS))
