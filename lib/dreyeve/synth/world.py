"""The 3D world of one run: road surface raster, static boxes and moving agents.

Every solid is an oriented box standing on (or floating above) the ground: centre ``(x, y)``
(m, world frame of :mod:`dreyeve.synth.motion`), base height ``z0``, size ``L`` along its yaw,
``W`` across, ``H`` up, yaw in radians clockwise from North, a Cityscapes train id ``cls`` and a
texture name. Moving agents carry per-frame tracks on the garmin clock.

The ground is a top-down raster of *materials* (asphalt, lane paint, sidewalk, terrain, ...)
drawn along the road; the renderer looks it up per pixel and modulates it with noise textures
sampled in world coordinates, so ground texture sticks to the world as the car moves.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from ..data import GARMIN_FPS
from .design import design_of
from .motion import Motion, rng_for

# Cityscapes train ids.
ROAD, SIDEWALK, BUILDING, WALL, FENCE, POLE, LIGHT, SIGN, VEGETATION, TERRAIN, SKY = range(11)
PERSON, RIDER, CAR, TRUCK, BUS, TRAIN, MOTORCYCLE, BICYCLE = range(11, 19)

# Ground materials: name, class id, base colour (RGB 0..1), fine / coarse texture weights.
MATERIALS = (
    ("terrain", TERRAIN, (0.42, 0.45, 0.26), 0.35, 0.45),
    ("asphalt", ROAD, (0.33, 0.33, 0.34), 0.30, 0.15),
    ("paint", ROAD, (0.85, 0.85, 0.82), 0.15, 0.05),
    ("sidewalk", SIDEWALK, (0.58, 0.55, 0.52), 0.30, 0.15),
    ("curb", SIDEWALK, (0.70, 0.70, 0.68), 0.20, 0.05),
    ("grass", TERRAIN, (0.30, 0.42, 0.20), 0.40, 0.40),
    ("field", TERRAIN, (0.55, 0.48, 0.30), 0.35, 0.55),
)
MAT = {m[0]: i for i, m in enumerate(MATERIALS)}

# Cross sections: (d_from, d_to, material) strips and (d, width, dash, gap) markings, metres.
CROSS = {
    "Highway": dict(
        default="grass",
        strips=[(-25.0, 4.4, "asphalt"), (-11.6, -8.8, "grass")],
        marks=[(1.75, 0.15, 0, 0), (-1.8, 0.15, 3.0, 9.0), (-5.4, 0.15, 3.0, 9.0), (-8.95, 0.15, 0, 0),
               (-11.65, 0.15, 0, 0), (-15.25, 0.15, 3.0, 9.0), (-18.85, 0.15, 3.0, 9.0), (-22.45, 0.15, 0, 0)],
        lanes_same=(0.0, -3.6, -7.2), lanes_opposite=(-13.45, -17.05, -20.65),
    ),
    "Countryside": dict(
        default="field",
        strips=[(-6.5, 3.2, "grass"), (-5.0, 1.7, "asphalt")],
        marks=[(1.55, 0.12, 0, 0), (-1.65, 0.12, 3.0, 6.0), (-4.85, 0.12, 0, 0)],
        lanes_same=(0.0,), lanes_opposite=(-3.3,),
    ),
    "Downtown": dict(
        default="sidewalk",
        strips=[(-10.4, 7.2, "sidewalk"), (-7.1, 3.9, "curb"), (-7.0, 3.8, "asphalt")],
        marks=[(1.6, 0.12, 1.0, 1.0), (-1.6, 0.12, 3.0, 3.0), (-4.8, 0.12, 1.0, 1.0)],
        lanes_same=(0.0,), lanes_opposite=(-3.2,),
    ),
}


@dataclass
class Agent:
    """A moving box: per-frame ``x``, ``y``, ``yaw`` tracks on the garmin clock (with padding)."""

    oid: int
    cls: int
    tex: str
    color: tuple[float, float, float]
    size: tuple[float, float, float]  # L, W, H (m)
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    role: str  # 'lead', 'oncoming', 'overtaking', 'slow', 'crossing', 'walker', 'cyclist'
    z0: float = 0.0
    lights: bool = True


@dataclass
class World:
    """Static boxes (struct of arrays), agents, ground raster and per-landscape settings."""

    run: int
    landscape: str
    time_of_day: str
    weather: str
    motion: Motion
    boxes: dict  # arrays: x y z0 L W H yaw cls oid color(n,3) tex(list)
    agents: list[Agent]
    raster: np.ndarray  # (Hr, Wr) uint8 materials
    raster_origin: tuple[float, float]  # world (x, y) of raster pixel (0, 0) centre; y grows north
    raster_res: float  # metres per raster pixel
    default_material: int
    lights: list[dict] = field(default_factory=list)  # traffic lights: oid, red intervals (s)

    def light_state(self, oid: int, t: float) -> str:
        """'red' or 'green' of traffic light ``oid`` at time ``t`` (s)."""
        for lt in self.lights:
            if lt["oid"] == oid:
                return "red" if any(a <= t <= b for a, b in lt["red"]) else "green"
        return "green"

    def agent_boxes(self, t: float) -> dict:
        """Agents' boxes at time ``t`` (s), in the same struct-of-arrays form as ``boxes``."""
        f = t * GARMIN_FPS
        i0 = int(np.clip(np.floor(f), 0, self.motion.t.size - 2))
        w = float(np.clip(f - i0, 0, 1))
        out = {k: [] for k in ("x", "y", "z0", "L", "W", "H", "yaw", "cls", "oid", "color", "tex")}
        for a in self.agents:
            out["x"].append(a.x[i0] * (1 - w) + a.x[i0 + 1] * w)
            out["y"].append(a.y[i0] * (1 - w) + a.y[i0 + 1] * w)
            out["yaw"].append(a.yaw[i0] * (1 - w) + a.yaw[i0 + 1] * w)
            out["z0"].append(a.z0)
            out["L"].append(a.size[0])
            out["W"].append(a.size[1])
            out["H"].append(a.size[2])
            out["cls"].append(a.cls)
            out["oid"].append(a.oid)
            out["color"].append(a.color)
            out["tex"].append(a.tex)
        return _to_arrays(out)


