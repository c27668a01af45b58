"""The front end of one camera: its tables, its IMU, one gravity estimate, and the stages per frame.

A :class:`FrontEnd` is built from a :class:`hal.calibration.Calibration` and the stages'
:class:`~pipeline.settings.StageSettings` (plus a place model for the place stage). It owns, one
definition each:

- the camera tables (:class:`CameraTables`): the model, the bearing of every pixel, its angular
  size and validity (:class:`pipeline.lines.BearingTable`), the interest points' mask (the mirror
  ring, :func:`pipeline.features.calibration_mask`) and the nominal down
  (:func:`pipeline.geometry.nominal_down` of the calibration's model);
- the IMU extrinsics (``R_cam_imu`` of the calibration's ``[imu]``; None: the IMU is not used,
  :attr:`FrontEnd.imu_missing` says why) and its clock: ``[imu] time_offset_s`` (Kalibr's
  ``timeshift_cam_imu``: IMU time = camera time + offset) is taken off every IMU stamp, so the
  gravity and the gyro rows are on the camera's time (camera time = IMU time - offset);
- the IMU buffering and the one gravity estimate (:class:`GravityEstimator`: ``feed_imu`` /
  ``feed_camera``, as OpenVINS's ``feed_measurement_imu`` / ``feed_measurement_camera``);
- the stages, driven per frame: odometry (every frame), place (every frame, with a model) and
  layout (the gate and the counts are here): a layout on a frame whose announced place changed,
  and on the later frames of that place their evidence gathered (the place stage's lines) and a
  refined layout of a window of them, moved into the frame by the odometry's pose, when it
  differs from the one given by more than the layout's resolution (and, from a window that
  stood still, is at least as confident: :class:`pipeline.layout_fusion.RoomLayout`); a change
  on a frame the head turned too fast for (:meth:`FrontEnd.blur_deg`, the gyro's) is laid out
  on the first sharp frame after it.

Per frame::

    fi = fe.prepare(image, t_ns, imu_samples)   # cheap: gravity, gyro rows, the frame
    pose = fe.odometry(fi)                       # OdometryResult
    place = fe.place(fi)                         # PlaceUpdate (None without a model)
    layout = fe.layout(fi, place, pose.pose)     # Layout on an announced change or a refined
                                                 # one of the same place, else None

or ``fe.step(image, t_ns, imu_samples)`` for the four in order. The state of each step is its own
(``prepare``: the IMU buffer; ``odometry``: the tracker; ``place``: the recognizer, its filter and
the announced place; ``layout``: the place's window and its counts), so a scheduler may run
different steps on different threads as long as each step's calls come in frame order (frame k's
place beside frame k+1's odometry); ``layout(fi, place, pose)`` needs that frame's place and pose
first. Nothing here starts a thread.
"""

from __future__ import annotations

import collections
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from pipeline.features import calibration_mask
from pipeline.geometry import nominal_down
from pipeline.layout import Layout, layout_evidence
from pipeline.layout_fusion import RoomLayout
from pipeline.lines import BearingTable
from pipeline.odometry import Odometry, OdometryResult
from pipeline.settings import StageSettings

if TYPE_CHECKING:
    from hal.camera_model import CameraModel
    from pipeline.place import PlaceModel, PlaceRecognizer, PlaceResult

#: standard gravity, m/s^2
G0 = 9.80665
#: the accelerometer's mean counts as gravity within this fraction of :data:`G0`
REST_TOLERANCE = 0.1
#: the accelerometer is averaged over the last this many seconds up to a frame, s: about half a
#: step of a walk (1.9 Hz steps) against the head's tilts (0.1-0.6 Hz)
GRAVITY_WINDOW_S = 0.25
#: why the IMU is not used when the calibration has no extrinsics (health and the commands say it)
IMU_MISSING = "the calibration has no camera-IMU extrinsics ([imu]): the IMU is not used"
#: the stages, in the order of a frame
STAGES = ("odometry", "place", "layout")


#: a place change whose filter posterior is below this is confirmed when the posterior reaches
#: it while the place holds (the place is then more likely than all the others together)
CONFIRMED_POSTERIOR = 0.5


