"""Write a simulated session as a data set folder anyone can read (json, numpy, PNG), or as MCAP.

Folder layout (also written into the folder as ``README``; see :data:`README_TEXT`)::

    frames/NNNNNN.png     uint8 grayscale frames
    frames/timestamps.txt per frame: TIMESTAMP FILENAME (walk time, s), as the file: camera reads it
    range/NNNNNN.npy      float32 (H, W) distance along each pixel's bearing, m (NaN: no ray)
    calibration.toml      the camera's calibration (hal.calibration format, with the mirror ring)
    truth.jsonl           per frame: frame, t_ns, position, orientation, place, camera_height
    trajectory.tum        per frame: timestamp tx ty tz qx qy qz qw (TUM RGB-D format, seconds)
    lines.jsonl           per frame: the visible 3D segments, their direction class and pixels
    layout.jsonl          per frame: the floor polygon of the space the wearer is in
    imu.csv               200 Hz: t_ns, gyro x y z (rad/s), accel x y z (m/s^2), helmet frame
    gps.nmea              NMEA 0183 RMC, GGA, GSA at 1 Hz (CRLF line ends)
    meta.json             how it was made: options, R_bc, t_bc, IMU noise, GPS origin, walk config

An ``.mcap`` output holds the same session in the recording format (hal.recording.writer) with the
ground truth on the JSON channels ``/truth/pose``, ``/truth/place``, ``/truth/lines``,
``/truth/layout`` and ``/truth/range``.
"""

from __future__ import annotations

import base64
import json
import logging
import math
import os
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from hal.device import Device
from hal.stream import SensorStream
from hal.types import Frame, GpsFix, ImuSample, seconds_text
from sim.session import SimSession, SimView

log = logging.getLogger(__name__)

Progress = Callable[[int], None]

README_TEXT = """\
omnihelm simulated data set
===========================

Made by `omnihelm sim` (see meta.json for the exact options). Readable with json, numpy and any PNG
reader; nothing here needs omnihelm.

Frames and units
- World frame: x east, y north, z up, metres; the ground storey's floor is z = 0.
- Camera frame (OpenCV / Mei unified model): x right in the image, y down in the image, z along
  the optical axis. The catadioptric helmet camera's z axis points world-down when the head is
  level (image centre = the camera's own reflection, the rim = near-horizontal rays).
- Helmet = IMU body frame: x forward, y left, z up. The camera sits at the helmet origin
  (t_bc = 0); R_bc (camera axes in the helmet frame, columns) is in meta.json: omni
  x_c = -y_b (right), y_c = -x_b (backward: image up is forward), z_c = -z_b (down); pinhole
  x_c = -y_b, y_c = -z_b, z_c = x_b (looking forward).
- Poses are camera-to-world: p_w = R_wc p_c + t_wc. `orientation` is q_wc = [w, x, y, z];
  `position` is t_wc in m. Timestamps t_ns are integer nanoseconds from the start of the walk.

Files
- frames/NNNNNN.png: uint8 grayscale, frame NNNNNN (from 000000).
- frames/timestamps.txt: `TIMESTAMP FILENAME` per frame (the TUM RGB-D `rgb.txt` list): the
  frame's walk time in s and its file name; `omnihelm odometry DIR/frames` reads it, so its
  trajectory is on the walk's time base as trajectory.tum is.
- range/NNNNNN.npy: float32 (H, W): distance in m from the camera centre to the surface along the
  pixel's bearing (the 3D point is range * bearing, bearing from calibration.toml); NaN where the
  pixel has no ray (outside the mirror ring, the camera's own reflection), inf where it sees sky.
- calibration.toml: [camera] model, size, xi, focal, center, distortion; [mirror] center, radius
  (r_min, r_max) px.
- truth.jsonl: one JSON object per frame: frame, t_ns, position [x, y, z] m, orientation
  [w, x, y, z], place (corridor | room | door | stairs | elevator | outdoor), camera_height (m,
  camera above the floor under it); pair walks also carry `pair`.
- trajectory.tum: `timestamp tx ty tz qx qy qz qw` per frame (camera pose; TUM RGB-D, as evo
  reads it); timestamp = the frame's walk time, s (the time base of timestamps.txt, of the .mcap
  session's log times, and so of `omnihelm replay --trajectory` on that session).
- lines.jsonl: per frame {frame, t_ns, lines: [{p0, p1 (world, m), direction_class, pixels}]}.
  direction_class: vertical, horizontal axis 1 (x), horizontal axis 2 (y), other; pixels: [u, v]
  image points along the visible part of the segment.
- layout.jsonl: per frame {frame, t_ns, place, space (id, -1 outside every space), floor_z,
  floor_polygon [[x, y], ...] (world, m; the space the camera is in)}.
- imu.csv: header `t_ns,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z`; 200 Hz; rad/s and m/s^2
  (specific force: +9.81 on z at rest), helmet frame, MPU-6050-class noise and biases
  (meta.json imu_model, imu_noise: densities per sqrt(Hz), turn-on bias sigmas, ranges). An IMU
  mounted turned or with a clock offset (meta.json imu_rotation_deg, imu_time_offset_s) reads in
  its own axes, late by the offset; meta.json imu_truth is the true camera-IMU extrinsics
  (rotation: v_cam = R v_imu; time_offset_s: IMU time = camera time + offset), calibration.toml
  keeps the helmet's nominal ones.
- gps.nmea: NMEA 0183 sentences (RMC, GGA, GSA per 1 Hz epoch, UTC from meta.json gps.start_utc);
  world x, y map to latitude/longitude through a local tangent plane at meta.json gps.origin_*.
  Indoors there is no fix (GGA quality 0, RMC V, GSA mode 1); at the entrance a degraded fix.
"""