def _to_arrays(d: dict) -> dict:
    res = {}
    for k, v in d.items():
        if k == "tex":
            res[k] = list(v)
        elif k == "color":
            res[k] = np.asarray(v, dtype=float).reshape(-1, 3)
        elif k in ("cls", "oid"):
            res[k] = np.asarray(v, dtype=np.int64)
        else:
            res[k] = np.asarray(v, dtype=float)
    return res


class _BoxList:
    def __init__(self):
        self.d = {k: [] for k in ("x", "y", "z0", "L", "W", "H", "yaw", "cls", "oid", "color", "tex")}
        self.next_id = 1

    def add(self, road, s, d, z0, L, W, H, cls, tex, color, yaw_offset=0.0):
        x, y, h = road.pose(s, d)
        for key, val in zip(("x", "y", "z0", "L", "W", "H", "yaw", "cls", "color", "tex"),
                            (float(x), float(y), z0, L, W, H, float(h) + yaw_offset, cls, color, tex), strict=True):
            self.d[key].append(val)
        self.d["oid"].append(self.next_id)
        self.next_id += 1
        return self.next_id - 1


def _jitter_color(rng, base, amount=0.08):
    return tuple(float(np.clip(c + rng.uniform(-amount, amount), 0, 1)) for c in base)


CAR_COLORS = ((0.8, 0.8, 0.82), (0.15, 0.15, 0.17), (0.6, 0.1, 0.1), (0.2, 0.3, 0.6), (0.5, 0.5, 0.52),
              (0.85, 0.85, 0.85), (0.3, 0.35, 0.3), (0.7, 0.6, 0.3))


