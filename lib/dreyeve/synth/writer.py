"""Writing a synthetic dataset in the public-release layout (see the package docstring)."""

from __future__ import annotations

import io
import json
import os
import shutil
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ..analysis.trajectory import trajectory_labels
from ..data import (
    ETG_FPS,
    GARMIN_FPS,
    GARMIN_SIZE,
    MAP_WINDOW_FRAMES,
    SET_NAMES,
    SIGMA_FULL_RES_PX,
    TRUTH_DIR,
)
from ..fixmaps.render import render_maps
from ..study.atomic import atomic_write_bytes, atomic_write_text, file_sha256
from ..study.parallel import map_jobs
from . import rig
from .design import DESIGN, design_of, design_text
from .driver import n_etg_frames, simulate_gaze
from .motion import rng_for, simulate_motion, speed_course_text
from .render import render_view, to_uint8
from .sensor import add_noise
from .world import build_world

#: Version of the generator; part of every run's ``.complete`` marker.
#: 1.2: sizes in ``meta.json`` are (height, width). 1.3: true optical flow in ``flow.npz``.
#: 1.4: boxes drawn by one compiled pass (``raster``: pixel coverage within a pixel of the old
#: OpenCV fills), the sensor noise drawn by ``sensor`` (its distribution unchanged, another
#: random stream), the fixation-map video in grey JPEGs, the truth's npz at zlib level 1.
SYNTH_VERSION = "1.4"
#: The truth holds the roof camera's true motion field for frames f with f % every == offset.
TRUE_FLOW_EVERY, TRUE_FLOW_OFFSET = 50, 25


def sigma_px(scale: float) -> float:
    """Gaussian sigma (roof pixels of the working resolution) of the oracle fixation maps: the
    release's :data:`dreyeve.data.SIGMA_FULL_RES_PX`, scaled with the frame height."""
    roof, _ = rig.sizes(scale)
    return SIGMA_FULL_RES_PX * roof[0] / GARMIN_SIZE[0]


def _params(run: int, frames_per_run: int, scale: float, seed: int) -> dict:
    return {"version": SYNTH_VERSION, "run": int(run), "frames": int(frames_per_run), "scale": float(scale),
            "seed": int(seed)}


# ---------------------------------------------------------------------------------- file helpers


NPZ_COMPRESSLEVEL = 1  # zlib's fastest: labels take 2x the space of level 6 in 1/3 of the time