def _jsonable(obj: Any) -> Any:
    """numpy arrays/scalars (and nested lists, tuples, dicts, dataclasses) -> JSON types."""
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if hasattr(obj, "__dataclass_fields__"):
        return {k: _jsonable(getattr(obj, k)) for k in obj.__dataclass_fields__}
    return obj


def _pixel_list(pixels: np.ndarray) -> list:
    """(M, 2) pixels as a JSON list: integers stay integers, sub-pixel values keep 2 decimals."""
    if pixels.size == 0:
        return []
    if np.issubdtype(pixels.dtype, np.integer):
        return pixels.reshape(-1, 2).tolist()
    return np.round(pixels.reshape(-1, 2).astype(np.float64), 2).tolist()


def line_record(line) -> dict:
    """One ground-truth line (:class:`sim.render.LineTruth`) as a JSON object."""
    pixels = np.asarray(line.pixels)
    return {
        "p0": [round(float(v), 6) for v in np.asarray(line.p0).ravel()],
        "p1": [round(float(v), 6) for v in np.asarray(line.p1).ravel()],
        "direction_class": _jsonable(line.direction_class),
        "pixels": _pixel_list(pixels),
    }


def layout_record(session: SimSession, truth: dict, polygon) -> dict:
    """The floor polygon of the space the wearer is in, for one frame."""
    poly = np.asarray(polygon, dtype=np.float64) if polygon is not None else np.zeros((0, 2))
    space = session.building.space_at(np.asarray(truth["position"]))
    floor_z = getattr(space, "floor_z", None)
    return {
        "frame": truth["frame"],
        "t_ns": truth["t_ns"],
        "place": truth["place"],
        "space": getattr(space, "id", -1),
        "floor_z": None if floor_z is None else float(floor_z),
        "floor_polygon": np.round(poly, 6).tolist(),
    }


#: the header comment of the data set's trajectory.tum
TUM_HEADER = (
    "# timestamp tx ty tz qx qy qz qw (TUM; camera to world; metres)\n"
    "# time: the walk's time base (frames/timestamps.txt, the .mcap session's log time), s\n"
)