def _downtown_scenery(rng, road, motion: Motion, boxes: _BoxList, s_lo: float, s_hi: float,
                      free, stops: list) -> list[dict]:
    """Facades on both sides, parked cars, poles with signs, traffic lights (one at every stop
    and maybe one more) and street trees; returns the lights (object id, red intervals (s),
    arc length)."""
    lights = []
    for side, d0 in ((1, 7.2), (-1, -10.4)):
        s = s_lo
        while s < s_hi:
            width = rng.uniform(8, 20)
            depth = rng.uniform(10, 16)
            if free(s + width / 2):
                hgt = rng.uniform(8, 24)
                col = _jitter_color(rng, (0.62, 0.55, 0.48), 0.12)
                boxes.add(road, s + width / 2, d0 + side * depth / 2, 0.0, width, depth, hgt, BUILDING,
                          f"facade{int(rng.integers(4))}", col)
            s += width + (rng.uniform(0.5, 6) if rng.random() < 0.3 else 0.2)
    for d_park in (2.7, -5.9):
        s = s_lo + rng.uniform(0, 6)
        while s < s_hi:
            if free(s) and rng.random() < 0.55:
                boxes.add(road, s, d_park, 0.0, 4.2, 1.8, 1.5, CAR, "car",
                          CAR_COLORS[int(rng.integers(len(CAR_COLORS)))])
            s += rng.uniform(5.5, 8)
    s = s_lo + rng.uniform(0, 20)
    while s < s_hi:
        side = 4.4 if rng.random() < 0.6 else -7.6
        boxes.add(road, s, side, 0.0, 0.2, 0.2, rng.uniform(4, 7), POLE, "pole", (0.4, 0.4, 0.42))
        if rng.random() < 0.5:
            boxes.add(road, s, side, 2.4, 0.08, 0.8, 0.8, SIGN, f"sign{int(rng.integers(3))}", (1, 1, 1), np.pi / 2)
        s += rng.uniform(15, 35)
    for e in stops + [None] * int(rng.integers(0, 2)):
        s_light = (motion.s[e.start] + 9.0) if e is not None else rng.uniform(s_lo + 30, s_hi - 30)
        boxes.add(road, s_light, 4.5, 0.0, 0.15, 0.15, 3.2, POLE, "pole", (0.3, 0.3, 0.3))
        oid = boxes.add(road, s_light, 4.5, 3.2, 0.35, 0.35, 1.0, LIGHT, "light", (1, 1, 1))
        red = [(e.start / GARMIN_FPS - 6.0, e.end / GARMIN_FPS - 0.5)] if e is not None else [(0.0, 1e9)] if rng.random() < 0.3 else []
        lights.append({"oid": oid, "red": red, "s": s_light})
    s = s_lo + rng.uniform(0, 40)
    while s < s_hi:
        if free(s) and rng.random() < 0.3:
            boxes.add(road, s, 6.3, 0.0, 0.3, 0.3, 2.8, POLE, "pole", (0.3, 0.3, 0.3))
            boxes.add(road, s, 6.3, 2.6, 0.6, 0.6, 3.5, VEGETATION, "foliage", (0.3, 0.5, 0.25))
        s += 12
    return lights


def _roadside_vegetation(rng, road, land: str, boxes: _BoxList, s_lo: float, s_hi: float,
                         free) -> None:
    """Trees and bushes beside the road, tree lines further away (countryside and highway)."""
    near = (4.5, 30.0) if land == "Countryside" else (8.0, 40.0)
    for side in (1, -1):
        s = s_lo
        while s < s_hi:
            dist = rng.uniform(*near)
            d = side * dist + (0 if side > 0 else (-5.0 if land == "Countryside" else -25.0))
            if free(s) or dist > 20:
                if rng.random() < 0.75:
                    trunk_h = rng.uniform(1.5, 3.0)
                    boxes.add(road, s, d, 0.0, 0.4, 0.4, trunk_h, VEGETATION, "bark", (0.35, 0.25, 0.18))
                    cw = rng.uniform(2.5, 6)
                    boxes.add(road, s, d, trunk_h, cw, cw, rng.uniform(3, 8), VEGETATION, "foliage",
                              _jitter_color(rng, (0.25, 0.42, 0.18), 0.08))
                else:
                    bw = rng.uniform(1, 3)
                    boxes.add(road, s, d, 0.0, bw, bw, rng.uniform(0.6, 1.8), VEGETATION, "foliage",
                              _jitter_color(rng, (0.3, 0.45, 0.2), 0.08))
            s += rng.uniform(4, 14) if land == "Countryside" else rng.uniform(8, 25)
        s = s_lo
        while s < s_hi:
            d = side * rng.uniform(60, 140)
            boxes.add(road, s, d, 0.0, rng.uniform(30, 60), rng.uniform(8, 15), rng.uniform(8, 18), VEGETATION,
                      "foliage", _jitter_color(rng, (0.22, 0.36, 0.16), 0.06))
            s += rng.uniform(30, 60)