class Confirmation:
    """Whether the filter's place, below :data:`CONFIRMED_POSTERIOR` at its change, reached it
    on this frame. The filter reports its place on every frame but its change once, at the
    posterior of the change's frame, often a fraction past the crossing; a listener that gates
    on the change's posterior (the announcer's ``[speech] min_confidence``) would never hear of
    a place that the filter then holds for a minute. :meth:`update` is true at most once per
    change."""

    def __init__(self) -> None:
        self.pending = False

    def update(self, changed: bool, posterior: float) -> bool:
        """One frame: whether the filter's place changed on it and its posterior (0..1)."""
        if changed:
            self.pending = posterior < CONFIRMED_POSTERIOR
            return False
        if self.pending and posterior >= CONFIRMED_POSTERIOR:
            self.pending = False
            return True
        return False


@dataclass(frozen=True)
class Gravity:
    """Gravity in the camera frame at one frame.

    Attributes
    ----------
    down
        (3,) float64 unit direction of gravity (down), camera frame.
    t_ns
        The frame's time, ns.
    samples
        Accelerometer samples averaged.
    norm
        Norm of their mean specific force, m/s^2 (within :data:`REST_TOLERANCE` of g).
    """

    down: np.ndarray
    t_ns: int
    samples: int
    norm: float


class GravityEstimator:
    """The direction of gravity in the camera frame from the accelerometer.

    ``feed_imu(samples)`` buffers the samples (any batching, time order); ``feed_camera(t_ns)``
    gives the gravity of the frame at ``t_ns``: minus the mean specific force of the samples of
    the last ``window_s`` up to it, turned into the camera frame, or None without samples or
    when its norm is more than ``tolerance`` of g away from g (the head is accelerating: the mean
    is not gravity).

    Parameters
    ----------
    R_cam_imu
        (3, 3) rotation, ``v_cam = R_cam_imu @ v_imu``.
    window_s, tolerance
        See :data:`GRAVITY_WINDOW_S`, :data:`REST_TOLERANCE`.
    time_offset_ns
        The IMU's clock ahead of the camera's, ns (``[imu] time_offset_s``): a sample stamped
        ``t_host_ns`` is buffered at camera time ``t_host_ns - time_offset_ns``.
    """

    def __init__(
        self,
        R_cam_imu: np.ndarray,
        window_s: float = GRAVITY_WINDOW_S,
        tolerance: float = REST_TOLERANCE,
        time_offset_ns: int = 0,
    ) -> None:
        R = np.asarray(R_cam_imu, dtype=np.float64)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-6):
            raise ValueError("R_cam_imu: expected a 3x3 rotation matrix")
        if not window_s > 0:
            raise ValueError(f"window_s: expected > 0 s, got {window_s}")
        self.R_cam_imu = R
        self.window_ns = int(window_s * 1e9)
        self.tolerance = float(tolerance)
        self.time_offset_ns = int(time_offset_ns)
        self._buffer: collections.deque[tuple[int, np.ndarray]] = collections.deque()

    def feed_imu(self, samples: Sequence) -> None:
        """Buffer ``hal.types.ImuSample`` s (``accel`` m/s^2, IMU frame; ``t_host_ns`` on the
        IMU's clock, buffered on the camera's)."""
        off = self.time_offset_ns
        for s in samples:
            self._buffer.append((int(s.t_host_ns) - off, np.asarray(s.accel, dtype=np.float64)))

    def feed_camera(self, t_ns: int) -> Gravity | None:
        """The gravity of the frame at ``t_ns`` (see the class docstring); the samples older
        than its window are forgotten (frames come in time order)."""
        t_ns = int(t_ns)
        start = t_ns - self.window_ns
        buf = self._buffer
        while buf and buf[0][0] <= start:
            buf.popleft()
        acc = [a for t, a in buf if t <= t_ns]
        if not acc:
            return None
        f = np.mean(acc, axis=0)
        n = float(np.linalg.norm(f))
        if not np.isfinite(n) or abs(n - G0) > self.tolerance * G0:
            return None
        return Gravity(-(self.R_cam_imu @ (f / n)), t_ns, len(acc), n)


