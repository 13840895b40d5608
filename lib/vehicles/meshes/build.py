"""Procedural vehicle meshes: a body lofted along the length from a side profile, four wheels and
four lamps, each a closed, outward-oriented triangle surface.

The body is a sequence of cross-sections at non-uniform stations ``x_f`` along the length (dense
over the wheel arches, sparse elsewhere, every profile break and keypoint included exactly).
Each cross-section is the rectangle ``|y| <= width / 2``, ``z_bottom(x_f) <= z <= z_top(x_f)``
walked as a closed ring (left side up, roof across, right side down, floor across); consecutive
rings are joined by quads, the two end rings closed by fans. The sides are therefore exactly the
planes ``y = +-width / 2`` and the roof exactly ``z = height``: the left, right and roof faces of
Warp and Learn are truly planar; the front and back faces (hood + windshield, trunk + rear
window) are planar only approximately (:func:`plane_deviation` measures by how much).
``z_bottom`` is the clearance, lifted into an arch over each wheel. Wheels are cylinders along y
whose outer caps are flush with the body sides, their centres the wheel keypoints.

Standardisation (Sec. 4.3.3): every model is centred on x = y = 0 (its bounding box), faces +x,
stands on z = 0 (the wheels touch the ground); :func:`standardised` rescales a copy to the pose
world's convention (major dimension 6, bounding-box centre at the origin).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import KEYPOINT_MIRROR, KEYPOINT_NAMES, PARTS, VehicleModel, plane_indices
from .topology import signed_volume


class ParameterError(ValueError):
    """A model's proportions cannot be built (a wheel would cut the hood, arches overlap, ...)."""


@dataclass(frozen=True)
class Tessellation:
    """How finely a model is triangulated (part of the world's cache key).

    Attributes:
        stations: (low, high) cross-sections spread evenly along the length; each model draws
            its count in this range, so triangle counts and sizes differ between models.
        arch_stations: extra cross-sections over each wheel arch.
        roof_segments: segments across the width (roof and floor).
        lower_rows: rows of each side below the belt line.
        upper_rows: rows of each side above the belt line (the side windows).
        wheel_segments: segments around each wheel.
    """

    stations: tuple[int, int] = (16, 40)
    arch_stations: int = 40
    roof_segments: int = 8
    lower_rows: int = 4
    upper_rows: int = 2
    wheel_segments: int = 32


#: Gap (metres) between a wheel's top and its arch.
ARCH_GAP = 0.04
#: Thinnest body (metres) left between the floor and the top.
MIN_THICKNESS = 0.08
#: Lamps: protrusion from the front / back face, size as fractions of width and face height.
LAMP_DEPTH = 0.015
LAMP_WIDTH_FRAC = 0.2
LAMP_HEIGHT = 0.12
#: Belt line: the side windows start at this share of the way from floor to roof at most.
BELT_FRAC = 0.62
#: Side stripe (textured models): the band between these shares of the lower side.
STRIPE_ROWS = (2,)


