"""Generative attention model of the eight drivers: 60 Hz gaze with fixations, saccades, blinks,
task-driven and inattentive episodes and measurement errors.

The driver looks at *world points*: the road ahead (an anchor on the ego lane at a speed-dependent
look-ahead, i.e. near the vanishing point), objects (class-dependent probabilities), irrelevant
scenery, or road points off the centre. Fixations last about 200-400 ms; saccades of 2-3 samples
interpolate between them; blinks are NaN runs. The spread around the anchor narrows as speed grows.

Episodes (annotated sub-sequences, garmin frames, real types): ``k`` task-driven drifts
(anticipation before curves and lane changes, traffic lights and crossing pedestrians at stops,
task objects), ``i`` inattentive (irrelevant scenery), ``u`` attentive but uninteresting (road
points off the centre, parked and oncoming cars), ``e`` measurement errors (the true gaze stays
normal; the written samples are lost or jump). About 20% of frames are annotated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from ..data import ETG_FPS, GARMIN_FPS, GAZE_HZ, SUBSEQUENCE_TYPES
from . import rig
from .design import design_of
from .motion import Motion, rng_for
from .world import (
    BICYCLE,
    BUILDING,
    BUS,
    CAR,
    LIGHT,
    PERSON,
    POLE,
    RIDER,
    SIGN,
    TRUCK,
    VEGETATION,
    World,
)

#: Height above the road of the point the driver follows ahead on the ego lane (m): the road
#: surface at the look-ahead distance.
ROAD_ANCHOR_HEIGHT_M = 0.0


@dataclass(frozen=True)
class DriverParams:
    """Individual biases of one driver (angles in degrees)."""

    bias_yaw: float
    bias_pitch: float
    spread: float  # scatter (deg) around the road anchor when standing still
    glance_rate: float  # probability that a fixation leaves the road anchor (at standstill)
    fix_ms: float  # mean fixation duration
    blink_per_min: float
    head_follow: float  # share of the gaze angle the head follows
    episode_share: float  # target fraction of annotated frames
    light_w: float
    person_w: float
    sign_w: float
    vehicle_w: float


def driver_params(driver: str, seed: int) -> DriverParams:
    """Parameters of driver ``'D1'``..``'D8'``; a function of (seed, driver) only."""
    rng = rng_for(seed, 1000 + int(driver[1:]), "driver")
    return DriverParams(
        bias_yaw=float(rng.normal(0, 1.0)), bias_pitch=float(rng.normal(-0.3, 0.5)),
        spread=float(rng.uniform(1.6, 2.4)), glance_rate=float(rng.uniform(0.18, 0.32)),
        fix_ms=float(rng.uniform(240, 320)), blink_per_min=float(rng.uniform(10, 20)),
        head_follow=float(rng.uniform(0.3, 0.6)), episode_share=float(rng.uniform(0.18, 0.22)),
        light_w=float(rng.lognormal(0, 0.3)), person_w=float(rng.lognormal(0, 0.3)),
        sign_w=float(rng.lognormal(0, 0.4)), vehicle_w=float(rng.lognormal(0, 0.3)),
    )


LANDSCAPE_EPISODES = {"Downtown": 1.15, "Countryside": 1.0, "Highway": 0.8}


@dataclass
class Gaze:
    """Gaze samples of one run at 60 Hz (S samples) and the episode record.

    ``t`` (S,) s; ``frame_gar``, ``frame_etg`` (S,) 0-based; ``point`` (S, 3) world point looked at
    (NaN during blinks); ``event`` (S,) 'Fixation'/'Saccade'/'Blink'; ``target_cls`` (S,) class id
    of the fixated object, -1 road anchor, -2 scenery/sky, -3 off-centre road point;
    ``target_oid`` (S,) object id or -1; ``episode`` (S,) '' or a type; ``head`` (S, 3) yaw, pitch,
    roll (rad, relative to the car); ``meas_offset`` (S, 2) measurement error (deg, yaw/pitch);
    ``lost`` (S,) bool, samples the tracker lost; ``episodes`` list of (start, end, type) in
    0-based inclusive garmin frames.
    """

    t: np.ndarray
    frame_gar: np.ndarray
    frame_etg: np.ndarray
    point: np.ndarray
    event: np.ndarray
    target_cls: np.ndarray
    target_oid: np.ndarray
    episode: np.ndarray
    head: np.ndarray
    meas_offset: np.ndarray
    lost: np.ndarray
    episodes: list


def n_etg_frames(n_garmin: int) -> int:
    """Glasses frames of a run: round(n_garmin * 30 / 25)."""
    return int(round(n_garmin * ETG_FPS / GARMIN_FPS))


def schedule_episodes(motion: Motion, params: DriverParams, seed: int) -> np.ndarray:
    """Episode type per garmin frame ('' outside annotated sub-sequences), (N,) str."""
    rng = rng_for(seed, motion.run, "episodes")
    n = motion.n_frames
    ep = np.full(n, "", dtype="<U1")
    land = design_of(motion.run).landscape
    target = params.episode_share * LANDSCAPE_EPISODES[land]
    for e in motion.events:
        if e.kind == "curve":
            a, b = e.start - int(2.0 * GARMIN_FPS), e.start + (e.end - e.start) // 3
        elif e.kind == "lane_change":
            a, b = e.start - int(1.5 * GARMIN_FPS), (e.start + e.end) // 2
        elif e.kind == "stop" and land == "Downtown":
            a, b = e.start - int(0.5 * GARMIN_FPS), min(e.end, e.start + int(3.0 * GARMIN_FPS))
        else:
            continue
        a, b = max(a, 0), min(b, n - 1)
        # Task-driven anticipation fills at most half of the annotated budget.
        if b - a >= 8 and (ep[max(a - 8, 0):b + 9] == "").all() and np.sum(ep != "") + (b - a + 1) <= 0.5 * target * n:
            ep[a:b + 1] = "k"
    speed_kmh = motion.speed_kmh[:n]
    weight = np.exp(-speed_kmh / 50.0) + 0.25
    for _ in range(200):
        have = int(np.sum(ep != ""))
        need = target * n - have
        if need < 10:
            break
        length = int(min(need, rng.uniform(1.2, 3.5) * GARMIN_FPS))
        if length < 10 or length > n:
            break
        starts = np.arange(0, n - length + 1)
        ok = np.array([(ep[max(a - 8, 0):a + length + 8] == "").all() for a in starts])
        if not ok.any():
            break
        w = weight[starts] * ok
        a = int(rng.choice(starts, p=w / w.sum()))
        v = float(np.mean(speed_kmh[a:a + length]))
        p = np.array([0.25, 0.40 * np.exp(-v / 80), 0.30 * np.exp(-v / 100), 0.12])
        ep[a:a + length] = SUBSEQUENCE_TYPES[int(rng.choice(4, p=p / p.sum()))]
    return ep


def episode_ranges(ep: np.ndarray) -> list[tuple[int, int, str]]:
    """Runs of equal non-empty types in a per-frame episode array -> (start, end, type), inclusive."""
    out = []
    i = 0
    n = len(ep)
    while i < n:
        if ep[i] == "":
            i += 1
            continue
        j = i
        while j + 1 < n and ep[j + 1] == ep[i]:
            j += 1
        out.append((i, j, str(ep[i])))
        i = j + 1
    return out


_CLASS_WEIGHT = {CAR: 0.5, TRUCK: 0.6, BUS: 0.6, PERSON: 0.5, RIDER: 1.2, BICYCLE: 0.2, LIGHT: 1.6,
                 SIGN: 0.9, BUILDING: 0.06, VEGETATION: 0.03, POLE: 0.03}


def _candidates(world: World, t: float, cam, max_dist=90.0):
    """Visible boxes at time t: (centres (n, 3), cls (n,), oid (n,), role list, image x (n,))."""
    from .render import _merge

    boxes = _merge(world.boxes, world.agent_boxes(t))
    roles = [""] * len(world.boxes["x"]) + [a.role for a in world.agents]
    ctr = np.stack([boxes["x"], boxes["y"], boxes["z0"] + boxes["H"] * 0.5], -1)
    uv, z = cam.project(ctr)
    h, w = cam.size
    dist = np.linalg.norm(ctr - cam.C, axis=1)
    ok = (z > 3.0) & (dist < max_dist) & np.isfinite(uv[:, 0])
    ok &= (uv[:, 0] > 0.03 * w) & (uv[:, 0] < 0.97 * w) & (uv[:, 1] > 0.03 * h) & (uv[:, 1] < 0.97 * h)
    idx = np.where(ok)[0]
    return ctr[idx], boxes["cls"][idx], boxes["oid"][idx], [roles[i] for i in idx], uv[idx], boxes, idx


def gaze_stream(draw: int) -> str:
    """Name of the random stream of the gaze's draw ``draw``: 0 is the one the release's files
    hold; 1, 2, ... are other draws of the same driver in the same world (the expected maps)."""
    if draw < 0:
        raise ValueError(f"draw must be 0 or more, got {draw}")
    return "gaze" if draw == 0 else f"gaze#{int(draw)}"


def gaze_times(n_frames: int) -> np.ndarray:
    """(S,) s, the 60 Hz sample times of a run of ``n_frames`` garmin frames."""
    return np.arange(2 * n_etg_frames(n_frames)) / GAZE_HZ


def eye_track(motion: Motion) -> np.ndarray:
    """(S, 3) world position (m) of the driver's eyes at each gaze sample time
    (:func:`gaze_times`); the same in every draw of the gaze, so draws may share it."""
    return np.array([rig.eye_position(motion, float(x)) for x in gaze_times(motion.n_frames)])


def _angular_offset(motion: Motion, eyes: np.ndarray, P: np.ndarray, ts: np.ndarray,
                    yaw_off, pitch_off) -> np.ndarray:
    """World points ``P`` (k, 3) moved by ``yaw_off`` / ``pitch_off`` degrees as seen from the
    driver's eyes at sample times ``ts`` (k,)."""
    eye = eyes[np.rint(ts * GAZE_HZ).astype(np.int64)]  # ts are sample times t[ks]
    _, _, c_, _ = motion.at(ts)
    right = np.stack([np.cos(c_), -np.sin(c_), np.zeros_like(c_)], -1)
    dist = np.linalg.norm(P - eye, axis=1, keepdims=True)
    return P + dist * (np.tan(np.deg2rad(yaw_off)) * right + np.tan(np.deg2rad(pitch_off)) * np.array([0, 0, 1.0]))