@dataclass(frozen=True)
class CameraTables:
    """What the stages need of the camera, computed once from its calibration.

    Attributes
    ----------
    model
        The camera model (:class:`hal.camera_model.CameraModel`).
    kind
        The calibration's model name (``omni``, ``ocam``, ``pinhole``).
    size
        ``(width, height)``, px.
    table
        Bearings (H, W, 3), pixel angle (H, W) rad and valid pixels (H, W) bool of the lines
        (:class:`pipeline.lines.BearingTable`).
    mask
        (H, W) bool: where the odometry's interest points may lie (the mirror ring), or None.
    down
        (3,) nominal down in the camera frame (:func:`pipeline.geometry.nominal_down`).
    """

    model: CameraModel
    kind: str
    size: tuple[int, int]
    table: BearingTable
    mask: np.ndarray | None
    down: np.ndarray

    @classmethod
    def from_calibration(cls, calibration) -> CameraTables:
        table = BearingTable.from_calibration(calibration)
        w, h = calibration.size
        return cls(
            model=calibration.camera_model(),
            kind=calibration.model,
            size=(int(w), int(h)),
            table=table,
            mask=calibration_mask(calibration, (h, w)),
            down=nominal_down(calibration.model),
        )


@dataclass(frozen=True)
class FrameInput:
    """One frame as the stages take it (:meth:`FrontEnd.prepare`).

    Attributes
    ----------
    image
        (H, W) uint8 gray frame.
    t_ns
        Its time, ns.
    seq
        The source's frame counter.
    gyro
        (K, 4) float64 ``[t_ns, wx, wy, wz]`` (rad/s, IMU frame; ``t_ns`` on the camera's time)
        since the previous frame, or None (no IMU extrinsics).
    gravity
        The frame's :class:`Gravity`, or None (no IMU, or the head was accelerating).
    exposure_s
        Its exposure, s, as the camera reported it (``hal.types.Frame.exposure_s``), or None.
    """

    image: np.ndarray
    t_ns: int
    seq: int = 0
    gyro: np.ndarray | None = None
    gravity: Gravity | None = None
    exposure_s: float | None = None


@dataclass(frozen=True)
class PlaceUpdate:
    """The place stage's output of one frame.

    Attributes
    ----------
    result
        The recognizer's :class:`pipeline.place.PlaceResult` (raw label, filtered label, lines,
        vanishing points).
    confidence
        The temporal filter's posterior of the filtered place (0..1).
    changed
        The announced place changed on this frame: the filtered place changed, to another place
        than the last announced (layout runs then; whether it is said is the speech policy's,
        with its one confidence floor).
    previous
        The place announced before the announced one's change (None: the first).
    confirmed
        The announced place, below :data:`CONFIRMED_POSTERIOR` at its change,
        reached it on this frame (:class:`Confirmation`).
    """

    result: PlaceResult
    confidence: float
    changed: bool
    previous: str | None = None
    confirmed: bool = False

    @property
    def category(self) -> str:
        """The filtered place."""
        return self.result.filtered_label


@dataclass
class LayoutStats:
    """The layout step's counts: frames seen, runs (announced changes) and their times (ms),
    refinements (fused box searches of a place's window, :class:`RoomLayout`), refined layouts
    given, frames a place change waited on for their motion blur (:meth:`FrontEnd.blur_deg`),
    and the times of the frames that only gathered their evidence (ms)."""

    frames: int = 0
    runs: int = 0
    durations_ms: list[float] = field(default_factory=list)
    refinements: int = 0
    refined: int = 0
    blurred: int = 0
    refine_ms: list[float] = field(default_factory=list)
    gather_ms: list[float] = field(default_factory=list)

    @property
    def median_ms(self) -> float | None:
        return float(np.median(self.durations_ms)) if self.durations_ms else None

    @property
    def max_ms(self) -> float | None:
        return float(max(self.durations_ms)) if self.durations_ms else None


@dataclass(frozen=True)
class FrameOutput:
    """:meth:`FrontEnd.step`'s result: the frame's input and each stage's result (None: the
    stage did not run)."""

    input: FrameInput
    pose: OdometryResult | None
    place: PlaceUpdate | None
    layout: Layout | None


