"""Walks of the simulated wearer: smooth helmet trajectories with exact derivatives.

A walk is a :class:`Trajectory` (the helmet's pose as a function of time) plus the times of the
camera frames. The trajectory is a uniform cubic B-spline (C2) over six channels, the helmet
position ``x, y, z`` (world, m) and its attitude ``yaw, pitch, roll`` (rad,
``R_wb = Rz(yaw) Ry(pitch) Rx(roll)``). Being a closed-form function of time, its first and
second derivatives are exact, so the simulated IMU (:mod:`sim.imu`) is derived from it without
numerical differentiation.

Frames (see the team brief):

- world: x east, y north, z up, metres; floor of the ground storey at z = 0;
- helmet = IMU body frame ``b``: x forward, y left, z up (FLU), origin at the camera's single
  viewpoint (``t_bc = 0``);
- camera ``c`` (OpenCV/Mei): x right in the image, y down in the image, z along the optical axis.
  ``R_wc = R_wb @ R_bc`` with the fixed rotations :data:`R_BC_OMNI` (the catadioptric camera looks
  up at its mirror, its z axis points world-down when the head is level, image up = forward) and
  :data:`R_BC_PINHOLE` (a forward-looking perspective camera).

Walk kinds:

- ``route``: along the building's planned route (:func:`sim.routes.plan_route`), walking 1.0-1.5 m/s
  (0.5-0.7 m/s along the flight on stairs) with stops, smooth turns, head bobbing at step
  frequency, head yaw / pitch / roll oscillating a few degrees, the helmet 1.75 m above the
  (smoothed) floor under it, and elevator rides with a smooth accelerate-cruise-decelerate
  profile. The ``N`` frames are spread
  evenly over the whole route unless a frame rate is given.
- ``rotation``: ``N`` (36) frames 10 degrees apart about the vertical axis at one spot, turning at a
  constant 20 deg/s (one frame every 0.5 s).
- ``reverse``: the same route walked backwards, from its end to its start.
- ``pairs``: ``N // 2`` pairs of frames 1/30 s apart, the pairs spread along the route.
- ``head-turn``: the camera-IMU calibration's motion (``omnihelm calib imu``): standing in the
  first room of the route, the wearer turns the head about all three axes (yaw, pitch and roll
  each a sum of two seeded sines, 0.2-1.1 Hz; rates of about 0.4-2 rad/s) for ``N`` frames at
  ``head_turn_fps`` (600 frames: 30 s at 20 fps), the camera swinging on the neck's pivot.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from sim.routes import plan_route

log = logging.getLogger(__name__)

WALK_KINDS = ("route", "reverse", "rotation", "pairs", "head-turn")

#: camera-in-helmet rotation of the catadioptric camera: columns are the camera axes in the helmet
#: frame; x_c = right (-y_b), y_c = backward (-x_b), z_c = down (-z_b). Image up = forward.
R_BC_OMNI = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
#: camera-in-helmet rotation of a forward-looking pinhole camera: x_c = right (-y_b),
#: y_c = down (-z_b), z_c = forward (x_b).
R_BC_PINHOLE = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
#: camera viewpoint in the helmet frame, m (the helmet frame is centred on it)
T_BC = np.zeros(3)


@dataclass(frozen=True)
class WalkConfig:
    """Every tunable of the walks, with its reason.

    Attributes
    ----------
    helmet_height
        Helmet (camera viewpoint) above the floor, m: a 1.65 m eye height plus the helmet.
    speed_range
        Walking speed on level floor, m/s (comfortable gait of adults, 1.0-1.5 m/s).
    stairs_speed_range
        Speed along the path on stairs and their landings, m/s, measured along the flight (the
        3D path length, so a flight takes longer than its plan length suggests): free speeds on
        stairs are about half the level walking speed, 0.5-0.7 m/s (Fruin 1987, *Pedestrian
        Planning and Design*; Fujiyama & Tyler 2010, *Transportation Planning and Technology*
        33(2)), and a person slows on the landing to turn into the next flight.
    stop_range
        Duration of a stop at a ``stop`` waypoint, s.
    rest
        Standing still at the start and at the end of a route, s.
    smoothing
        Gaussian smoothing of the path in time, s (sets the turn radius, about speed x smoothing,
        and the speed-up / slow-down at stops, about 1.5 m/s^2).
    step_frequency
        Steps per second (cadence about 1.9 Hz); the head bobs once per step.
    bob_amplitude
        Vertical head bob, m (amplitude; 4 cm peak to peak at full speed, scaled by speed).
    sway_amplitude
        Lateral head sway at half the step frequency, m.
    yaw_amplitude, pitch_amplitude, roll_amplitude
        Head oscillation about the walking direction, degrees (sums of two slow sines).
    ride_speed
        Elevator cruise speed, m/s; rides follow a quintic smooth step (peak accel < 1 m/s^2).
    ride_dwell
        Standing in the cabin before and after the travel, s: the doors closing behind the
        wearer before the car starts, and opening after it stops (about 1.5 s each for a 1 m
        side-opening door, so about 3 s of door time per ride; the travel itself, one 3 m storey
        at ``ride_speed``, takes 4.5 s).
    knot_interval
        Spacing of the B-spline knots, s (50 Hz: far above the head's motion frequencies).
    rotation_rate
        Turning rate of the rotation sweep, deg/s (10 degrees per 0.5 s frame).
    pair_interval
        Time between the two frames of a pair, s (1/30 s, the matching paper's setting).
    head_turn_fps
        Frame rate of a ``head-turn`` walk when none is given, Hz (20: the head turns up to
        about 6 degrees between frames, which the vision-only odometry follows).
    head_turn_yaw, head_turn_pitch, head_turn_roll
        Amplitudes of the head's two sines about each axis, degrees (slow, fast): a person
        looking left and right, nodding and tilting the head (the rate's magnitude: median
        1 rad/s, 95 % under 1.9 rad/s). Zero pitch and roll is a turn about one axis (the
        calibration refuses it).
    head_turn_ramp
        The turning fades in and out over this many seconds at each end (the head starts and
        ends at rest), s.
    neck_lever
        Height of the camera's viewpoint above the neck's pivot, m: the head turns about the
        neck, so the camera also moves a little (as it does on a wearer).
    """

    helmet_height: float = 1.75
    speed_range: tuple[float, float] = (1.0, 1.5)
    stairs_speed_range: tuple[float, float] = (0.5, 0.7)
    stop_range: tuple[float, float] = (1.5, 4.0)
    rest: float = 2.0
    smoothing: float = 0.3
    step_frequency: float = 1.9
    bob_amplitude: float = 0.02
    sway_amplitude: float = 0.01
    yaw_amplitude: float = 4.0
    pitch_amplitude: float = 2.5
    roll_amplitude: float = 1.5
    ride_speed: float = 1.25
    ride_dwell: float = 1.5
    knot_interval: float = 0.02
    rotation_rate: float = 20.0
    pair_interval: float = 1.0 / 30.0
    head_turn_fps: float = 20.0
    head_turn_yaw: tuple[float, float] = (35.0, 10.0)
    head_turn_pitch: tuple[float, float] = (15.0, 6.0)
    head_turn_roll: tuple[float, float] = (12.0, 5.0)
    head_turn_ramp: float = 1.0
    neck_lever: float = 0.15


def rot_zyx(yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` for arrays of angles (rad) -> (N, 3, 3) float64."""
    cy, sy = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cr, sr = np.cos(roll), np.sin(roll)
    R = np.empty((len(yaw), 3, 3))
    R[:, 0, 0] = cy * cp
    R[:, 0, 1] = cy * sp * sr - sy * cr
    R[:, 0, 2] = cy * sp * cr + sy * sr
    R[:, 1, 0] = sy * cp
    R[:, 1, 1] = sy * sp * sr + cy * cr
    R[:, 1, 2] = sy * sp * cr - cy * sr
    R[:, 2, 0] = -sp
    R[:, 2, 1] = cp * sr
    R[:, 2, 2] = cp * cr
    return R


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) -> unit quaternions (N, 4) ``[w, x, y, z]`` with w >= 0."""
    R = np.asarray(R, dtype=np.float64).reshape(-1, 3, 3)
    q = np.empty((len(R), 4))
    for i, m in enumerate(R):
        tr = m[0, 0] + m[1, 1] + m[2, 2]
        if tr > 0:
            s = 2.0 * math.sqrt(tr + 1.0)
            q[i] = (
                0.25 * s,
                (m[2, 1] - m[1, 2]) / s,
                (m[0, 2] - m[2, 0]) / s,
                (m[1, 0] - m[0, 1]) / s,
            )
        elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
            s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
            q[i] = (
                (m[2, 1] - m[1, 2]) / s,
                0.25 * s,
                (m[0, 1] + m[1, 0]) / s,
                (m[0, 2] + m[2, 0]) / s,
            )
        elif m[1, 1] > m[2, 2]:
            s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
            q[i] = (
                (m[0, 2] - m[2, 0]) / s,
                (m[0, 1] + m[1, 0]) / s,
                0.25 * s,
                (m[1, 2] + m[2, 1]) / s,
            )
        else:
            s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
            q[i] = (
                (m[1, 0] - m[0, 1]) / s,
                (m[0, 2] + m[2, 0]) / s,
                (m[1, 2] + m[2, 1]) / s,
                0.25 * s,
            )
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1.0
    return q


class Trajectory:
    """The helmet's pose as a uniform cubic B-spline of time, with exact derivatives.

    Parameters
    ----------
    t0
        Time of the first knot, s.
    knot_interval
        Knot spacing ``h``, s.
    control
        (M, 6) float64 control points: x, y, z (m), yaw, pitch, roll (rad). The curve is
        ``s(t) = sum_i c_i B3((t - t0) / h - i)``; it is defined on ``[t0, t0 + (M - 1) h]`` (the
        control points are padded by repeating the end values, so it starts and ends at rest).
    """

    def __init__(self, t0: float, knot_interval: float, control: np.ndarray) -> None:
        control = np.asarray(control, dtype=np.float64)
        if control.ndim != 2 or control.shape[1] != 6 or len(control) < 2:
            raise ValueError(f"control points must have shape (M>=2, 6), got {control.shape}")
        self.t0 = float(t0)
        self.h = float(knot_interval)
        self._c = np.concatenate([control[:1], control[:1], control, control[-1:], control[-1:]])
        self.t_end = self.t0 + (len(control) - 1) * self.h

    @property
    def duration(self) -> float:
        """Length of the trajectory, s."""
        return self.t_end - self.t0

    def channels(self, t: np.ndarray, order: int = 0) -> np.ndarray:
        """The ``order``-th time derivative (0, 1, 2) of the six channels at times ``t`` (s).

        Returns
        -------
        ndarray
            (N, 6) float64; times outside the trajectory are clamped to its ends.
        """
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        s = np.clip((t - self.t0) / self.h, 0.0, (len(self._c) - 5) * 1.0)
        j = np.minimum(np.floor(s).astype(np.int64), len(self._c) - 6)
        u = (s - j)[:, None]
        # the four control points around segment j are c[j-1..j+2]; +2 for the padding
        c0, c1, c2, c3 = (self._c[j + 1 + k] for k in range(4))
        if order == 0:
            w = ((1 - u) ** 3, 3 * u**3 - 6 * u**2 + 4, -3 * u**3 + 3 * u**2 + 3 * u + 1, u**3)
            return (w[0] * c0 + w[1] * c1 + w[2] * c2 + w[3] * c3) / 6.0
        if order == 1:
            w = (-((1 - u) ** 2), 3 * u**2 - 4 * u, -3 * u**2 + 2 * u + 1, u**2)
            return (w[0] * c0 + w[1] * c1 + w[2] * c2 + w[3] * c3) / (2.0 * self.h)
        if order == 2:
            w = (1 - u, 3 * u - 2, 1 - 3 * u, u)
            return (w[0] * c0 + w[1] * c1 + w[2] * c2 + w[3] * c3) / self.h**2
        raise ValueError(f"derivative order must be 0, 1 or 2, got {order}")

    def pose(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Helmet pose at times ``t`` (s): ``(R_wb (N, 3, 3), p_wb (N, 3))``."""
        c = self.channels(t, 0)
        return rot_zyx(c[:, 3], c[:, 4], c[:, 5]), c[:, :3].copy()

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """World velocity of the helmet, (N, 3) m/s."""
        return self.channels(t, 1)[:, :3]

    def acceleration(self, t: np.ndarray) -> np.ndarray:
        """World acceleration of the helmet, (N, 3) m/s^2 (gravity not included)."""
        return self.channels(t, 2)[:, :3]

    def angular_velocity(self, t: np.ndarray) -> np.ndarray:
        """Angular velocity of the helmet in its own (body) frame, (N, 3) rad/s.

        From the ZYX Euler rates: ``omega_b = R_x(roll)^T R_y(pitch)^T (0, 0, yaw') +
        R_x(roll)^T (0, pitch', 0) + (roll', 0, 0)``.
        """
        c = self.channels(t, 0)
        d = self.channels(t, 1)
        pitch, roll = c[:, 4], c[:, 5]
        dy, dp, dr = d[:, 3], d[:, 4], d[:, 5]
        cp, sp, cr, sr = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
        return np.stack(
            [dr - dy * sp, dp * cr + dy * sr * cp, -dp * sr + dy * cr * cp],
            axis=1,
        )


@dataclass(frozen=True)
class Ride:
    """An elevator ride: the cabin floor goes from ``z0`` to ``z1`` between ``t0`` and ``t1``, s."""

    t0: float
    t1: float
    z0: float
    z1: float

    def floor(self, t: np.ndarray) -> np.ndarray:
        """Cabin floor height at times ``t`` (quintic smooth step), m."""
        s = np.clip((np.asarray(t, dtype=np.float64) - self.t0) / (self.t1 - self.t0), 0.0, 1.0)
        return self.z0 + (self.z1 - self.z0) * (10 * s**3 - 15 * s**4 + 6 * s**5)


@dataclass(frozen=True)
class Walk:
    """A walk: the helmet trajectory and the frames taken along it.

    Attributes
    ----------
    kind
        ``route``, ``rotation`` or ``pairs``.
    trajectory
        The helmet pose over time.
    frame_t_ns
        (N,) int64 frame times, ns from the start of the walk.
    rides
        Elevator rides (their cabin floor is the floor under the wearer).
    pair
        (N,) int64 pair index of each frame for ``pairs`` walks, else None.
    config
        The configuration the walk was made with.
    """

    kind: str
    trajectory: Trajectory
    frame_t_ns: np.ndarray
    rides: tuple[Ride, ...] = ()
    pair: np.ndarray | None = None
    config: WalkConfig = field(default_factory=WalkConfig)

    @property
    def frame_t(self) -> np.ndarray:
        """(N,) float64 frame times, s."""
        return self.frame_t_ns.astype(np.float64) * 1e-9

    @property
    def n_frames(self) -> int:
        return int(len(self.frame_t_ns))

    def camera_pose(self, t: np.ndarray, R_bc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Camera pose at times ``t`` (s): ``(R_wc (N, 3, 3), t_wc (N, 3))``."""
        R_wb, p_wb = self.trajectory.pose(t)
        return R_wb @ R_bc, p_wb + R_wb @ T_BC


def _gaussian_smooth(x: np.ndarray, sigma_samples: float) -> np.ndarray:
    """Gaussian smoothing along axis 0 with the ends held (edge padding)."""
    if sigma_samples <= 0:
        return x.copy()
    r = int(math.ceil(4 * sigma_samples))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma_samples) ** 2)
    k /= k.sum()
    pad = [(r, r)] + [(0, 0)] * (x.ndim - 1)
    xp = np.pad(x, pad, mode="edge")
    if x.ndim == 1:
        return np.convolve(xp, k, mode="valid")
    return np.stack([np.convolve(xp[:, i], k, mode="valid") for i in range(x.shape[1])], axis=1)


def _head_motion(t: np.ndarray, rng: np.random.Generator, amplitude_deg: float) -> np.ndarray:
    """A slow head oscillation: two sines (0.1-0.6 Hz) of random phase, peak about ``amplitude``."""
    f = rng.uniform([0.1, 0.3], [0.25, 0.6])
    ph = rng.uniform(0, 2 * np.pi, 2)
    a = math.radians(amplitude_deg)
    return a * (
        0.6 * np.sin(2 * np.pi * f[0] * t + ph[0]) + 0.4 * np.sin(2 * np.pi * f[1] * t + ph[1])
    )


def _attr(obj, name: str):
    return obj[name] if isinstance(obj, dict) else getattr(obj, name)


def route_walk(
    waypoints: Sequence,
    floor_z_at: Callable[[np.ndarray], float],
    *,
    seed: int,
    config: WalkConfig | None = None,
) -> tuple[Trajectory, tuple[Ride, ...]]:
    """The helmet trajectory along ``waypoints``.

    Parameters
    ----------
    waypoints
        Objects (or dicts) with ``position`` (3,) (a floor point, m), ``place`` (str) and ``action``
        (``"walk"``: walk to it; ``"stop"``: walk to it and stand ``duration`` seconds (when the
        waypoint has none, a seeded 1.5-4 s); ``"ride"``: ride the elevator to its height, then
        walk to its x, y if it differs).
    floor_z_at
        Floor height under a helmet position (3,) (x, y and a height that picks the storey), m;
        NaN inside a wall or outside the building.
    seed
        Seeds the speeds, stop durations and head motion.
    config
        Walk tunables.

    Returns
    -------
    trajectory, rides
    """
    cfg = config or WalkConfig()
    if len(waypoints) < 2:
        raise ValueError(f"a route needs at least 2 waypoints, got {len(waypoints)}")
    rng = np.random.default_rng([int(seed), 0x3A17])
    h = cfg.knot_interval
    # piecewise-linear nominal schedule: (time, x, y, storey z) keyframes and elevator rides
    p0 = np.asarray(_attr(waypoints[0], "position"), dtype=np.float64)
    keys: list[tuple[float, float, float, float]] = [(0.0, p0[0], p0[1], p0[2])]
    stairs: list[tuple[float, float]] = []
    rides: list[Ride] = []
    t = cfg.rest
    keys.append((t, p0[0], p0[1], p0[2]))
    prev_place = _attr(waypoints[0], "place")
    for wp in waypoints[1:]:
        p = np.asarray(_attr(wp, "position"), dtype=np.float64)
        action, place = _attr(wp, "action"), _attr(wp, "place")
        _, x, y, z = keys[-1]
        if action == "ride" and abs(p[2] - z) > 0.05:
            t += cfg.ride_dwell
            keys.append((t, x, y, z))
            dz = abs(p[2] - z)
            # quintic smooth step: peak speed 1.875 dz/T; choose T so it equals the cruise speed
            T = max(3.0, 1.875 * dz / cfg.ride_speed)
            rides.append(Ride(t, t + T, z, float(p[2])))
            t += T
            z = float(p[2])
            keys.append((t, x, y, z))
            t += cfg.ride_dwell
            keys.append((t, x, y, z))
        dist = math.hypot(p[0] - x, p[1] - y)
        on_stairs = "stairs" in (place, prev_place) or abs(p[2] - z) > 0.05
        lo, hi = cfg.stairs_speed_range if on_stairs else cfg.speed_range
        if dist > 1e-6 or abs(p[2] - z) > 1e-6:
            v = rng.uniform(lo, hi)
            t0 = t
            # on stairs the speed is along the flight (3D path), on level floor along the floor
            t += (math.hypot(dist, p[2] - z) if on_stairs else max(dist, abs(p[2] - z))) / v
            if on_stairs:
                stairs.append((t0, t))
            keys.append((t, p[0], p[1], p[2]))
        if action == "stop":
            duration = (
                float(getattr(wp, "duration", 0.0) or 0.0) if not isinstance(wp, dict) else 0.0
            )
            if isinstance(wp, dict):
                duration = float(wp.get("duration", 0.0) or 0.0)
            t += duration if duration > 0 else rng.uniform(*cfg.stop_range)
            keys.append((t, p[0], p[1], p[2]))
        prev_place = place
    t += cfg.rest
    keys.append((t, *keys[-1][1:]))
    K = np.array(keys)
    n = int(math.ceil(K[-1, 0] / h)) + 1
    ts = np.arange(n) * h
    xy = np.stack([np.interp(ts, K[:, 0], K[:, 1]), np.interp(ts, K[:, 0], K[:, 2])], axis=1)
    z_storey = np.interp(ts, K[:, 0], K[:, 3])
    sig = cfg.smoothing / h
    xy = _gaussian_smooth(xy, sig)
    # floor under the wearer: the building's floor (steps on stairs), the cabin floor in rides
    step = max(1, int(round(0.1 / h)))
    idx = np.arange(0, n, step)
    # floor_z_at takes the helmet position (its height picks the storey)
    helmet_z = z_storey + cfg.helmet_height
    floor_coarse = np.array(
        [floor_z_at(np.array([xy[i, 0], xy[i, 1], helmet_z[i]])) for i in idx], dtype=np.float64
    )
    if not np.all(np.isfinite(floor_coarse)):
        bad = idx[~np.isfinite(floor_coarse)][0]
        raise ValueError(
            f"route leaves the building's floor (in a wall or outside) near x={xy[bad, 0]:.2f}, "
            f"y={xy[bad, 1]:.2f} at t={ts[bad]:.1f} s"
        )
    floor = np.interp(ts, ts[idx], floor_coarse)
    for ride in rides:
        sel = (ts >= ride.t0 - cfg.ride_dwell) & (ts <= ride.t1 + cfg.ride_dwell)
        floor[sel] = ride.floor(ts[sel])
    floor = _gaussian_smooth(floor, sig)
    # heading from the walking direction; while standing (stops, rides) the wearer turns steadily
    # from the arrival direction to the departure direction instead of spinning on departure
    vel = np.gradient(xy, h, axis=0)
    speed = np.linalg.norm(vel, axis=1)
    moving = speed > 0.25
    if moving.any():
        heading = np.unwrap(np.arctan2(vel[moving, 1], vel[moving, 0]))
        heading = np.interp(ts, ts[moving], heading)
    else:
        heading = np.zeros(n)
    yaw = _gaussian_smooth(heading, sig)
    # gait: step phase advances with speed, so the bob stops when the wearer stands
    gait = np.clip(speed / np.mean(cfg.speed_range), 0.0, 1.0)
    phase = 2 * np.pi * cfg.step_frequency * np.cumsum(gait) * h
    bob = cfg.bob_amplitude * gait * np.cos(phase)
    sway = cfg.sway_amplitude * gait * np.sin(phase / 2.0)
    left = np.stack([-np.sin(yaw), np.cos(yaw)], axis=1)
    xy = xy + sway[:, None] * left
    z = floor + cfg.helmet_height + bob
    yaw = yaw + _head_motion(ts, rng, cfg.yaw_amplitude)
    pitch = _head_motion(ts, rng, cfg.pitch_amplitude) + math.radians(0.5) * gait * np.sin(phase)
    roll = _head_motion(ts, rng, cfg.roll_amplitude) + math.radians(1.0) * gait * np.sin(phase / 2)
    control = np.column_stack([xy, z, yaw, pitch, roll])
    log.debug("route walk: %.1f s, %d waypoints, %d rides", ts[-1], len(waypoints), len(rides))
    return Trajectory(0.0, h, control), tuple(rides)


def rotation_trajectory(
    spot: np.ndarray, n_frames: int, config: WalkConfig | None = None, start_yaw: float = 0.0
) -> tuple[Trajectory, np.ndarray]:
    """A turn on the spot at a constant rate, head level, ``n_frames`` 10 degrees apart.

    Parameters
    ----------
    spot
        (3,) floor point, m.
    n_frames
        Number of frames.
    config
        Walk tunables (helmet height, turning rate).
    start_yaw
        Yaw of the first frame, rad.

    Returns
    -------
    trajectory, frame_t_ns
    """
    cfg = config or WalkConfig()
    step_deg = 10.0
    dt = step_deg / cfg.rotation_rate
    h = cfg.knot_interval
    # knots chosen so the frame times fall on knots; a linear control sequence makes the B-spline
    # exactly linear (constant rate) away from the padded ends, so margins of 3 knots are kept
    margin = 3
    n = int(round((n_frames - 1) * dt / h)) + 1 + 2 * margin
    ts = (np.arange(n) - margin) * h
    rate = math.radians(cfg.rotation_rate)
    control = np.zeros((n, 6))
    control[:, 0], control[:, 1] = spot[0], spot[1]
    control[:, 2] = spot[2] + cfg.helmet_height
    control[:, 3] = start_yaw + rate * ts
    frame_t_ns = np.round((np.arange(n_frames) * dt + margin * h) * 1e9).astype(np.int64)
    return Trajectory(0.0, h, control), frame_t_ns


def head_turn_trajectory(
    spot: np.ndarray,
    n_frames: int,
    *,
    seed: int,
    fps: float | None = None,
    config: WalkConfig | None = None,
) -> tuple[Trajectory, np.ndarray]:
    """The head turning about all three axes at one spot (the ``head-turn`` walk).

    Each Euler angle (yaw, pitch, roll) is a sum of two sines (the amplitudes of
    ``config.head_turn_*``; frequencies seeded in 0.2-0.35 Hz and 0.6-1.1 Hz, random phases),
    faded in and out over ``head_turn_ramp`` seconds; the camera sits ``neck_lever`` above the
    neck's pivot, which stands ``helmet_height - neck_lever`` above ``spot``.

    Parameters
    ----------
    spot
        (3,) floor point, m.
    n_frames
        Number of frames, ``1 / fps`` apart.
    seed
        Seeds the frequencies and phases.
    fps
        Frame rate, Hz (None: ``config.head_turn_fps``).
    config
        Walk tunables.

    Returns
    -------
    trajectory, frame_t_ns
    """
    cfg = config or WalkConfig()
    fps = cfg.head_turn_fps if fps is None else float(fps)
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    rng = np.random.default_rng([int(seed), 0x4E7])
    h = cfg.knot_interval
    ramp = cfg.head_turn_ramp
    T = (n_frames - 1) / fps + 2 * ramp
    ts = np.arange(int(math.ceil(T / h)) + 1) * h
    # fade: 0 at the ends, 1 between the ramps (smooth step, so the rates start at zero)
    u = np.clip(np.minimum(ts, T - ts) / ramp, 0.0, 1.0) if ramp > 0 else np.ones_like(ts)
    fade = u * u * (3 - 2 * u)
    angles = []
    for slow, fast in (cfg.head_turn_yaw, cfg.head_turn_pitch, cfg.head_turn_roll):
        f = rng.uniform([0.2, 0.6], [0.35, 1.1])
        ph = rng.uniform(0.0, 2 * np.pi, 2)
        a = math.radians(slow) * np.sin(2 * np.pi * f[0] * ts + ph[0])
        a = a + math.radians(fast) * np.sin(2 * np.pi * f[1] * ts + ph[1])
        angles.append(fade * a)
    yaw, pitch, roll = angles
    R = rot_zyx(yaw, pitch, roll)
    pivot = np.asarray(spot, dtype=np.float64) + [0.0, 0.0, cfg.helmet_height - cfg.neck_lever]
    pos = pivot + R[:, :, 2] * cfg.neck_lever  # the camera on the head's up axis
    control = np.column_stack([pos, yaw, pitch, roll])
    frame_t_ns = np.round((ramp + np.arange(n_frames) / fps) * 1e9).astype(np.int64)
    return Trajectory(0.0, h, control), frame_t_ns


def frame_times(kind: str, trajectory: Trajectory, n_frames: int, fps: float | None, config=None):
    """Frame times (ns) of a ``route`` or ``pairs`` walk over ``trajectory``.

    ``route``: ``n_frames`` evenly spread over the trajectory, or ``fps`` apart from its start (then
    stopping at its end). ``pairs``: ``n_frames // 2`` pairs ``pair_interval`` apart, the pairs
    spread evenly (or ``1 / fps`` apart).

    Returns
    -------
    frame_t_ns (N,) int64, pair (N,) int64 or None
    """
    cfg = config or WalkConfig()
    if n_frames < 1:
        raise ValueError(f"frames must be >= 1, got {n_frames}")
    T = trajectory.duration
    if kind in ("route", "reverse"):
        if fps:
            t = np.arange(n_frames) / fps
            t = t[t <= T]
        else:
            t = np.linspace(0.0, T, n_frames) if n_frames > 1 else np.zeros(1)
        return np.round(t * 1e9).astype(np.int64), None
    if kind == "pairs":
        n_pairs = max(1, n_frames // 2)
        span = T - cfg.pair_interval
        start = np.arange(n_pairs) / fps if fps else np.linspace(0.0, span, n_pairs)
        start = start[start <= span]
        t = np.stack([start, start + cfg.pair_interval], axis=1).ravel()
        pair = np.repeat(np.arange(len(start)), 2)
        return np.round(t * 1e9).astype(np.int64), pair
    raise ValueError(f"walk must be one of {', '.join(WALK_KINDS)}, got {kind!r}")


def make_walk(
    building,
    kind: str,
    n_frames: int,
    *,
    seed: int,
    fps: float | None = None,
    config: WalkConfig | None = None,
) -> Walk:
    """A walk of ``kind`` through ``building``.

    Parameters
    ----------
    building
        The building (:class:`sim.geometry.Building`).
    kind
        ``route``, ``reverse`` (the route walked from its end to its start), ``rotation``,
        ``pairs`` or ``head-turn``.
    n_frames
        Number of frames (``rotation``: frames 10 degrees apart, 36 for a full turn).
    seed
        Route and wearer seed.
    fps
        Frame rate of ``route`` (or pair rate of ``pairs``); None spreads the frames over the route
        (``head-turn``: None is ``config.head_turn_fps``).
    config
        Walk tunables.

    Raises
    ------
    ValueError
        Unknown kind, or fewer than one frame.
    """
    cfg = config or WalkConfig()
    if kind not in WALK_KINDS:
        raise ValueError(f"walk must be one of {', '.join(WALK_KINDS)}, got {kind!r}")
    if n_frames < 1:
        raise ValueError(f"frames must be >= 1, got {n_frames}")
    waypoints = plan_route(building, seed)
    if kind == "reverse":  # the same survey walked from its end to its start
        waypoints = waypoints[::-1]
    if kind in ("rotation", "head-turn"):
        # the first room on the route (else its start): a place with walls all around
        spot_wp = next((w for w in waypoints if _attr(w, "place") == "room"), waypoints[0])
        spot = np.asarray(_attr(spot_wp, "position"), dtype=np.float64)
        if kind == "rotation":
            traj, t_ns = rotation_trajectory(spot, n_frames, cfg)
        else:
            traj, t_ns = head_turn_trajectory(spot, n_frames, seed=seed, fps=fps, config=cfg)
        return Walk(kind, traj, t_ns, config=cfg)
    traj, rides = route_walk(waypoints, building.floor_z_at, seed=seed, config=cfg)
    t_ns, pair = frame_times(kind, traj, n_frames, fps, cfg)
    return Walk(kind, traj, t_ns, rides, pair, cfg)