def _road_anchor(motion: Motion, eyes: np.ndarray, ts: np.ndarray, yaw_off, pitch_off,
                 extra_ahead=0.0, d_target=None) -> np.ndarray:
    """(k, 3) gaze points on the road ahead (farther at speed; on lane ``d_target`` when
    given), offset by the angles (degrees)."""
    s_, d_, c_, _ = motion.at(ts)
    v = np.interp(ts, motion.t, motion.speed)
    ahead = np.clip(18.0 + 2.6 * v, 20.0, 110.0) + extra_ahead
    lane = d_ if d_target is None else np.full_like(d_, d_target)
    lane_ahead = np.interp(s_ + ahead, motion.s, motion.d) if d_target is None else lane
    x, y, _ = motion.road.pose(s_ + ahead, lane_ahead)
    P = np.stack([x, y, np.full_like(x, ROAD_ANCHOR_HEIGHT_M)], -1)
    return _angular_offset(motion, eyes, P, ts, yaw_off, pitch_off)


@dataclass
class _Fixation:
    """What one fixation looks at: ``kind`` (anchor, anticipate, object, scenery, offroad), the
    target's class and object id (-1: none), its duration (samples) and, for ``anticipate``,
    the road anchor's (yaw, pitch, extra_ahead, lane)."""

    kind: str
    cls_id: int
    oid: int
    duration: int
    anticipation: tuple | None = None


