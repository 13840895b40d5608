"""Ego motion of the synthetic car: speed and course profiles, the road it follows, GPS.

Everything here is pure numpy and needs no rendering, so statistical checks are cheap.

Conventions (used by the whole ``dreyeve.synth`` package):

* World frame: X east, Y north, Z up, metres; ground plane Z = 0.
* Course: degrees clockwise from North in [0, 360); the forward unit vector of course ``c`` is
  ``(sin c, cos c, 0)`` and the right-hand unit vector is ``(cos c, -sin c, 0)``.
* The road is a *reference line* parametrised by arc length ``s`` (m); a lateral offset ``d``
  (m, positive to the right of the travel direction) places lanes and objects across it.
* Time runs on the roof-camera clock: garmin frame ``f`` is at ``f / 25`` s.

Trajectory labels come from the analysis rule, :func:`dreyeve.analysis.trajectory.trajectory_labels`;
the generator shapes the motion so that the shares of thesis Table 3.5 come out of that rule.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import gaussian_filter1d

from .. import thesis
from ..analysis.trajectory import CURVE_DEG_S, STILL_KMH, trajectory_labels
from ..data import GARMIN_FPS
from .design import design_of, landscape_slot

#: Frames simulated beyond the last written frame, so that glasses frames and gaze samples near
#: the end of a run can be interpolated.
PAD_FRAMES = 50

#: Thesis Table 3.5 (still, straight, curving) fractions per landscape, used as design targets.
THESIS_TABLE_3_5 = {
    landscape: tuple(shares[k] / 100 for k in ("still", "straight", "curving"))
    for landscape, shares in thesis.TRAJECTORY_SHARES_PERCENT.items()
}


@dataclass(frozen=True)
class LandscapeMotion:
    """Speed and geometry parameters of one landscape (speeds km/h, lengths m, times s)."""

    cruise_kmh: tuple[float, float]
    cruise_sd_kmh: float
    decel: float  # m/s^2
    accel: float  # m/s^2
    still_share: float  # target fraction of still frames (thesis Table 3.5)
    still_event_frames: tuple[int, int]  # still frames of one stop, incl. the < 5 km/h ramps
    curve_share: float
    curve_kmh: float  # speed through a sharp bend / turn
    curve_radius: tuple[float, float]
    curve_angle_deg: tuple[float, float]
    curve_event_frames: float  # measured curving frames of one event (calibrated)
    gentle_kappa: float  # amplitude of gentle curvature (1/m)
    gentle_length: float  # correlation length of gentle curvature (m)
    lane_change_rate: float  # per second
    lane_change_s: float  # duration of one lane change
    lane_width: float
    bump_deg: float  # camera pitch vibration amplitude


LANDSCAPE_MOTION = {
    "Highway": LandscapeMotion(
        (100, 128), 4.0, 3.0, 2.0, 0.01, (60, 90), 0.01, 85.0, (200, 240), (24, 32), 110.0,
        1 / 2500, 500.0, 1 / 14, 4.5, 3.6, 0.10,
    ),
    "Countryside": LandscapeMotion(
        (55, 85), 6.0, 2.5, 2.0, 0.03, (60, 100), 0.05, 45.0, (55, 70), (32, 48), 90.0,
        1 / 450, 150.0, 1 / 70, 4.5, 3.3, 0.18,
    ),
    "Downtown": LandscapeMotion(
        (28, 45), 6.0, 2.5, 2.0, 0.25, (60, 140), 0.06, 17.0, (13, 15), (80, 95), 132.0,
        1 / 2500, 80.0, 1 / 90, 3.0, 3.2, 0.14,
    ),
}


@dataclass
class Road:
    """The reference line, sampled every ``ds`` metres from ``s[0]`` (may be negative)."""

    s: np.ndarray  # (M,) arc length, m
    x: np.ndarray  # (M,) east, m
    y: np.ndarray  # (M,) north, m
    heading: np.ndarray  # (M,) course of the line, radians clockwise from North
    kappa: np.ndarray  # (M,) curvature, 1/m (positive: turning right)

    def pose(self, s: np.ndarray, d: np.ndarray | float = 0.0):
        """World (x, y) and heading (rad) of the point at arc length ``s``, lateral offset ``d``."""
        s = np.asarray(s, dtype=float)
        x = np.interp(s, self.s, self.x)
        y = np.interp(s, self.s, self.y)
        h = np.interp(s, self.s, self.heading)
        d = np.asarray(d, dtype=float)
        return x + d * np.cos(h), y - d * np.sin(h), h


@dataclass
class Event:
    """A manoeuvre: ``kind`` in {'stop', 'curve', 'lane_change'}; frames on the garmin clock."""

    kind: str
    start: int
    end: int
    direction: int = 0  # curve: +1 right / -1 left; lane change: +1 to the right, -1 left


@dataclass
class Motion:
    """Ego motion of one run, on the garmin clock (``n_frames`` + ``PAD_FRAMES`` samples).

    Arrays: ``t`` (s), ``speed`` (m/s), ``s`` (m along the road), ``d`` (m, lateral offset of the
    car from the reference line), ``course`` (deg from North in [0, 360)), ``x``/``y`` (m),
    ``lat``/``lon`` (deg), ``pitch`` (camera pitch vibration, deg). ``n_frames`` is the number of
    written frames; the padding serves interpolation only.
    """

    run: int
    landscape: str
    n_frames: int
    t: np.ndarray
    speed: np.ndarray
    s: np.ndarray
    d: np.ndarray
    course: np.ndarray
    x: np.ndarray
    y: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    pitch: np.ndarray
    road: Road
    events: list[Event] = field(default_factory=list)

    @property
    def speed_kmh(self) -> np.ndarray:
        return self.speed * 3.6

    def at(self, t: np.ndarray):
        """Interpolated (s, d, course_rad, pitch_deg) at times ``t`` (s)."""
        t = np.asarray(t, dtype=float)
        s = np.interp(t, self.t, self.s)
        d = np.interp(t, self.t, self.d)
        c = np.interp(t, self.t, np.unwrap(np.deg2rad(self.course)))
        p = np.interp(t, self.t, self.pitch)
        return s, d, c, p

    def labels(self) -> np.ndarray:
        """Trajectory labels of the written frames (see :func:`trajectory_labels`)."""
        n = self.n_frames
        return trajectory_labels(self.speed_kmh[:n], self.course[:n])


def rng_for(seed: int, run: int, stage: str) -> np.random.Generator:
    """Independent generator for one (seed, run, stage); never depends on other runs."""
    key = [int(seed), int(run)] + [ord(ch) for ch in stage]
    return np.random.default_rng(np.random.SeedSequence(key))


def _event_count(seed: int, run: int, kind: str, expected_per_run: float) -> int:
    """Number of events of ``kind`` in ``run``: a low-discrepancy share of the landscape's total.

    Runs of one landscape (all of DESIGN, not only generated ones) split round(m * lambda) events
    between them, so landscape shares are close to their targets without depending on which runs
    are generated.
    """
    k, m = landscape_slot(run)
    land = design_of(run).landscape
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 7919] + [ord(c) for c in land + kind]))
    order = rng.permutation(m)
    u = rng.random()
    j = int(order[k])
    return int(np.floor((j + 1) * expected_per_run + u) - np.floor(j * expected_per_run + u))


def _ou(rng: np.random.Generator, n: int, dt: float, tau: float, sd: float) -> np.ndarray:
    """Ornstein-Uhlenbeck path of ``n`` samples, stationary standard deviation ``sd``."""
    a = np.exp(-dt / tau)
    out = np.empty(n)
    out[0] = rng.normal(0, sd)
    noise = rng.normal(0, sd * np.sqrt(1 - a * a), n)
    for i in range(1, n):
        out[i] = a * out[i - 1] + noise[i]
    return out


def _place(rng, n_total: int, length: int, taken: list[tuple[int, int]], margin: int) -> int | None:
    """Random start frame for an interval of ``length`` frames not overlapping ``taken``."""
    lo, hi = 0, n_total - length
    if hi < lo:
        return None
    for _ in range(50):
        a = int(rng.integers(lo, hi + 1))
        if all(a + length + margin <= s or a >= e + margin for s, e in taken):
            return a
    return None


def _place_curves(rng, lm, seed: int, run: int, n_frames: int, t: np.ndarray, cap: np.ndarray,
                  taken: list, events: list) -> tuple[np.ndarray, list]:
    """Sharp bends and turns: speed capped at ``curve_kmh`` while on the arc (m/s ``cap``
    lowered, with the braking and acceleration ramps around it).

    Returns:
        the new cap (n,) m/s and the curves' (start, end, radius m, direction) in frames.
    """
    dt = 1.0 / GARMIN_FPS
    curve_mean = min(lm.curve_event_frames, 0.6 * n_frames)
    n_curve = _event_count(seed, run, "curve", lm.curve_share * n_frames / curve_mean)
    curve_specs = []
    v_turn = lm.curve_kmh / 3.6
    for _ in range(n_curve):
        radius = rng.uniform(*lm.curve_radius)
        angle = np.deg2rad(rng.uniform(*lm.curve_angle_deg))
        frames = int(round(angle * radius / v_turn * GARMIN_FPS))
        frames = min(frames, int(0.6 * n_frames))
        a = _place(rng, n_frames, frames, taken, 10)
        if a is None:
            continue
        b = a + frames
        taken.append((a - 10, b + 10))
        direction = int(rng.choice([-1, 1]))
        events.append(Event("curve", a, b, direction))
        curve_specs.append((a, b, radius, direction))
        ta, tb = a * dt, b * dt
        cap = np.minimum(
            cap,
            np.where(t < ta, v_turn + lm.decel * (ta - t), np.where(t > tb, v_turn + lm.accel * (t - tb), v_turn)),
        )
    return cap, curve_specs


def _place_stops(rng, lm, seed: int, run: int, n_frames: int, t: np.ndarray, cap: np.ndarray,
                 taken: list, events: list) -> np.ndarray:
    """Stops: still for D frames, i.e. the measured still frames minus the ramps below 5 km/h;
    returns the cap (n,) m/s with the stops' ramps to 0."""
    dt = 1.0 / GARMIN_FPS
    ramp = (STILL_KMH / 3.6) * (1 / lm.decel + 1 / lm.accel) * GARMIN_FPS
    still_mean = float(np.mean(lm.still_event_frames))
    still_mean = min(still_mean, 0.6 * n_frames)
    n_stop = _event_count(seed, run, "stop", lm.still_share * n_frames / max(still_mean, 1.0))
    for _ in range(n_stop):
        size = min(rng.uniform(*lm.still_event_frames), 0.6 * n_frames)
        hold = max(2, int(round(size - ramp)))
        a = _place(rng, n_frames, hold, taken, int(ramp))
        if a is None:
            hold = max(2, hold // 2)
            a = _place(rng, n_frames, hold, taken, int(ramp))
        if a is None:
            continue
        b = a + hold
        taken.append((a - int(ramp), b + int(ramp)))
        events.append(Event("stop", a, b))
        ta, tb = a * dt, b * dt
        cap = np.minimum(cap, np.where(t < ta, lm.decel * (ta - t), np.where(t > tb, lm.accel * (t - tb), 0.0)))
    return cap


def _speed_and_distance(cap: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Speed (n,) m/s following the cap smoothly (never above it by more than 0.3 m/s, 0 where
    it is 0) and the distance travelled s (n,) m."""
    dt = 1.0 / GARMIN_FPS
    speed = gaussian_filter1d(cap, 0.3 * GARMIN_FPS, mode="nearest")
    speed = np.minimum(speed, cap + 0.3)
    speed[cap <= 0.0] = 0.0
    speed = np.maximum(speed, 0.0)
    s = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * dt)])
    return speed, s


def _build_road(rng, lm, s: np.ndarray, speed: np.ndarray, cruise: np.ndarray,
                curve_specs: list) -> Road:
    """The road: gentle random curvature on a 0.5 m arc-length grid (bounded by what the speed
    allows), the placed curves' arcs, integrated into a centre line of random heading."""
    ds = 0.5
    s_grid = np.arange(-60.0, s[-1] + 420.0, ds)
    v_at_s = np.interp(s_grid, s, speed, left=speed[0], right=cruise[-1])
    gentle = gaussian_filter1d(rng.normal(0, 1, s_grid.size), lm.gentle_length / ds / 2, mode="wrap")
    gentle = gentle / (gentle.std() + 1e-12) * lm.gentle_kappa
    bound = np.minimum(0.7 * np.deg2rad(CURVE_DEG_S) / np.maximum(v_at_s, 0.1), 1 / 150)
    kappa = np.clip(gentle, -bound, bound)
    for a, b, radius, direction in curve_specs:
        inside = (s_grid >= s[a]) & (s_grid <= s[b])
        kappa[inside] = direction / radius
    kappa = gaussian_filter1d(kappa, 1.5 / ds, mode="nearest")
    heading0 = rng.uniform(0, 2 * np.pi)
    heading = heading0 + np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * ds)])
    heading -= np.interp(0.0, s_grid, heading) - heading0
    rx = np.concatenate([[0.0], np.cumsum(np.sin(heading[:-1]) * ds)])
    ry = np.concatenate([[0.0], np.cumsum(np.cos(heading[:-1]) * ds)])
    rx -= np.interp(0.0, s_grid, rx)
    ry -= np.interp(0.0, s_grid, ry)
    return Road(s_grid, rx, ry, heading, kappa)