class FrontEnd:
    """The stages of one camera (see the module docstring).

    Parameters
    ----------
    calibration
        The camera's :class:`hal.calibration.Calibration` (its ``[imu]`` sets the extrinsics).
    settings
        The stages' settings (:class:`pipeline.settings.StageSettings`; ``camera_height`` is the
        odometry's scale and the layout's floor).
    place_model
        A LIS :class:`pipeline.place.PlaceModel` made for this calibration; None: no place
        stage (nor layout).
    use_imu
        False: the IMU is not used even when the calibration has extrinsics (vision only).
    clock
        Seconds counter of the layout's timings (injectable).

    Raises
    ------
    pipeline.place.ModelError
        The place model was made for another calibration.
    """

    def __init__(
        self,
        calibration,
        settings: StageSettings | None = None,
        place_model=None,
        *,
        use_imu: bool = True,
        clock=time.perf_counter,
    ) -> None:
        self.calibration = calibration
        self.settings = settings or StageSettings()
        self.camera = CameraTables.from_calibration(calibration)
        extr = getattr(calibration, "imu", None)
        self.R_cam_imu = (
            np.asarray(extr.rotation, dtype=np.float64) if extr is not None and use_imu else None
        )
        self.imu_missing: str | None = IMU_MISSING if extr is None else None
        #: ``[imu] time_offset_s`` in ns: taken off the IMU's stamps (camera = IMU - offset)
        self.imu_time_offset_ns = 0 if extr is None else round(extr.time_offset_s * 1e9)
        self.gravity = self._gravity_estimator()
        self._clock = clock
        self._tracker: Odometry | None = None
        self.recognizer: PlaceRecognizer | None = None
        if place_model is not None:
            self.recognizer = self._recognizer(place_model)
        self.place_model = place_model
        self.layout_stats = LayoutStats()
        #: the layout of the announced place over its frames (given, window)
        self.room = RoomLayout(self.settings.layout_fusion)
        self.reset_place()

    # ---------------------------------------------------------------- construction
    def _recognizer(self, model: PlaceModel) -> PlaceRecognizer:
        from pipeline.place import PlaceRecognizer

        return PlaceRecognizer(model, self.camera.table, self.settings.place)

    def _odometry(self, down: np.ndarray) -> Odometry:
        return Odometry(
            self.camera.model,
            self.settings.odometry,
            self.R_cam_imu,
            self.settings.camera_height,
            mask=self.camera.mask,
            gravity_cam=down,
            table=self.camera.table,
        )

    @property
    def tracker(self) -> Odometry | None:
        """The odometry's tracker (None before the first frame)."""
        return self._tracker

    def warm_up(self, stage: str) -> None:
        """Compile (or load from the numba cache) ``stage``'s kernels on textured frames through
        throwaway objects, so that the real ones start fresh."""
        w, h = self.camera.size
        rng = np.random.default_rng(0)
        image = (rng.random((h, w)) * 255).astype(np.uint8)
        if stage == "odometry":
            import pipeline.relpose

            odo = self._odometry(self.camera.down)
            odo.update(image, 1_000_000_000)
            odo.update(np.roll(image, 2, axis=1), 1_033_000_000)
            pipeline.relpose.warm_up()
            self.camera.model.project(np.array([[0.0, 0.6, 0.8]]))  # the gyro's predictions
        elif stage == "place" and self.recognizer is not None:
            import pipeline.place

            pipeline.place.warm_up()
            # clean bars, not the noise: the edge thresholds follow the image's noise, and on the
            # noisy frame no boundary was long enough to reach the line fit's kernels
            bars = np.zeros_like(image)
            for x in range(w // 32, w, max(1, w // 8)):
                bars[:, x : x + max(2, w // 64)] = 200
            self._recognizer(self.place_model).update(bars)
        elif stage == "layout":
            import pipeline.layout
            import pipeline.layout_fusion

            pipeline.layout.warm_up()
            pipeline.layout_fusion.warm_up()
        elif stage not in STAGES:
            raise ValueError(f"stage {stage!r}: expected one of {', '.join(STAGES)}")

    # ------------------------------------------------------------------- per frame
    def prepare(
        self,
        image: np.ndarray,
        t_ns: int,
        imu: Sequence = (),
        seq: int = 0,
        exposure_s: float | None = None,
    ) -> FrameInput:
        """The frame's :class:`FrameInput`: its IMU samples (``hal.types.ImuSample``, those since
        the previous frame) buffered, its gravity and gyro rows, their stamps moved onto the
        camera's time (less ``[imu] time_offset_s``); ``exposure_s`` the camera's report (None:
        unknown). Call it in frame order."""
        gyro = None
        gravity = None
        if self.gravity is not None:
            self.gravity.feed_imu(imu)
            gravity = self.gravity.feed_camera(t_ns)
            off = self.imu_time_offset_ns
            gyro = np.array([(s.t_host_ns - off, *s.gyro) for s in imu], dtype=np.float64)
            gyro = gyro.reshape(-1, 4)
        if exposure_s is not None:
            exposure_s = float(exposure_s)
            if not (math.isfinite(exposure_s) and exposure_s >= 0):
                raise ValueError(f"frame {seq}: exposure expected >= 0 s, got {exposure_s}")
        return FrameInput(image, int(t_ns), int(seq), gyro, gravity, exposure_s)

    @property
    def world_down(self) -> np.ndarray | None:
        """(3,) down in the odometry's world frame (the first camera frame), or None before the
        first frame."""
        return None if self._tracker is None else self._tracker.down_world

    def down(self, fi: FrameInput) -> np.ndarray:
        """The frame's down direction: the IMU's gravity, else the nominal down."""
        return self.camera.down if fi.gravity is None else fi.gravity.down

    def odometry(self, fi: FrameInput) -> OdometryResult:
        """The odometry of the frame; the trajectory starts at the first frame, its down the
        first frame's :meth:`down`."""
        if self._tracker is None:
            self._tracker = self._odometry(self.down(fi))
        return self._tracker.update(fi.image, fi.t_ns, fi.gyro)

    def place(self, fi: FrameInput) -> PlaceUpdate | None:
        """The place of the frame (None without a place model). The filter runs on the frames'
        own times (its dwell times are seconds, not frames)."""
        if self.recognizer is None:
            return None
        g = None if fi.gravity is None else fi.gravity.down
        result = self.recognizer.update(fi.image, gravity_cam=g, t_ns=fi.t_ns)
        confidence = float(np.max(self.recognizer.filter.posterior))
        changed = result.changed and result.filtered_label != self.announced
        if changed:
            self._before, self.announced = self.announced, result.filtered_label
        confirmed = self._confirmation.update(changed, confidence)
        return PlaceUpdate(result, confidence, changed, self._before, confirmed)

    def reset_place(self) -> None:
        """Forget the place stage's past (its filter, the announced place): the next frame is a
        place change, as the first after a start (``omnihelm eval real`` puts the wearer in
        another room without rebuilding the camera's tables)."""
        if self.recognizer is not None:
            self.recognizer.filter.reset()
        self.announced: str | None = None
        self._before: str | None = None
        self._confirmation = Confirmation()
        self.room.reset()
        self._change_due = False  # a place change not laid out yet (its frames blurred)
        #: whether the last layout given was a window's refinement (else a place change's)
        self.layout_refined = False

    def _gravity_estimator(self) -> GravityEstimator | None:
        """A fresh estimator on the IMU's mount and clock offset (None without the IMU)."""
        if self.R_cam_imu is None:
            return None
        return GravityEstimator(self.R_cam_imu, time_offset_ns=self.imu_time_offset_ns)

    def reset(self) -> None:
        """Forget every frame: the next one starts a new session, as on a new front end (the
        tables and the place model are kept; ``omnihelm batch replay`` reuses one front end
        for a worker's sessions and gets the events of a fresh one)."""
        self.gravity = self._gravity_estimator()
        self._tracker = None
        self.reset_place()
        self.layout_stats = LayoutStats()

    def blur_deg(self, fi: FrameInput) -> float | None:
        """How far the image may have moved during the frame's exposure, degrees: the gyro's
        fastest angular speed within an exposure of the frame's time (every bearing turns at
        most that fast; either side, whichever end of the exposure the camera stamps; the
        nearest row when none is that near) times the exposure: the camera's own
        (``fi.exposure_s``), else ``[layout_fusion] exposure_s``. None without gyro rows (no
        IMU: unknown)."""
        g = fi.gyro
        if g is None or len(g) == 0:
            return None
        exposure = fi.exposure_s
        if exposure is None:
            exposure = self.settings.layout_fusion.exposure_s
        dt = np.abs(g[:, 0] - fi.t_ns)
        near = dt <= exposure * 1e9
        rows = g[near] if near.any() else g[[int(np.argmin(dt))]]
        speed = float(np.max(np.linalg.norm(rows[:, 1:4], axis=1)))  # rad/s
        return math.degrees(speed) * exposure

    def layout(
        self, fi: FrameInput, place: PlaceUpdate | None, pose: np.ndarray | None = None
    ) -> Layout | None:
        """The room's layout on a frame whose announced place changed (``place.changed``), from
        that frame's lines, labels and vanishing points; on a later frame of the same place the
        refined layout of its window when one is given (:class:`RoomLayout`); else None.
        ``pose``: the frame's (4, 4) ``T_world_cam`` (:attr:`OdometryResult.pose`), which
        moves the window's frames into it; None or not finite: unknown, the frame is not
        gathered (a camera known not to move passes ``np.eye(4)``). A place change on a frame
        blurred beyond ``[layout_fusion] max_blur_deg`` (:meth:`blur_deg`) is laid out on the
        first sharp frame after it (its layout is the change's: :attr:`layout_refined` False);
        the window gathers every frame."""
        stats = self.layout_stats
        stats.frames += 1
        if pose is not None and not np.all(np.isfinite(pose)):
            pose = None  # the odometry lost its track: this frame cannot be moved
        if place is None:
            return None
        self._change_due = self._change_due or place.changed
        if not (self._change_due or (self.room.given is not None and pose is not None)):
            return None
        if self._change_due:  # the wearer hears the change's one-frame layout: a sharp frame's
            blur = self.blur_deg(fi)
            if blur is not None and blur > self.settings.layout_fusion.max_blur_deg:
                stats.blurred += 1  # its boundaries smeared: the box of it alone may be wrong
                return None
        t0 = self._clock()
        r = place.result
        config = self.settings.layout
        evidence = layout_evidence(
            r.lines,
            r.labels,
            r.vps,
            self.settings.camera_height,
            down_cam=self.down(fi),
            model=self.camera.kind,
            config=config,
        )
        if self._change_due:
            self._change_due, self.layout_refined = False, False
            layout = self.room.change(evidence, r.lines, pose, config, self._clock)
            stats.durations_ms.append(1e3 * (self._clock() - t0))
            stats.runs += 1
            return layout
        runs = self.room.runs
        layout = self.room.frame(evidence, r.lines, pose, config, self._clock)
        ms = 1e3 * (self._clock() - t0)
        if self.room.runs > runs:
            stats.refinements += 1
            stats.refine_ms.append(ms)
        else:
            stats.gather_ms.append(ms)
        stats.refined += layout is not None
        if layout is not None:
            self.layout_refined = True
        return layout

    def step(
        self,
        image: np.ndarray,
        t_ns: int,
        imu: Sequence = (),
        seq: int = 0,
        exposure_s: float | None = None,
    ) -> FrameOutput:
        """:meth:`prepare`, then :meth:`odometry`, :meth:`place` and :meth:`layout` in order."""
        fi = self.prepare(image, t_ns, imu, seq, exposure_s)
        pose = self.odometry(fi)
        place = self.place(fi)
        return FrameOutput(fi, pose, place, self.layout(fi, place, pose.pose))


__all__ = [
    "CONFIRMED_POSTERIOR",
    "G0",
    "GRAVITY_WINDOW_S",
    "IMU_MISSING",
    "REST_TOLERANCE",
    "STAGES",
    "CameraTables",
    "Confirmation",
    "FrameInput",
    "FrameOutput",
    "FrontEnd",
    "Gravity",
    "GravityEstimator",
    "LayoutStats",
    "PlaceUpdate",
]