def tum_line(truth: dict) -> str:
    """``timestamp tx ty tz qx qy qz qw`` of one frame (TUM RGB-D format, time exact to 1 ns)."""
    w, x, y, z = truth["orientation"]
    tx, ty, tz = truth["position"]
    t = seconds_text(truth["t_ns"])
    return f"{t} {tx:.9f} {ty:.9f} {tz:.9f} {x:.9f} {y:.9f} {z:.9f} {w:.9f}"


def timestamps_line(t_ns: int, name: str) -> str:
    """One ``frames/timestamps.txt`` line: ``TIMESTAMP FILENAME`` (s, exact to 1 ns)."""
    return f"{seconds_text(t_ns)} {name}"


class _WalkDevice(Device):
    """Base of the writers' sources: one session's samples on the walk's clock (t = walk ns),
    unpaced (the writers read as fast as they write), ending with the walk."""

    realtime = False

    def __init__(self, session: SimSession) -> None:
        super().__init__()
        self.session = session
        self.uri = f"sim-writer:{type(self).__name__}"
        self._next = 0

    def _open(self) -> None:
        self._next = 0

    def _close(self) -> None:
        pass


class _WalkCamera(_WalkDevice):
    """The frames of ``view``, rendered with their ground truth; :meth:`result` gives it."""

    def __init__(self, session: SimSession, view: SimView, noise: float) -> None:
        super().__init__(session)
        self.view, self.noise = view, noise
        self._results: dict[int, Any] = {}

    def _read(self, timeout: float | None) -> Frame:
        k = self._next
        if k >= self.session.walk.n_frames:
            raise EOFError("end of the simulated walk")
        exposure = self.session.options.exposure
        res = self.view.render(k, self.noise, exposure_s=exposure)
        self._results[k] = res
        self._next += 1
        t = int(self.session.walk.frame_t_ns[k])
        return Frame(np.ascontiguousarray(res.image), k, t, t, exposure)

    def result(self, seq: int):
        """The :class:`sim.render.RenderResult` of frame ``seq`` (once: it is let go)."""
        return self._results.pop(seq)


class _WalkImu(_WalkDevice):
    def _read(self, timeout: float | None) -> ImuSample:
        imu, i = self.session.imu, self._next
        if i >= len(imu):
            raise EOFError("end of the simulated walk")
        self._next += 1
        t = int(imu.t_ns[i])
        return ImuSample(tuple(imu.gyro[i].tolist()), tuple(imu.accel[i].tolist()), t, t)


class _WalkGps(_WalkDevice):
    def _read(self, timeout: float | None) -> GpsFix:
        from hal.gps.sim import epoch_fix

        gps, j = self.session.gps, self._next
        if j >= len(gps):
            raise EOFError("end of the simulated walk")
        self._next += 1
        return epoch_fix(gps[j], gps[j].t_ns)


def walk_stream(session: SimSession, view: SimView, noise: float) -> tuple[SensorStream, Any]:
    """The session's frames (rendered with truth), IMU and GPS as one lossless
    :class:`hal.stream.SensorStream` on the walk's clock, and its camera (for
    ``camera.result(seq)``)."""
    camera = _WalkCamera(session, view, noise)
    devices = {"camera": camera, "imu": _WalkImu(session), "gps": _WalkGps(session)}
    for device in devices.values():
        device.open()
    return SensorStream(**devices, live=False), camera


def _prepare_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise ValueError(f"sim --out {out}: exists and is not a directory")
    if out.is_dir() and any(out.iterdir()):
        raise ValueError(f"sim --out {out}: directory is not empty (choose a new one)")
    (out / "frames").mkdir(parents=True, exist_ok=True)
    (out / "range").mkdir(exist_ok=True)


IMU_CSV_HEADER = "t_ns,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n"


def imu_csv_row(t_ns: int, g, a) -> str:
    """One ``imu.csv`` row: t_ns, then gyro (rad/s) and accel (m/s^2) x y z."""
    return f"{t_ns},{g[0]:.9g},{g[1]:.9g},{g[2]:.9g},{a[0]:.9g},{a[1]:.9g},{a[2]:.9g}\n"