def _choose_fixation(world: World, motion: Motion, params: DriverParams, rng, ep_type: str,
                     frame: int, tk: float, v: float, cam, duration: int,
                     lights_red: set) -> _Fixation:
    """The next fixation's target, by the episode type (``k``: the task's objects or the road
    ahead of a manoeuvre; ``i``: scenery; ``u``: off the road; else glances at objects weighted
    by class and role); draws from ``rng`` in the generator's fixed order."""
    fix = _Fixation("anchor", -1, -1, duration)
    if ep_type == "k":
        ev = _active_event(motion, frame)
        ctr, cls, oids, roles, uv, boxes, bidx = _candidates(world, tk, cam)
        task = [i for i in range(len(cls)) if cls[i] == LIGHT or roles[i] in ("crossing", "overtaking", "cyclist")
                or cls[i] == SIGN]
        if ev is not None and ev.kind in ("curve", "lane_change") and rng.random() < 0.8:
            fix.kind = "anticipate"
            d_t = None
            if ev.kind == "lane_change":
                d_t = float(np.interp(ev.end, np.arange(motion.d.size), motion.d))
            extra = rng.uniform(-10, 5) if ev.kind == "curve" else rng.uniform(0, 20)
            yaw_a = rng.normal(0, 1.0) + (4.0 * ev.direction if ev.kind == "lane_change" else 0.0)
            pitch_a = rng.normal(-1, 0.8)
            fix.anticipation = (yaw_a, pitch_a, extra, d_t)
        elif task and rng.random() < 0.85:
            j = task[int(rng.integers(len(task)))]
            fix.kind, fix.cls_id, fix.oid = "object", int(cls[j]), int(oids[j])
        else:
            fix.kind = "offroad"
    elif ep_type == "i":
        fix.kind = "scenery"
        fix.duration = int(duration * 1.4)
    elif ep_type == "u":
        fix.kind = "offroad"
    elif rng.random() < params.glance_rate * (0.3 + 0.7 * np.exp(-v / 35.0)):
        ctr, cls, oids, roles, uv, boxes, bidx = _candidates(world, tk, cam)
        if len(cls):
            wts = np.array([_CLASS_WEIGHT.get(int(c), 0.05) for c in cls])
            for j, (c, r) in enumerate(zip(cls, roles, strict=True)):
                if c == LIGHT:
                    wts[j] *= params.light_w * (2.0 if oids[j] in lights_red else 1.0)
                elif c in (PERSON, RIDER):
                    wts[j] *= params.person_w * (5.0 if r == "crossing" else 1.0)
                elif c == SIGN:
                    wts[j] *= params.sign_w
                elif c in (CAR, TRUCK, BUS):
                    wts[j] *= params.vehicle_w * (2.0 if r == "lead" else 0.4 if r == "" else 1.0)
            j = int(rng.choice(len(cls), p=wts / wts.sum()))
            fix.kind, fix.cls_id, fix.oid = "object", int(cls[j]), int(oids[j])
    return fix