def profile_breaks(p: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """Break points of the top profile: (x_f, z) arrays, x_f from the front (metres)."""
    xs = [0.0]
    zs = [p["h_front"]]
    steps = [(p["hood_len"], p["h_hood"]), (p["ws_len"], p["h_cab"]),
             (p["cab_roof_len"], p["h_cab"]), (p["step_len"], p["height"]),
             (p["roof_len"], p["height"]), (p["rw_len"], p["h_deck"])]
    for run, z in steps:
        if run > 1e-9:
            xs.append(xs[-1] + run)
            zs.append(z)
    if p["length"] - xs[-1] > 1e-9:
        xs.append(p["length"])
        zs.append(p["h_back"])
    else:
        zs[-1] = p["h_back"]
    return np.array(xs), np.array(zs)


def key_stations(p: dict[str, float]) -> dict[str, float]:
    """x_f (metres from the front) of the windshield top and of the rear-window top."""
    ws_top = p["hood_len"] + p["ws_len"]
    rw_top = ws_top + p["cab_roof_len"] + p["step_len"] + p["roof_len"]
    return {"ws_top": ws_top, "rw_top": rw_top, "rw_bottom": rw_top + p["rw_len"]}


def top_height(p: dict[str, float], x_f: np.ndarray) -> np.ndarray:
    xs, zs = profile_breaks(p)
    return np.interp(x_f, xs, zs)


def _arch_radius(p: dict[str, float]) -> float:
    """Radius of an arch centred at the clearance height that clears its wheel by ARCH_GAP."""
    return 2 * p["wheel_radius"] + ARCH_GAP - p["clearance"]


def axles(p: dict[str, float]) -> tuple[float, float]:
    """x_f of the front and rear axles (metres from the front)."""
    return p["front_axle"], p["length"] - p["rear_axle"]


def bottom_height(p: dict[str, float], x_f: np.ndarray) -> np.ndarray:
    """The floor: the clearance, lifted into a circular arch over each wheel."""
    x_f = np.asarray(x_f, dtype=np.float64)
    z = np.full_like(x_f, p["clearance"])
    radius = _arch_radius(p)
    for xc in axles(p):
        dx = x_f - xc
        inside = np.abs(dx) < radius
        arch = p["clearance"] + np.sqrt(np.maximum(radius ** 2 - dx ** 2, 0.0))
        z = np.where(inside, np.maximum(z, arch), z)
    return z


def check_params(p: dict[str, float]) -> None:
    """Raise :class:`ParameterError` when proportions cannot make a sound vehicle."""
    needed = ("length", "width", "height", "h_front", "h_hood", "h_cab", "hood_len", "ws_len",
              "cab_roof_len", "step_len", "roof_len", "rw_len", "h_deck", "h_back",
              "wheel_radius", "tire_width", "front_axle", "rear_axle", "clearance")
    missing = [n for n in needed if n not in p]
    if missing:
        raise ParameterError(f"missing proportions {missing}")
    stations = key_stations(p)
    if stations["rw_bottom"] > p["length"] + 1e-9 or p["roof_len"] <= 0.2:
        raise ParameterError("the profile is longer than the vehicle or has no roof")
    radius = _arch_radius(p)
    front, rear = axles(p)
    if front - radius < 0.05 or rear + radius > p["length"] - 0.05:
        raise ParameterError("a wheel arch reaches past the bumper")
    if rear - front < 2 * radius + 0.2:
        raise ParameterError("the wheel arches overlap")
    x = np.linspace(0, p["length"], 400)
    if np.any(bottom_height(p, x) > top_height(p, x) - MIN_THICKNESS):
        raise ParameterError("an arch cuts through the hood or the trunk")
    if p["h_front"] - LAMP_HEIGHT - 0.05 < p["clearance"] or \
            p["h_back"] - LAMP_HEIGHT - 0.05 < p["clearance"]:
        raise ParameterError("the front or back face is too low for its lamps")
    if p["tire_width"] > 0.3 * p["width"]:
        raise ParameterError("tires too wide")


# --------------------------------------------------------------------------------------------
# pieces


def _stations(p: dict[str, float], n_even: int, n_arch: int) -> np.ndarray:
    """Sorted x_f stations: even ones, dense ones over the arches, every break and keypoint."""
    length = p["length"]
    exact = np.unique(np.concatenate([[0.0, length], profile_breaks(p)[0],
                                      list(key_stations(p).values()), list(axles(p))]))
    parts = [np.linspace(0.0, length, n_even)]
    radius = _arch_radius(p)
    for xc in axles(p):
        # cosine spacing: densest at the arch's ends, where the floor's slope is steepest
        t = np.linspace(0.0, np.pi, n_arch)
        parts.append(xc - radius * np.cos(t))
    extra = np.concatenate(parts)
    extra = extra[(extra > 0) & (extra < length)]
    # drop extra stations too close to an exact one or to each other
    extra = extra[np.min(np.abs(extra[:, None] - exact[None, :]), axis=1) > 2e-3]
    extra = np.unique(extra)
    extra = extra[np.concatenate([[True], np.diff(extra) > 2e-3])]
    return np.unique(np.concatenate([exact, extra]))


def _side_levels(z_b: float, z_t: float, tess: Tessellation) -> np.ndarray:
    """Heights of one side's row boundaries, floor to top (lower_rows + upper_rows + 1)."""
    belt = z_b + BELT_FRAC * (z_t - z_b)
    lower = np.linspace(z_b, belt, tess.lower_rows + 1)
    upper = np.linspace(belt, z_t, tess.upper_rows + 1)[1:]
    return np.concatenate([lower, upper])


def _ring(width: float, levels: np.ndarray, n_across: int) -> np.ndarray:
    """One closed cross-section ring of (y, z) points: left side up, roof to the right, right
    side down, floor back to the left (the starting corner is not repeated)."""
    z_b, z_t = levels[0], levels[-1]
    half = width / 2
    ys = np.linspace(half, -half, n_across + 1)
    left = np.stack([np.full(len(levels), half), levels], axis=1)
    top = np.stack([ys[1:], np.full(n_across, z_t)], axis=1)
    right = np.stack([np.full(len(levels) - 1, -half), levels[::-1][1:]], axis=1)
    floor = np.stack([ys[::-1][1:-1], np.full(n_across - 1, z_b)], axis=1)
    return np.concatenate([left, top, right, floor])


def _outward(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``faces`` of one closed component, reversed if they enclose a negative volume."""
    return faces if signed_volume(vertices, faces) > 0 else faces[:, ::-1].copy()


def _body(p: dict[str, float], tess: Tessellation, n_even: int, textured: bool, cargo: bool
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x_f = _stations(p, n_even, tess.arch_stations)
    z_top = top_height(p, x_f)
    z_bot = bottom_height(p, x_f)
    n_rows = tess.lower_rows + tess.upper_rows
    rings = [_ring(p["width"], _side_levels(zb, zt, tess), tess.roof_segments)
             for zb, zt in zip(z_bot, z_top, strict=True)]
    m = len(rings[0])
    n = len(x_f)
    x_vehicle = p["length"] / 2 - x_f  # the front at +x
    vertices = np.concatenate([np.column_stack([np.full(m, x), r[:, 0], r[:, 1]])
                               for x, r in zip(x_vehicle, rings, strict=True)])
    # ring position k -> region: left side rows 0..n_rows-1, roof, right side, floor
    region = np.empty(m, dtype=object)
    row = np.full(m, -1)
    for k in range(m):
        if k < n_rows:
            region[k], row[k] = "left", k
        elif k < n_rows + tess.roof_segments:
            region[k] = "roof"
        elif k < 2 * n_rows + tess.roof_segments:
            region[k], row[k] = "right", 2 * n_rows + tess.roof_segments - 1 - k
        else:
            region[k] = "floor"
    roof_col = np.arange(m) - n_rows  # column index across the roof for roof segments
    stations = key_stations(p)
    windshield = (p["hood_len"], stations["ws_top"])
    rear_window = (stations["rw_top"], stations["rw_bottom"])
    side_window = (p["hood_len"] + 0.03,
                   (stations["ws_top"] + p["cab_roof_len"] - 0.03) if cargo and p["cab_roof_len"]
                   else (stations["ws_top"] + 0.45) if cargo
                   else stations["rw_top"] - 0.03)
    faces, parts = [], []
    body, window, stripe = PARTS.index("body"), PARTS.index("window"), PARTS.index("stripe")
    for i in range(n - 1):
        xm = 0.5 * (x_f[i] + x_f[i + 1])
        for k in range(m):
            a, b = i * m + k, i * m + (k + 1) % m
            c, d = (i + 1) * m + (k + 1) % m, (i + 1) * m + k
            # split each quad along the diagonal that mirrors its twin's across y = 0, so that
            # the triangulation (not only the vertex set) is left-right symmetric
            if vertices[a, 1] + vertices[b, 1] < 0:
                faces += [(a, b, d), (b, c, d)]
            else:
                faces += [(a, b, c), (a, c, d)]
            part = body
            if region[k] == "roof":
                if windshield[0] < xm < windshield[1] or \
                        (not cargo and rear_window[0] < xm < rear_window[1]):
                    part = window
                elif textured and abs(roof_col[k] - (tess.roof_segments - 1) / 2) < 1:
                    part = stripe
            elif region[k] in ("left", "right"):
                if row[k] >= tess.lower_rows and side_window[0] < xm < side_window[1]:
                    part = window
                elif textured and row[k] in STRIPE_ROWS:
                    part = stripe
            parts += [part, part]
    # end caps: fans around the centre of the first and last rings
    centres = []
    for i in (0, n - 1):
        ring = vertices[i * m:(i + 1) * m]
        centres.append(ring.mean(axis=0))
    first_c, last_c = len(vertices), len(vertices) + 1
    vertices = np.concatenate([vertices, np.array(centres)])
    for k in range(m):
        faces.append((first_c, (k + 1) % m, k))
        last = (n - 1) * m
        faces.append((last_c, last + k, last + (k + 1) % m))
        parts += [body, body]
    faces = np.array(faces, dtype=np.int64)
    return vertices, _outward(vertices, faces), np.array(parts, dtype=np.int8)


def _wheel(xc: float, zc: float, radius: float, y_out: float, y_in: float, segments: int
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """A closed cylinder along y: outer cap (rim disc + tire annulus), tread, inner cap.

    Returns:
        vertices, faces, parts, and the index of the outer cap's centre (the wheel keypoint).
    """
    t = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    circle = np.stack([np.cos(t), np.sin(t)], axis=1)

    def ring(r: float, y: float) -> np.ndarray:
        return np.column_stack([xc + r * circle[:, 0], np.full(segments, y),
                                zc + r * circle[:, 1]])

    rim, tire_out, tire_in = ring(0.62 * radius, y_out), ring(radius, y_out), ring(radius, y_in)
    centre_out, centre_in = np.array([[xc, y_out, zc]]), np.array([[xc, y_in, zc]])
    vertices = np.concatenate([rim, tire_out, tire_in, centre_out, centre_in])
    s = segments
    c_out, c_in = 3 * s, 3 * s + 1
    faces, parts = [], []
    rim_part, tire_part = PARTS.index("rim"), PARTS.index("tire")
    for k in range(s):
        k1 = (k + 1) % s
        faces.append((c_out, k, k1))
        parts.append(rim_part)
        faces += [(k, s + k, s + k1), (k, s + k1, k1)]
        faces += [(s + k, 2 * s + k, 2 * s + k1), (s + k, 2 * s + k1, s + k1)]
        faces.append((c_in, 2 * s + k1, 2 * s + k))
        parts += [tire_part] * 5
    faces = np.array(faces, dtype=np.int64)
    return vertices, _outward(vertices, faces), np.array(parts, dtype=np.int8), c_out


def _box(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned box as 8 vertices and 12 outward triangles."""
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))], dtype=np.int64)
    return corners, _outward(corners, faces)