def write_imu_csv(session: SimSession, path: Path) -> None:
    """``imu.csv``: header, then t_ns and the six measured values per 200 Hz sample."""
    imu = session.imu
    with open(path, "w", newline="\n") as f:
        f.write(IMU_CSV_HEADER)
        for t, g, a in zip(imu.t_ns.tolist(), imu.gyro.tolist(), imu.accel.tolist(), strict=True):
            f.write(imu_csv_row(t, g, a))


def write_dataset(
    session: SimSession,
    out: str | os.PathLike,
    *,
    view: SimView | None = None,
    noise: float | None = None,
    progress: Progress | None = None,
) -> dict:
    """Render every frame of ``session`` and write the data set folder ``out``.

    Parameters
    ----------
    session
        The simulated session.
    out
        Folder to create (must not exist or be empty).
    view
        Camera view (default: the session options' camera, size and visit).
    noise
        Image noise sigma, gray levels (default: the session options').
    progress
        Called with the number of frames done after each frame.

    Returns
    -------
    dict
        Summary: frames, places (counts), duration_s, imu_samples, gps_epochs, gps_fixes, paths.

    Raises
    ------
    ValueError
        ``out`` exists and is not an empty directory.
    OSError
        A file could not be written.
    """
    from hal.calibration import save_calibration

    out = Path(out)
    view = view or session.view()
    noise = session.options.noise if noise is None else float(noise)
    _prepare_out(out)
    save_calibration(view.calibration, out / "calibration.toml")
    meta = session.metadata()
    meta.update(camera=view.camera, size=list(view.size), visit=view.visit, noise=noise)
    meta["R_bc"] = view.R_bc.tolist()
    meta["imu_truth"] = session.imu_truth(view.camera).to_dict()
    (out / "meta.json").write_text(json.dumps(_jsonable(meta), indent=2, sort_keys=True) + "\n")
    (out / "README").write_text(README_TEXT)
    places: Counter[str] = Counter()
    stream, camera = walk_stream(session, view, noise)
    with (
        stream,
        open(out / "truth.jsonl", "w") as f_truth,
        open(out / "trajectory.tum", "w") as f_tum,
        open(out / "frames" / "timestamps.txt", "w") as f_times,
        open(out / "lines.jsonl", "w") as f_lines,
        open(out / "layout.jsonl", "w") as f_layout,
        open(out / "imu.csv", "w", newline="\n") as f_imu,
        open(out / "gps.nmea", "w", newline="") as f_gps,
    ):
        f_tum.write(TUM_HEADER)
        f_times.write("# TIMESTAMP FILENAME: the frame's walk time (s) and its image\n")
        f_imu.write(IMU_CSV_HEADER)
        for sample in stream:
            if isinstance(sample, ImuSample):
                f_imu.write(imu_csv_row(sample.t_device_ns, sample.gyro, sample.accel))
                continue
            if isinstance(sample, GpsFix):
                f_gps.write("".join(line + "\r\n" for line in sample.sentences))
                continue
            k = sample.seq
            truth = view.truth(k)
            res = camera.result(k)
            name = f"{k:06d}"
            if not cv2.imwrite(str(out / "frames" / f"{name}.png"), sample.image):
                raise OSError(f"cannot write {out / 'frames' / (name + '.png')}")
            f_times.write(timestamps_line(truth["t_ns"], f"{name}.png") + "\n")
            np.save(out / "range" / f"{name}.npy", np.ascontiguousarray(res.range, np.float32))
            f_truth.write(json.dumps(truth) + "\n")
            f_tum.write(tum_line(truth) + "\n")
            lines = [line_record(li) for li in res.lines]
            f_lines.write(json.dumps({"frame": k, "t_ns": truth["t_ns"], "lines": lines}) + "\n")
            f_layout.write(json.dumps(layout_record(session, truth, res.floor_polygon)) + "\n")
            places[truth["place"]] += 1
            if progress is not None:
                progress(k + 1)
    names = ("frames", "frames/timestamps.txt", "range", "calibration.toml", "truth.jsonl")
    names += ("trajectory.tum", "lines.jsonl", "layout.jsonl", "imu.csv", "gps.nmea", "meta.json")
    names += ("README",)
    return {
        "out": str(out),
        "frames": session.walk.n_frames,
        "places": dict(places),
        "duration_s": round(session.t_end, 3),
        "imu_samples": len(session.imu),
        "gps_epochs": len(session.gps),
        "gps_fixes": sum(ep.lat is not None for ep in session.gps),
        "paths": {name: str(out / name) for name in names},
    }


