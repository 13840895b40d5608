"""Files of the vehicle world, written close to the originals' formats, and their readers.

* **Models** (the Warp and Learn CAD folder): ``<name>.ply``, ASCII PLY, one vertex per line
  (``x y z``, metres) and one face per line (``3 a b c red green blue part``: vertex indices
  counter-clockwise from outside, the face's colour, its part index of
  :data:`vehicles.meshes.PARTS`); ``<name>.yaml`` with ``kpoints_3d`` (name -> [x, y, z]),
  ``planes`` (name -> keypoint names in drawing order), ``family``, ``model_id``, ``textured``.
* **Pose views** (Sec. 4.3): ``views.csv``, one line per image: the image and mask files, model
  and family ids, the split, the 4x4 camera-to-world pose (Blender convention, row-major
  ``pose_00 .. pose_33``) and the intrinsics ``fx, fy, cx, cy, width, height``.
* **Novel-view metadata** (Sec. 4.4, the ``meta_<split>/`` YAML of the original loader): per
  image ``kpoints_2d`` (name -> [u, v] as fractions of the image width and height; only the
  keypoints the z-buffer sees), ``vpoint`` ([azimuth, elevation], degrees, Pascal convention),
  ``distance`` (metres), ``focal_px`` and ``cad_idx``.

Every reader checks what it reads and raises :class:`FormatError` naming the file and the line
(1-based) of the first problem. The writers write through :mod:`dreyeve.study.atomic` and never
use the readers, so each checks the other in the tests.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from dreyeve.study.atomic import atomic_write_text

from ..meshes.model import KEYPOINT_NAMES, PARTS, PLANES, VehicleModel


class FormatError(ValueError):
    """A file of the world is malformed; the message starts with ``<path>:<line>:``."""

    def __init__(self, path: str | Path, line: int, problem: str):
        self.path, self.line = Path(path), line
        super().__init__(f"{path}:{line}: {problem}")


# --------------------------------------------------------------------------------------------
# models: PLY + keypoint YAML


def write_ply(path: str | Path, model: VehicleModel) -> Path:
    """The model's mesh as ASCII PLY with per-face colour and part."""
    rgb = model.face_colours()
    out = io.StringIO()
    out.write("ply\nformat ascii 1.0\n")
    out.write(f"comment vehicles model {model.model_id} family {model.family}\n")
    out.write(f"element vertex {len(model.vertices)}\n")
    out.write("property double x\nproperty double y\nproperty double z\n")
    out.write(f"element face {len(model.faces)}\n")
    out.write("property list uchar int vertex_indices\n")
    out.write("property uchar red\nproperty uchar green\nproperty uchar blue\n")
    out.write("property uchar part\nend_header\n")
    np.savetxt(out, model.vertices, fmt="%.9g")
    np.savetxt(out, np.column_stack([np.full(len(model.faces), 3), model.faces, rgb,
                                     model.face_part]).astype(np.int64), fmt="%d")
    return atomic_write_text(path, out.getvalue())


