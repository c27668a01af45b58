"""The simulated helmet IMU: exact rates and specific force from a walk, plus MEMS errors.

The truth comes from the closed-form trajectory (:class:`sim.walk.Trajectory`):

- angular rate ``omega_b`` = the helmet's angular velocity in its own frame (from the Euler rates);
- specific force ``f_b = R_bw (a_w - g_w)`` with ``g_w = (0, 0, -9.80665)`` m/s^2, so a helmet at
  rest reads +9.80665 on its up (z) axis.

The sensor adds, per axis and independently, a constant initial bias, a bias random walk, white
noise and (optionally) the quantisation and saturation of the chosen full-scale range, as an
InvenSense MPU-6050 would (see :class:`ImuNoise` for the figures and their sources). The axes are
the helmet's (x forward, y left, z up) unless the IMU is mounted turned (``mount``: the IMU's axes
in the helmet frame, ``v_b = mount @ v_imu``); the IMU sits at the camera's viewpoint (no lever
arm). Its clock may run ``time_offset_s`` ahead of the camera's (Kalibr's sign: IMU time = camera
time + offset): the sample stamped ``t`` measures the motion at camera time ``t - offset``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from sim.walk import Trajectory

#: standard gravity, m/s^2
G0 = 9.80665
GRAVITY_W = np.array([0.0, 0.0, -G0])
_DEG = math.pi / 180.0


@dataclass(frozen=True)
class ImuNoise:
    """Error model of an MPU-6050-class MEMS IMU (per axis, continuous-time densities).

    Attributes
    ----------
    gyro_noise_density
        Gyro white noise, rad/s/sqrt(Hz). MPU-6050 datasheet (PS-MPU-6000A rev 3.4, table 6.1):
        rate noise spectral density 0.005 deg/s/sqrt(Hz).
    accel_noise_density
        Accelerometer white noise, m/s^2/sqrt(Hz). Datasheet table 6.2: noise power spectral
        density 400 ug/sqrt(Hz).
    gyro_bias_walk
        Gyro bias random walk, rad/s^2/sqrt(Hz). Not on the datasheet; 2e-5 is the order that
        Allan-variance studies of this part class report (bias instability of a few deg/h).
    accel_bias_walk
        Accelerometer bias random walk, m/s^3/sqrt(Hz); 4e-4, same kind of source.
    gyro_bias_sigma
        Standard deviation of the turn-on gyro bias, rad/s. The datasheet's zero-rate output
        tolerance is +-20 deg/s (untrimmed worst case); 1 deg/s is typical of real units.
    accel_bias_sigma
        Standard deviation of the turn-on accelerometer bias, m/s^2. Datasheet initial calibration
        tolerance +-50 mg (x, y), +-80 mg (z); 20 mg (0.196 m/s^2) is typical.
    gyro_range
        Full-scale gyro range, deg/s (250, 500, 1000, 2000), or 0 for no quantisation/saturation.
    accel_range
        Full-scale accelerometer range, g (2, 4, 8, 16), or 0 for no quantisation/saturation.
    """

    gyro_noise_density: float = 0.005 * _DEG
    accel_noise_density: float = 400e-6 * G0
    gyro_bias_walk: float = 2e-5
    accel_bias_walk: float = 4e-4
    gyro_bias_sigma: float = 1.0 * _DEG
    accel_bias_sigma: float = 0.020 * G0
    gyro_range: float = 500.0
    accel_range: float = 4.0

    @classmethod
    def none(cls) -> ImuNoise:
        """A perfect IMU: the exact rates and specific force."""
        return cls(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def without_bias(self) -> ImuNoise:
        """The same part with no turn-on bias (as after a static bias calibration)."""
        return replace(self, gyro_bias_sigma=0.0, accel_bias_sigma=0.0)


@dataclass(frozen=True)
class ImuSeries:
    """Simulated IMU samples.

    Attributes
    ----------
    t_ns
        (N,) int64 sample times, ns from the start of the walk.
    gyro, accel
        (N, 3) float64 measured rate (rad/s) and specific force (m/s^2), helmet frame.
    gyro_true, accel_true
        (N, 3) float64 exact values.
    gyro_bias, accel_bias
        (N, 3) float64 bias in force at each sample.
    """

    t_ns: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    gyro_true: np.ndarray
    accel_true: np.ndarray
    gyro_bias: np.ndarray
    accel_bias: np.ndarray

    def __len__(self) -> int:
        return int(len(self.t_ns))


def true_imu(trajectory: Trajectory, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact angular rate (rad/s) and specific force (m/s^2) in the helmet frame at times ``t`` (s).

    Returns
    -------
    gyro (N, 3), accel (N, 3) float64
    """
    R_wb, _ = trajectory.pose(t)
    a_w = trajectory.acceleration(t)
    f_b = np.einsum("nji,nj->ni", R_wb, a_w - GRAVITY_W)  # R_bw = R_wb^T
    return trajectory.angular_velocity(t), f_b