def _lane_changes(rng, lm, landscape: str, n_frames: int, speed: np.ndarray, taken: list,
                  events: list) -> np.ndarray:
    """Lateral offset d (n,) m: lane changes as smooth cosine steps, at exponential intervals,
    where no other event is placed and the car moves."""
    dt = 1.0 / GARMIN_FPS
    n = speed.size
    d = np.zeros(n)
    lane = 0.0
    tt = rng.exponential(1 / lm.lane_change_rate)
    while tt < n_frames * dt:
        a = int(tt * GARMIN_FPS)
        length = int(lm.lane_change_s * GARMIN_FPS)
        clear = all(a + length + 10 <= s0 or a >= e0 + 10 for s0, e0 in taken)
        if clear and speed[min(a, n - 1)] > 5.0:
            if landscape == "Downtown":
                target = float(rng.choice([-0.6, 0.6])) if lane == 0.0 else 0.0
            elif lane == 0.0:
                target = -lm.lane_width
            else:
                target = 0.0
            b = min(a + length, n)
            w = 0.5 - 0.5 * np.cos(np.pi * np.clip((np.arange(n) - a) / length, 0, 1))
            d = np.where(np.arange(n) >= a, lane + (target - lane) * w, d)
            events.append(Event("lane_change", a, min(b, n_frames - 1), int(np.sign(target - lane))))
            taken.append((a, b))
            lane = target
        tt += rng.exponential(1 / lm.lane_change_rate) + lm.lane_change_s
    return d