def _fixation_points(world: World, motion: Motion, eyes: np.ndarray, rng, fix: _Fixation,
                     ts: np.ndarray, tk: float, cam, yaw_off, pitch_off) -> np.ndarray:
    """(k, 3) world points of a fixation at sample times ``ts``; sets ``fix.cls_id`` to the
    class actually looked at (-1 road, -2 sky/scenery, -3 off the road)."""
    if fix.kind == "anchor":
        return _road_anchor(motion, eyes, ts, yaw_off, pitch_off)
    if fix.kind == "anticipate":
        fix.cls_id = -1
        return _road_anchor(motion, eyes, ts, *fix.anticipation)
    if fix.kind == "object":
        return _object_track(world, fix.oid, ts, rng)
    if fix.kind == "scenery":
        ctr, cls, oids, roles, uv, boxes, bidx = _candidates(world, tk, cam, max_dist=150.0)
        w_img = cam.size[1]
        far = [j for j in range(len(cls)) if cls[j] in (BUILDING, VEGETATION, POLE, SIGN) and abs(uv[j, 0] - w_img / 2) > 0.12 * w_img]
        if far and rng.random() < 0.8:
            j = far[int(rng.integers(len(far)))]
            fix.cls_id, fix.oid = int(cls[j]), int(oids[j])
            return _object_track(world, fix.oid, ts, rng)
        fix.cls_id = -2
        side = rng.choice([-1, 1])
        return _road_anchor(motion, eyes, ts, side * rng.uniform(10, 25), rng.uniform(2, 10))
    # offroad: road points off the centre, near the car
    fix.cls_id = -3
    return _road_anchor(motion, eyes, ts, rng.normal(0, 9.0), rng.uniform(-7, -2),
                        extra_ahead=-rng.uniform(5, 40))