def _quantise(x: np.ndarray, full_scale: float) -> np.ndarray:
    """16-bit signed output of a range of +-``full_scale``: round to the LSB, clip at the ends."""
    if full_scale <= 0:
        return x
    lsb = full_scale / 32768.0
    return np.clip(np.round(x / lsb), -32768, 32767) * lsb


def simulate_imu(
    trajectory: Trajectory,
    *,
    rate_hz: float = 200.0,
    noise: ImuNoise | None = None,
    seed: int = 0,
    t_end: float | None = None,
    mount: np.ndarray | None = None,
    time_offset_s: float = 0.0,
) -> ImuSeries:
    """Sample the IMU along ``trajectory`` from its start to ``t_end`` (default: its end).

    Parameters
    ----------
    trajectory
        The helmet trajectory.
    rate_hz
        Output data rate, Hz (200 Hz: the MPU-6050 with its 42 Hz low-pass and divider 4).
    noise
        Error model; None is the MPU-6050 default, :meth:`ImuNoise.none` a perfect IMU.
    seed
        Seeds the noise and biases.
    t_end
        Last time, s.
    mount
        (3, 3) rotation: the IMU's axes in the helmet frame (``v_b = mount @ v_imu``); None: the
        helmet's own axes. The readings (and their errors) are in the IMU's axes.
    time_offset_s
        The IMU clock's lead over the camera's, s: the sample stamped ``t`` (IMU time) is the
        motion at walk (camera) time ``t - time_offset_s`` (held at the walk's ends).

    Returns
    -------
    ImuSeries
    """
    if rate_hz <= 0:
        raise ValueError(f"IMU rate must be > 0 Hz, got {rate_hz}")
    noise = ImuNoise() if noise is None else noise
    t_end = trajectory.t_end if t_end is None else min(t_end, trajectory.t_end)
    period_ns = round(1e9 / rate_hz)
    t_ns = np.arange(0, int(round(t_end * 1e9)) + 1, period_ns, dtype=np.int64)
    t = t_ns.astype(np.float64) * 1e-9
    gyro_true, accel_true = true_imu(trajectory, t - float(time_offset_s))
    if mount is not None:
        R_ib = np.asarray(mount, dtype=np.float64).T  # v_imu = mount^T v_b
        gyro_true, accel_true = gyro_true @ R_ib.T, accel_true @ R_ib.T
    rng = np.random.default_rng([int(seed), 0x1A0])
    dt = period_ns * 1e-9
    n = len(t)

    def bias(sigma0: float, walk: float) -> np.ndarray:
        b0 = rng.normal(0.0, sigma0, 3) if sigma0 > 0 else np.zeros(3)
        steps = rng.normal(0.0, walk * math.sqrt(dt), (n, 3)) if walk > 0 else np.zeros((n, 3))
        steps[0] = 0.0
        return b0 + np.cumsum(steps, axis=0)

    gyro_bias = bias(noise.gyro_bias_sigma, noise.gyro_bias_walk)
    accel_bias = bias(noise.accel_bias_sigma, noise.accel_bias_walk)
    # discrete white noise of a continuous density N sampled every dt: sigma = N / sqrt(dt)
    wg = rng.normal(0.0, noise.gyro_noise_density / math.sqrt(dt), (n, 3))
    wa = rng.normal(0.0, noise.accel_noise_density / math.sqrt(dt), (n, 3))
    gyro = _quantise(gyro_true + gyro_bias + wg, noise.gyro_range * _DEG)
    accel = _quantise(accel_true + accel_bias + wa, noise.accel_range * G0)
    return ImuSeries(t_ns, gyro, accel, gyro_true, accel_true, gyro_bias, accel_bias)


def integrate_gyro(t_ns: np.ndarray, gyro: np.ndarray) -> np.ndarray:
    """Rotation ``R_b0_bk`` of the helmet from the first sample to each one, from the gyro alone.

    Each step applies the rotation vector of the trapezoidal mean rate over the interval (exact
    for a constant rate; second order otherwise).

    Parameters
    ----------
    t_ns
        (N,) int64 sample times, ns.
    gyro
        (N, 3) rad/s.

    Returns
    -------
    ndarray
        (N, 3, 3) float64 rotations.
    """
    R = np.empty((len(t_ns), 3, 3))
    R[0] = np.eye(3)
    for k in range(1, len(t_ns)):
        dt = (t_ns[k] - t_ns[k - 1]) * 1e-9
        R[k] = R[k - 1] @ _exp_so3(0.5 * (gyro[k] + gyro[k - 1]) * dt)
    return R


def _exp_so3(v: np.ndarray) -> np.ndarray:
    """Rodrigues' formula: rotation vector (3,) rad -> (3, 3)."""
    th = math.sqrt(float(v @ v))
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    if th < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + math.sin(th) / th * K + (1 - math.cos(th)) / th**2 * (K @ K)


def rotation_angle(R: np.ndarray) -> float:
    """Angle of a rotation matrix, rad."""
    return math.acos(max(-1.0, min(1.0, (float(np.trace(R)) - 1.0) / 2.0)))