def _position_and_course(road: Road, s: np.ndarray, d: np.ndarray,
                         speed: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World position x, y (n,) m and GPS course (n,) degrees in [0, 360): the road's heading
    plus the lane change's yaw; while standing the course holds its last value."""
    dt = 1.0 / GARMIN_FPS
    n = speed.size
    _, _, road_heading = road.pose(s)
    x, y, _ = road.pose(s, d)
    dd = np.gradient(d, dt)
    yaw = np.arctan2(dd, np.maximum(speed, 0.5)) * (speed > 0.3)
    course_rad = road_heading + yaw
    moving = speed > 0.3
    if moving.any():
        idx = np.where(moving, np.arange(n), 0)
        np.maximum.accumulate(idx, out=idx)
        first = int(np.argmax(moving))
        idx[:first] = first
        course_rad = course_rad[idx]
    return x, y, np.mod(np.rad2deg(course_rad), 360.0)


def _gps_and_pitch(rng, lm, landscape: str, x: np.ndarray,
                   y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Latitude and longitude (n,) degrees around the landscape's area, and the road bumps'
    camera pitch (n,) degrees."""
    base = {"Downtown": (44.6471, 10.9252), "Countryside": (44.5600, 10.8500), "Highway": (44.6800, 10.9800)}
    lat0, lon0 = base[landscape]
    lat0 += rng.uniform(-0.02, 0.02)
    lon0 += rng.uniform(-0.02, 0.02)
    lat = lat0 + y / 111_320.0
    lon = lon0 + x / (111_320.0 * np.cos(np.deg2rad(lat0)))
    pitch = gaussian_filter1d(rng.normal(0, 1, x.size), 2.0) * lm.bump_deg * 2.5
    return lat, lon, pitch


def simulate_motion(run: int, n_frames: int, seed: int) -> Motion:
    """Ego motion of ``run`` for ``n_frames`` garmin frames; deterministic in (seed, run).

    The steps, in the order of their random draws: cruise speed, curves, stops, the speed
    profile, the road, lane changes, position and course, GPS and pitch.
    """
    des = design_of(run)
    lm = LANDSCAPE_MOTION[des.landscape]
    rng = rng_for(seed, run, "motion")
    dt = 1.0 / GARMIN_FPS
    n = n_frames + PAD_FRAMES
    t = np.arange(n) * dt

    cruise = rng.uniform(*lm.cruise_kmh) + _ou(rng, n, dt, 8.0, lm.cruise_sd_kmh)
    cruise = np.clip(cruise, lm.cruise_kmh[0] * 0.7, lm.cruise_kmh[1] * 1.05) / 3.6
    events: list[Event] = []
    taken: list[tuple[int, int]] = []
    cap, curve_specs = _place_curves(rng, lm, seed, run, n_frames, t, cruise.copy(), taken, events)
    cap = _place_stops(rng, lm, seed, run, n_frames, t, cap, taken, events)
    speed, s = _speed_and_distance(cap)
    road = _build_road(rng, lm, s, speed, cruise, curve_specs)
    d = _lane_changes(rng, lm, des.landscape, n_frames, speed, taken, events)
    x, y, course = _position_and_course(road, s, d, speed)
    lat, lon, pitch = _gps_and_pitch(rng, lm, des.landscape, x, y)

    events.sort(key=lambda e: e.start)
    return Motion(run, des.landscape, n_frames, t, speed, s, d, course, x, y, lat, lon, pitch, road, events)


def speed_course_text(motion: Motion) -> str:
    """Content of ``speed_course_coord.txt`` (tab separated, no header, lat/lon every 25th row)."""
    lines = []
    for f in range(motion.n_frames):
        course = f"{motion.course[f]:.2f}"
        course = "0.00" if course == "360.00" else course  # [0, 360) after rounding too
        head = f"{f}\t{motion.speed_kmh[f]:.2f}\t{course}"
        if f % int(GARMIN_FPS) == 0:
            lines.append(f"{head}\t{motion.lat[f]:.7f}\t{motion.lon[f]:.7f}\n")
        else:
            lines.append(f"{head}\t\t\n")
    return "".join(lines)
