"""One simulated helmet session: building + walk + IMU + GPS, and camera views of it.

A :class:`SimSession` is everything the simulator knows about one walk: the building
(:func:`sim.generate.generate_building`), the helmet trajectory (:mod:`sim.walk`), the IMU
samples (:mod:`sim.imu`) and the GPS epochs (:mod:`sim.gps`). Cameras look at it through a
:class:`SimView` (calibration, camera-in-helmet rotation, renderer), so the camera frames, the IMU
and the GPS of a session all come from the same walk. The data set writer
(:mod:`sim.dataset`) and the ``sim:`` backends (``hal/camera/sim.py``, ``hal/imu/sim.py``,
``hal/gps/sim.py``) share sessions through :func:`get_session`, a small cache keyed by the options
that define the walk, so three backends opened from the same URI see one walk and one clock.

Seeds: ``seed`` (default: the building seed) seeds the route, the wearer's motion, the IMU and GPS
errors; the image noise of frame ``k`` is seeded by ``(seed, visit, k)`` so any frame can be
rendered alone and still be identical.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from functools import cached_property
from typing import Any

import numpy as np

from sim.gps import GpsConfig, GpsEpoch, simulate_gps, sky_view
from sim.imu import ImuNoise, ImuSeries, simulate_imu
from sim.walk import (
    R_BC_OMNI,
    R_BC_PINHOLE,
    T_BC,
    WALK_KINDS,
    Walk,
    WalkConfig,
    make_walk,
    quat_from_matrix,
)

log = logging.getLogger(__name__)

CAMERAS = ("omni", "pinhole")
DEFAULT_SIZE = (640, 480)
#: camera-in-helmet rotation per camera kind (see sim.walk)
R_BC = {"omni": R_BC_OMNI, "pinhole": R_BC_PINHOLE}

#: catadioptric default: unified model with xi = 1 (a parabolic mirror seen by a telecentric lens,
#: the usual helmet design), rays from OMNI_THETA_MIN to OMNI_THETA_MAX degrees off the camera's
#: z axis (world down): the rim at OMNI_RIM of the shorter image side sees 25 degrees above the
#: horizon, the camera's own reflection fills r < r(45 deg). The real camera in
#: shared/data/catadioptric (outdoor_mei.yaml: xi 1.52, fy 464 px on a 1000 px crop) has its
#: horizon at 0.31 of the image height; this default puts it at 0.29. The real images' reflection
#: is larger (r_min/r_max 0.40-0.46, `omnihelm calib ring`); 45 degrees (0.26) keeps the floor-wall
#: boundary of a 3 m wide corridor in view, which layout recovery needs.
OMNI_THETA_MIN = 45.0
OMNI_THETA_MAX = 115.0
OMNI_RIM = 0.45
#: pinhole default: 60 degrees horizontal field of view, a typical webcam
PINHOLE_HFOV = 60.0
#: frames of a walk when none are asked for: a route, a full turn of 10-degree steps, 50 pairs,
#: a 30 s head turn at 20 fps
DEFAULT_FRAMES = {"route": 300, "reverse": 300, "rotation": 36, "pairs": 100, "head-turn": 600}
#: the longest exposure a ``sim:`` camera takes, s (a frame period at 10 frames/s)
MAX_EXPOSURE_S = 0.1
#: IMU error models by name (see sim.imu.ImuNoise)
IMU_MODELS = {
    "mpu6050": ImuNoise(),
    "mpu6050-calibrated": ImuNoise().without_bias(),
    "perfect": ImuNoise.none(),
}


def default_calibration(camera: str = "omni", size: tuple[int, int] = DEFAULT_SIZE):
    """The simulator's calibration for ``camera`` at ``size`` (width, height).

    Returns
    -------
    hal.calibration.Calibration
        ``omni``: xi = 1, no distortion, centred, with its mirror ring; ``pinhole``: 60 degrees
        horizontal field of view, square pixels, centred. Both with the helmet's IMU extrinsics
        (:func:`imu_extrinsics`).

    Raises
    ------
    ValueError
        Unknown camera kind or non-positive size.
    """
    from hal.calibration import Calibration, MirrorRing

    w, h = (int(size[0]), int(size[1]))
    if camera not in CAMERAS:
        raise ValueError(f"camera must be one of {', '.join(CAMERAS)}, got {camera!r}")
    if w < 16 or h < 16:
        raise ValueError(f"image size must be at least 16x16, got {w}x{h}")
    imu = imu_extrinsics(camera)
    if camera == "pinhole":
        center = ((w - 1) / 2.0, (h - 1) / 2.0)
        f = (w / 2.0) / math.tan(math.radians(PINHOLE_HFOV / 2.0))
        return Calibration(
            "pinhole", (w, h), center, focal=(f, f), xi=0.0, distortion=(0, 0, 0, 0), imu=imu
        )
    # a real mirror is never centred on the sensor (the shared real images: ~10 px off)
    center = ((w - 1) / 2.0 + 0.004 * w, (h - 1) / 2.0 - 0.005 * h)
    r_max = OMNI_RIM * min(w, h)
    # xi = 1: r = f * tan(theta / 2), theta the angle from the optical axis
    f = r_max / math.tan(math.radians(OMNI_THETA_MAX) / 2.0)
    r_min = f * math.tan(math.radians(OMNI_THETA_MIN) / 2.0)
    mirror = MirrorRing(center=center, radius=(round(r_min, 3), round(r_max, 3)))
    return Calibration(
        "omni",
        (w, h),
        center,
        focal=(f, f),
        xi=1.0,
        distortion=(0, 0, 0, 0),
        mirror=mirror,
        imu=imu,
    )


def imu_extrinsics(camera: str = "omni", mount=None, time_offset_s: float = 0.0):
    """The helmet's camera-IMU extrinsics for ``camera`` (:class:`hal.calibration.ImuExtrinsics`).

    The simulated IMU measures in the helmet frame b (x forward, y left, z up) and the camera
    sits in it by ``R_wc = R_wb @ R_bc`` and ``p_wc = p_wb + R_wb @ T_BC`` (:mod:`sim.walk`):
    ``v_b = R_bc @ v_c``. So ``v_cam = R_bc.T @ v_imu`` and the IMU's origin in the camera frame
    is ``-R_bc.T @ T_BC``. An IMU mounted turned (``mount``: its axes in the helmet frame,
    ``v_b = mount @ v_imu``) has ``v_cam = R_bc.T @ mount @ v_imu``; ``time_offset_s`` is its
    clock's lead (Kalibr's sign).
    """
    from hal.calibration import ImuExtrinsics

    R_bc = R_BC[camera]
    R = R_bc.T if mount is None else R_bc.T @ np.asarray(mount, dtype=np.float64)
    return ImuExtrinsics(R, -R_bc.T @ T_BC, time_offset_s)


def imu_mount(rotation_deg) -> np.ndarray:
    """The IMU's axes in the helmet frame from its ``(roll, pitch, yaw)`` degrees off the
    helmet's: ``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (3, 3)."""
    from sim.walk import rot_zyx

    r, p, y = (np.array([math.radians(float(v))]) for v in rotation_deg)
    return rot_zyx(y, p, r)[0]


