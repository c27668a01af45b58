"""``omnihelm calib imu``: the camera-IMU rotation and time offset from a recorded head turn.

Usage::

    omnihelm calib imu SESSION.mcap --calib FILE [--out FILE] [--json]

SESSION is a recorded (or simulated: ``omnihelm sim --walk head-turn``) session of 30 s of turning
the head about all three axes in a textured place; ``--calib`` the camera's calibration (its
``[imu]``, if any, is replaced; its translation is kept: a head turn does not see the lever arm).
The camera's rates come from the vision-only odometry of the frames, the gyro's from the
session's IMU (:mod:`pipeline.calibration.imu`). ``--out FILE`` writes the calibration with the
found ``[imu]`` table (``rotation``, ``time_offset_s``: IMU time = camera time + offset); without
it the table is printed to paste. The uncertainty is printed beside: the standard deviation of the
rotation's angle (degrees) and of the offset (ms). A motion that does not turn about every axis
is refused (exit 2) with the spread about the least-turned axis, deg/s. ``--json`` prints
``{"imu": {...}, "uncertainty": {...}, "excitation_deg_s", ..., "written"}``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from device.commands._common import print_json


def register(sub) -> None:
    """Add ``calib imu`` to the ``calib`` subcommands."""
    p = sub.add_parser(
        "imu",
        help="camera-IMU rotation and time offset from a recorded head turn",
        description="Find the camera-IMU rotation and time offset (and the gyro bias) from a "
        "recorded head turn: vision's rotation rates against the gyro's; write the calibration "
        "with its [imu] table and print the uncertainty.",
    )
    p.add_argument("session", metavar="SESSION", help="recorded session (.mcap) of a head turn")
    p.add_argument("--calib", metavar="FILE", required=True, help="the camera's calibration")
    p.add_argument("--out", metavar="FILE", help="write the calibration with the [imu] found")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


class SessionData:
    """A session's frames (read lazily, in order) and all its IMU samples.

    Parameters
    ----------
    path
        The ``.mcap`` session.

    Raises
    ------
    ValueError
        No such file, not a session, or no IMU samples.
    """

    def __init__(self, path: str) -> None:
        p = Path(path)
        if not p.is_file():
            raise ValueError(f"{path}: no such session file")
        if p.suffix.lower() != ".mcap":
            raise ValueError(f"{path}: expected a recorded session (.mcap)")
        self.path = path
        self.uri = f"file://{p.resolve()}?rate=0"

    def imu(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t_ns (K,) int64, gyro (K, 3) rad/s)`` of every IMU sample (host clock), in order.

        Raises
        ------
        ValueError
            The session has no IMU samples.
        """
        from hal.imu import open_imu

        dev = open_imu(self.uri)
        dev.open()
        try:
            rows = [(s.t_host_ns, *s.gyro) for s in dev]
        finally:
            dev.close()
        if len(rows) < 2:
            raise ValueError(f"{self.path}: the session has no IMU samples (expected its gyro)")
        a = np.array(rows, dtype=np.float64)
        t = np.array([r[0] for r in rows], dtype=np.int64)
        order = np.argsort(t, kind="stable")
        return t[order], a[order, 1:]

    def frames(self, size: tuple[int, int], keep_every: int = 0, kept: list | None = None):
        """Yield ``(image, t_ns)`` of every frame (host clock); every ``keep_every``-th frame
        (0: none) is also appended to ``kept`` as ``(k, image)``.

        Raises
        ------
        ValueError
            A frame that is not of ``size`` (the calibration's).
        """
        from hal.camera import open_camera

        cam = open_camera(self.uri)
        cam.open()
        w, h = size
        try:
            for k, frame in enumerate(cam):
                image = frame.image
                if image.ndim == 3:
                    import cv2

                    image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
                if image.shape != (h, w):
                    raise ValueError(
                        f"{self.path}: frame {k} is {image.shape[1]}x{image.shape[0]}, the "
                        f"calibration is for {w}x{h}"
                    )
                if keep_every and kept is not None and k % keep_every == 0:
                    kept.append((k, image))
                yield image, int(frame.t_host_ns)
        finally:
            cam.close()


def vision_rotations(data: SessionData, calib, keep_every: int = 0, kept: list | None = None):
    """The vision-only odometry's ``(t_ns, R_wc, ok)`` over the session's frames
    (:func:`pipeline.calibration.imu.vision_rotations`)."""
    from pipeline.calibration.imu import vision_rotations as rotations

    t, R, ok = rotations(data.frames(calib.size, keep_every, kept), calib)
    if len(t) < 2:
        raise ValueError(f"{data.path}: the session has {len(t)} frame(s) (expected a head turn)")
    return t, R, ok


def _angle_deg(R: np.ndarray) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, (float(np.trace(R)) - 1.0) / 2.0))))


def run(args: argparse.Namespace) -> int:
    from hal.calibration import load_calibration, save_calibration
    from pipeline.calibration.imu import calibrate_imu, camera_rates

    calib = load_calibration(args.calib)
    if args.out:
        out = Path(args.out)
        if out.is_dir() or not out.parent.is_dir():
            raise ValueError(f"--out {args.out}: expected a file in an existing folder")
    data = SessionData(args.session)
    gyro_t, gyro = data.imu()
    t, R_wc, ok = vision_rotations(data, calib)
    rates, n_frames = camera_rates(t, R_wc, ok), len(t)
    result = calibrate_imu(rates, gyro_t, gyro)
    translation = calib.imu.translation if calib.imu is not None else np.zeros(3)
    extr = result.extrinsics(translation)
    new = calib.with_imu(extr)
    if args.out:
        save_calibration(new, args.out)
    changed = None if calib.imu is None else _angle_deg(calib.imu.rotation.T @ extr.rotation)
    if args.json:
        doc = result.to_dict()
        print_json(
            {
                "imu": extr.to_dict() | {"time_offset_s": extr.time_offset_s},
                "uncertainty": {
                    "rotation_std_deg": doc.pop("rotation_std_deg"),
                    "offset_std_ms": doc.pop("offset_std_ms"),
                },
                **{k: v for k, v in doc.items() if k not in ("rotation", "time_offset_s")},
                "frames": n_frames,
                "rotation_change_deg": changed,
                "written": args.out,
            }
        )
        return 0
    print(
        f"{args.session}: {n_frames} frames, {result.intervals} intervals with vision's "
        f"rotation ({result.inliers} within the loss), turning spread "
        + ", ".join(f"{v:.0f}" for v in result.excitation_deg_s)
        + " deg/s"
    )
    print(
        f"  time offset   {1e3 * result.time_offset_s:+.2f} ms +- {result.offset_std_ms:.2f} ms "
        f"(IMU time = camera time + offset; cross-correlation {1e3 * result.offset_xcorr_s:+.2f}"
        f" ms, r = {result.correlation:.3f})"
    )
    print(f"  rotation      +- {result.rotation_std_deg:.3f} deg (v_cam = R v_imu)")
    if changed is not None:
        print(f"                {changed:.2f} deg from {args.calib}'s")
    bias = ", ".join(f"{v:+.3f}" for v in result.gyro_bias / (math.pi / 180))
    print(f"  gyro bias     [{bias}] deg/s; residual RMS {result.residual_rms_deg_s:.2f} deg/s")
    from hal.calibration.toml import format_toml

    # the [imu] table as the calibration's own writer spells it
    table = format_toml({"imu": new.to_toml_dict()["imu"]})
    if args.out:
        print(f"wrote {args.out} with its [imu] table")
    else:
        sys.stdout.write(table)
        print("(not written: give --out FILE)")
    return 0
