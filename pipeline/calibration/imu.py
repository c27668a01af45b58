"""Camera-IMU rotation and time offset from a head turn: the gyro's rates against vision's.

A head turn (30 s of turning the head about all three axes in a textured place) is seen twice:
the vision-only odometry (:class:`pipeline.frontend.FrontEnd` with ``use_imu=False``) gives the
camera's rotation between consecutive frames, hence its mean rate ``w_k`` over each frame interval
(camera frame), and the gyro gives its rate in its own frame. With ``R`` the camera-IMU rotation
(``v_cam = R v_imu``), ``d`` the time offset (Kalibr's sign: IMU time = camera time + ``d``) and
``b`` the gyro bias::

    w_k = R (g_k(d) - b),   g_k(d) = the gyro's mean over IMU times [t_k + d, t_k+1 + d]

(the mean of the linearly interpolated samples, exact through the integral of that line, so
``g_k`` is smooth in ``d``). The steps, each the published one:

1. **Excitation**: the covariance of the rates ``w_k`` (deg/s); its smallest eigenvalue's root is
   the spread of the turning about the least-turned axis. Below ``min_excitation_deg_s`` the
   rotation about that axis (and the bias along it) cannot be told apart: refused, with the
   figure (:class:`NotExcitedError`).
2. **Time offset** by cross-correlating the rates' magnitudes ``|w_k|`` and ``|g_k(d)|`` (both
   rotation-invariant; the bias is small beside rates of 1 rad/s) on a grid of lags one IMU sample
   apart within ``+-max_offset_s``; the peak is refined to sub-sample by a parabola through its
   neighbours, then by Brent's method on the correlation within one sample of it.
3. **Rotation** in closed form: Kabsch/Horn's alignment of the centred rate vectors (centring
   removes the bias exactly: ``w - mean(w) = R (g - mean(g))``), then ``b = mean(g) - R' mean(w)``.
4. **Joint refinement** of ``R``, ``d`` and ``b`` by robust least squares (``soft_l1`` of scale
   ``loss_scale_deg_s``: an interval where vision failed does not pull the answer), and the
   uncertainty from its Jacobian at the optimum (Gauss-Newton covariance scaled by the residual's
   variance): the standard deviation of the rotation's angle (the root of the trace of its
   covariance, degrees) and of the offset (ms).

:func:`rate_agreement` is the health check of a calibration (``omnihelm calib check``): the RMS of
``w_k - R (g_k(d) - b)`` with the calibration's ``R`` and ``d`` and the bias fitted.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from pipeline.geometry import exp_so3, log_so3
from pipeline.tunables import check_ranges, tunable

_DEG = math.pi / 180.0


class NotExcitedError(ValueError):
    """The motion does not turn the camera about all three axes enough (one line saying how
    much it did).

    Attributes
    ----------
    excitation_deg_s : float
        The rates' spread about the least-turned axis, deg/s.
    """

    def __init__(self, message: str, excitation_deg_s: float) -> None:
        super().__init__(message)
        self.excitation_deg_s = float(excitation_deg_s)


@dataclass(frozen=True)
class ImuCalibConfig:
    """Tunables of :func:`calibrate_imu`, with their reasons.

    Attributes
    ----------
    max_offset_s
        Lags searched by the cross-correlation, +- s (0.2 s: far beyond a USB camera's and an
        I2C IMU's latencies, tens of ms; the search costs one pass per IMU sample of lag).
    min_excitation_deg_s
        The least spread of the rates about any axis, deg/s (10: the simulated head turn has
        24-28 deg/s about its least-turned axis; a turn about one axis with a level head about
        3, vision's rotation noise of 0.1 degree per frame at 20 fps).
    min_intervals
        Fewer frame intervals with a measured rotation are refused (100: 5 s at 20 fps).
    loss_scale_deg_s
        Scale of the robust loss, deg/s: residuals beyond it count less than squared (5 deg/s:
        a few times vision's rate noise at 20 fps, 0.05-0.1 degree per frame).
    """

    max_offset_s: float = tunable(0.2, gt=0, le=1.0)
    min_excitation_deg_s: float = tunable(10.0, ge=0)
    min_intervals: int = tunable(100, ge=10)
    loss_scale_deg_s: float = tunable(5.0, gt=0)

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass(frozen=True)
class CameraRates:
    """The camera's mean rotation rate over frame intervals, from vision.

    Attributes
    ----------
    t0_ns, t1_ns
        (M,) int64 start and end of each interval, camera time, ns.
    omega
        (M, 3) float64 mean rate over the interval (the rotation vector of the rotation from the
        first frame to the second, divided by the interval), camera frame, rad/s.
    """

    t0_ns: np.ndarray
    t1_ns: np.ndarray
    omega: np.ndarray

    def __len__(self) -> int:
        return int(len(self.t0_ns))


@dataclass(frozen=True)
class ImuCalibration:
    """What :func:`calibrate_imu` found.

    Attributes
    ----------
    rotation
        (3, 3) float64 ``R_cam_imu`` (``v_cam = rotation @ v_imu``).
    time_offset_s
        IMU time = camera time + offset, s (Kalibr's ``timeshift_cam_imu``).
    gyro_bias
        (3,) float64 gyro bias over the head turn, IMU frame, rad/s.
    rotation_std_deg
        Standard deviation of the rotation's angle, degrees (root of the trace of the rotation
        error's covariance).
    offset_std_ms
        Standard deviation of the offset, ms.
    residual_rms_deg_s
        RMS of the refined residuals ``w - R (g - b)`` over all intervals, deg/s.
    excitation_deg_s
        (3,) the rates' spread about their principal axes, deg/s, smallest first.
    correlation
        Normalised cross-correlation of the magnitudes at the offset (0..1).
    offset_xcorr_s
        The cross-correlation's offset (step 2), before the joint refinement, s.
    intervals
        Frame intervals used.
    inliers
        Of them, those whose residual is within ``3 loss_scale_deg_s``.
    """

    rotation: np.ndarray
    time_offset_s: float
    gyro_bias: np.ndarray
    rotation_std_deg: float
    offset_std_ms: float
    residual_rms_deg_s: float
    excitation_deg_s: np.ndarray
    correlation: float
    offset_xcorr_s: float
    intervals: int
    inliers: int

    def extrinsics(self, translation=(0.0, 0.0, 0.0)):
        """The :class:`hal.calibration.ImuExtrinsics` of this rotation and offset (a head turn
        says nothing of the lever arm: ``translation`` is kept from elsewhere, m)."""
        from hal.calibration import ImuExtrinsics

        return ImuExtrinsics(self.rotation, np.asarray(translation), self.time_offset_s)

    def to_dict(self) -> dict:
        """A JSON-ready summary (degrees, ms, deg/s)."""
        return {
            "rotation": self.rotation.tolist(),
            "time_offset_s": self.time_offset_s,
            "gyro_bias_deg_s": (self.gyro_bias / _DEG).tolist(),
            "rotation_std_deg": self.rotation_std_deg,
            "offset_std_ms": self.offset_std_ms,
            "residual_rms_deg_s": self.residual_rms_deg_s,
            "excitation_deg_s": self.excitation_deg_s.tolist(),
            "correlation": self.correlation,
            "offset_xcorr_s": self.offset_xcorr_s,
            "intervals": self.intervals,
            "inliers": self.inliers,
        }


def camera_rates(
    t_ns: np.ndarray, R_wc: np.ndarray, ok: np.ndarray | None = None, step: int = 1
) -> CameraRates:
    """The mean rates over frame intervals (frame k to frame k + ``step``) whose rotations vision
    measured.

    Parameters
    ----------
    t_ns
        (N,) int64 frame times, camera clock, increasing, ns.
    R_wc
        (N, 3, 3) float64 camera orientations (any fixed world frame).
    ok
        (N,) bool: vision measured the frame's pose (the odometry's ``ok``; the first frame, the
        world frame, counts as measured); None: all. An interval is kept when both ends are.
    step
        Frames per interval (1: consecutive frames; more: longer intervals, where vision's
        rotation noise weighs less against the rate).

    Returns
    -------
    CameraRates

    Raises
    ------
    ValueError
        Shapes that do not agree, times not increasing, or a step < 1.
    """
    if step < 1:
        raise ValueError(f"step must be >= 1 frame, got {step}")
    t = np.asarray(t_ns, dtype=np.int64).reshape(-1)
    R = np.asarray(R_wc, dtype=np.float64)
    if R.shape != (len(t), 3, 3):
        raise ValueError(f"rotations must be ({len(t)}, 3, 3) for {len(t)} frames, got {R.shape}")
    if np.any(np.diff(t) <= 0):
        raise ValueError("frame times must increase")
    keep = np.ones(len(t), bool) if ok is None else np.asarray(ok, bool).reshape(-1).copy()
    if keep.shape != t.shape:
        raise ValueError(f"ok must have {len(t)} entries, got {keep.shape}")
    if len(t):
        keep[0] = True
    sel = np.flatnonzero(keep[:-step] & keep[step:]) if len(t) > step else np.zeros(0, int)
    omega = np.empty((len(sel), 3))
    for i, k in enumerate(sel):
        dt = (t[k + step] - t[k]) * 1e-9
        omega[i] = log_so3(R[k].T @ R[k + step]) / dt  # R_wc(k+s) = R_wc(k) exp(w dt)
    return CameraRates(t[sel], t[sel + step], omega)


class GyroIntegral:
    """The integral of the linearly interpolated gyro samples, at any time (smooth in it).

    Parameters
    ----------
    t_ns
        (K,) int64 sample stamps, IMU clock, increasing, ns.
    gyro
        (K, 3) float64 rates, IMU frame, rad/s.
    """

    def __init__(self, t_ns: np.ndarray, gyro: np.ndarray) -> None:
        t = np.asarray(t_ns, dtype=np.int64).reshape(-1)
        g = np.asarray(gyro, dtype=np.float64)
        if g.shape != (len(t), 3) or len(t) < 2:
            raise ValueError(f"gyro must be (K >= 2, 3) for {len(t)} stamps, got {g.shape}")
        if not np.all(np.isfinite(g)):
            raise ValueError("gyro samples must be finite")
        if np.any(np.diff(t) <= 0):
            raise ValueError("gyro stamps must increase")
        self.origin_ns = int(t[0])
        self.t = (t - self.origin_ns) * 1e-9
        self.g = g
        dt = np.diff(self.t)[:, None]
        self.G = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (g[1:] + g[:-1]) * dt, axis=0)])
        self.period = float(np.median(np.diff(self.t)))

    def span_s(self) -> tuple[float, float]:
        """The first and last stamp, s after :attr:`origin_ns`."""
        return float(self.t[0]), float(self.t[-1])

    def at(self, s: np.ndarray) -> np.ndarray:
        """The integral (rad) at times ``s`` (s after :attr:`origin_ns`), (n, 3); NaN outside."""
        s = np.asarray(s, dtype=np.float64)
        j = np.clip(np.searchsorted(self.t, s, side="right") - 1, 0, len(self.t) - 2)
        h = self.t[j + 1] - self.t[j]
        tau = (s - self.t[j])[:, None]
        g0, g1 = self.g[j], self.g[j + 1]
        out = self.G[j] + g0 * tau + (g1 - g0) * tau**2 / (2.0 * h[:, None])
        out[(s < self.t[0]) | (s > self.t[-1])] = np.nan
        return out

    def means(self, rates: CameraRates, offset_s: float) -> np.ndarray:
        """The gyro's mean over each interval of ``rates`` shifted by ``offset_s`` (IMU time =
        camera time + offset), (M, 3) rad/s; NaN rows where the IMU does not cover it."""
        s0 = (rates.t0_ns - self.origin_ns) * 1e-9 + offset_s
        s1 = (rates.t1_ns - self.origin_ns) * 1e-9 + offset_s
        return (self.at(s1) - self.at(s0)) / (s1 - s0)[:, None]

    def rotations(self, rates: CameraRates, offset_s: float, bias: np.ndarray) -> np.ndarray:
        """The gyro's rotation (IMU frame, ``R_i0_i1``) over each interval of ``rates`` shifted
        by ``offset_s``, the bias taken off: the product of the rotations of the interpolated
        rate's mean between consecutive samples (and the interval's ends), (M, 3, 3); NaN where
        the IMU does not cover it."""
        b = np.asarray(bias, dtype=np.float64).reshape(3)
        s0 = (rates.t0_ns - self.origin_ns) * 1e-9 + offset_s
        s1 = (rates.t1_ns - self.origin_ns) * 1e-9 + offset_s
        out = np.full((len(s0), 3, 3), np.nan)
        lo, hi = self.span_s()
        for i in range(len(s0)):
            if s0[i] < lo or s1[i] > hi:
                continue
            inner = self.t[(self.t > s0[i]) & (self.t < s1[i])]
            knots = np.concatenate([[s0[i]], inner, [s1[i]]])
            G = self.at(knots)
            R = np.eye(3)
            for j in range(len(knots) - 1):
                R = R @ exp_so3(G[j + 1] - G[j] - b * (knots[j + 1] - knots[j]))
            out[i] = R
        return out


def excitation(omega: np.ndarray) -> np.ndarray:
    """The rates' spread about their principal axes, (3,) deg/s, smallest first: the roots of
    the eigenvalues of their covariance."""
    w = np.asarray(omega, dtype=np.float64) / _DEG
    if len(w) < 2:
        return np.zeros(3)
    ev = np.linalg.eigvalsh(np.cov(w.T))
    return np.sqrt(np.clip(ev, 0.0, None))


def _pearson(a: np.ndarray, b: np.ndarray) -> float:
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 3:
        return -1.0
    a, b = a[ok] - a[ok].mean(), b[ok] - b[ok].mean()
    den = math.sqrt(float(a @ a) * float(b @ b))
    return float(a @ b) / den if den > 0 else -1.0


def estimate_time_offset(
    rates: CameraRates, gyro: GyroIntegral, max_offset_s: float = 0.2
) -> tuple[float, float]:
    """The time offset by cross-correlating the rates' magnitudes (step 2 of the module doc).

    Returns
    -------
    offset_s, correlation
        The offset (IMU time = camera time + offset, s) and the correlation there (-1..1).
    """
    from scipy.optimize import minimize_scalar

    m_cam = np.linalg.norm(rates.omega, axis=1)
    step = gyro.period
    n = int(math.ceil(max_offset_s / step))
    lags = np.arange(-n, n + 1) * step

    def corr(d: float) -> float:
        return _pearson(m_cam, np.linalg.norm(gyro.means(rates, d), axis=1))

    c = np.array([corr(d) for d in lags])
    i = int(np.argmax(c))
    d0 = float(lags[i])
    if 0 < i < len(c) - 1:  # the parabola through the peak and its neighbours
        den = c[i - 1] - 2 * c[i] + c[i + 1]
        if den < 0:
            d0 += 0.5 * (c[i - 1] - c[i + 1]) / den * step
    lo, hi = max(d0 - step, lags[0]), min(d0 + step, lags[-1])
    res = minimize_scalar(
        lambda d: -corr(d), bounds=(lo, hi), method="bounded", options={"xatol": 1e-6}
    )
    if res.success and -res.fun >= corr(d0):
        d0 = float(res.x)
    return d0, corr(d0)


def align_rotation(omega_cam: np.ndarray, gyro_imu: np.ndarray) -> np.ndarray:
    """The rotation ``R`` minimising ``sum |w_c - mean - R (g - mean)|^2`` (Kabsch/Horn on the
    centred vectors, so a constant bias drops out), (3, 3) with det +1."""
    a = np.asarray(gyro_imu, dtype=np.float64)
    b = np.asarray(omega_cam, dtype=np.float64)
    H = (a - a.mean(axis=0)).T @ (b - b.mean(axis=0))
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, float(np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0)])
    return Vt.T @ D @ U.T


def calibrate_imu(
    rates: CameraRates,
    gyro_t_ns: np.ndarray,
    gyro: np.ndarray,
    config: ImuCalibConfig | None = None,
) -> ImuCalibration:
    """The camera-IMU rotation, time offset and gyro bias (the module doc's four steps).

    Parameters
    ----------
    rates
        Vision's rates (:func:`camera_rates`).
    gyro_t_ns
        (K,) int64 gyro stamps, IMU clock, ns (the same clock as the frames up to the offset).
    gyro
        (K, 3) float64 rates, IMU frame, rad/s.
    config
        Tunables.

    Raises
    ------
    NotExcitedError
        The rates do not spread about every axis by ``min_excitation_deg_s`` (the message
        says how much the least-turned axis had and what to do).
    ValueError
        Too few measured intervals, or the gyro does not cover the frames.
    """
    from scipy.optimize import least_squares

    cfg = config or ImuCalibConfig()
    gi = GyroIntegral(gyro_t_ns, gyro)
    if len(rates) < cfg.min_intervals:
        raise ValueError(
            f"too few frame intervals with a measured rotation: {len(rates)} (expected >= "
            f"{cfg.min_intervals}: a 30 s head turn in a textured place)"
        )
    covered = np.isfinite(gi.means(rates, 0.0)).all(axis=1)
    if covered.sum() < cfg.min_intervals:
        raise ValueError(
            f"the gyro covers only {int(covered.sum())} of the {len(rates)} frame intervals "
            f"(expected >= {cfg.min_intervals}): its samples are not on the frames' clock"
        )
    exc = excitation(rates.omega)
    if exc[0] < cfg.min_excitation_deg_s:
        raise NotExcitedError(
            f"the motion does not turn the head about all three axes: the rates spread only "
            f"{exc[0]:.1f} deg/s about the least-turned axis (expected >= "
            f"{cfg.min_excitation_deg_s:g} deg/s; spreads {exc[0]:.1f}, {exc[1]:.1f}, "
            f"{exc[2]:.1f} deg/s): turn the head left and right, nod and tilt it",
            exc[0],
        )
    # 2. time offset
    d_x, corr = estimate_time_offset(rates, gi, cfg.max_offset_s)
    # 3. closed-form rotation on the intervals the shifted gyro covers
    g0 = gi.means(rates, d_x)
    ok = np.isfinite(g0).all(axis=1)
    w, g = rates.omega[ok], g0[ok]
    R0 = align_rotation(w, g)
    b0 = g.mean(axis=0) - R0.T @ w.mean(axis=0)
    # 4. joint robust refinement: x = (rotation vector of R0' R, offset, bias)
    sub = CameraRates(rates.t0_ns[ok], rates.t1_ns[ok], w)
    margin = cfg.max_offset_s

    def residual(x: np.ndarray) -> np.ndarray:
        R = R0 @ exp_so3(x[:3])
        gm = gi.means(sub, x[3])
        gm = np.where(np.isfinite(gm), gm, g)  # an interval shifted off the IMU's span
        return ((gm - x[4:]) @ R.T - w).ravel()

    x0 = np.concatenate([np.zeros(3), [d_x], b0])
    lower = np.concatenate([np.full(3, -np.inf), [d_x - margin], np.full(3, -np.inf)])
    upper = np.concatenate([np.full(3, np.inf), [d_x + margin], np.full(3, np.inf)])
    scale = cfg.loss_scale_deg_s * _DEG
    sol = least_squares(
        residual, x0, bounds=(lower, upper), loss="soft_l1", f_scale=scale, x_scale="jac"
    )
    x = sol.x
    R = R0 @ exp_so3(x[:3])
    r = residual(x).reshape(-1, 3)
    m, p = r.size, len(x)
    J = sol.jac
    try:
        cov = np.linalg.inv(J.T @ J) * (2.0 * sol.cost / max(1, m - p))
    except np.linalg.LinAlgError:
        cov = np.full((p, p), np.inf)
    # the perturbation is on the right (R0 exp(x)): the angle's spread is the same either side
    rot_std = math.degrees(math.sqrt(max(0.0, float(np.trace(cov[:3, :3])))))
    off_std = 1e3 * math.sqrt(max(0.0, float(cov[3, 3])))
    norms = np.linalg.norm(r, axis=1)
    return ImuCalibration(
        rotation=R,
        time_offset_s=float(x[3]),
        gyro_bias=x[4:].copy(),
        rotation_std_deg=rot_std,
        offset_std_ms=off_std,
        residual_rms_deg_s=float(np.sqrt(np.mean(norms**2))) / _DEG,
        excitation_deg_s=exc,
        correlation=float(corr),
        offset_xcorr_s=float(d_x),
        intervals=int(len(w)),
        inliers=int(np.count_nonzero(norms <= 3 * scale)),
    )


@dataclass(frozen=True)
class RateAgreement:
    """How well a calibration's rotation and offset map the gyro onto vision's rates.

    Attributes
    ----------
    rms_deg_s
        RMS of ``|w - R (g(d) - b)|`` over the intervals, deg/s (the bias fitted).
    median_deg_s
        Its median, deg/s.
    gyro_bias
        (3,) the fitted bias, IMU frame, rad/s.
    intervals
        Intervals compared.
    """

    rms_deg_s: float
    median_deg_s: float
    gyro_bias: np.ndarray
    intervals: int


def rate_agreement(
    rates: CameraRates,
    gyro_t_ns: np.ndarray,
    gyro: np.ndarray,
    rotation: np.ndarray,
    time_offset_s: float,
    window: tuple[np.ndarray, np.ndarray] | None = None,
) -> RateAgreement:
    """The gyro-vision agreement of a calibration (``R_cam_imu`` and offset given): the bias is
    fitted on ``rates`` (it changes every power-up), then the residuals' RMS.

    ``window``: ``(t_ns (W,), R_wc (W, 3, 3))`` of frames a window apart (measured ones); then
    the residual is the rotation between vision's rotation over each window and the gyro's
    (integrated, turned by the calibration's rotation), over the window's length: exact for any
    motion, where the mean rates differ on long windows when the axis turns. Vision's rotation
    error weighs ``1 / window`` on it, an error of the calibration's rotation the same at any
    window (about its angle times the turning rate).

    Raises
    ------
    ValueError
        No interval the gyro covers.
    """
    gi = GyroIntegral(gyro_t_ns, gyro)
    R = np.asarray(rotation, dtype=np.float64)
    g = gi.means(rates, float(time_offset_s))
    ok = np.isfinite(g).all(axis=1)
    if not ok.any():
        raise ValueError("the gyro covers none of the frame intervals")
    b = np.mean(g[ok] - rates.omega[ok] @ R, axis=0)  # R' w = g - b in the mean
    if window is None:
        norms = np.linalg.norm((g[ok] - b) @ R.T - rates.omega[ok], axis=1) / _DEG
        return RateAgreement(
            float(np.sqrt(np.mean(norms**2))), float(np.median(norms)), b, int(ok.sum())
        )
    t_ns, R_wc = window
    rw = CameraRates(t_ns[:-1], t_ns[1:], np.zeros((len(t_ns) - 1, 3)))
    Rg = gi.rotations(rw, float(time_offset_s), b)
    norms = []
    for k in range(len(rw)):
        if not np.all(np.isfinite(Rg[k])):
            continue
        R_vis = R_wc[k].T @ R_wc[k + 1]
        e = log_so3(R_vis.T @ R @ Rg[k] @ R.T)
        norms.append(np.linalg.norm(e) / ((t_ns[k + 1] - t_ns[k]) * 1e-9) / _DEG)
    if not norms:
        raise ValueError("the gyro covers none of the windows")
    n = np.array(norms)
    return RateAgreement(float(np.sqrt(np.mean(n**2))), float(np.median(n)), b, len(n))


def vision_rotations(
    frames: Iterable, calibration, settings=None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The vision-only odometry's orientation of every frame (the front end without its IMU).

    Parameters
    ----------
    frames
        ``(image, t_ns)`` pairs in time order: (H, W) uint8 gray frames of the calibration's size,
        camera clock, ns.
    calibration
        The camera's :class:`hal.calibration.Calibration`.
    settings
        The stages' :class:`pipeline.settings.StageSettings` (None: defaults).

    Returns
    -------
    t_ns (N,) int64, R_wc (N, 3, 3) float64, ok (N,) bool
    """
    from pipeline.frontend import FrontEnd

    fe = FrontEnd(calibration, settings, use_imu=False)
    times, rots, oks = [], [], []
    for k, (image, t_ns) in enumerate(frames):
        res = fe.odometry(fe.prepare(image, int(t_ns), (), k))
        times.append(int(t_ns))
        rots.append(res.pose[:3, :3].copy())
        oks.append(bool(res.ok) or k == 0)
    return (
        np.array(times, dtype=np.int64),
        np.array(rots, dtype=np.float64).reshape(-1, 3, 3),
        np.array(oks, dtype=bool),
    )


__all__ = [
    "CameraRates",
    "GyroIntegral",
    "ImuCalibConfig",
    "ImuCalibration",
    "NotExcitedError",
    "RateAgreement",
    "align_rotation",
    "calibrate_imu",
    "camera_rates",
    "estimate_time_offset",
    "excitation",
    "rate_agreement",
    "vision_rotations",
]