def _countryside_extras(rng, road, boxes: _BoxList, s_lo: float, s_hi: float) -> None:
    """Wooden poles, small signs and farm buildings of the countryside."""
    s = s_lo + rng.uniform(0, 40)
    while s < s_hi:
        boxes.add(road, s, 4.0, 0.0, 0.25, 0.25, 7.0, POLE, "pole", (0.45, 0.38, 0.3))
        s += 40
    s = s_lo + rng.uniform(20, 120)
    while s < s_hi:
        boxes.add(road, s, 3.0, 0.0, 0.08, 0.08, 2.0, POLE, "pole", (0.6, 0.6, 0.6))
        boxes.add(road, s, 3.0, 1.7, 0.06, 0.7, 0.7, SIGN, f"sign{int(rng.integers(3))}", (1, 1, 1), np.pi / 2)
        s += rng.uniform(80, 200)
    s = s_lo + rng.uniform(0, 100)
    while s < s_hi:
        side = rng.choice([-1, 1])
        boxes.add(road, s, side * rng.uniform(22, 50), 0.0, rng.uniform(8, 14), rng.uniform(8, 12),
                  rng.uniform(5, 9), BUILDING, f"facade{int(rng.integers(4))}", _jitter_color(rng, (0.75, 0.65, 0.5)))
        s += rng.uniform(60, 200)


def _highway_extras(rng, road, boxes: _BoxList, s_lo: float, s_hi: float) -> None:
    """Guard rails on both sides and big signs of the highway."""
    for d in (4.7, -10.2):
        s = s_lo
        while s < s_hi:
            boxes.add(road, s + 6, d, 0.35, 12.0, 0.25, 0.4, FENCE, "rail", (0.7, 0.7, 0.72))
            boxes.add(road, s + 6, d, 0.0, 0.12, 0.12, 0.4, FENCE, "pole", (0.55, 0.55, 0.55))
            s += 12.0
    s = s_lo + rng.uniform(50, 250)
    while s < s_hi:
        boxes.add(road, s, 6.5, 0.0, 0.25, 0.25, 3.5, POLE, "pole", (0.5, 0.5, 0.5))
        boxes.add(road, s, 6.5, 3.5, 0.1, 4.0, 2.2, SIGN, "sign_big", (1, 1, 1), np.pi / 2)
        s += rng.uniform(200, 400)



def build_world(motion: Motion, seed: int) -> World:
    """All static and moving content of one run; deterministic in (seed, run)."""
    des = design_of(motion.run)
    land = des.landscape
    rng = rng_for(seed, motion.run, "world")
    road = motion.road
    cross = CROSS[land]
    s_lo, s_hi = float(road.s[0]) + 5, float(road.s[-1]) - 5
    n = motion.t.size
    boxes = _BoxList()
    # s ranges of sharp curves: keep junction-like gaps there.
    curve_gaps = [(motion.s[e.start] - 15, motion.s[min(e.end, n - 1)] + 15) for e in motion.events if e.kind == "curve"]
    stops = [e for e in motion.events if e.kind == "stop"]

    def free(s):
        return not any(a <= s <= b for a, b in curve_gaps)

    if land == "Downtown":
        lights = _downtown_scenery(rng, road, motion, boxes, s_lo, s_hi, free, stops)
    else:
        lights = []
        _roadside_vegetation(rng, road, land, boxes, s_lo, s_hi, free)
        if land == "Countryside":
            _countryside_extras(rng, road, boxes, s_lo, s_hi)
        else:
            _highway_extras(rng, road, boxes, s_lo, s_hi)

    agents = _make_agents(motion, rng, land, cross, boxes, stops)
    raster, origin, res = _ground_raster(motion, cross, stops if land == "Downtown" else [])
    return World(motion.run, land, des.time_of_day, des.weather, motion, _to_arrays(boxes.d), agents,
                 raster, origin, res, MAT[cross["default"]], lights)


def _track(road, s, d):
    x, y, h = road.pose(s, d)
    return x, y, h