def save_npz(path: Path, **arrays) -> None:
    """Compressed npz with fixed zip timestamps, so equal arrays give byte-identical files."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, arr in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            a = io.BytesIO()
            np.lib.format.write_array(a, np.asanyarray(arr), allow_pickle=False)
            zf.writestr(info, a.getvalue(), compresslevel=NPZ_COMPRESSLEVEL)
    _write_bytes(path, buf.getvalue())


def _write_bytes(path: Path, data: bytes) -> None:
    atomic_write_bytes(path, data)


def _write_text(path: Path, text: str) -> None:
    atomic_write_text(path, text)


class _Video:
    """MJPG AVI writer of RGB frames, or of grey frames (one-channel JPEGs, which readers
    decode to three equal channels) when ``grey`` (intra-only, so seeking is exact)."""

    def __init__(self, path: Path, fps: float, size: tuple[int, int], grey: bool = False):
        height, width = size
        self.writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps,
                                      (width, height), isColor=not grey)
        if not self.writer.isOpened():
            raise RuntimeError(f"cannot open a video writer for {path}")

    def write_rgb(self, rgb: np.ndarray) -> None:
        self.writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))

    def write_grey(self, grey: np.ndarray) -> None:
        self.writer.write(grey)

    def close(self) -> None:
        self.writer.release()


# ---------------------------------------------------------------------------------- one run


def fixation_map(points: np.ndarray, size: tuple[int, int], sigma: float) -> np.ndarray | None:
    """Oracle map (thesis Eq. 3.1): pixel-wise max of isotropic Gaussians at ``points`` (n, 2)
    in the target frame's pixels, normalised to max 1, values < 1e-4 set to 0; rendered by the
    pipeline's own :func:`dreyeve.fixmaps.render.render_maps`. ``size`` is (H, W). None if
    empty."""
    if len(points) == 0:
        return None
    m = render_maps([np.asarray(points, np.float64)], tuple(size), sigma=(sigma, sigma))[0]
    return m if m.max() > 0 else None


def samples_by_frame(gaze, n_frames: int) -> list[np.ndarray]:
    """Indices of the gaze samples with a world point (no blink) of each garmin frame."""
    valid = np.isfinite(gaze.point).all(1)
    order = np.argsort(gaze.frame_gar, kind="stable")
    order = order[valid[order]]
    bounds = np.searchsorted(gaze.frame_gar[order], np.arange(n_frames + 1))
    return [order[bounds[f]:bounds[f + 1]] for f in range(n_frames)]


def window_points(gaze, by_frame: list[np.ndarray], cam, frame: int, half: int) -> np.ndarray:
    """(k, 2) roof px in ``cam`` (the roof camera of ``frame``) of the true gaze samples of
    frames ``frame - half .. frame + half`` (clipped at the run's ends): the points of the oracle
    map of ``frame`` (the Eq. 3.1 window). ``by_frame`` from :func:`samples_by_frame`."""
    n = len(by_frame)
    idx = np.concatenate(by_frame[max(0, frame - half):min(n, frame + half + 1)])
    if not idx.size:
        return np.zeros((0, 2))
    uv, _ = cam.project(gaze.point[idx])
    return uv[np.isfinite(uv).all(1)]


def _fit_homography(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares homography src -> dst (both (n, 2)) and its RMS transfer error (px)."""
    ok = np.isfinite(src).all(1) & np.isfinite(dst).all(1)
    if ok.sum() < 8:
        return np.full((3, 3), np.nan), float("nan")
    H, _ = cv2.findHomography(src[ok].astype(np.float64), dst[ok].astype(np.float64), 0)
    if H is None:
        return np.full((3, 3), np.nan), float("nan")
    p = cv2.perspectiveTransform(src[ok][None].astype(np.float64), H)[0]
    return H / H[2, 2], float(np.sqrt(np.mean(np.sum((p - dst[ok]) ** 2, 1))))


def _grid(size, nx=16, ny=12):
    h, w = size
    u, v = np.meshgrid((np.arange(nx) + 0.5) * w / nx, (np.arange(ny) + 0.5) * h / ny)
    return np.stack([u.ravel(), v.ravel()], -1)


def _backproject(cam, uv, depth_img):
    """World points of pixels ``uv`` (n, 2) with z-depths from a depth image (NaN where < 2 m)."""
    ui = np.clip(uv[:, 0].astype(int), 0, cam.size[1] - 1)
    vi = np.clip(uv[:, 1].astype(int), 0, cam.size[0] - 1)
    z = depth_img[vi, ui].astype(float)
    z[z < 2.0] = np.nan
    rays = np.stack([(uv[:, 0] - cam.K[0, 2]) / cam.K[0, 0], (uv[:, 1] - cam.K[1, 2]) / cam.K[1, 1], np.ones(len(uv))], -1)
    return (rays * z[:, None]) @ cam.R + cam.C


def true_forward_flow(cam0, cam1, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """True motion field of the static scene from camera ``cam0`` to ``cam1`` (consecutive roof
    frames), on ``cam0``'s pixel grid, from the rendered z-depth of ``cam0``'s frame.

    Only pixels whose depth is exact are valid: the ground plane (the depth equals the analytic
    ray-ground intersection) and the sky (rendered at 1e4 m, i.e. at infinity). Box and quad faces
    are drawn with one depth per face, and agents move, so they are left out.

    Returns:
        flow (H, W, 2) float32 px (u right, v down), valid (H, W) bool.
    """
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    K0, K1 = cam0.K, cam1.K
    rays = np.stack([(u - K0[0, 2]) / K0[0, 0], (v - K0[1, 2]) / K0[1, 1], np.ones_like(u)], -1)
    z = depth.astype(np.float64)
    world = (rays * z[..., None]).reshape(-1, 3) @ cam0.R + cam0.C
    pc = (world - cam1.C) @ cam1.R.T
    with np.errstate(invalid="ignore", divide="ignore"):
        uv1 = pc[:, :2] / pc[:, 2:3] * np.array([K1[0, 0], K1[1, 1]]) + K1[:2, 2]
    flow = (uv1.reshape(h, w, 2) - np.stack([u, v], -1)).astype(np.float32)
    ray_z = (rays.reshape(-1, 3) @ cam0.R)[:, 2].reshape(h, w)  # world up-component of each ray
    with np.errstate(invalid="ignore", divide="ignore"):
        ground = np.where(ray_z < -1e-6, -cam0.C[2] / ray_z, np.inf)
    on_ground = np.isfinite(ground) & (np.abs(z - ground) <= 1e-3 * np.where(
        np.isfinite(ground), ground, 0.0))
    valid = on_ground | (z >= 1e4 * (1 - 1e-6))
    valid &= np.isfinite(flow).all(-1) & (pc[:, 2].reshape(h, w) > 0)
    return flow, valid


def _post_roof(img, look_night, rain, rng, rng_noise):
    rgb = to_uint8(img, gain=1.0 if not look_night else 2.2)
    if rain:
        h, w = rgb.shape[:2]
        streaks = np.zeros((h, w), np.uint8)
        n = int(w * h / 2500)
        x = rng.integers(0, w, n)
        y = rng.integers(0, h, n)
        ln = rng.integers(max(2, h // 40), max(4, h // 15), n)
        for xi, yi, li in zip(x, y, ln, strict=True):
            cv2.line(streaks, (int(xi), int(yi)), (int(xi) + 1, int(yi + li)), 255, 1)
        rgb = cv2.addWeighted(rgb, 1.0, cv2.merge([streaks] * 3), 0.12, 0)
    return add_noise(rgb, 1.5 if not look_night else 3.0, rng_noise)


# ETG colour response: a little warmer and less saturated, its own gamma and noise.
_ETG_COLOR = np.array([[0.92, 0.10, 0.02], [0.05, 0.88, 0.07], [0.02, 0.10, 0.80]], np.float32)


def _post_etg(img, gain, rng_noise):
    x = cv2.transform(img, _ETG_COLOR * np.float32(gain))  # (img @ _ETG_COLOR.T) * gain; to_uint8 clips
    rgb = to_uint8(x, gamma=1 / 1.9).astype(np.float32)
    rgb = cv2.GaussianBlur(rgb, (3, 3), 0.6).astype(np.uint8)
    return add_noise(rgb, 3.0, rng_noise)


@dataclass
class _RoofPass:
    """What the roof camera's pass leaves for the later steps (n garmin frames)."""

    cams: list  # n roof cameras
    labels: np.ndarray  # (n, H, W) uint8 semantic truth
    depth_grid: list  # n (g, 3) world points of the pixel grid (NaN: no depth)
    grid: np.ndarray  # (g, 2) the roof pixel grid the homographies are fitted on
    objects: list  # (frame, oid, cls, x0, y0, x1, y1, distance) of every visible object
    flow_frames: list = field(default_factory=list)  # frames f of the true motion field into f
    flows: list = field(default_factory=list)  # (H, W, 2) float16 px
    flow_valid: list = field(default_factory=list)  # (H, W) bool


def _render_roof(world, motion, n: int, roof_size: tuple[int, int], *, night: bool, rain: bool,
                 rng_post, rng_noise, out_dir: Path) -> _RoofPass:
    """Render the roof camera's ``n`` frames into ``video_garmin.avi`` and ``mean_frame.png``;
    keep the labels, depths, visible objects and the sampled true motion fields."""
    cams = [rig.roof_camera(motion, f / GARMIN_FPS, roof_size) for f in range(n)]
    roof = _RoofPass(cams=cams, labels=np.zeros((n, *roof_size), np.uint8), depth_grid=[],
                     grid=_grid(roof_size), objects=[])
    video = _Video(out_dir / "video_garmin.avi", GARMIN_FPS, roof_size)
    mean_acc = np.zeros((*roof_size, 3), np.float64)
    for f in range(n):
        vis: list = []
        img, lab, depth = render_view(world, cams[f], f / GARMIN_FPS, visible=vis)
        if f + 1 < n and (f + 1) % TRUE_FLOW_EVERY == TRUE_FLOW_OFFSET:
            field_, valid = true_forward_flow(cams[f], cams[f + 1], depth)
            roof.flow_frames.append(f + 1)
            with np.errstate(over="ignore"):  # beyond float16: inf, read as not valid
                roof.flows.append(field_.astype(np.float16))
            roof.flow_valid.append(valid)
        rgb = _post_roof(img, night, rain, rng_post, rng_noise)
        video.write_rgb(rgb)
        mean_acc += rgb
        roof.labels[f] = lab
        roof.depth_grid.append(_backproject(cams[f], roof.grid, depth))
        roof.objects.extend((f,) + o for o in vis)
    video.close()
    cv2.imwrite(str(out_dir / "mean_frame.png"), np.round(mean_acc / max(n, 1)).astype(np.uint8)[..., ::-1])
    return roof


def _render_glasses(world, motion, gaze, n: int, etg_size: tuple[int, int], *, night: bool,
                    rng_noise, out_dir: Path) -> tuple[list, np.ndarray, dict]:
    """Render the glasses camera (auto exposure, the car's interior) into ``video_etg.avi``.

    Returns:
        the glasses cameras, the glasses frame of each garmin frame (n,), and for the glasses
        frames some garmin frame uses: (pixel grid (g, 2), its world points (g, 3)).
    """
    n_etg = n_etg_frames(n)
    cams = []
    video = _Video(out_dir / "video_etg.avi", ETG_FPS, etg_size)
    gain = 1.0
    etg_of_gar = np.minimum(np.round(np.arange(n) * ETG_FPS / GARMIN_FPS).astype(int), n_etg - 1)
    points_for_gar = {}
    grid_etg = _grid(etg_size)
    need = set(etg_of_gar.tolist())
    for i in range(n_etg):
        yaw, pitch, roll = gaze.head[min(2 * i, len(gaze.head) - 1)]
        t = i / ETG_FPS
        cam = rig.etg_camera(motion, t, float(yaw), float(pitch), float(roll), etg_size)
        cams.append(cam)
        img, _, depth = render_view(world, cam, t, labels=False, headlights=True, extra_quads=rig.interior_quads(motion, t))
        # Auto exposure: drift towards a target mean brightness.
        mean = float(np.mean(img)) + 1e-3
        target = 0.22 if not night else 0.06
        gain = float(np.clip(0.85 * gain + 0.15 * (target / mean), 0.5, 6.0))
        video.write_rgb(_post_etg(img, gain, rng_noise))
        if i in need:
            points_for_gar[i] = (grid_etg, _backproject(cam, grid_etg, depth))
    video.close()
    return cams, etg_of_gar, points_for_gar


def _project_gaze(gaze, etg_cams: list, roof_cams: list) -> tuple[np.ndarray, np.ndarray,
                                                                   np.ndarray]:
    """The true gaze points projected: (S, 2) glasses pixels, the tracker's measured glasses
    pixels (with its angular offset), and roof pixels (truth); NaN where not visible."""
    samples = gaze.t.size
    etg_xy = np.full((samples, 2), np.nan)
    meas_xy = np.full((samples, 2), np.nan)
    roof_xy = np.full((samples, 2), np.nan)
    for k in range(samples):
        P = gaze.point[k]
        if not np.isfinite(P).all():
            continue
        cam = etg_cams[gaze.frame_etg[k]]
        uv, z = cam.project(P[None])
        etg_xy[k] = uv[0]
        pc = (P - cam.C) @ cam.R.T
        yaw = np.arctan2(pc[0], pc[2]) + np.deg2rad(gaze.meas_offset[k, 0])
        pit = np.arctan2(pc[1], np.hypot(pc[0], pc[2])) - np.deg2rad(gaze.meas_offset[k, 1])
        if pc[2] > 0:
            meas_xy[k] = (cam.K[0, 0] * np.tan(yaw) + cam.K[0, 2], cam.K[1, 1] * np.tan(pit) / np.cos(yaw) + cam.K[1, 2])
        uvr, _ = roof_cams[gaze.frame_gar[k]].project(P[None])
        roof_xy[k] = uvr[0]
    return etg_xy, meas_xy, roof_xy


def _write_gaze_file(out_dir: Path, gaze, meas_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Write ``etg_samples.txt`` (tracker losses as NaN, event ``-``); returns the written
    coordinates (S, 2) and events (S,)."""
    written = meas_xy.copy()
    event = gaze.event.copy()
    lost = gaze.lost & (event != "Blink")
    written[lost] = np.nan
    event[lost] = "-"
    lines = ["frame_etg frame_gar X Y event_type code\n"]
    for k in range(gaze.t.size):
        x, y = written[k]
        xs = "NaN" if not np.isfinite(x) else f"{x:.2f}"
        ys = "NaN" if not np.isfinite(y) else f"{y:.2f}"
        lines.append(f"{gaze.frame_etg[k]} {gaze.frame_gar[k]} {xs} {ys} {event[k]} {int(round(gaze.t[k] * 1e6))}\n")
    _write_text(out_dir / "etg_samples.txt", "".join(lines))
    return written, event


def _write_fixation_maps(out_dir: Path, gaze, roof_cams: list, n: int, roof_size: tuple[int, int],
                         sig: float) -> list[int]:
    """The oracle fixation maps into ``video_saliency.avi`` and ``mean_gt.png``; returns the
    frames without any gaze point in their window (``missing_gt.txt``)."""
    half = MAP_WINDOW_FRAMES // 2
    video = _Video(out_dir / "video_saliency.avi", GARMIN_FPS, roof_size, grey=True)
    by_frame = samples_by_frame(gaze, n)
    missing = []
    gt_acc = np.zeros(roof_size, np.float64)
    for f in range(n):
        m = fixation_map(window_points(gaze, by_frame, roof_cams[f], f, half), roof_size, sig)
        if m is None:
            missing.append(f)
            g8 = np.zeros(roof_size, np.uint8)
        else:
            g8 = np.round(m * 255).astype(np.uint8)
        gt_acc += g8
        video.write_grey(g8)
    video.close()
    mean_gt = gt_acc / max(n, 1)
    mean_gt = mean_gt / max(mean_gt.max(), 1e-9) * 255
    cv2.imwrite(str(out_dir / "mean_gt.png"), np.round(mean_gt).astype(np.uint8))
    return missing


def _vanishing_points(motion, roof_cams: list, n: int) -> np.ndarray:
    """(n, 2) roof pixels of the road's centre line 150 m ahead of the car."""
    vp = np.zeros((n, 2))
    for f in range(n):
        s_, d_, _, _ = motion.at(f / GARMIN_FPS)
        x, y, _ = motion.road.pose(s_ + 150.0, d_)
        uv, _ = roof_cams[f].project(np.array([[float(x), float(y), 0.0]]))
        vp[f] = uv[0]
    return vp


def _true_homographies(roof: _RoofPass, etg_of_gar: np.ndarray, etg_points_for_gar: dict,
                       n: int) -> dict[str, np.ndarray]:
    """Per garmin frame, the homography glasses -> roof and roof -> next roof frame fitted on
    the true scene points, with their RMS residuals (px); NaN where none fits."""
    H_er = np.full((n, 3, 3), np.nan)
    H_er_rms = np.full(n, np.nan)
    H_next = np.full((n, 3, 3), np.nan)
    H_next_rms = np.full(n, np.nan)
    for f in range(n):
        src, P = etg_points_for_gar[int(etg_of_gar[f])]
        dst, _ = roof.cams[f].project(np.where(np.isfinite(P), P, 0.0))
        dst[~np.isfinite(P).all(1)] = np.nan
        H_er[f], H_er_rms[f] = _fit_homography(src, dst)
        if f + 1 < n:
            P = roof.depth_grid[f]
            dst, _ = roof.cams[f + 1].project(np.where(np.isfinite(P), P, 0.0))
            dst[~np.isfinite(P).all(1)] = np.nan
            H_next[f], H_next_rms[f] = _fit_homography(roof.grid, dst)
    return dict(H_etg_to_roof=H_er, H_etg_to_roof_rms=H_er_rms, H_roof_next=H_next,
                H_roof_next_rms=H_next_rms)


def _write_truth(truth_dir: Path, *, motion, gaze, roof: _RoofPass, etg_cams: list,
                 etg_of_gar: np.ndarray, etg_points_for_gar: dict, projected: tuple,
                 written: np.ndarray, event: np.ndarray, n: int, roof_size: tuple[int, int]
                 ) -> None:
    """The truth folder's arrays: frames (cameras, homographies, motion), gaze, labels, true
    flow and objects."""
    etg_xy, _, roof_xy = projected
    vp = _vanishing_points(motion, roof.cams, n)
    homographies = _true_homographies(roof, etg_of_gar, etg_points_for_gar, n)
    ep_frames = np.full(n, "", dtype="<U1")
    for a, b, ty in gaze.episodes:
        ep_frames[a:b + 1] = ty
    roof_cams = roof.cams
    save_npz(
        truth_dir / "frames.npz",
        vp=vp.astype(np.float32), roof_K=roof_cams[0].K, etg_K=etg_cams[0].K,
        roof_R=np.array([c.R for c in roof_cams]), roof_C=np.array([c.C for c in roof_cams]),
        etg_R=np.array([c.R for c in etg_cams]), etg_C=np.array([c.C for c in etg_cams]),
        etg_frame_of_gar=etg_of_gar, **homographies,
        speed_kmh=motion.speed_kmh[:n], course_deg=motion.course[:n], s_m=motion.s[:n], d_m=motion.d[:n],
        episode=ep_frames, trajectory=trajectory_labels(motion.speed_kmh[:n], motion.course[:n]),
    )
    save_npz(
        truth_dir / "gaze.npz",
        t=gaze.t, frame_gar=gaze.frame_gar, frame_etg=gaze.frame_etg, roof_xy=roof_xy.astype(np.float32),
        etg_xy=etg_xy.astype(np.float32), written_xy=written.astype(np.float32), world=gaze.point,
        event=event, target_cls=gaze.target_cls, target_oid=gaze.target_oid, episode=gaze.episode,
        head=gaze.head.astype(np.float32),
    )
    save_npz(truth_dir / "labels.npz", labels=roof.labels)
    save_npz(truth_dir / "flow.npz", frames=np.array(roof.flow_frames, np.int64),
             flow=np.array(roof.flows, np.float16).reshape(-1, *roof_size, 2),
             valid=np.array(roof.flow_valid, bool).reshape(-1, *roof_size))
    obj = np.array(roof.objects, dtype=np.float64).reshape(-1, 8)
    save_npz(truth_dir / "objects.npz", frame=obj[:, 0].astype(np.int32), oid=obj[:, 1].astype(np.int32),
             cls=obj[:, 2].astype(np.uint8), box=obj[:, 3:7].astype(np.float32), distance_m=obj[:, 7].astype(np.float32))


def generate_run(run: int, out_dir: Path, truth_dir: Path, *, frames_per_run: int, scale: float, seed: int) -> dict:
    """Render and write one run into ``out_dir`` (release files) and ``truth_dir`` (truth).

    The steps, in the order their random draws are taken: motion, world and gaze simulated;
    the roof camera rendered, then the glasses camera; the gaze samples projected and written;
    the oracle fixation maps; the truth folder and ``meta.json``.

    Returns {'subsequences': [(start, end, type)], 'missing': [frames]} (0-based frames).
    """
    cv2.setNumThreads(1)
    # One process per core already. The generator never calls torch: where a caller has it
    # loaded its threads are limited as before, but it is not imported for this (3-4 s per
    # worker process of a generation).
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
    out_dir.mkdir(parents=True, exist_ok=True)
    truth_dir.mkdir(parents=True, exist_ok=True)
    des = design_of(run)
    roof_size, etg_size = rig.sizes(scale)
    n = int(frames_per_run)
    motion = simulate_motion(run, n, seed)
    world = build_world(motion, seed)
    gaze = simulate_gaze(world, seed, roof_size)
    night = des.time_of_day == "Night"
    rain = des.weather == "Rainy"
    rng_post = rng_for(seed, run, "post")  # rain streaks
    rng_noise = rng_for(seed, run, "noise")  # sensor noise, roof frames then glasses frames

    roof = _render_roof(world, motion, n, roof_size, night=night, rain=rain, rng_post=rng_post,
                        rng_noise=rng_noise, out_dir=out_dir)
    etg_cams, etg_of_gar, etg_points_for_gar = _render_glasses(
        world, motion, gaze, n, etg_size, night=night, rng_noise=rng_noise, out_dir=out_dir)
    projected = _project_gaze(gaze, etg_cams, roof.cams)
    written, event = _write_gaze_file(out_dir, gaze, projected[1])
    _write_text(out_dir / "speed_course_coord.txt", speed_course_text(motion))
    sig = sigma_px(scale)
    missing = _write_fixation_maps(out_dir, gaze, roof.cams, n, roof_size, sig)
    _write_truth(truth_dir, motion=motion, gaze=gaze, roof=roof, etg_cams=etg_cams,
                 etg_of_gar=etg_of_gar, etg_points_for_gar=etg_points_for_gar,
                 projected=projected, written=written, event=event, n=n, roof_size=roof_size)
    meta = dict(
        _params(run, n, scale, seed),
        design=[des.run, des.time_of_day, des.weather, des.landscape, des.driver,
                SET_NAMES[des.split]],
        roof_size=list(roof_size), etg_size=list(etg_size),
        sigma_px=sig, sigma_full_px=SIGMA_FULL_RES_PX, window=MAP_WINDOW_FRAMES,
        episodes=[[int(a), int(b), t] for a, b, t in gaze.episodes],
        events=[[e.kind, int(e.start), int(e.end), int(e.direction)] for e in motion.events],
        missing=[int(f) for f in missing],
    )
    _write_text(truth_dir / "meta.json", json.dumps(meta, indent=1, sort_keys=True))
    return {"subsequences": gaze.episodes, "missing": missing}


# ------------------------------------------------------------------------------ whole dataset


def _marker(root: Path, run: int) -> Path:
    return root / f"{run:02d}" / ".complete"


def _file_record(folder: Path) -> dict[str, list]:
    """``{name: [size, sha256]}`` of every file in a run's folder (the marker itself aside)."""
    return {p.relative_to(folder).as_posix(): [p.stat().st_size, file_sha256(p)]
            for p in sorted(folder.rglob("*")) if p.is_file() and p.name != ".complete"}


def _run_done(root: Path, run: int, params: dict) -> bool:
    """Whether run ``run`` was committed with ``params`` and every file it committed is still
    there, unchanged (size and SHA-256 recorded in the marker at commit)."""
    m = _marker(root, run)
    truth_folder = root / TRUTH_DIR / f"{run:02d}"
    if not m.is_file() or not (truth_folder / "meta.json").is_file():
        return False
    try:
        record = json.loads(m.read_text())
    except (OSError, ValueError):
        return False
    if record.get("params") != params:
        return False
    return (record.get("files") == _file_record(root / f"{run:02d}")
            and record.get("truth_files") == _file_record(truth_folder))


def _marker_params(root: Path, run: int) -> dict | None:
    try:
        return json.loads(_marker(root, run).read_text()).get("params")
    except (OSError, ValueError, AttributeError):
        return None


def is_complete(root, *, runs, frames_per_run: int, scale: float, seed: int) -> bool:
    """True when every requested run and the root files exist for exactly these parameters."""
    root = Path(root)
    for name in ("dr(eye)ve_design.txt", "subsequences.txt", "missing_gt.txt"):
        if not (root / name).is_file():
            return False
    gen = root / TRUTH_DIR / "generation.json"
    if not gen.is_file():
        return False
    return all(_run_done(root, r, _params(r, frames_per_run, scale, seed)) for r in runs)


def _worker(args):
    run, root, frames_per_run, scale, seed = args
    root = Path(root)
    tmp = root / f".tmp_{run:02d}_{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    run_tmp, truth_tmp = tmp / f"{run:02d}", tmp / "truth"
    generate_run(run, run_tmp, truth_tmp, frames_per_run=frames_per_run, scale=scale, seed=seed)
    marker = {"params": _params(run, frames_per_run, scale, seed), "files": _file_record(run_tmp),
              "truth_files": _file_record(truth_tmp)}
    _write_text(run_tmp / ".complete", json.dumps(marker, sort_keys=True))
    final_run, final_truth = root / f"{run:02d}", root / TRUTH_DIR / f"{run:02d}"
    for p in (final_run, final_truth):
        if p.exists():
            shutil.rmtree(p)
    final_truth.parent.mkdir(parents=True, exist_ok=True)
    os.replace(truth_tmp, final_truth)
    os.replace(run_tmp, final_run)  # the commit point: the run folder appears complete
    shutil.rmtree(tmp, ignore_errors=True)
    return run


def generate(root, *, runs: list[int], frames_per_run: int, scale: float, seed: int,
             workers: int | None = None, progress: bool = True) -> Path:
    """Generate (or complete) a synthetic dataset at ``root``; return the root path.

    Resumable and idempotent: finished runs are kept, partial ones (``.tmp_*`` folders, missing
    markers) and runs whose committed files changed since (sizes and checksums recorded in
    ``NN/.complete``) are redone. A root generated with another (frames_per_run, scale, seed) or
    generator version raises ValueError (its generation record, or when that is gone its runs'
    markers, say so): use a new root or delete it. Runs may be added to an existing root with the
    same parameters; the root files list every complete run present.
    """
    root = Path(root)
    runs = sorted({int(r) for r in runs})
    for r in runs:
        design_of(r)
    root.mkdir(parents=True, exist_ok=True)
    gen_path = root / TRUTH_DIR / "generation.json"
    gen = {"version": SYNTH_VERSION, "frames": int(frames_per_run), "scale": float(scale), "seed": int(seed)}
    if gen_path.is_file():
        old = json.loads(gen_path.read_text())
        if old != gen:
            raise ValueError(
                f"{root} holds a synthetic dataset generated with {old}, not {gen}; "
                "use another root or delete this one")
    else:
        for folder in sorted(root.glob("[0-9][0-9]")):
            old = _marker_params(root, int(folder.name))
            if old is not None and old != _params(int(folder.name), frames_per_run, scale, seed):
                raise ValueError(
                    f"{root} has no generation record but run {folder.name} was generated with "
                    f"{old}; use another root or delete this one")
        gen_path.parent.mkdir(parents=True, exist_ok=True)
        _write_text(gen_path, json.dumps(gen, sort_keys=True))
    if is_complete(root, runs=runs, frames_per_run=frames_per_run, scale=scale, seed=seed):
        return root
    for tmp in root.glob(".tmp_*"):
        shutil.rmtree(tmp, ignore_errors=True)
    todo = [r for r in runs if not _run_done(root, r, _params(r, frames_per_run, scale, seed))]
    jobs = [((r, str(root), frames_per_run, scale, seed),) for r in todo]
    for _ in map_jobs(_worker, jobs, workers=workers, desc="synthetic runs", progress=progress):
        pass
    for tmp in root.glob(".tmp_*"):  # left by a worker that died (its run was done again)
        shutil.rmtree(tmp, ignore_errors=True)
    _write_root_files(root, frames_per_run, scale, seed)
    return root


def _write_root_files(root: Path, frames_per_run: int, scale: float, seed: int) -> None:
    """design (all 74 runs), subsequences.txt and missing_gt.txt over all complete runs present."""
    _write_text(root / "dr(eye)ve_design.txt", design_text())
    sub, miss = [], []
    for d in DESIGN:
        if not _run_done(root, d.run, _params(d.run, frames_per_run, scale, seed)):
            continue
        meta = json.loads((root / TRUTH_DIR / f"{d.run:02d}" / "meta.json").read_text())
        sub += [f"{d.run}\t{a + 1}\t{b + 1}\t{t}\n" for a, b, t in meta["episodes"]]
        miss += [f"{d.run}\t{f}\n" for f in meta["missing"]]
    _write_text(root / "subsequences.txt", "".join(sub))
    _write_text(root / "missing_gt.txt", "".join(miss))


def simulate_truth(run: int, frames_per_run: int, seed: int, scale: float = 0.25) -> dict:
    """The world, ego motion and driver of one run WITHOUT rendering, with the truth projected.

    Returns {'motion', 'world', 'gaze', 'roof_size', 'roof_xy' (S, 2) true gaze in roof px of
    each sample's garmin frame, 'vp' (N, 2) vanishing point in roof px, 'labels' (N,) trajectory
    labels}. Same draws as :func:`generate` for (seed, run), so statistics carry over.
    """
    roof_size, _ = rig.sizes(scale)
    motion = simulate_motion(run, frames_per_run, seed)
    world = build_world(motion, seed)
    gaze = simulate_gaze(world, seed, roof_size)
    n = frames_per_run
    cams = [rig.roof_camera(motion, f / GARMIN_FPS, roof_size) for f in range(n)]
    roof_xy = np.full((gaze.t.size, 2), np.nan)
    for f in range(n):
        idx = np.where((gaze.frame_gar == f) & np.isfinite(gaze.point).all(1))[0]
        if idx.size:
            roof_xy[idx], _ = cams[f].project(gaze.point[idx])
    vp = np.zeros((n, 2))
    for f in range(n):
        s_, d_, _, _ = motion.at(f / GARMIN_FPS)
        x, y, _ = motion.road.pose(s_ + 150.0, d_)
        vp[f] = cams[f].project(np.array([[float(x), float(y), 0.0]]))[0][0]
    return {"motion": motion, "world": world, "gaze": gaze, "roof_size": roof_size, "roof_xy": roof_xy,
            "vp": vp, "labels": trajectory_labels(motion.speed_kmh[:n], motion.course[:n])}