def simulate_gaze(world: World, seed: int, roof_size: tuple[int, int], draw: int = 0,
                  eyes: np.ndarray | None = None) -> Gaze:
    """The driver's true gaze and head pose over a run, with the episode record.

    ``draw`` picks the random stream of the gaze alone (:func:`gaze_stream`): the driver's
    parameters and the annotated episodes (their own streams) are the same in every draw.
    ``eyes``: :func:`eye_track` of the run, when the caller has it already.

    Per fixation: a blink when one is due; else the duration and angular offsets, the target
    (:func:`_choose_fixation`), its points (:func:`_fixation_points`), fixational
    micro-movements and the saccade from the previous fixation."""
    motion = world.motion
    des = design_of(motion.run)
    params = driver_params(des.driver, seed)
    rng = rng_for(seed, motion.run, gaze_stream(draw))
    n = motion.n_frames
    t = gaze_times(n)
    S = t.size
    eyes = eye_track(motion) if eyes is None else eyes
    frame_gar = np.minimum((np.arange(S) * GARMIN_FPS / GAZE_HZ).astype(np.int64), n - 1)
    frame_etg = np.arange(S) // 2
    ep_frames = schedule_episodes(motion, params, seed)
    episode = ep_frames[frame_gar]

    point = np.full((S, 3), np.nan)
    event = np.full(S, "Fixation", dtype="<U8")
    tcls = np.full(S, -1, np.int64)
    toid = np.full(S, -1, np.int64)
    speed = np.interp(t, motion.t, motion.speed) * 3.6
    lights_red = {lt["oid"] for lt in world.lights}

    k = 0
    last_dir_point = None
    blink_next = rng.exponential(60.0 / params.blink_per_min) * GAZE_HZ
    while k < S:
        # Blink?
        if k >= blink_next:
            length = int(rng.integers(6, 11))
            event[k:k + length] = "Blink"
            k += length
            blink_next = k + rng.exponential(60.0 / params.blink_per_min) * GAZE_HZ
            continue
        tk = t[k]
        v = speed[k]
        cam = rig.roof_camera(motion, tk, roof_size)
        dur = int(max(8, rng.gamma(9.0, params.fix_ms / 9.0) * GAZE_HZ / 1000.0))
        spread = params.spread * (0.15 + 1.0 / (1.0 + v / 25.0))
        yaw_off = params.bias_yaw + rng.normal(0, spread)
        pitch_off = params.bias_pitch + rng.normal(0, 0.55 * spread)
        fix = _choose_fixation(world, motion, params, rng, episode[k], frame_gar[k], tk, v, cam,
                               dur, lights_red)
        ks = np.arange(k, min(k + fix.duration, S))
        P = _fixation_points(world, motion, eyes, rng, fix, t[ks], tk, cam, yaw_off, pitch_off)
        # Fixational micro-movements.
        P = P + rng.normal(0, 0.02, P.shape) * np.linalg.norm(P - eyes[ks[0]], axis=1, keepdims=True) * 0.15
        # Saccade from the previous fixation: the first 2-3 samples interpolate.
        n_sac = int(rng.integers(2, 4)) if last_dir_point is not None else 0
        n_sac = min(n_sac, len(ks) - 1)
        for i in range(n_sac):
            a = (i + 1) / (n_sac + 1)
            P[i] = (1 - a) * last_dir_point + a * P[n_sac]
            event[ks[i]] = "Saccade"
        point[ks] = P
        tcls[ks] = fix.cls_id
        toid[ks] = fix.oid
        last_dir_point = P[-1]
        k = ks[-1] + 1

    head = _head_pose(motion, t, point, params, rng, eyes)
    meas, lost = _measurement_errors(episode, rng, S)
    return Gaze(t, frame_gar, frame_etg, point, event, tcls, toid, episode, head, meas, lost, episode_ranges(ep_frames))