def parse_size(text: str) -> tuple[int, int]:
    """``"640x480"`` -> ``(640, 480)``."""
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise ValueError(f"size must be WIDTHxHEIGHT, e.g. 640x480, got {text!r}")
    w, h = int(parts[0]), int(parts[1])
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise ValueError(f"size {w}x{h} out of range (16..4096 per side)")
    return w, h


@dataclass(frozen=True)
class SimOptions:
    """What defines a simulated session (the ``sim:`` URI options and ``omnihelm sim``'s flags).

    Attributes
    ----------
    building
        Building seed.
    walk
        ``route``, ``rotation`` or ``pairs``.
    frames
        Number of frames; None: :data:`DEFAULT_FRAMES` of the walk (route 300, rotation 36,
        pairs 100).
    fps
        Frame (or pair) rate; None spreads the frames over the route (see :mod:`sim.walk`).
    seed
        Route / wearer / sensor-noise seed; None uses the building seed.
    camera
        ``omni`` or ``pinhole``.
    size
        Image (width, height).
    noise
        Gaussian image noise, gray levels (25 = the papers' setting).
    exposure
        The camera's exposure time, s: each frame is blurred by the head's motion over it
        (:mod:`sim.motion_blur`), the frame's time its middle; 0: an instant (no blur). Not the
        renderer's ``exposure``, a gain on the light.
    visit
        Visit index: the same building with changed textures and lighting.
    imu
        IMU error model (:data:`IMU_MODELS`): ``mpu6050`` (the datasheet part, turn-on bias
        included), ``mpu6050-calibrated`` (its turn-on bias removed, as after a static bias
        calibration) or ``perfect`` (the exact values).
    imu_rotation
        The IMU's mounting on the helmet, ``(roll, pitch, yaw)`` degrees off the helmet's axes
        (:func:`imu_mount`; each within +-180): the camera-IMU rotation the calibration finds.
    imu_time_offset
        The IMU clock's lead over the camera's, s (Kalibr's sign: IMU time = camera time +
        offset; within +-1 s): every IMU stamp is late by it.
    """

    building: int = 0
    walk: str = "route"
    frames: int | None = None
    fps: float | None = None
    seed: int | None = None
    camera: str = "omni"
    size: tuple[int, int] = DEFAULT_SIZE
    noise: float = 0.0
    exposure: float = 0.0
    visit: int = 0
    imu: str = "mpu6050"
    imu_rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    imu_time_offset: float = 0.0

    def __post_init__(self) -> None:
        if self.imu not in IMU_MODELS:
            raise ValueError(f"imu must be one of {', '.join(IMU_MODELS)}, got {self.imu!r}")
        if self.walk not in WALK_KINDS:
            raise ValueError(f"walk must be one of {', '.join(WALK_KINDS)}, got {self.walk!r}")
        if self.camera not in CAMERAS:
            raise ValueError(f"camera must be one of {', '.join(CAMERAS)}, got {self.camera!r}")
        if self.frames is None:
            object.__setattr__(self, "frames", DEFAULT_FRAMES[self.walk])
        if self.frames < 1:
            raise ValueError(f"frames must be >= 1, got {self.frames}")
        if self.fps is not None and not self.fps > 0:
            raise ValueError(f"fps must be > 0, got {self.fps}")
        if not (0.0 <= self.noise <= 255.0):
            raise ValueError(f"noise must be a sigma in gray levels (0..255), got {self.noise}")
        if not (0.0 <= self.exposure <= MAX_EXPOSURE_S):
            raise ValueError(
                f"exposure must be seconds within 0..{MAX_EXPOSURE_S:g}, got {self.exposure}"
            )
        if self.visit < 0:
            raise ValueError(f"visit must be >= 0, got {self.visit}")
        rot = tuple(float(v) for v in self.imu_rotation)
        if len(rot) != 3 or not all(math.isfinite(v) and abs(v) <= 180.0 for v in rot):
            raise ValueError(
                "imu rotation must be roll, pitch, yaw degrees within +-180, "
                f"got {self.imu_rotation}"
            )
        object.__setattr__(self, "imu_rotation", rot)
        if not (math.isfinite(self.imu_time_offset) and abs(self.imu_time_offset) <= 1.0):
            raise ValueError(
                f"imu time offset must be seconds within +-1, got {self.imu_time_offset}"
            )

    @property
    def walk_seed(self) -> int:
        return self.building if self.seed is None else self.seed

    @property
    def walk_key(self) -> tuple:
        """The options that define the walk (and so the IMU and GPS), not the camera."""
        return (
            self.building,
            self.walk,
            self.frames,
            self.fps,
            self.walk_seed,
            self.imu,
            self.imu_rotation,
            self.imu_time_offset,
        )


