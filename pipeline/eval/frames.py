"""Simulated walks for the evaluations, rendered once and cached on disk.

A :class:`WalkFrames` is the frames of one simulated walk (``sim``) with what the evaluations
need from its truth: the place label of every frame, the camera attitude, and the IMU's gravity
direction in the camera frame as the helmet's front end estimates it
(:class:`pipeline.frontend.GravityEstimator` on the simulated accelerometer, turned by the
calibration's ``[imu]``: what the vertical-VP prior uses). Rendering is most of the
cost of an evaluation (about 0.1 s a frame), so the frames are kept as PNG (lossless) under a
cache folder keyed by the walk's options and the simulator's sources; a second run reads them
back.
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import os
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

import sim
from hal.types import ImuSample
from pipeline.frontend import GravityEstimator
from pipeline.tasks import Mapper, chunks, serial_map
from sim.session import SimOptions, SimSession
from sim.walk import WalkConfig

log = logging.getLogger(__name__)

#: bump to invalidate every cached frame when what is stored with them changes (this module, the
#: front end's :class:`GravityEstimator`); the simulator's sources are in the key
#: (:func:`simulator_digest`)
CACHE_VERSION = 1


@functools.cache
def simulator_digest() -> str:
    """16 hex digits of the simulator's sources (``sim/*.py``): the renderer, the building and
    the walks the frames are made by."""
    h = hashlib.sha1()
    for path in sorted(Path(sim.__file__).parent.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def default_cache_dir() -> Path:
    """``$OMNIHELM_CACHE`` or ``$XDG_CACHE_HOME/omnihelm`` (``~/.cache/omnihelm``), else the
    system temporary folder, plus ``/sim-frames``."""
    root = os.environ.get("OMNIHELM_CACHE") or os.environ.get("XDG_CACHE_HOME")
    if root:
        base = Path(root) / ("" if os.environ.get("OMNIHELM_CACHE") else "omnihelm")
    elif Path.home().is_dir():
        base = Path.home() / ".cache" / "omnihelm"
    else:
        base = Path(tempfile.gettempdir()) / "omnihelm"
    return base / "sim-frames"


@dataclass
class WalkFrames:
    """The rendered frames of one walk and their truth.

    Attributes
    ----------
    name
        What the walk is in the evaluation (``train``, ``test``, ``rotation``, ``tilt``).
    images
        (N, H, W) uint8 frames.
    places
        (N,) place labels (``corridor``, ``room``, ``door``, ``stairs``, ``elevator``).
    R_wc
        (N, 3, 3) float64 camera-to-world rotations (truth).
    gravity_cam
        (N, 3) float64 unit gravity (down) direction in the camera frame from the simulated
        IMU's accelerometer, as the helmet's front end estimates it; NaN rows where it gives none
        (the head accelerating).
    t_s
        (N,) float64 frame times, s.
    calibration
        The camera's :class:`hal.calibration.Calibration` (with its mirror ring).
    """

    name: str
    images: np.ndarray
    places: np.ndarray
    R_wc: np.ndarray
    gravity_cam: np.ndarray
    t_s: np.ndarray
    calibration: object

    def __len__(self) -> int:
        return len(self.images)

    def subset(self, step: int) -> WalkFrames:
        """Every ``step``-th frame (views, no copies)."""
        return WalkFrames(
            self.name,
            self.images[::step],
            self.places[::step],
            self.R_wc[::step],
            self.gravity_cam[::step],
            self.t_s[::step],
            self.calibration,
        )

    @property
    def up_cam_truth(self) -> np.ndarray:
        """(N, 3) exact world-up direction in the camera frame."""
        return self.R_wc[:, 2, :].copy()  # R_cw @ z = row 2 of R_wc


def _cache_key(options: SimOptions, walk_config: WalkConfig) -> str:
    opts = asdict(options)
    if options.fps is not None and options.walk in ("route", "reverse"):
        opts["frames"] = None  # frame k is at k / fps whatever the frame cap
    doc = {
        "v": CACHE_VERSION,
        "sim": simulator_digest(),
        "options": opts,
        "walk": asdict(walk_config),
    }
    return hashlib.sha1(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def imu_per_frame(imu, frame_t_ns: np.ndarray) -> list[tuple[ImuSample, ...]]:
    """The simulated IMU's samples (:class:`sim.imu.ImuSeries`) of each frame's interval, as the
    sensor stream bundles them: those after the previous frame's time up to the frame's own.

    Parameters
    ----------
    imu
        The session's IMU series (``t_ns``, ``gyro`` rad/s, ``accel`` m/s^2, IMU frame).
    frame_t_ns
        (N,) int frame times, ns, increasing.
    """
    cut = np.searchsorted(imu.t_ns, np.asarray(frame_t_ns), side="right")
    out, lo = [], 0
    for hi in cut:
        out.append(
            tuple(
                ImuSample(tuple(imu.gyro[i]), tuple(imu.accel[i]), int(imu.t_ns[i]))
                for i in range(lo, int(hi))
            )
        )
        lo = int(hi)
    return out


def _gravity_cam(session: SimSession, calibration) -> np.ndarray:
    t_ns = session.walk.frame_t_ns
    imu = calibration.imu
    est = GravityEstimator(imu.rotation, time_offset_ns=round(imu.time_offset_s * 1e9))
    down = np.full((len(t_ns), 3), np.nan)
    for i, samples in enumerate(imu_per_frame(session.imu, t_ns)):
        est.feed_imu(samples)
        g = est.feed_camera(int(t_ns[i]))
        if g is not None:
            down[i] = g.down
    return down


#: frames per piece of rendering work (a frame is about 0.1-0.5 s at 640x480)
RENDER_CHUNK = 8


def render_frames(options: SimOptions, walk_config: WalkConfig, ks: tuple[int, ...]) -> list:
    """The (H, W) uint8 frames ``ks`` of the walk ``options``, rendered (a piece of work of
    :func:`render_walk`; the walk is made once per process and walk)."""
    key = _cache_key(options, walk_config)
    view = _views.get(key)
    if view is None:
        _views.clear()  # one walk at a time: a worker renders a walk's pieces in a row
        view = _views[key] = SimSession(options, walk_config=walk_config).view()
    return [view.render(k, options.noise, lines=False).image for k in ks]


_views: dict[str, object] = {}


def render_walk(
    name: str,
    options: SimOptions,
    walk_config: WalkConfig | None = None,
    *,
    cache_dir: Path | None = None,
    mapper: Mapper | None = None,
) -> WalkFrames:
    """Render (or read back from the cache) every frame of a simulated walk.

    Parameters
    ----------
    name
        The walk's role, kept in the result.
    options
        The simulated session (building, walk, frames, seed, visit, size, noise).
    walk_config
        Walk tunables (e.g. larger head pitch / roll amplitudes for the head-tilt walk).
    cache_dir
        Folder of the frame cache; None renders without caching.
    mapper
        Renders the frames not in the cache, in pieces of :data:`RENDER_CHUNK` (default: here;
        ``omnihelm batch eval``: on a cluster). The frames are the same either way.
    """
    cfg = walk_config or WalkConfig()
    session = SimSession(options, walk_config=cfg)
    view = session.view()
    n = session.walk.n_frames
    folder = None
    if cache_dir is not None:
        folder = Path(cache_dir) / _cache_key(options, cfg)
        folder.mkdir(parents=True, exist_ok=True)
    images = np.empty((n, options.size[1], options.size[0]), dtype=np.uint8)
    R_wc = np.empty((n, 3, 3))
    missing = []
    for k in range(n):
        path = None if folder is None else folder / f"{k:06d}.png"
        img = None
        if path is not None and path.is_file():
            img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if img is None or img.shape != images.shape[1:]:
            missing.append(k)
        else:
            images[k] = img
        R_wc[k] = view.camera_pose(k)[0]
    hits = n - len(missing)
    pieces = [(options, cfg, tuple(missing[a:b])) for a, b in chunks(len(missing), RENDER_CHUNK)]
    for ks, rendered in zip(
        (p[2] for p in pieces), (mapper or serial_map)(render_frames, pieces), strict=True
    ):
        for k, img in zip(ks, rendered, strict=True):
            images[k] = img
            if folder is not None:
                path = folder / f"{k:06d}.png"
                tmp = path.with_suffix(".tmp.png")
                cv2.imwrite(str(tmp), img)
                os.replace(tmp, path)
    log.info("%s walk: %d frames (%d from the cache)", name, n, hits)
    t_s = session.walk.frame_t_ns * 1e-9
    places = np.array(session.places())
    return WalkFrames(
        name=name,
        images=images,
        places=places,
        R_wc=R_wc,
        gravity_cam=_gravity_cam(session, view.calibration),
        t_s=t_s,
        calibration=view.calibration,
    )