def write_mcap(
    session: SimSession,
    path: str | os.PathLike,
    *,
    view: SimView | None = None,
    noise: float | None = None,
    progress: Progress | None = None,
    include_range: bool = True,
) -> dict:
    """Write ``session`` as one MCAP recording (:class:`hal.recording.writer.SessionWriter`).

    Sensor messages are those the ``sim:`` backends yield (log time = walk time, ns; device time
    beside it); the truth goes, with its frame's log time and stamp, on JSON channels
    ``/truth/pose`` (t_ns, position, orientation, camera_height, place), ``/truth/place``,
    ``/truth/lines``, ``/truth/layout`` and, unless ``include_range`` is False, ``/truth/range``
    (width, height, dtype float32, little-endian bytes in base64).

    Returns
    -------
    dict
        Summary as :func:`write_dataset`'s.

    Raises
    ------
    ValueError
        ``path`` exists (a recorded session is never overwritten, as ``omnihelm record`` does
        without ``--force``; the data set folder must not exist or be empty either).
    """
    from hal.recording.writer import SessionWriter

    if Path(path).exists():
        raise ValueError(f"sim --out {path}: exists (choose a new name)")
    view = view or session.view()
    noise = session.options.noise if noise is None else float(noise)
    meta = session.metadata()
    meta.update(camera=view.camera, size=list(view.size), visit=view.visit, noise=noise)
    meta["R_bc"] = view.R_bc.tolist()
    meta["imu_truth"] = session.imu_truth(view.camera).to_dict()
    meta["source"] = "omnihelm sim"
    imu, gps = session.imu, session.gps
    places: Counter[str] = Counter()
    stream, camera = walk_stream(session, view, noise)
    with stream, SessionWriter(path, calibration=view.calibration, device=_jsonable(meta)) as w:
        done = 0
        for sample in stream:  # in time order; on a tie the IMU, the GPS, then the frame
            if isinstance(sample, ImuSample):
                w.write_imu(sample)
                continue
            if isinstance(sample, GpsFix):
                w.write_gps(sample)
                continue
            i, t_ns = sample.seq, sample.t_host_ns
            truth = view.truth(i)
            res = camera.result(i)
            w.write_frame(sample)
            w.write_json("/truth/pose", t_ns, truth, frame=sample)
            w.write_json("/truth/place", t_ns, {"frame": i, "place": truth["place"]}, frame=sample)
            lines = [line_record(li) for li in res.lines]
            w.write_json("/truth/lines", t_ns, {"frame": i, "lines": lines}, frame=sample)
            w.write_json(
                "/truth/layout",
                t_ns,
                layout_record(session, truth, res.floor_polygon),
                frame=sample,
            )
            if include_range:
                rng = np.ascontiguousarray(res.range, dtype="<f4")
                data = base64.b64encode(rng.tobytes()).decode("ascii")
                w.write_json(
                    "/truth/range",
                    t_ns,
                    {
                        "frame": i,
                        "width": rng.shape[1],
                        "height": rng.shape[0],
                        "dtype": "<f4",
                        "data": data,
                    },
                    frame=sample,
                )
            places[truth["place"]] += 1
            done += 1
            if progress is not None:
                progress(done)
    return {
        "out": str(path),
        "paths": {"session": str(path)},
        "frames": session.walk.n_frames,
        "places": dict(places),
        "duration_s": round(session.t_end, 3),
        "imu_samples": len(imu),
        "gps_epochs": len(gps),
        "gps_fixes": sum(ep.lat is not None for ep in gps),
    }