def _make_agents(motion, rng, land, cross, boxes, stops) -> list[Agent]:
    road = motion.road
    n = motion.t.size
    t = motion.t
    agents: list[Agent] = []
    next_id = boxes.next_id + 1000

    def add(cls, tex, color, size, s, d, role, yaw_off=0.0, z0=0.0):
        nonlocal next_id
        s = np.clip(s, road.s[0], road.s[-1])
        x, y, h = _track(road, s, d)
        agents.append(Agent(next_id, cls, tex, color, size, x, y, h + yaw_off, role, z0))
        next_id += 1

    # Lead vehicle: in the ego lane, time headway 1.2-2.5 s plus a standstill gap.
    if rng.random() < (0.9 if land != "Countryside" else 0.6):
        headway = rng.uniform(1.2, 2.5)
        gap = 6.0 + headway * motion.speed + 4.0 * np.sin(t / rng.uniform(6, 12) + rng.uniform(0, 6))
        lane = np.interp(motion.s + gap, motion.s, motion.d)
        big = land == "Highway" and rng.random() < 0.3
        add(TRUCK if big else CAR, "truck" if big else "car", CAR_COLORS[int(rng.integers(8))],
            (9.0, 2.5, 3.6) if big else (4.3, 1.8, 1.5), motion.s + gap, lane, "lead")
    lanes_opp = cross["lanes_opposite"]
    v_mean = max(float(np.mean(motion.speed)), 5.0)
    # Oncoming vehicles (on the opposite carriageway or lane), driving the other way.
    rate = {"Highway": 0.35, "Countryside": 0.12, "Downtown": 0.15}[land]
    tt = rng.uniform(0, 3)
    while tt < t[-1] + 8:
        v = {"Highway": 30.0, "Countryside": 20.0, "Downtown": 10.0}[land] * rng.uniform(0.8, 1.15)
        s_meet = np.interp(tt, t, motion.s)  # where the car is when they meet (time tt)
        s_track = s_meet + v * (tt - t)  # before tt it is further ahead
        big = rng.random() < (0.3 if land == "Highway" else 0.1)
        if land == "Downtown" and rng.random() < 0.12:
            add(BUS, "truck", (0.9, 0.6, 0.1), (11.0, 2.5, 3.2), s_track, lanes_opp[0], "oncoming", np.pi)
        else:
            add(TRUCK if big else CAR, "truck" if big else "car", CAR_COLORS[int(rng.integers(8))],
                (10.0, 2.5, 3.6) if big else (4.3, 1.8, 1.5), s_track, float(rng.choice(lanes_opp)), "oncoming", np.pi)
        tt += rng.exponential(1 / rate)
    if land == "Highway":
        # Slow trucks in the right lane that the ego overtakes, faster cars overtaking on the left.
        for _ in range(int(rng.integers(1, 4))):
            v = rng.uniform(22, 25)
            s0 = rng.uniform(30, 300)
            s_truck = s0 + v * t
            # Never closer than 25 m ahead of the car while the car is in the same (right) lane.
            same_lane = np.abs(motion.d) < 1.8
            s_truck = np.where(same_lane, np.maximum(s_truck, motion.s + 25.0), s_truck)
            s_truck = np.maximum.accumulate(s_truck)
            add(TRUCK, "truck", _jitter_color(rng, (0.8, 0.8, 0.8), 0.2), (12.0, 2.5, 3.8), s_truck, 0.0, "slow")
        for _ in range(int(rng.integers(1, 4))):
            v = v_mean + rng.uniform(4, 10)
            s0 = rng.uniform(-80, -10)
            add(CAR, "car", CAR_COLORS[int(rng.integers(8))], (4.5, 1.8, 1.45), s0 + v * t, -7.2, "overtaking")
    if land == "Downtown":
        # Walkers on the sidewalks and pedestrians crossing in front of the car at stops.
        for _ in range(int(rng.integers(6, 14))):
            s0 = rng.uniform(motion.s[0] - 10, motion.s[motion.n_frames - 1] + 120)
            v = rng.uniform(0.8, 1.6) * rng.choice([-1, 1])
            d = float(rng.choice([rng.uniform(4.5, 6.8), rng.uniform(-10.0, -7.6)]))
            add(PERSON, "person", _jitter_color(rng, (0.4, 0.35, 0.5), 0.25), (0.4, 0.5, 1.75), s0 + v * t, d,
                "walker", 0.0 if v > 0 else np.pi)
        for e in stops:
            for _ in range(int(rng.integers(1, 4))):
                s_cross = motion.s[e.start] + rng.uniform(4.5, 7.5)
                t0 = e.start / GARMIN_FPS + rng.uniform(-0.5, 1.5)
                v = rng.uniform(1.0, 1.5)
                d_track = np.clip(6.0 - v * (t - t0), -9.0, 6.0)
                add(PERSON, "person", _jitter_color(rng, (0.5, 0.3, 0.3), 0.25), (0.4, 0.5, 1.75),
                    np.full(n, s_cross), d_track, "crossing", np.pi / 2)
        if rng.random() < 0.5:
            v = rng.uniform(3.5, 5.5)
            s0 = rng.uniform(10, 60)
            add(BICYCLE, "pole", (0.2, 0.2, 0.2), (1.7, 0.5, 1.0), s0 + v * t, 1.0, "cyclist")
            add(RIDER, "person", _jitter_color(rng, (0.3, 0.4, 0.6), 0.2), (0.5, 0.5, 0.8), s0 + v * t, 1.0,
                "cyclist", 0.0, 1.0)
    return agents


