"""Visual odometry of the helmet: MI/CC matches between consecutive frames -> camera motion.

One :class:`Odometry` object is driven frame by frame (no threads, no files)::

    odo = Odometry(model, OdometryConfig(), R_cam_imu=R_ci, camera_height=1.75, mask=ring)
    for frame, gyro in stream:
        result = odo.update(frame.image, frame.t_ns, gyro)   # gyro: (K, 4) [t_ns, wx, wy, wz]
        result.pose                                           # T_world_cam (4, 4)

Per frame:

1. **Points**: Harris corners (:func:`pipeline.features.detect`, in the mirror ring ``mask``),
   their matching windows described once (:meth:`pipeline.matching.Matcher.describe`), and
   their bearings (the camera model's ``lift`` of each corner at the sub-pixel peak of its own
   Harris response, :func:`pipeline.features.detect_subpixel`; ``cv2.cornerSubPix``, a
   different criterion (the gradients' orthogonality), made the matched pairs' errors larger
   on simulated frames, median 0.78 px against 0.62 px for whole pixels).
2. **Matching** with the previous frame (proximity-weighted MI/CC, seed 000). The proximity
   distance is measured from where the rotation between the frames predicts each point
   (:func:`pipeline.matching.predict_points`): the gyro's integrated rotation when there is an
   IMU, else the last frame's rotation (constant angular velocity).
3. **Pose** (:func:`pipeline.relpose.relative_pose`): essential matrix on the sphere by RANSAC
   (8-point; 2-point on the translation direction with the gyro's rotation held), refined, or
   the rotation-only model when the baseline is too small to see.
4. **Gyro fusion**: the gyro's integrated rotation (bias-corrected) is the prior of the
   rotation, weighted by its covariance (white noise over the interval plus the bias's
   uncertainty); vision's own rotation, compared with the gyro's, updates the bias estimate
   (a Kalman filter on a random-walk bias), so vision bounds the gyro's drift and the gyro
   carries the frames where vision fails.
5. **Scale** (:func:`pipeline.relpose.floor_scale`): the length of the unit translation that
   puts the matched points below the horizon on the floor ``camera_height`` below the camera
   (down = gravity, tracked through the poses from the first frame's). No floor in view: the
   last metric speed is kept.

The world frame is the first camera frame (its pose is the identity); lengths are in the unit of
``camera_height`` (metres by default).

Choices where the issue is silent (each tested in ``tests/unit/test_odometry.py``):

- a frame without a usable pose (``ok = False``: too few matches or inliers) moves by the
  gyro's rotation (or the last rotation without IMU) and the last velocity: the trajectory
  never stops on a dropped frame, and ``ok`` says it was not seen;
- the first frame's down direction is given (``gravity_cam``): the front end
  (:class:`pipeline.frontend.FrontEnd`) gives the IMU's gravity, else the camera's nominal down
  (:func:`pipeline.geometry.nominal_down`).
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from pipeline.features import HarrisConfig, HarrisRegion, detect, detect_subpixel
from pipeline.geometry import exp_so3, invert_pose, log_so3, make_pose
from pipeline.lines import BearingTable, to_pixels
from pipeline.matching import BOX_THRESHOLD, MatchConfig, Matcher, Windows, predict_points
from pipeline.relpose import (
    FloorConfig,
    RelPose,
    RelPoseConfig,
    condition_on_rotation,
    floor_votes,
    fuse_rotation_prior,
    lowest_consensus,
    relative_pose,
)
from pipeline.tunables import check_ranges, tunable

_DEG = math.pi / 180.0
#: the camera's height above the floor when none is given, m: a standing adult's 1.65 m eye
#: height plus the helmet (the simulator's walker); the configuration's ``[pipeline]
#: camera_height`` sets it (:class:`pipeline.settings.StageSettings`)
CAMERA_HEIGHT = 1.75


@dataclass(frozen=True)
class OdometryConfig:
    """Every tunable of the odometry, with its reason (``[odometry]`` of the configuration).

    The defaults were chosen on the simulator's helmet (640x480 catadioptric frames at 10 fps,
    ``omnihelm eval odometry`` and the 4 s clip of ``tests/unit/test_odometry.py``); on a real
    camera the ones to look at first are the detector (``harris``), ``search_radius_deg`` (the
    frame rate and walking speed) and the gyro's noise (its datasheet). The search radius (the
    parallax of a walk) is an angle, turned into pixels of the camera's median pixel angle
    (:attr:`pipeline.lines.BearingTable.pixel_deg`, :func:`pipeline.lines.to_pixels`; its
    default is its pixel value on the simulator's 640x480 frames, a pixel of
    :data:`pipeline.lines.SIM_PIXEL_DEG` = 0.3648 deg); the inlier threshold, the corners'
    localisation noise, stays in pixels.

    Attributes
    ----------
    harris
        Interest points (:class:`pipeline.features.HarrisConfig`, ``[odometry.harris]``): the box
        detector (``integration="box"``), not the library's default Gaussian one. With the
        Gaussian detector and its threshold the 200 m route came out worse with the IMU (ATE
        1.61 % against 1.02 %, final heading 1.40 against 0.89 deg, distance +11.6 % against
        +6.3 %; ``omnihelm eval odometry --distance 200``) and the 4 s clip 36-37 % short (the
        box: 4 %), though its rotation was better (vision 0.27 against 0.71 deg, IMU 0.13
        against 0.21).
    match
        Matcher (:class:`pipeline.matching.MatchConfig`, the ``[matching]`` section), with the
        box points' threshold (:data:`pipeline.matching.BOX_THRESHOLD`, NMI 0.3; set
        ``threshold`` with the measure and the detector); the search radius is set per frame
        from ``search_radius_deg``.
    search_radius_deg
        Hard gate of the matcher around each point's predicted position, deg (None: off), used
        when the gyro predicts the rotation: only the translation's parallax is left then, a
        few degrees per frame (8.7552 deg = 24 px of the simulator's 640x480 frames: a brisk
        walk at 10 fps; raise it for a lower frame rate).
    inlier_threshold_px
        RANSAC inlier threshold, px: residual angles are converted to pixels with the angular
        size of the pixel at each point (:func:`pipeline.lines.pixel_angle`). 2 px: matched
        whole-pixel corners of true pairs are within 2 px for 89 % of them on simulated frames.
    subpixel
        Lift each corner at the sub-pixel peak of its Harris response
        (:func:`pipeline.features.detect_subpixel`) instead of its whole pixel (the matching
        windows stay on the whole pixel). True: median pair error 0.62 px against 0.78 px for
        ``cv2.cornerSubPix`` on simulated frames (module docstring).
    ransac_iterations, ransac_confidence
        RANSAC cap (300 hypotheses) and adaptive-stop confidence (0.999: the usual choice).
    min_inliers
        Fewer inliers (>= 8, the 8-point minimum): the frame's pose is not seen (``ok =
        False``); 12 leaves the 8-point solver a margin against one wrong match.
    keyframe_tracks
        The pose is measured from the last keyframe through the tracks of chained
        frame-to-frame matches (a longer baseline than one frame: the floor's parallax, hence
        the scale, and the rotation are measured over it, and errors add per keyframe, not per
        frame); a new keyframe starts when fewer than this share (0..1; 0.5 on the simulated
        walks) of the tracks of the first frame after it are left (or inliers fall under twice
        ``min_inliers``).
    floor
        Floor-scale tunables (:class:`pipeline.relpose.FloorConfig`, ``[odometry.floor]``).
    gyro_noise_density
        Gyro white noise, rad/s/sqrt(Hz) (MPU-6050 datasheet: 0.005 deg/s/sqrt(Hz); set it from
        your IMU's datasheet).
    gyro_bias_walk
        Gyro bias random walk, rad/s^2/sqrt(Hz) (Allan-variance order of MEMS parts, 2e-5).
    gyro_bias_sigma
        Turn-on bias uncertainty, rad/s (1 deg/s: a typical untrimmed MEMS gyro).
    gate_probability
        With a gyro, vision's rotation from the keyframe is tested against the gyro's
        (chi-square of their difference, 3 degrees of freedom, over the sum of both
        covariances): beyond this quantile (0.5..1) vision's rotation is not fused and does not
        update the bias (the gyro's rotation is taken, the translation's direction conditioned
        on it). 0.999: a false rejection per thousand frames costs only that frame's vision.
    vision_noise_window
        Frames of innovations (vision against gyro) from which :class:`VisionNoise` learns how
        much larger vision's rotation errors are than its inlier information says (200: 20 s at
        10 fps).
    seed
        Seed of the RANSAC sampling (the same frames give the same trajectory).

    The camera's height above the floor is not here: it is the front end's
    (:class:`pipeline.settings.StageSettings`, ``[pipeline] camera_height``), passed to
    :class:`Odometry`.
    """

    harris: HarrisConfig = field(default_factory=lambda: HarrisConfig(integration="box"))
    match: MatchConfig = field(default_factory=lambda: MatchConfig(threshold=BOX_THRESHOLD["mi"]))
    search_radius_deg: float | None = tunable(8.7552, gt=0)
    inlier_threshold_px: float = tunable(2.0, gt=0)
    subpixel: bool = True
    ransac_iterations: int = tunable(300, ge=1)
    ransac_confidence: float = tunable(0.999, gt=0, lt=1)
    min_inliers: int = tunable(12, ge=8)
    keyframe_tracks: float = tunable(0.5, ge=0, le=1)
    floor: FloorConfig = field(default_factory=FloorConfig)
    gyro_noise_density: float = tunable(0.005 * _DEG, gt=0)
    gyro_bias_walk: float = tunable(2e-5, ge=0)
    gyro_bias_sigma: float = tunable(1.0 * _DEG, gt=0)
    gate_probability: float = tunable(0.999, gt=0.5, lt=1)
    vision_noise_window: int = tunable(200, ge=1)
    seed: int = 0

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass(frozen=True)
class OdometryResult:
    """What :meth:`Odometry.update` returns for one frame.

    Attributes
    ----------
    pose
        (4, 4) float64 ``T_world_cam`` (world = the first camera frame).
    ok
        True if vision measured this frame's motion (False: first frame, or dead-reckoned).
    model
        ``first``, ``essential``, ``rotation`` or ``none``.
    points, matches, inliers
        Interest points of this frame, matches with the previous one, RANSAC inliers.
    scale_from
        ``floor`` (measured), ``kept`` (the last speed), ``none`` (no translation).
    timings
        Wall ms per part: ``points`` (detect + describe + lift), ``matching``, ``pose``,
        ``scale``, ``total``.
    gyro_bias
        (3,) current gyro bias estimate in the IMU frame, rad/s, or None without IMU.
    cpu_timings
        The same parts in this thread's CPU ms (what each part costs, without the time spent
        waiting for a core on a loaded machine).
    gated
        True if vision's rotation failed the chi-square test against the gyro's (the gyro's
        rotation was taken); always False without IMU.
    """

    pose: np.ndarray
    ok: bool
    model: str
    points: int
    matches: int
    inliers: int
    scale_from: str
    timings: dict[str, float]
    gyro_bias: np.ndarray | None = None
    cpu_timings: dict[str, float] = field(default_factory=dict)
    gated: bool = False


def _rotation_covariance(pose: RelPose) -> np.ndarray | None:
    """(3, 3) covariance of vision's rotation (rad^2, camera frame) from the pose's
    information, the translation direction marginalised out (an essential pose's rotation and
    translation are correlated: forward motion and a turn look alike at the edges of the
    view); None if singular."""
    k = 3 if pose.model == "rotation" else 5
    try:
        return np.linalg.inv(pose.information[:k, :k])[:3, :3]
    except np.linalg.LinAlgError:
        return None


def integrate_gyro(
    samples: np.ndarray, t0_ns: int, t1_ns: int, bias: np.ndarray, last: np.ndarray | None
) -> np.ndarray:
    """Rotation ``R_b0_b1`` of the IMU body from ``t0_ns`` to ``t1_ns``.

    Parameters
    ----------
    samples
        (K, 4) float64 ``[t_ns, wx, wy, wz]`` (rad/s), time-ordered.
    t0_ns, t1_ns
        The interval, ns.
    bias
        (3,) rad/s subtracted from every sample.
    last
        The sample before ``samples`` (the previous call's last one), or None.

    The rate is linear between samples (trapezoid) and held past the first and last one.
    """
    s = np.asarray(samples, dtype=np.float64).reshape(-1, 4)
    if last is not None:
        s = np.vstack([last[None, :], s])
    R = np.eye(3)
    if len(s) == 0 or t1_ns <= t0_ns:
        return R
    ts = s[:, 0]
    w = s[:, 1:] - bias
    # knots: the interval ends and the samples inside it
    inside = (ts > t0_ns) & (ts < t1_ns)
    knots = np.concatenate([[t0_ns], ts[inside], [t1_ns]])
    rates = np.stack([np.interp(knots, ts, w[:, k]) for k in range(3)], axis=1)
    for k in range(len(knots) - 1):
        dt = (knots[k + 1] - knots[k]) * 1e-9
        R = R @ exp_so3(0.5 * (rates[k] + rates[k + 1]) * dt)
    return R


class GyroBias:
    """Kalman filter of the gyro bias (3,) rad/s, a random walk, from vision's rotations.

    Measurement: with the gyro integrated over ``T`` seconds after removing the estimate ``b``,
    ``z = log(R_gyro' R_vision) ~ -T (b_true - b) + n`` (body frame), ``n`` vision's rotation
    noise."""

    def __init__(self, sigma0: float, walk: float) -> None:
        self.b = np.zeros(3)
        self.P = np.eye(3) * sigma0**2
        self.walk = float(walk)

    def predict(self, T: float) -> None:
        self.P = self.P + np.eye(3) * (self.walk**2 * T)

    def update(self, z: np.ndarray, T: float, cov_z: np.ndarray) -> None:
        S = T * T * self.P + cov_z
        K = -T * self.P @ np.linalg.inv(S)
        self.b = self.b + K @ z
        self.P = (np.eye(3) + T * K) @ self.P
        self.P = 0.5 * (self.P + self.P.T)


def chi2_3_quantile(p: float) -> float:
    """Quantile ``p`` of the chi-square distribution with 3 degrees of freedom (bisection on
    its closed-form CDF; no SciPy)."""

    def cdf(x: float) -> float:
        r = math.sqrt(x)
        return math.erf(r / math.sqrt(2.0)) - math.sqrt(2.0 / math.pi) * r * math.exp(-x / 2.0)

    lo, hi = 0.0, 100.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if cdf(mid) < p else (lo, mid)
    return 0.5 * (lo + hi)


#: median of the chi-square distribution with 3 degrees of freedom
_CHI2_3_MEDIAN = chi2_3_quantile(0.5)


class VisionNoise:
    """How much larger vision's rotation errors are than its inlier information says.

    The information of a relative pose (:attr:`pipeline.relpose.RelPose.information`) treats
    the matched points' errors as independent; they are not (the same blur, the same corner
    shift on neighbouring points, the same scene geometry), so it is overconfident, by a factor
    that depends on the camera and the scene, not on the point count. The factor ``s`` (>= 1)
    multiplies vision's covariance; it is learnt from the innovations ``d`` of vision's rotation
    against the gyro's, whose covariance ``C_g`` is known from the datasheet and the bias
    filter: ``s`` makes the median of ``d' (s C_v + C_g)^-1 d`` over the last ``window`` frames
    the chi-square median (3 degrees of freedom). A median, so that the gated-out failures do
    not inflate it. Only frames where the gyro is the more precise (``tr C_g < tr C_v``) are
    learnt from: before the bias is known the gyro's error is one draw of the turn-on bias
    shared by every frame, which says nothing about vision. Until ``min_samples`` such frames
    are in, ``s = prior_scale``: the first bias update comes before anything is learnt, and
    one overconfident measurement then (the inlier information as is) leaves the bias filter
    sure of a wrong bias for a minute and more (0.035 deg/s of yaw at 4 of its sigmas on the
    simulated route); a prior that under-trusts vision lets the first updates share the work."""

    def __init__(self, window: int, min_samples: int = 10, prior_scale: float = 10.0) -> None:
        self.min_samples = int(min_samples)
        self._q: deque = deque(maxlen=int(window))
        self._g: deque = deque(maxlen=int(window))
        self.scale = float(prior_scale)

    def add(self, d: np.ndarray, cov_vision: np.ndarray, cov_gyro: np.ndarray) -> None:
        """One frame's innovation ``d`` (3,) rad, vision's covariance as its information says
        and the gyro's (3, 3) rad^2; re-estimates :attr:`scale`.

        Each frame is kept as ``q = d' C_v^-1 d`` and the gyro's share ``g = tr(C_v^-1 C_g) / 3``
        in vision's units, so that its NIS at scale ``s`` is ``q / (s + g)`` (exact when
        ``C_g`` is proportional to ``C_v``; the gyro is the smaller term here anyway): the
        scale is then a median, not a search."""
        cov_vision = np.asarray(cov_vision, dtype=np.float64)
        cov_gyro = np.asarray(cov_gyro, dtype=np.float64)
        if not np.trace(cov_gyro) < np.trace(cov_vision):
            return
        d = np.asarray(d, dtype=np.float64)
        try:
            info = np.linalg.inv(cov_vision)
        except np.linalg.LinAlgError:
            return
        self._q.append(float(d @ info @ d))
        self._g.append(float(np.trace(info @ cov_gyro)) / 3.0)
        if len(self._q) < self.min_samples:
            return
        # NIS_i(s) = q_i / (s + g_i) exceeds the chi-square median m exactly when
        # s < q_i / m - g_i: the median NIS is m at the median of those
        r = np.array(self._q) / _CHI2_3_MEDIAN - np.array(self._g)
        self.scale = max(1.0, float(np.median(r)))


@dataclass
class _Frame:
    image: np.ndarray
    t_ns: int
    windows: Windows
    bearings: np.ndarray  # (N, 3), NaN rows where a point has no ray
    points: np.ndarray
    px_per_rad: np.ndarray  # (N,) at each point
    track: np.ndarray | None = None  # (N,) index of each point's track start in the keyframe


class Odometry:
    """The odometry stage (see the module docstring).

    Parameters
    ----------
    model
        The camera model (:class:`hal.camera_model.CameraModel`) of every frame.
    config
        Tunables (:class:`OdometryConfig`).
    R_cam_imu
        (3, 3) rotation with ``v_cam = R_cam_imu @ v_imu`` (the calibration's IMU extrinsics);
        None: the gyro samples are not used.
    camera_height
        Camera above the floor (m, or any unit the trajectory should have); None:
        :data:`CAMERA_HEIGHT`.
    mask
        (H, W) bool: where interest points may lie (the mirror ring); None: the whole image.
    gravity_cam
        (3,) down direction in the first camera frame: the IMU's gravity, else the camera's
        nominal down (:func:`pipeline.geometry.nominal_down` of the calibration's model).
    table
        The camera's :class:`pipeline.lines.BearingTable` (the front end's): the angular size
        of each pixel and the median one, which turn the angular settings into pixels; None:
        made from the model.
    matcher
        The matcher object (``describe`` / ``match_windows``); None: the MI/CC matcher of
        ``config.match`` (with ``search_radius_deg`` when the gyro predicts). Tests and
        comparisons inject another one.
    """

    def __init__(
        self,
        model,
        config: OdometryConfig | None = None,
        R_cam_imu: np.ndarray | None = None,
        camera_height: float | None = None,
        *,
        mask: np.ndarray | None = None,
        gravity_cam: np.ndarray,
        table: BearingTable | None = None,
        matcher=None,
    ) -> None:
        self.model = model
        self.config = cfg = config or OdometryConfig()
        self.R_ci = None if R_cam_imu is None else np.asarray(R_cam_imu, dtype=np.float64)
        if self.R_ci is not None:
            if self.R_ci.shape != (3, 3) or not np.allclose(
                self.R_ci @ self.R_ci.T, np.eye(3), atol=1e-6
            ):
                raise ValueError("R_cam_imu must be a 3x3 rotation matrix")
        self.height = float(CAMERA_HEIGHT if camera_height is None else camera_height)
        if not (self.height > 0 and math.isfinite(self.height)):
            raise ValueError(f"camera height must be a positive number, got {camera_height}")
        w, h = model.size
        if mask is not None and (mask.shape != (h, w) or mask.dtype != np.bool_):
            raise ValueError(f"mask must be a bool array of shape {(h, w)}")
        self.mask = mask
        # the detector's region of this camera's frames, once (not eroded again per frame)
        self._region = HarrisRegion.of((h, w), mask, cfg.harris)
        down = np.asarray(gravity_cam, float)
        if down.shape != (3,) or not np.linalg.norm(down) > 0:
            raise ValueError("gravity_cam must be a non-zero 3-vector")
        self.down_world = down / np.linalg.norm(down)
        if table is None:
            table = BearingTable(model)
        if table.size != (w, h):
            raise ValueError(f"table is for {table.size}, the model for {(w, h)}")
        # pixels per radian of ray angle at each pixel (the RANSAC threshold's conversion)
        self.px_per_rad = 1.0 / table.pixel_angle
        radius = cfg.search_radius_deg
        self.search_radius_px = None if radius is None else to_pixels(radius, table.pixel_deg)
        self.relpose_config = RelPoseConfig(
            threshold=cfg.inlier_threshold_px,
            iterations=cfg.ransac_iterations,
            confidence=cfg.ransac_confidence,
            min_inliers=cfg.min_inliers,
            seed=cfg.seed,
        )
        if matcher is None:
            self.matcher = Matcher(cfg.match)
            self.gated_matcher = Matcher(replace(cfg.match, radius=self.search_radius_px))
        else:
            self.matcher = self.gated_matcher = matcher
        self.bias = (
            GyroBias(cfg.gyro_bias_sigma, cfg.gyro_bias_walk) if self.R_ci is not None else None
        )
        self.vision_noise = VisionNoise(cfg.vision_noise_window)
        self._gate = chi2_3_quantile(cfg.gate_probability)
        self.reset()

    def reset(self) -> None:
        """Forget the past frames: the next one starts a new trajectory at the identity."""
        self._prev: _Frame | None = None
        self._kf: _Frame | None = None
        self._kf_pose = np.eye(4)  # T_world_kf
        self._kf_tracks = 0
        self._pose = np.eye(4)
        self._R_prev_kf = np.eye(3)  # X_prev = R X_kf + t: the previous frame from the keyframe
        self._t_prev_kf = np.zeros(3)
        self._R_gyro_kf: np.ndarray | None = None  # the gyro's R_cur_kf (camera frame)
        self._R_step = np.eye(3)  # last inter-frame rotation (constant-rate prediction)
        self._speed = 0.0  # last measured speed, unit/s
        self._votes: deque = deque()  # (t_ns, speed votes) of recent frames
        self._last_gyro: np.ndarray | None = None
        self._gated = False  # this frame's vision rotation failed the gyro's chi-square test

    @property
    def pose(self) -> np.ndarray:
        """Current ``T_world_cam`` (4, 4)."""
        return self._pose.copy()

    # ---------------------------------------------------------------- per frame
    def _describe(self, image: np.ndarray, t_ns: int) -> _Frame:
        cfg = self.config
        if cfg.subpixel:
            pts, exact = detect_subpixel(image, None, cfg.harris, region=self._region)
        else:
            pts = exact = detect(image, None, cfg.harris, region=self._region)
        windows = self.matcher.describe(image, pts)
        bearings = self.model.lift(exact) if len(pts) else np.zeros((0, 3))
        ij = pts.astype(np.int64)
        scale = self.px_per_rad[ij[:, 1], ij[:, 0]] if len(pts) else np.zeros(0)
        bearings[~np.isfinite(scale)] = np.nan
        return _Frame(image, int(t_ns), windows, bearings, pts, scale)

    def _gyro_step(self, gyro, t0: int, t1: int) -> np.ndarray | None:
        """R_21 (camera) from the gyro samples of the interval, or None without IMU."""
        if self.R_ci is None or gyro is None:
            return None
        g = np.asarray(gyro, dtype=np.float64).reshape(-1, 4)
        if g.size and not np.all(np.isfinite(g)):
            raise ValueError("gyro samples must be finite [t_ns, wx, wy, wz] rows")
        if len(g) == 0 and self._last_gyro is None:
            return None
        R_b = integrate_gyro(g, t0, t1, self.bias.b, self._last_gyro)
        if len(g):
            self._last_gyro = g[-1].copy()
        return self.R_ci @ R_b.T @ self.R_ci.T

    def _set_keyframe(self, frame: _Frame, pose: np.ndarray) -> None:
        frame.track = np.arange(len(frame.points), dtype=np.int64)
        self._kf = frame
        self._kf_pose = pose.copy()
        self._kf_tracks = 0  # tracks of the first frame after the keyframe (set then)
        self._R_prev_kf = np.eye(3)
        self._t_prev_kf = np.zeros(3)
        self._R_gyro_kf = np.eye(3) if self.R_ci is not None else None

    def update(self, image: np.ndarray, t_ns: int, gyro: np.ndarray | None = None):
        """Take one frame; returns its :class:`OdometryResult`.

        Parameters
        ----------
        image
            (H, W) uint8 gray frame of the model's size.
        t_ns
            Its time, ns (increasing).
        gyro
            (K, 4) float64 ``[t_ns, wx, wy, wz]`` (rad/s, IMU frame) samples since the last
            frame, or None (no IMU, or none this frame).

        Raises
        ------
        ValueError
            Wrong image size or type, time not increasing, bad gyro samples.
        """
        w, h = self.model.size
        if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.shape != (h, w):
            got = getattr(image, "shape", None)
            raise ValueError(
                f"frame must be a uint8 gray image of {w}x{h} (the calibration's), got shape {got}"
            )
        t_ns = int(t_ns)
        prev = self._prev
        if prev is not None and t_ns <= prev.t_ns:
            raise ValueError(f"frame time {t_ns} ns is not after the previous one {prev.t_ns} ns")
        timings: dict[str, float] = {}
        c0 = time.perf_counter()
        u0 = time.thread_time()
        cur = self._describe(image, t_ns)
        c1 = time.perf_counter()
        u1 = time.thread_time()
        timings["points"] = (c1 - c0) * 1e3
        cpu = {"points": (u1 - u0) * 1e3}
        if prev is None:
            self._set_keyframe(cur, self._pose)
            self._prev = cur
            if gyro is not None and len(gyro):
                self._last_gyro = np.asarray(gyro, dtype=np.float64).reshape(-1, 4)[-1].copy()
            timings.update(matching=0.0, pose=0.0, scale=0.0, total=timings["points"])
            return OdometryResult(
                self.pose,
                False,
                "first",
                len(cur.points),
                0,
                0,
                "none",
                timings,
                self._bias_vector(),
            )
        kf = self._kf
        dt = (t_ns - prev.t_ns) * 1e-9
        T_kf = (t_ns - kf.t_ns) * 1e-9
        R_step_gyro = self._gyro_step(gyro, prev.t_ns, t_ns)
        R_gyro = None
        if R_step_gyro is not None and self._R_gyro_kf is not None:
            R_gyro = R_step_gyro @ self._R_gyro_kf
        R_pred = R_step_gyro if R_step_gyro is not None else self._R_step
        predicted = predict_points(prev.points, R_pred, self.model) if len(prev.points) else None
        # the gate only where the gyro predicts the rotation: the last frame's rotation is no
        # promise (and the first pair of a recording has none)
        matcher = self.gated_matcher if R_step_gyro is not None else self.matcher
        m = matcher.match_windows(prev.windows, cur.windows, predicted)
        # chain the matches into tracks from the keyframe
        cur.track = np.full(len(cur.points), -1, dtype=np.int64)
        if len(m.pairs):
            cur.track[m.pairs[:, 1]] = prev.track[m.pairs[:, 0]]
        sel = np.flatnonzero(cur.track >= 0)
        f1 = kf.bearings[cur.track[sel]]
        f2 = cur.bearings[sel]
        good = np.isfinite(f1).all(axis=1) & np.isfinite(f2).all(axis=1)
        sel, f1, f2 = sel[good], f1[good], f2[good]
        weights = 0.5 * (kf.px_per_rad[cur.track[sel]] + cur.px_per_rad[sel])
        c2 = time.perf_counter()
        u2 = time.thread_time()
        timings["matching"] = (c2 - c1) * 1e3
        cpu["matching"] = (u2 - u1) * 1e3
        # the rotation RANSAC holds: the last frame's fused rotation from the keyframe carried
        # on by the gyro's step (its error is one step of bias, not the whole span's: holding
        # the gyro's own rotation from the keyframe, 3-4 deg off after a long standing
        # keyframe with the turn-on bias still unknown, made RANSAC pick inliers of the wrong
        # rotation and the refinement stop 1-3 deg off)
        R_hold = None if R_step_gyro is None else R_step_gyro @ self._R_prev_kf
        pose = relative_pose(f1, f2, self.relpose_config, R_prior=R_hold, weights=weights)
        R, t_unit = self._fuse(pose, R_gyro, T_kf)
        c3 = time.perf_counter()
        u3 = time.thread_time()
        timings["pose"] = (c3 - c2) * 1e3
        cpu["pose"] = (u3 - u2) * 1e3
        t, scale_from = self._scale(pose, f1, f2, weights, R, t_unit, T_kf, dt, t_ns)
        c4 = time.perf_counter()
        u4 = time.thread_time()
        timings["scale"] = (c4 - c3) * 1e3
        timings["total"] = (c4 - c0) * 1e3
        cpu["scale"] = (u4 - u3) * 1e3
        cpu["total"] = (u4 - u0) * 1e3
        # X_cur = R X_kf + t  ->  T_world_cur = T_world_kf [R' | -R' t]
        self._pose = self._kf_pose @ invert_pose(make_pose(R, t))
        self._R_step = R @ self._R_prev_kf.T
        self._R_prev_kf, self._t_prev_kf = R, t
        if R_gyro is not None:
            self._R_gyro_kf = R_gyro
        self._prev = cur
        tracked = len(sel)
        if self._kf_tracks == 0:
            self._kf_tracks = tracked
        if (
            pose.model == "none"
            or tracked < self.config.keyframe_tracks * self._kf_tracks
            or pose.n_inliers < 2 * self.config.min_inliers
        ):
            self._update_bias(pose, R_gyro, T_kf)
            self._set_keyframe(cur, self._pose)
        return OdometryResult(
            self.pose,
            pose.model != "none",
            pose.model,
            len(cur.points),
            int(len(m.pairs)),
            pose.n_inliers,
            scale_from,
            timings,
            self._bias_vector(),
            cpu,
            self._gated,
        )

    def _bias_vector(self) -> np.ndarray | None:
        return None if self.bias is None else self.bias.b.copy()

    def _gyro_cov_cam(self, T: float) -> np.ndarray:
        """Covariance (camera frame, rad^2) of the gyro's rotation over ``T`` seconds: white
        noise plus the bias estimate's uncertainty."""
        cfg = self.config
        cov_body = np.eye(3) * cfg.gyro_noise_density**2 * T + self.bias.P * T * T
        return self.R_ci @ cov_body @ self.R_ci.T

    def _fuse(self, pose: RelPose, R_gyro: np.ndarray | None, T: float):
        """Vision's rotation from the keyframe with the gyro's prior. Returns (R, t unit)."""
        self._gated = False
        if R_gyro is None:
            if pose.model == "none":
                return self._R_step @ self._R_prev_kf, np.zeros(3)
            return pose.R, pose.t
        if pose.model == "none":
            return R_gyro, np.zeros(3)
        cov_vis = _rotation_covariance(pose)
        if cov_vis is None:
            self._gated = True
            return condition_on_rotation(pose, R_gyro)
        cov_gyro = self._gyro_cov_cam(T)
        d = log_so3(R_gyro @ pose.R.T)
        self.vision_noise.add(d, cov_vis, cov_gyro)
        s = self.vision_noise.scale
        nis = float(d @ np.linalg.solve(s * cov_vis + cov_gyro, d))
        if nis > self._gate:
            # vision disagrees with the gyro beyond both their errors: a failure of vision
            # (wrong inliers, a moving crowd), not of the gyro, whose errors are bounded by
            # its datasheet and the bias filter
            self._gated = True
            return condition_on_rotation(pose, R_gyro)
        return fuse_rotation_prior(pose, R_gyro, cov_gyro, information_scale=1.0 / s)

    def _update_bias(self, pose: RelPose, R_gyro: np.ndarray | None, T: float) -> None:
        """At a keyframe change: vision's own rotation over the keyframe's span, against the
        gyro's, updates the bias (the span is long, so the measurement is precise)."""
        if R_gyro is None or pose.model == "none" or T <= 0 or self._gated:
            return
        cov_vis_cam = _rotation_covariance(pose)
        if cov_vis_cam is None:
            return
        cov_vis_cam = cov_vis_cam * self.vision_noise.scale
        kf = self.bias
        kf.predict(T)
        R_b_gyro = self.R_ci.T @ R_gyro.T @ self.R_ci
        R_b_vis = self.R_ci.T @ pose.R.T @ self.R_ci
        z = log_so3(R_b_gyro.T @ R_b_vis)
        kf.update(z, T, self.R_ci.T @ cov_vis_cam @ self.R_ci)

    def _scale(self, pose: RelPose, f1, f2, w, R, t_unit, T: float, dt: float, t_ns: int):
        """Metric translation from the keyframe and where its length came from.

        Each essential pose's floor votes, divided by the time since the keyframe, are speed
        votes; the votes of the last ``floor.window_s`` seconds are pooled and their
        :func:`pipeline.relpose.lowest_consensus` is the speed. A rotation-only pose (Torr's
        GRIC: no baseline to see, the wearer stands) empties the pool and sets the speed to
        zero: the next walk starts afresh, and a frame whose length is not measured after it
        (``kept``) carries the standing speed, not the walking one from before the stop (which,
        alternating with rotation-only frames that put the pose back on the keyframe, drew a
        zigzag of up to 0.5 m a frame while standing: 1-1.5 m of the 20 m walk's path)."""
        cfg = self.config.floor
        if pose.model == "rotation":
            self._votes.clear()
            self._speed = 0.0
            return np.zeros(3), "none"
        if pose.model == "essential":
            down_kf = self._kf_pose[:3, :3].T @ self.down_world
            inl = pose.inliers
            v = floor_votes(f1[inl], f2[inl], R, t_unit, down_kf, self.height, cfg, w[inl])
            horizon = t_ns - int(cfg.window_s * 1e9)
            while self._votes and self._votes[0][0] < horizon:
                self._votes.popleft()
            if len(v.scale):
                self._votes.append((t_ns, v.scale / max(T, 1e-9)))
            if self._votes:
                speeds = np.concatenate([x[1] for x in self._votes])
                members = lowest_consensus(speeds, cfg.tolerance, cfg.min_points, cfg.share)
                if members is not None:
                    self._speed = float(np.exp(np.mean(np.log(speeds[members]))))
                    return self._speed * T * t_unit, "floor"
            # the direction is seen, the length is not: the last speed along it
            return self._speed * T * t_unit, "kept"
        # no pose at all: keep going at the last velocity (constant-velocity dead reckoning)
        step = self._t_prev_kf / max(T - dt, 1e-9) * dt if T > dt else np.zeros(3)
        return self._t_prev_kf + step, "kept"