def _mirror(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The image under y -> -y (faces reversed so that they stay outward)."""
    return vertices * np.array([1.0, -1.0, 1.0]), faces[:, ::-1].copy()


# --------------------------------------------------------------------------------------------
# the model


def build_model(model_id: int, family: str, p: dict[str, float], *, colour: np.ndarray,
                stripe_colour: np.ndarray, textured: bool, tess: Tessellation = Tessellation(),
                n_stations: int | None = None) -> VehicleModel:
    """A standardised :class:`VehicleModel` from proportions ``p`` (metres).

    Args:
        n_stations: even cross-sections along the length (default: the middle of
            ``tess.stations``).
    """
    check_params(p)
    n_even = n_stations or (tess.stations[0] + tess.stations[1]) // 2
    cargo = family == "cargo"
    pieces: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    pieces.append(_body(p, tess, n_even, textured, cargo))
    length, width, r = p["length"], p["width"], p["wheel_radius"]
    wheel_keys: dict[str, np.ndarray] = {}
    offset = sum(len(v) for v, _, _ in pieces)
    front, rear = axles(p)
    for name, x_f in (("front", front), ("back", rear)):
        v, f, part, centre = _wheel(length / 2 - x_f, r, r, width / 2, width / 2 - p["tire_width"],
                                    tess.wheel_segments)
        wheel_keys[f"left_{name}_wheel"] = v[centre]
        vm, fm = _mirror(v, f)
        wheel_keys[f"right_{name}_wheel"] = vm[centre]
        pieces += [(v, f, part), (vm, fm, part.copy())]
    lamp_w = LAMP_WIDTH_FRAC * width
    head_z = p["h_front"] - 0.06 - LAMP_HEIGHT
    tail_z = p["h_back"] - 0.06 - LAMP_HEIGHT
    y_lo = width / 2 - 0.08 - lamp_w
    for x0, x1, z0, part_name in ((length / 2 - 0.003, length / 2 + LAMP_DEPTH, head_z,
                                   "head_light"),
                                  (-length / 2 - LAMP_DEPTH, -length / 2 + 0.003, tail_z,
                                   "tail_light")):
        v, f = _box(np.array([x0, y_lo, z0]), np.array([x1, y_lo + lamp_w, z0 + LAMP_HEIGHT]))
        part = np.full(len(f), PARTS.index(part_name), dtype=np.int8)
        vm, fm = _mirror(v, f)
        pieces += [(v, f, part), (vm, fm, part.copy())]
    vertices, faces, parts = [], [], []
    offset = 0
    for v, f, part in pieces:
        vertices.append(v)
        faces.append(f + offset)
        parts.append(part)
        offset += len(v)
    vertices = np.concatenate(vertices)
    faces = np.concatenate(faces)
    parts = np.concatenate(parts)
    stations = key_stations(p)
    half = width / 2
    named = {
        **wheel_keys,
        "upper_left_windshield": (length / 2 - stations["ws_top"], half, p["h_cab"]),
        "upper_left_rearwindow": (length / 2 - stations["rw_top"], half, p["height"]),
        "left_front_light": (length / 2, half, head_z + LAMP_HEIGHT / 2),
        "left_back_trunk": (-length / 2, half, p["h_back"]),
    }
    for left in ("upper_left_windshield", "upper_left_rearwindow", "left_front_light",
                 "left_back_trunk"):
        x, y, z = named[left]
        named[left.replace("left", "right")] = (x, -y, z)
    keypoints = np.array([named[n] for n in KEYPOINT_NAMES], dtype=np.float64)
    # standardise: bounding box centred on x = y = 0, wheels on z = 0
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    shift = np.array([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    return VehicleModel(
        model_id=model_id, family=family, vertices=vertices + shift, faces=faces,
        face_part=parts, keypoints=keypoints + shift, colour=np.asarray(colour, dtype=float),
        stripe_colour=np.asarray(stripe_colour, dtype=float), textured=bool(textured),
        params={k: float(v) for k, v in p.items()})


def mirror_model(model: VehicleModel) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and keypoints of the model's mirror image (y -> -y), the keypoints re-ordered
    so that each name holds its own mirror's position (equal to the model's for a symmetric
    model)."""
    flip = np.array([1.0, -1.0, 1.0])
    return model.vertices * flip, (model.keypoints * flip)[list(KEYPOINT_MIRROR)]


def plane_deviation(model: VehicleModel, plane: str) -> float:
    """Largest distance (metres) of the plane's keypoints from their least-squares plane: 0 for
    an exactly planar keypoint polygon."""
    pts = model.plane_points(plane)
    centred = pts - pts.mean(axis=0)
    normal = np.linalg.svd(centred)[2][-1]
    return float(np.max(np.abs(centred @ normal)))


def standardised(model: VehicleModel, major: float = 6.0) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and keypoints in the pose world's units (Sec. 4.3.3): scaled so that the major
    dimension is ``major``, the bounding-box centre (z included) at the origin."""
    lo, hi = model.vertices.min(axis=0), model.vertices.max(axis=0)
    centre = (lo + hi) / 2
    scale = major / float(np.max(hi - lo))
    return (model.vertices - centre) * scale, (model.keypoints - centre) * scale


def keypoint_planes(model: VehicleModel) -> dict[str, list[int]]:
    """Each planar face's keypoint indices (drawing order)."""
    return {name: plane_indices(name) for name in ("left", "right", "roof", "front", "back")}