def _ground_raster(motion: Motion, cross: dict, stops) -> tuple[np.ndarray, tuple[float, float], float]:
    """Top-down material raster along the road: (raster, origin (x, y) of pixel (0,0), metres/px)."""
    road = motion.road
    margin = 160.0
    x0, x1 = road.x.min() - margin, road.x.max() + margin
    y0, y1 = road.y.min() - margin, road.y.max() + margin
    res = 0.1
    area = (x1 - x0) * (y1 - y0)
    if area / res**2 > 30e6:
        res = float(np.sqrt(area / 30e6))
    w = int(np.ceil((x1 - x0) / res)) + 1
    h = int(np.ceil((y1 - y0) / res)) + 1
    raster = np.full((h, w), MAT[cross["default"]], np.uint8)
    origin = (x0, y1)  # pixel (row 0, col 0) is the north-west corner

    def to_px(x, y):
        return np.stack([(x - origin[0]) / res, (origin[1] - y) / res], axis=-1)

    step = 4  # reference-line samples (0.5 m each) per quad
    idx = np.arange(0, road.s.size, step)

    def strip(d_from, d_to, value, s_from=None, s_to=None):
        sel = idx
        if s_from is not None:
            sel = idx[(road.s[idx] >= s_from) & (road.s[idx] <= s_to)]
        if sel.size < 2:
            return
        xa, ya, _ = road.pose(road.s[sel], d_from)
        xb, yb, _ = road.pose(road.s[sel], d_to)
        pa, pb = to_px(xa, ya), to_px(xb, yb)
        quads = np.stack([pa[:-1], pa[1:], pb[1:], pb[:-1]], axis=1)
        cv2.fillPoly(raster, list(np.round(quads * 4).astype(np.int32)), int(value), lineType=cv2.LINE_8, shift=2)

    for d_from, d_to, mat in cross["strips"]:
        strip(d_from, d_to, MAT[mat])
    for d, width, dash, gap in cross["marks"]:
        if dash == 0:
            strip(d - width / 2, d + width / 2, MAT["paint"])
        else:
            s = float(road.s[0])
            period = dash + gap
            # dashes as separate short strips
            starts = np.arange(np.ceil(s / period) * period, road.s[-1], period)
            for a in starts:
                sa = a
                sel = np.array([sa, sa + dash])
                xa, ya, _ = road.pose(sel, d - width / 2)
                xb, yb, _ = road.pose(sel, d + width / 2)
                quad = np.concatenate([to_px(xa, ya), to_px(xb, yb)[::-1]])
                cv2.fillConvexPoly(raster, np.round(quad * 4).astype(np.int32), MAT["paint"], shift=2)
    for e in stops:  # zebra crossing a few metres ahead of the stop line
        s_c = motion.s[e.start] + 5.0
        strip(-7.0, 3.8, MAT["paint"], s_c - 0.25, s_c + 0.25)  # stop line
        for dz in np.arange(-6.5, 3.5, 1.0):
            sel = np.array([s_c + 1.0, s_c + 4.0])
            xa, ya, _ = road.pose(sel, dz)
            xb, yb, _ = road.pose(sel, dz + 0.5)
            quad = np.concatenate([to_px(xa, ya), to_px(xb, yb)[::-1]])
            cv2.fillConvexPoly(raster, np.round(quad * 4).astype(np.int32), MAT["paint"], shift=2)
    return raster, origin, res