def read_ply(path: str | Path) -> dict[str, np.ndarray]:
    """An ASCII PLY written by :func:`write_ply`.

    Returns:
        ``vertices`` (V, 3) float64, ``faces`` (F, 3) int64, ``face_rgb`` (F, 3) uint8 and
        ``face_part`` (F,) int8.
    Raises:
        FormatError: naming the file and line of the first problem.
    """
    path = Path(path)
    lines = path.read_text(encoding="ascii", errors="replace").splitlines()
    if not lines or lines[0].strip() != "ply":
        raise FormatError(path, 1, "not a PLY file (the first line must be 'ply')")
    if len(lines) < 2 or lines[1].strip() != "format ascii 1.0":
        raise FormatError(path, 2, "only 'format ascii 1.0' is read")
    counts: dict[str, int] = {}
    end = None
    for i, line in enumerate(lines[2:], start=3):
        words = line.split()
        if words[:1] == ["element"]:
            if len(words) != 3 or not words[2].isdigit():
                raise FormatError(path, i, f"bad element line {line!r}")
            counts[words[1]] = int(words[2])
        elif words == ["end_header"]:
            end = i
            break
    if end is None:
        raise FormatError(path, len(lines), "no 'end_header' line")
    for name in ("vertex", "face"):
        if name not in counts:
            raise FormatError(path, end, f"the header declares no '{name}' element")
    n_v, n_f = counts["vertex"], counts["face"]
    body = lines[end:]
    if len(body) < n_v + n_f:
        raise FormatError(path, len(lines) + 1, f"the header announces {n_v} vertices and "
                          f"{n_f} faces, the file ends after {len(body)} lines")
    vertices = np.empty((n_v, 3))
    for k in range(n_v):
        words = body[k].split()
        try:
            if len(words) != 3:
                raise ValueError
            vertices[k] = [float(w) for w in words]
        except ValueError:
            raise FormatError(path, end + k + 1, f"vertex {k}: expected 'x y z', got "
                              f"{body[k]!r}") from None
        if not np.all(np.isfinite(vertices[k])):
            raise FormatError(path, end + k + 1, f"vertex {k} is not finite")
    faces = np.empty((n_f, 3), dtype=np.int64)
    rgb = np.empty((n_f, 3), dtype=np.uint8)
    part = np.empty(n_f, dtype=np.int8)
    for k in range(n_f):
        lineno = end + n_v + k + 1
        words = body[n_v + k].split()
        try:
            values = [int(w) for w in words]
        except ValueError:
            raise FormatError(path, lineno, f"face {k}: non-integer field in "
                              f"{body[n_v + k]!r}") from None
        if len(values) != 8 or values[0] != 3:
            raise FormatError(path, lineno, f"face {k}: expected '3 a b c red green blue part'")
        if min(values[1:4]) < 0 or max(values[1:4]) >= n_v:
            raise FormatError(path, lineno, f"face {k}: vertex index outside 0..{n_v - 1}")
        if not all(0 <= v <= 255 for v in values[4:7]) or not 0 <= values[7] < len(PARTS):
            raise FormatError(path, lineno, f"face {k}: colour or part out of range")
        faces[k], rgb[k], part[k] = values[1:4], values[4:7], values[7]
    if any(line.strip() for line in body[n_v + n_f:]):
        raise FormatError(path, end + n_v + n_f + 1, "data after the last face")
    return {"vertices": vertices, "faces": faces, "face_rgb": rgb, "face_part": part}


def write_keypoints_yaml(path: str | Path, model: VehicleModel) -> Path:
    """The model's annotations (module docstring)."""
    doc = {
        "model_id": int(model.model_id),
        "family": model.family,
        "textured": bool(model.textured),
        "colour": [round(float(c), 4) for c in model.colour],
        "symmetry": "y -> -y (left <-> right)",
        "kpoints_3d": {n: [round(float(v), 9) for v in p]
                       for n, p in zip(KEYPOINT_NAMES, model.keypoints, strict=True)},
        "planes": {name: list(points) for name, points in PLANES.items()},
    }
    return atomic_write_text(path, yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))


def _yaml_document(path: Path) -> tuple[Any, yaml.Node]:
    text = path.read_text(encoding="utf-8")
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else 1
        raise FormatError(path, line, f"not valid YAML ({getattr(exc, 'problem', exc)})") \
            from None
    if not isinstance(data, dict) or node is None:
        raise FormatError(path, 1, "expected a mapping at the top level")
    return data, node


def _require_keys(path: Path, data: dict, keys: tuple[str, ...]) -> None:
    """Raise naming ``path`` (line 1: the document) for the first of ``keys`` it lacks."""
    for key in keys:
        if key not in data:
            raise FormatError(path, 1, f"no '{key}' key")


def _key_lines(node: yaml.Node) -> dict[str, int]:
    """1-based line of each key of a mapping node (and of the keys nested one level below,
    as ``outer.inner``)."""
    lines: dict[str, int] = {}
    if not isinstance(node, yaml.MappingNode):
        return lines
    for key, value in node.value:
        lines[str(key.value)] = key.start_mark.line + 1
        if isinstance(value, yaml.MappingNode):
            for inner, _ in value.value:
                lines[f"{key.value}.{inner.value}"] = inner.start_mark.line + 1
    return lines