class SimView:
    """One camera on a session: calibration, camera-in-helmet rotation and (lazily) a renderer.

    Parameters
    ----------
    session
        The session it looks at.
    camera, size, visit
        See :class:`SimOptions`.
    """

    def __init__(self, session: SimSession, camera: str, size: tuple[int, int], visit: int):
        self.session = session
        self.camera = camera
        self.size = (int(size[0]), int(size[1]))
        self.visit = int(visit)
        self.calibration = default_calibration(camera, self.size)
        self.R_bc = R_BC[camera]
        self._renderer = None
        self._lock = threading.Lock()

    @property
    def renderer(self):
        """:class:`sim.render.Renderer` for this camera (built on first use)."""
        with self._lock:
            if self._renderer is None:
                from sim.render import Renderer

                self._renderer = Renderer(self.session.building, self.calibration, visit=self.visit)
            return self._renderer

    def camera_pose(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """``(R_wc (3, 3), t_wc (3,))`` of frame ``k``."""
        R, t = self.session.walk.camera_pose(self.session.walk.frame_t[k : k + 1], self.R_bc)
        return R[0], t[0]

    def render(self, k: int, noise: float = 0.0, *, lines: bool = True, exposure_s: float = 0.0):
        """Render frame ``k``: a :class:`sim.render.RenderResult` (image, range, lines,
        floor_polygon); the noise of frame ``k`` is seeded by (seed, visit, k). ``lines=False``
        skips the GT lines (more than half the time of a frame), for sources of images only.
        ``exposure_s``: blurred by the camera's motion from half of it before the frame's time
        to half after (0: sharp)."""
        R_wc, t_wc = self.camera_pose(k)
        rng = np.random.default_rng([self.session.options.walk_seed, self.visit, int(k)])
        motion = None
        if exposure_s > 0:
            t = float(self.session.walk.frame_t[k])  # the trajectory clamps times to its ends
            R_e, t_e = self.session.walk.camera_pose(
                np.array([t - exposure_s / 2, t + exposure_s / 2]), self.R_bc
            )
            motion = ((R_e[0], t_e[0]), (R_e[1], t_e[1]))
        return self.renderer.render(
            R_wc,
            t_wc,
            noise_sigma=float(noise),
            rng=rng,
            lines=lines,
            time_s=float(self.session.walk.frame_t[k]),
            motion=motion,
        )

    def truth(self, k: int) -> dict[str, Any]:
        """Ground truth of frame ``k``: t_ns, position, orientation (q_wc, w x y z), place,
        camera_height (m above the floor under the camera), and the pair index of pair walks."""
        R_wc, t_wc = self.camera_pose(k)
        s = self.session
        t_ns = int(s.walk.frame_t_ns[k])
        out = {
            "frame": int(k),
            "t_ns": t_ns,
            "position": [float(v) for v in t_wc],
            "orientation": [float(v) for v in quat_from_matrix(R_wc)[0]],
            "place": s.place_at(t_wc),
            "camera_height": None,
        }
        floor = s.floor_under(t_wc)
        if math.isfinite(floor):  # NaN: the camera is over a wall cell (never on a planned route)
            out["camera_height"] = float(t_wc[2] - floor)
        if s.walk.pair is not None:
            out["pair"] = int(s.walk.pair[k])
        return out


class SimSession:
    """A building, a walk through it, and the IMU and GPS along that walk.

    Parameters
    ----------
    options
        What to simulate.
    imu_noise, gps_config, walk_config
        Sensor error models and walk tunables (documented defaults).
    building
        A building to use instead of generating ``options.building`` (tests).
    """

    def __init__(
        self,
        options: SimOptions,
        *,
        imu_noise: ImuNoise | None = None,
        gps_config: GpsConfig | None = None,
        walk_config: WalkConfig | None = None,
        building=None,
    ) -> None:
        self.options = options
        self.imu_noise = IMU_MODELS[options.imu] if imu_noise is None else imu_noise
        self.gps_config = gps_config or GpsConfig()
        self.walk_config = walk_config or WalkConfig()
        if building is None:
            from sim.generate import generate_building

            building = generate_building(options.building)
        self.building = building
        self.walk: Walk = make_walk(
            building,
            options.walk,
            options.frames,
            seed=options.walk_seed,
            fps=options.fps,
            config=self.walk_config,
        )
        self._views: dict[tuple, SimView] = {}
        self._lock = threading.Lock()
        self._users = 0
        self._origin_ns: int | None = None
        log.info(
            "sim session: building %d, %s walk, %d frames over %.1f s",
            options.building,
            options.walk,
            self.walk.n_frames,
            self.t_end,
        )

    @property
    def t_end(self) -> float:
        """Time of the last frame, s: the IMU and GPS run from 0 to here."""
        return float(self.walk.frame_t[-1])

    @cached_property
    def imu(self) -> ImuSeries:
        """The IMU samples at 200 Hz from 0 to :attr:`t_end` (turned by the options' mounting,
        stamped late by their time offset)."""
        o = self.options
        return simulate_imu(
            self.walk.trajectory,
            noise=self.imu_noise,
            seed=o.walk_seed,
            t_end=self.t_end,
            mount=imu_mount(o.imu_rotation) if any(o.imu_rotation) else None,
            time_offset_s=o.imu_time_offset,
        )

    def imu_truth(self, camera: str | None = None):
        """The true camera-IMU extrinsics of ``camera`` (default: the options'), with the
        mounting and the time offset (:func:`imu_extrinsics`); the calibration a session carries
        keeps the helmet's nominal ones, as an uncalibrated helmet's would."""
        o = self.options
        return imu_extrinsics(camera or o.camera, imu_mount(o.imu_rotation), o.imu_time_offset)

    @cached_property
    def gps(self) -> list[GpsEpoch]:
        """The GPS epochs at 1 Hz from 0 to :attr:`t_end`."""
        sky = sky_view(self.building, self.gps_config)
        return simulate_gps(
            self.walk.trajectory,
            sky,
            config=self.gps_config,
            seed=self.options.walk_seed,
            t_end=self.t_end,
        )

    def view(self, camera: str | None = None, size=None, visit: int | None = None) -> SimView:
        """The camera view (cached per camera, size and visit); defaults from the options."""
        o = self.options
        key = (camera or o.camera, tuple(size or o.size), o.visit if visit is None else visit)
        with self._lock:
            if key not in self._views:
                self._views[key] = SimView(self, *key)
            return self._views[key]

    def place_at(self, p: np.ndarray) -> str:
        """Place category at world point ``p`` (``Building.place_at``)."""
        return str(self.building.place_at(np.asarray(p, dtype=np.float64)))

    def floor_under(self, p: np.ndarray) -> float:
        """Height of the floor under the camera at ``p`` (the step on stairs, the cabin floor in
        the elevator: ``Building.floor_z_at``, the floor the renderer draws), m."""
        return float(self.building.floor_z_at(np.asarray(p, dtype=np.float64)))

    def places(self) -> list[str]:
        """Place category of every frame (from the camera positions; nothing is rendered)."""
        _, t = self.walk.camera_pose(self.walk.frame_t, R_BC_OMNI)
        return [self.place_at(p) for p in t]

    def metadata(self) -> dict[str, Any]:
        """What a data set records about how it was made (options, frames, sensor models)."""
        o = self.options
        return {
            "building": o.building,
            "walk": o.walk,
            "frames": self.walk.n_frames,
            "fps": o.fps,
            "seed": o.walk_seed,
            "camera": o.camera,
            "size": list(o.size),
            "noise": o.noise,
            "exposure_s": o.exposure,
            "visit": o.visit,
            "duration_s": self.t_end,
            "R_bc": R_BC[o.camera].tolist(),
            "t_bc": T_BC.tolist(),
            "imu_rate_hz": 200.0,
            "imu_model": o.imu,
            "imu_noise": asdict(self.imu_noise),
            "imu_rotation_deg": list(o.imu_rotation),
            "imu_time_offset_s": o.imu_time_offset,
            "imu_truth": self.imu_truth().to_dict(),
            "gps": {
                k: (v.isoformat() if hasattr(v, "isoformat") else v)
                for k, v in asdict(self.gps_config).items()
            },
            "walk_config": asdict(self.walk_config),
        }

    # ---------------------------------------------------------------- shared clock of backends
    def attach(self) -> int:
        """A backend opens: returns the host-monotonic ns of walk time 0, shared by the backends
        open at the same time (a new origin when none is open)."""
        with self._lock:
            if self._users == 0 or self._origin_ns is None:
                self._origin_ns = time.monotonic_ns()
            self._users += 1
            return self._origin_ns

    def detach(self) -> None:
        """A backend closes."""
        with self._lock:
            self._users = max(0, self._users - 1)


_CACHE: OrderedDict[tuple, SimSession] = OrderedDict()
_CACHE_LOCK = threading.Lock()
_CACHE_SIZE = 4


def get_session(options: SimOptions) -> SimSession:
    """The shared session of ``options`` (cached by :attr:`SimOptions.walk_key`)."""
    key = options.walk_key
    with _CACHE_LOCK:
        session = _CACHE.get(key)
        if session is not None:
            _CACHE.move_to_end(key)
            return session
    session = SimSession(options)  # built outside the lock: it may take a second
    with _CACHE_LOCK:
        session = _CACHE.setdefault(key, session)
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
        return session


#: the ``sim:`` URI options, shared by the camera, IMU and GPS backends so that one URI opens all
URI_OPTIONS: Mapping[str, Any] = {
    "building": int,
    "walk": str,
    "frames": int,
    "fps": float,
    "seed": int,
    "camera": str,
    "size": parse_size,
    "noise": float,
    "exposure": float,
    "visit": int,
    "imu": str,
    "rate": float,
}


@dataclass(frozen=True)
class SimUri:
    """A parsed ``sim:`` URI: the session options and the real-time factor ``rate``."""

    options: SimOptions
    rate: float = 1.0


def parse_sim_uri(uri) -> SimUri:
    """Options of a ``sim:`` :class:`hal.uri.DeviceUri`; unknown or bad options are errors.

    Raises
    ------
    ValueError
        Unknown option, or a value out of range (the message names the URI).
    """
    opts = uri.take_options(URI_OPTIONS)
    rate = opts.pop("rate", 1.0)
    if not (rate >= 0.0 and math.isfinite(rate)):
        raise ValueError(f"device URI {uri.text!r}: rate must be >= 0 (0 = as fast as possible)")
    try:
        return SimUri(SimOptions(**opts), rate)
    except ValueError as exc:
        raise ValueError(f"device URI {uri.text!r}: {exc}") from None


class Pacer:
    """Deliver samples of walk time ``t`` at host time ``origin + t / rate`` (rate 0: at once).

    Parameters
    ----------
    origin_ns
        Host monotonic ns of walk time 0 (:meth:`SimSession.attach`).
    rate
        Real-time factor: 1 real time, 2 twice as fast, 0 as fast as possible.
    """

    def __init__(self, origin_ns: int, rate: float) -> None:
        self.origin_ns = int(origin_ns)
        self.rate = float(rate)

    def wait(self, t_ns: int, timeout: float | None) -> bool:
        """Sleep until walk time ``t_ns`` is due; False if ``timeout`` (s) ran out first."""
        if self.rate <= 0:
            return True
        due = self.origin_ns + t_ns / self.rate
        left = (due - time.monotonic_ns()) * 1e-9
        if left <= 0:
            return True
        if timeout is not None and left > timeout:
            time.sleep(max(0.0, timeout))
            return False
        time.sleep(left)
        return True


class SimSource:
    """What the ``sim:`` camera, IMU and GPS share: the URI, the session of their walk, the pacer.

    A mixin placed before the device base class (``class SimImu(SimSource, Imu)``); subclasses
    call :meth:`_attach` in ``_open`` and read ``self._next`` samples on.
    """

    def __init__(self, uri) -> None:
        super().__init__()
        self.uri = uri.text
        self._sim = parse_sim_uri(uri)
        self.realtime = self._sim.rate > 0  # rate 0: as fast as possible, nothing paces it
        self._session: SimSession | None = None
        self._pacer: Pacer | None = None
        self._next = 0

    def _attach(self) -> SimSession:
        """Join the walk's session (shared with the other open ``sim:`` devices)."""
        self._session = get_session(self._sim.options)
        self._pacer = Pacer(self._session.attach(), self._sim.rate)
        self._next = 0
        return self._session

    def _close(self) -> None:
        if self._session is not None:
            self._session.detach()
