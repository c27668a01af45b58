"""``omnihelm odometry``: the camera's trajectory from recorded frames (and the IMU's gyro).

    omnihelm odometry SOURCE [--calib FILE] [--camera-height H] [--imu URI] [--no-imu]
                     --out TRAJ.tum [--json]

SOURCE is a folder of frames (name order, or its ``timestamps.txt`` of ``TIMESTAMP FILENAME``
lines in seconds, as the HAL's ``file:`` backend reads it), a recorded MCAP session (its IMU is
used unless ``--no-imu``) or any camera URI of the HAL (``sim:?...&rate=0``, ``file:///...``).
Paths are read as fast as possible. ``--calib`` may be left out where the source carries its
calibration (sessions, the simulator). The gyro is used when the calibration has camera-IMU
extrinsics (``[imu]``); its samples come from ``--imu URI`` or the session.

``TRAJ.tum``: one ``timestamp tx ty tz qx qy qz qw`` line per frame (the first camera frame is the
world frame; metres, or the unit of ``--camera-height``), after a header comment saying the time
base: the stream's, in seconds: a session's recorded log time (as ``omnihelm replay
--trajectory`` writes), a folder's ``timestamps.txt`` times or a video's presentation times (the
source's own axis, which the stream only shifts onto the host clock), else the time from the
first frame (a folder without list: at ``fps``), or the host clock of a live or ``sim:`` camera. A
pose vision did not measure (too few matches or inliers: carried on by the gyro's rotation, or
the last rotation, and the last velocity) follows a ``# unmeasured: ...`` comment line.
``--json`` prints ``{"frames", "poses", "seen", "unmeasured": [frame index, ...], "imu",
"ms_per_frame": {part: median ms}, "out"}`` (the first frame, the world frame, is neither seen
nor unmeasured); a progress bar goes to a terminal otherwise.

The frames go through the helmet's front end (:class:`pipeline.frontend.FrontEnd`: the
calibration's tables and ``[imu]``, its gravity estimate), as ``omnihelm run`` drives them.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

import numpy as np

from device.commands._common import print_json


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "odometry",
        description="Visual odometry (MI/CC matches, essential matrix on the sphere, gyro "
        "fusion, metric scale from the camera's height above the floor) over a folder of "
        "frames, a recorded session or any camera URI; writes a TUM trajectory.",
    )
    p.add_argument("source", metavar="SOURCE", help="folder of frames, session.mcap or URI")
    p.add_argument("--calib", metavar="FILE", help="calibration (default: the source's own)")
    p.add_argument(
        "--camera-height",
        type=float,
        metavar="H",
        help="camera above the floor (default 1.75 m); the trajectory is in its unit",
    )
    p.add_argument("--imu", metavar="URI", help="IMU source (file:///imu.csv, a session, sim:)")
    p.add_argument("--no-imu", action="store_true", help="vision only, even if there is an IMU")
    p.add_argument("--out", metavar="TRAJ.tum", required=True, help="trajectory file to write")
    p.add_argument("--json", action="store_true", help="print a summary as JSON")
    p.set_defaults(func=run)


def _source_uri(source: str) -> str:
    """A path becomes an unpaced ``file:`` URI; a URI is kept."""
    path = Path(source)
    if path.exists():
        if path.is_dir() and not any(path.iterdir()):
            raise ValueError(f"{source}: the folder is empty (expected image files)")
        return f"file://{path.resolve()}?rate=0"
    if ":" in source.split("/")[0]:
        return source
    raise ValueError(f"{source}: no such file or folder (expected frames, a session or a URI)")


def _calibration(args: argparse.Namespace, camera):
    from hal.calibration import load_calibration

    if args.calib:
        return load_calibration(args.calib)
    calib = getattr(camera, "calibration", None)
    if calib is None:
        raise ValueError(f"{args.source}: the source carries no calibration: give --calib FILE")
    return calib


def _tum_times(clocked: bool, t_host: list[int], t_own: list[int | None]) -> tuple[np.ndarray, str]:
    """(N,) ns of the trajectory and the header's name of their time base.

    A clocked source (a session, a live or ``sim:`` camera) is on the stream's timebase already;
    a file source without a host clock is put on it by an offset only (``hal.stream`` anchors
    it), so its own axis, the list's times or a video's PTS, is written instead.
    """
    if clocked:
        return np.array(
            t_host, dtype=np.int64
        ), "the stream's timebase (t_host_ns: a session's log time)"
    if all(t is not None for t in t_own):
        return np.array(t_own, dtype=np.int64), "the source's own (timestamps.txt or video PTS)"
    t = np.array(t_host, dtype=np.int64)
    return t - t[0], "from the first frame (no timestamps.txt: at the folder's fps)"


def run(args: argparse.Namespace) -> int:
    from hal.camera import open_camera
    from hal.errors import DeviceInitError, DeviceIOError
    from hal.imu import open_imu
    from hal.stream import SensorStream
    from pipeline.frontend import FrontEnd
    from pipeline.geometry import format_tum
    from pipeline.settings import StageSettings

    if args.camera_height is not None and not (
        args.camera_height > 0 and math.isfinite(args.camera_height)
    ):
        raise ValueError(f"--camera-height {args.camera_height}: expected a positive number")
    if args.imu and args.no_imu:
        raise ValueError("--imu and --no-imu: give one of them")
    out = Path(args.out)
    if out.is_dir():
        raise ValueError(f"--out {args.out}: is a folder (expected a file name)")
    if not out.parent.is_dir():
        raise ValueError(f"--out {args.out}: no such folder {out.parent}")
    uri = _source_uri(args.source)
    is_session = uri.split("?")[0].lower().endswith(".mcap")
    camera = open_camera(uri)
    try:
        camera.open()
    except DeviceInitError as exc:
        if uri.startswith("file:"):  # a folder without images, a list naming none...
            raise ValueError(str(exc)) from None
        raise
    imu = None
    try:
        calib = _calibration(args, camera)
        extr = getattr(calib, "imu", None)
        imu_uri = args.imu or (uri if is_session and not args.no_imu else None)
        if imu_uri and not args.no_imu:
            if extr is None:
                raise ValueError(
                    f"{args.calib or args.source}: the calibration has no camera-IMU "
                    "extrinsics ([imu]): add them or give --no-imu"
                )
            imu = open_imu(imu_uri)
            imu.open()
        settings = StageSettings()
        if args.camera_height is not None:
            settings = StageSettings(camera_height=args.camera_height)
        fe = FrontEnd(calib, settings, use_imu=imu is not None)
        w, h = fe.camera.size
        stream = SensorStream(camera, imu)
        poses, times, own, seen, unmeasured = [], [], [], 0, []
        timings: list[dict[str, float]] = []
        bar = None
        if not args.json and sys.stderr.isatty():
            from tqdm import tqdm

            bar = tqdm(unit="frame", file=sys.stderr)
        try:
            for k, bundle in enumerate(stream.frames()):
                image = bundle.frame.image
                if image.shape != (h, w):
                    what = "the calibration's" if k == 0 else "the first frame's"
                    raise ValueError(
                        f"{args.source}: frame {k} is {image.shape[1]}x{image.shape[0]}, "
                        f"expected {what} {w}x{h}"
                    )
                t = bundle.frame.t_host_ns
                if times and t <= times[-1]:
                    raise ValueError(f"{args.source}: frame {k} is not later than frame {k - 1}")
                own.append(bundle.frame.t_device_ns)
                res = fe.odometry(fe.prepare(image, t, bundle.imu, bundle.frame.seq))
                poses.append(res.pose)
                times.append(t)
                seen += int(res.ok)
                if k:
                    timings.append(res.timings)
                    if not res.ok:
                        unmeasured.append(k)
                if bar is not None:
                    bar.update(1)
        except DeviceIOError as exc:
            if uri.startswith("file:"):  # an unreadable image, or one of another size
                raise ValueError(str(exc)) from None
            raise
        finally:
            if bar is not None:
                bar.close()
            faults = dict(stream.faults)
    finally:
        camera.close()
        if imu is not None:
            imu.close()
    if "camera" in faults:
        if uri.startswith("file:"):
            raise ValueError(faults["camera"])
        from hal.errors import HalError

        raise HalError(faults["camera"])
    if not poses:
        raise ValueError(f"{args.source}: no frame could be read")
    tum_times, base = _tum_times(getattr(camera, "clocked", True), times, own)
    tmp = out.with_name(out.name + ".part")
    gap = "gyro's" if imu is not None else "last"
    notes = [
        f"unmeasured: too few matches or inliers, carried on by the {gap} rotation and the "
        "last velocity"
        if k in set(unmeasured)
        else None
        for k in range(len(poses))
    ]
    notes[0] = "the world frame: the first camera frame"
    header = f"timestamp tx ty tz qx qy qz qw (TUM)\ntime: {base}, s"
    tmp.write_text(format_tum(tum_times, np.array(poses), notes, header=header))
    os.replace(tmp, out)
    if args.json:
        parts = ("points", "matching", "pose", "scale", "total")
        print_json(
            {
                "frames": len(poses),
                "poses": len(poses),
                "seen": seen,
                "unmeasured": unmeasured,
                "imu": imu is not None,
                "ms_per_frame": {
                    p: (round(float(np.median([t[p] for t in timings])), 3) if timings else None)
                    for p in parts
                },
                "out": str(out),
            }
        )
    return 0
