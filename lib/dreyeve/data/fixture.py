"""A tiny dataset in the public-release layout, written independently of the reader.

This writer knows the layout only from dreyeve-dataset-and-protocol.md (section 1) and writes every file
with plain string formatting and ``cv2.VideoWriter``; it never imports the reader (only the release's
constants of :mod:`dreyeve.data.layout`), so the reader's tests check the reader against an independent account of the format. It is what the
reader's tests and the ``ci`` profile (until the synthetic world replaces it) read.

Each roof and glasses frame carries its own index as a row of black/white blocks
(:func:`decode_frame_index`), so a test can verify that a seek landed on the right frame. The
scene itself is a moving gradient with a bright disc where the "driver" looks.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .. import thesis
from .layout import ETG_FPS, GARMIN_FPS, GARMIN_SIZE, GAZE_HZ, SET_NAMES, SIGMA_FULL_RES_PX

#: The release's clocks as integers (frames and samples are counted exactly).
_GAR_FPS, _ETG_FPS, _GAZE_HZ = int(GARMIN_FPS), int(ETG_FPS), int(GAZE_HZ)

INDEX_BITS = 14
_BLOCK = 6  # pixels per bit block (a side)


@dataclass(frozen=True)
class FixtureSpec:
    """What :func:`write_fixture` writes.

    Attributes:
        runs: run numbers to write (folders ``NN/``); the design file lists all 74.
        n_frames: garmin frames per run (25 fps); glasses frames are ``round(n * 30 / 25)``.
        garmin_size: roof-camera (height, width).
        etg_size: glasses (height, width).
        seed: random seed of the gaze and speed traces.
    """

    runs: tuple[int, ...] = (1, 2, 38, 40)
    n_frames: int = 60
    garmin_size: tuple[int, int] = (90, 160)
    etg_size: tuple[int, int] = (72, 96)
    seed: int = 0


def encode_frame_index(image: np.ndarray, index: int) -> None:
    """Paint ``index`` in binary as blocks along the top-left edge of ``image`` (in place)."""
    for bit in range(INDEX_BITS):
        value = 255 if (index >> bit) & 1 else 0
        x0 = bit * _BLOCK
        image[0:_BLOCK, x0:x0 + _BLOCK] = value


def decode_frame_index(image: np.ndarray) -> int:
    """Read back the index painted by :func:`encode_frame_index` (robust to JPEG noise)."""
    grey = image if image.ndim == 2 else image.mean(axis=2)
    index = 0
    for bit in range(INDEX_BITS):
        x0 = bit * _BLOCK
        block = grey[1:_BLOCK - 1, x0 + 1:x0 + _BLOCK - 1]
        if block.mean() > 127:
            index |= 1 << bit
    return index


def _writer(path: Path, fps: float, size: tuple[int, int]) -> cv2.VideoWriter:
    height, width = size
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (width, height))
    if not writer.isOpened():
        raise RuntimeError(f"cannot write {path} with the MJPG codec")
    return writer


def _scene(size: tuple[int, int], t: float, gaze_xy: tuple[float, float]) -> np.ndarray:
    height, width = size
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    base = 90 + 60 * np.sin(xx / width * 6.283 + t) * np.cos(yy / height * 3.14)
    image = np.stack([base, np.roll(base, 7, axis=1), 200 - base * 0.5], axis=-1)
    image = np.clip(image, 0, 255).astype(np.uint8)
    cv2.circle(image, (int(gaze_xy[0]), int(gaze_xy[1])), max(2, height // 15),
               (250, 250, 40), -1)
    return image


def _design_lines() -> list[str]:
    return [f"{run:02d}\t{tod}\t{weather}\t{land}\t{driver}\t{SET_NAMES[split]}"
            for run, tod, weather, land, driver, split in thesis.DESIGN_ROWS]


def write_run(folder: Path, run: int, spec: FixtureSpec) -> dict[str, object]:
    """Write one run folder; return what was written (for tests to compare against)."""
    rng = np.random.default_rng([spec.seed, run])
    folder.mkdir(parents=True, exist_ok=True)
    n_gar = spec.n_frames
    n_etg = int(round(n_gar * _ETG_FPS / _GAR_FPS))
    gh, gw = spec.garmin_size
    eh, ew = spec.etg_size

    # Gaze: 60 Hz samples; sample s is at time s/60 s, in ETG frame floor(s/2) and garmin frame
    # floor(s * 25 / 60). A random walk around the centre with a few blinks (NaN).
    n_samples = int(n_gar * _GAZE_HZ / _GAR_FPS)
    walk = np.cumsum(rng.normal(0, 0.8, size=(n_samples, 2)), axis=0)
    gaze_x = np.clip(ew / 2 + walk[:, 0], 0, ew - 1)
    gaze_y = np.clip(eh / 2 + walk[:, 1], 0, eh - 1)
    events = np.where(rng.random(n_samples) < 0.8, "Fixation", "Saccade").astype(object)
    blinks = rng.random(n_samples) < 0.03
    events[blinks] = "Blink"
    gaze_x[blinks] = np.nan
    gaze_y[blinks] = np.nan
    frame_etg = np.minimum(np.arange(n_samples) // (_GAZE_HZ // _ETG_FPS), n_etg - 1)
    frame_gar = np.minimum((np.arange(n_samples) * _GAR_FPS) // _GAZE_HZ, n_gar - 1)
    lines = ["frame_etg frame_gar X Y event_type code"]
    for s in range(n_samples):
        x = "NaN" if np.isnan(gaze_x[s]) else f"{gaze_x[s]:.2f}"
        y = "NaN" if np.isnan(gaze_y[s]) else f"{gaze_y[s]:.2f}"
        lines.append(f"{frame_etg[s]} {frame_gar[s]} {x} {y} {events[s]} {s * 16667}")
    (folder / "etg_samples.txt").write_text("\n".join(lines) + "\n")

    # Speed and course, GPS every 25th frame, empty fields in between.
    speed = np.clip(40 + np.cumsum(rng.normal(0, 0.5, n_gar)), 0, None)
    course = np.mod(90 + np.cumsum(rng.normal(0, 0.2, n_gar)), 360)
    rows = []
    for f in range(n_gar):
        if f % _GAR_FPS == 0:
            gps = f"{44.6 + f * 1e-5:.6f}\t{10.9 + f * 1e-5:.6f}"
        else:
            gps = "\t"
        rows.append(f"{f}\t{speed[f]:.3f}\t{course[f]:.3f}\t{gps}")
    (folder / "speed_course_coord.txt").write_text("\n".join(rows) + "\n")

    # Videos.
    sx, sy = gw / ew, gh / eh
    per_frame_x = np.array([np.nanmean(gaze_x[frame_gar == f]) if np.any(
        (frame_gar == f) & ~np.isnan(gaze_x)) else ew / 2 for f in range(n_gar)])
    per_frame_y = np.array([np.nanmean(gaze_y[frame_gar == f]) if np.any(
        (frame_gar == f) & ~np.isnan(gaze_y)) else eh / 2 for f in range(n_gar)])
    garmin = _writer(folder / "video_garmin.avi", GARMIN_FPS, spec.garmin_size)
    saliency = _writer(folder / "video_saliency.avi", GARMIN_FPS, spec.garmin_size)
    mean_frame = np.zeros((gh, gw, 3), np.float64)
    mean_gt = np.zeros((gh, gw), np.float64)
    yy, xx = np.mgrid[0:gh, 0:gw]
    sigma = SIGMA_FULL_RES_PX * gh / GARMIN_SIZE[0] * 4  # wide at this tiny size, to stay visible
    for f in range(n_gar):
        gxy = (per_frame_x[f] * sx, per_frame_y[f] * sy)
        frame = _scene(spec.garmin_size, f / GARMIN_FPS, gxy)
        encode_frame_index(frame, f)
        garmin.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
        mean_frame += frame
        fmap = np.exp(-((xx - gxy[0]) ** 2 + (yy - gxy[1]) ** 2) / (2 * sigma**2))
        fmap8 = np.rint(255 * fmap / fmap.max()).astype(np.uint8)
        encode_frame_index(fmap8, f)
        saliency.write(cv2.cvtColor(fmap8, cv2.COLOR_GRAY2BGR))
        mean_gt += fmap
    garmin.release()
    saliency.release()
    etg = _writer(folder / "video_etg.avi", ETG_FPS, spec.etg_size)
    for e in range(n_etg):
        samples = frame_etg == e
        ex = float(np.nanmean(gaze_x[samples])) if np.any(samples & ~blinks) else ew / 2
        ey = float(np.nanmean(gaze_y[samples])) if np.any(samples & ~blinks) else eh / 2
        frame = _scene(spec.etg_size, e / ETG_FPS + 0.3, (ex, ey))
        encode_frame_index(frame, e)
        etg.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    etg.release()
    cv2.imwrite(str(folder / "mean_frame.png"),
                cv2.cvtColor(np.rint(mean_frame / n_gar).astype(np.uint8), cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(folder / "mean_gt.png"),
                np.rint(255 * mean_gt / mean_gt.max()).astype(np.uint8))
    return {"n_frames": n_gar, "n_etg_frames": n_etg, "n_samples": n_samples,
            "speed": speed, "course": course, "gaze_x": gaze_x, "gaze_y": gaze_y,
            "frame_gar": frame_gar, "frame_etg": frame_etg, "events": events}


def subsequence_rows(spec: FixtureSpec) -> list[tuple[int, int, int, str]]:
    """The sub-sequences the fixture writes, as (run, start, end, type), 0-BASED inclusive.

    The file holds them 1-based (start + 1, end + 1), the original metric code's convention.
    """
    rows = []
    for run in spec.runs:
        n = spec.n_frames
        rows.append((run, n // 6, n // 6 + 9, "k"))
        rows.append((run, n // 2, n // 2 + 4, "i"))
    rows.append((spec.runs[-1], spec.n_frames - 5, spec.n_frames - 1, "e"))
    return rows


def write_fixture(root: str | os.PathLike[str], spec: FixtureSpec = FixtureSpec()) -> Path:
    """Write the whole fixture at ``root`` (replacing it), atomically: built in a temporary
    folder beside ``root``, then renamed into place."""
    root = Path(root)
    root.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{root.name}.", dir=root.parent))
    try:
        (tmp / "dr(eye)ve_design.txt").write_text("\n".join(_design_lines()) + "\n")
        (tmp / "subsequences.txt").write_text("".join(
            f"{run}\t{start + 1}\t{end + 1}\t{kind}\n"
            for run, start, end, kind in subsequence_rows(spec)))
        (tmp / "missing_gt.txt").write_text(f"{spec.runs[0]}\t0\n")
        for run in spec.runs:
            write_run(tmp / f"{run:02d}", run, spec)
        (tmp / ".fixture_complete").write_text(repr(spec) + "\n")
        if root.exists():
            shutil.rmtree(root)
        os.replace(tmp, root)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return root


def is_complete(root: str | os.PathLike[str], spec: FixtureSpec = FixtureSpec()) -> bool:
    """Whether ``root`` holds a finished fixture written with ``spec``."""
    marker = Path(root) / ".fixture_complete"
    return marker.is_file() and marker.read_text().strip() == repr(spec)