def _numbers(value: Any, n: int) -> list[float] | None:
    if not isinstance(value, list) or len(value) != n:
        return None
    if not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
               for v in value):
        return None
    return [float(v) for v in value]


def read_keypoints_yaml(path: str | Path) -> dict[str, Any]:
    """A model's annotation file.

    Returns:
        dict with ``keypoints`` (12, 3) in :data:`KEYPOINT_NAMES` order, ``family``,
        ``model_id``, ``textured`` and ``planes``.
    Raises:
        FormatError: naming the file and line of the first problem.
    """
    path = Path(path)
    data, node = _yaml_document(path)
    lines = _key_lines(node)
    _require_keys(path, data, ("model_id", "family", "kpoints_3d"))
    kp = data["kpoints_3d"]
    if not isinstance(kp, dict):
        raise FormatError(path, lines["kpoints_3d"], "kpoints_3d must map names to [x, y, z]")
    missing = [n for n in KEYPOINT_NAMES if n not in kp]
    if missing:
        raise FormatError(path, lines["kpoints_3d"], f"kpoints_3d lacks {missing}")
    points = []
    for name in KEYPOINT_NAMES:
        xyz = _numbers(kp[name], 3)
        if xyz is None:
            raise FormatError(path, lines.get(f"kpoints_3d.{name}", lines["kpoints_3d"]),
                              f"keypoint {name}: expected [x, y, z] numbers, got {kp[name]!r}")
        points.append(xyz)
    extra = sorted(set(kp) - set(KEYPOINT_NAMES))
    if extra:
        raise FormatError(path, lines.get(f"kpoints_3d.{extra[0]}", lines["kpoints_3d"]),
                          f"unknown keypoint {extra[0]!r}")
    if not isinstance(data["model_id"], int):
        raise FormatError(path, lines["model_id"], "model_id must be an integer")
    return {"keypoints": np.array(points), "family": data["family"],
            "model_id": data["model_id"], "textured": bool(data.get("textured", False)),
            "planes": data.get("planes", {})}


# --------------------------------------------------------------------------------------------
# pose views (Sec. 4.3)

POSE_COLUMNS: tuple[str, ...] = tuple(f"pose_{i}{j}" for i in range(4) for j in range(4))
VIEW_COLUMNS: tuple[str, ...] = ("image", "mask", "model_id", "family_id", "split",
                                 *POSE_COLUMNS, "fx", "fy", "cx", "cy", "width", "height")