def _active_event(motion: Motion, frame: int):
    best = None
    for e in motion.events:
        if e.kind in ("curve", "lane_change", "stop") and e.start - 60 <= frame <= e.end:
            if best is None or abs(e.start - frame) < abs(best.start - frame):
                best = e
    return best


def _object_track(world: World, oid: int, ts: np.ndarray, rng) -> np.ndarray:
    """World point on object ``oid`` over times ``ts`` (a fixed spot on the box)."""
    b = world.boxes
    hit = np.where(b["oid"] == oid)[0]
    jitter = rng.uniform(-0.25, 0.25, 3)
    if hit.size:
        i = hit[0]
        P = np.array([b["x"][i], b["y"][i], b["z0"][i] + b["H"][i] * (0.5 + 0.4 * jitter[2])])
        P[:2] += jitter[:2] * np.minimum([b["L"][i], b["W"][i]], 4.0)
        return np.repeat(P[None], len(ts), 0)
    for a in world.agents:
        if a.oid == oid:
            f = ts * GARMIN_FPS
            x = np.interp(f, np.arange(a.x.size), a.x)
            y = np.interp(f, np.arange(a.y.size), a.y)
            z = np.full_like(x, a.z0 + a.size[2] * (0.55 + 0.3 * jitter[2]))
            return np.stack([x, y, z], -1)
    raise KeyError(oid)


def _head_pose(motion: Motion, t: np.ndarray, point: np.ndarray, params: DriverParams, rng,
               eyes: np.ndarray) -> np.ndarray:
    """Head yaw, pitch, roll (rad, relative to the car) following the gaze partly, with vibration;
    ``eyes`` (S, 3) the eye positions at ``t``."""
    S = t.size
    _, _, c, _ = motion.at(t)
    fwd = np.stack([np.sin(c), np.cos(c), np.zeros_like(c)], -1)
    right = np.stack([np.cos(c), -np.sin(c), np.zeros_like(c)], -1)
    v = point - eyes
    yaw = np.arctan2(np.sum(v * right, 1), np.sum(v * fwd, 1))
    pitch = np.arctan2(v[:, 2], np.hypot(np.sum(v * right, 1), np.sum(v * fwd, 1)))
    valid = np.isfinite(yaw)
    if not valid.any():
        yaw[:] = 0
        pitch[:] = 0
    else:
        idx = np.arange(S)
        yaw = np.interp(idx, idx[valid], yaw[valid])
        pitch = np.interp(idx, idx[valid], pitch[valid])
    sm = 0.25 * GAZE_HZ
    hy = params.head_follow * gaussian_filter1d(yaw, sm, mode="nearest")
    hp = params.head_follow * 0.5 * gaussian_filter1d(pitch, sm, mode="nearest")
    vib = np.deg2rad(0.35) * gaussian_filter1d(rng.normal(0, 1, (S, 3)), 3.0, axis=0) * 2.0
    return np.stack([hy + vib[:, 0], hp + vib[:, 1], vib[:, 2] * 0.6], -1)


def _measurement_errors(episode: np.ndarray, rng, S: int):
    """Measurement offsets (deg) and lost samples: small noise everywhere, errors in 'e' episodes."""
    meas = rng.normal(0, 0.25, (S, 2))
    lost = rng.random(S) < 0.004
    k = 0
    while k < S:
        if episode[k] != "e":
            k += 1
            continue
        j = k
        while j < S and episode[j] == "e":
            j += 1
        mode = rng.integers(3)
        if mode == 0:  # lost track
            lost[k:j] |= rng.random(j - k) < 0.7
        elif mode == 1:  # jumping samples
            i = k
            while i < j:
                m = int(rng.integers(4, 14))
                meas[i:min(i + m, j)] += rng.normal(0, 8.0, 2)
                i += m
        else:  # calibration slip
            meas[k:j] += rng.normal(0, 6.0, 2)
            lost[k:j] |= rng.random(j - k) < 0.15
        k = j
    return meas, lost