def write_pose_views(path: str | Path, rows: list[dict[str, Any]]) -> Path:
    """``views.csv`` from rows holding every name of :data:`VIEW_COLUMNS` (``pose`` may be
    given as a 4x4 array under ``pose``)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(VIEW_COLUMNS)
    for row in rows:
        row = dict(row)
        if "pose" in row:
            pose = np.asarray(row.pop("pose"), dtype=np.float64).reshape(16)
            row.update({c: v for c, v in zip(POSE_COLUMNS, pose, strict=True)})
        writer.writerow([f"{row[c]:.12g}" if isinstance(row[c], float) else row[c]
                         for c in VIEW_COLUMNS])
    return atomic_write_text(path, out.getvalue())


def read_pose_views(path: str | Path) -> list[dict[str, Any]]:
    """``views.csv`` as a list of rows, each with ``pose`` a (4, 4) array.

    Checks: the header, integer ids and sizes, finite numbers, a rigid pose (orthonormal
    rotation with determinant +1, last row 0 0 0 1), positive focal lengths.
    Raises:
        FormatError: naming the file and line of the first problem.
    """
    path = Path(path)
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None or tuple(header) != VIEW_COLUMNS:
            raise FormatError(path, 1, f"expected the header {','.join(VIEW_COLUMNS)}")
        rows = []
        for lineno, fields in enumerate(reader, start=2):
            if not fields:
                continue
            if len(fields) != len(VIEW_COLUMNS):
                raise FormatError(path, lineno, f"{len(fields)} fields, expected "
                                  f"{len(VIEW_COLUMNS)}")
            rec = dict(zip(VIEW_COLUMNS, fields, strict=True))
            try:
                row: dict[str, Any] = {"image": rec["image"], "mask": rec["mask"],
                                       "split": rec["split"]}
                for c in ("model_id", "family_id", "width", "height"):
                    row[c] = int(rec[c])
                for c in ("fx", "fy", "cx", "cy"):
                    row[c] = float(rec[c])
                pose = np.array([float(rec[c]) for c in POSE_COLUMNS]).reshape(4, 4)
            except ValueError as exc:
                raise FormatError(path, lineno, f"not a number ({exc})") from None
            if not np.all(np.isfinite(pose)) or not all(
                    math.isfinite(row[c]) for c in ("fx", "fy", "cx", "cy")):
                raise FormatError(path, lineno, "non-finite value")
            rot = pose[:3, :3]
            if (np.abs(rot.T @ rot - np.eye(3)).max() > 1e-6 or np.linalg.det(rot) < 0
                    or np.abs(pose[3] - [0, 0, 0, 1]).max() > 1e-9):
                raise FormatError(path, lineno, "the pose is not a rigid transform")
            if row["fx"] <= 0 or row["fy"] <= 0 or row["width"] <= 0 or row["height"] <= 0:
                raise FormatError(path, lineno, "focal lengths and sizes must be positive")
            row["pose"] = pose
            rows.append(row)
    return rows


# --------------------------------------------------------------------------------------------
# novel-view metadata (Sec. 4.4)


def write_view_meta(path: str | Path, *, kpoints_2d: dict[str, tuple[float, float]],
                    azimuth: float, elevation: float, distance: float, focal_px: float,
                    cad_idx: int) -> Path:
    """One image's ``meta_<split>/<image>.yaml`` (module docstring)."""
    doc = {
        "kpoints_2d": {n: [round(float(u), 6), round(float(v), 6)]
                       for n, (u, v) in kpoints_2d.items()},
        "vpoint": [round(float(azimuth), 6), round(float(elevation), 6)],
        "distance": round(float(distance), 6),
        "focal_px": float(focal_px),
        "cad_idx": int(cad_idx),
    }
    return atomic_write_text(path, yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))


def read_view_meta(path: str | Path) -> dict[str, Any]:
    """One image's metadata; keypoint fractions must lie in [0, 1].

    Returns:
        dict with ``kpoints_2d`` (name -> (u, v) fractions), ``azimuth``, ``elevation``,
        ``distance``, ``focal_px``, ``cad_idx``.
    Raises:
        FormatError: naming the file and line of the first problem.
    """
    path = Path(path)
    data, node = _yaml_document(path)
    lines = _key_lines(node)
    _require_keys(path, data, ("kpoints_2d", "vpoint", "cad_idx"))
    kp = data["kpoints_2d"] or {}
    if not isinstance(kp, dict):
        raise FormatError(path, lines["kpoints_2d"], "kpoints_2d must map names to [u, v]")
    points = {}
    for name, value in kp.items():
        line = lines.get(f"kpoints_2d.{name}", lines["kpoints_2d"])
        if name not in KEYPOINT_NAMES:
            raise FormatError(path, line, f"unknown keypoint {name!r}")
        uv = _numbers(value, 2)
        if uv is None or not all(0.0 <= c <= 1.0 for c in uv):
            raise FormatError(path, line, f"keypoint {name}: expected [u, v] fractions in "
                              f"[0, 1], got {value!r}")
        points[name] = (uv[0], uv[1])
    vpoint = _numbers(data["vpoint"], 2)
    if vpoint is None:
        raise FormatError(path, lines["vpoint"], "vpoint must be [azimuth, elevation]")
    if not isinstance(data["cad_idx"], int) or isinstance(data["cad_idx"], bool):
        raise FormatError(path, lines["cad_idx"], "cad_idx must be an integer")
    return {"kpoints_2d": points, "azimuth": vpoint[0], "elevation": vpoint[1],
            "distance": float(data.get("distance", math.nan)),
            "focal_px": float(data.get("focal_px", math.nan)), "cad_idx": data["cad_idx"]}
