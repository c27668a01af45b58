"""``omnihelm calib check``: a calibration's health on a recorded walk.

Usage::

    omnihelm calib check SESSION.mcap --calib FILE [--every K] [--json]

Three checks, each with its bound (exit 1 when one fails, 0 when all that could run passed):

- **lines**: the frames' lines (every ``K``-th frame, 30) straight on the sphere: the RMS angle of
  their points to their great circles (lines spanning 15 degrees or more, refitted), degrees, at
  most :data:`LINES_BOUND_PX` times the median angular size of the ring's pixels;
- **gyro**: the gyro-vision rotation agreement: vision-only odometry's rotation over
  :data:`GYRO_WINDOW_S` windows against the gyro's (integrated, bias fitted) after the
  calibration's ``[imu]`` rotation and time offset, over the window's length, RMS at most
  :data:`GYRO_BOUND_DEG_S` (skipped without ``[imu]`` or IMU samples);
- **ring**: the mirror ring found on the frames against the calibration's ``[mirror]``: the
  centre within :data:`RING_CENTER_BOUND_PX`, the outer radius within :data:`RING_RADIUS_BOUND`
  (skipped without ``[mirror]``).

``--json`` prints ``{"checks": {name: {"value", "bound", "unit", "passed", ...}}, "passed"}``.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from device.commands._common import print_json

#: lines: RMS angle to their great circles, in the median angular size of the ring's pixels (the
#: bound is said in degrees: 0.36 degree per pixel on the simulator's 640x480 frames, 0.73 on
#: 320x240). The head turn's frames through the right calibration: 0.75 px (0.27 and 0.56
#: degree). The extraction's RANSAC splits a bent line into pieces that each fit, so on 640x480
#: a centre 20 px off, xi 0.6 for 1, the focal 15 % short or k1 0.3 gave 0.28, 0.23, 0.30, 0.25
#: degree: the bound catches lines that fit no great circle at all; the ring and the gyro catch
#: a wrong centre
LINES_BOUND_PX = 1.0
#: gyro: RMS of the rotation between vision's and the calibrated gyro's over a window, over its
#: length, deg/s (the simulated 30 s head turn with the MPU-6050, 640x480, through the
#: calibration ``calib imu`` found: 0.57; its rotation 1, 2, 3 degrees off: 0.93, 1.61, 2.35; its
#: offset 10 ms off: 1.95; 6 s at 320x240: 1.46, and 2.81 with 3 degrees off)
GYRO_BOUND_DEG_S = 2.0
#: gyro: the rotations are compared over windows of this length, s (vision's rotation error
#: weighs 1 / window on the rate, an error of the calibration's rotation about its angle times the
#: turning rate, which a longer window of a head turning back and forth averages away: 0.25 s,
#: 0.5 s, 1 s and 2 s gave the right calibration 0.87, 0.57, 0.39, 0.32 deg/s and one 3 degrees
#: off 2.62, 2.35, 1.97, 1.11)
GYRO_WINDOW_S = 0.5
#: ring: the found centre's distance from the calibration's, px
RING_CENTER_BOUND_PX = 3.0
#: ring: the outer radius's relative difference
RING_RADIUS_BOUND = 0.02
#: lines shorter than this arc are not measured, degrees (a short piece of a bent line fits a
#: great circle)
MIN_ARC_DEG = 15.0


def register(sub) -> None:
    """Add ``calib check`` to the ``calib`` subcommands."""
    p = sub.add_parser(
        "check",
        help="a calibration's health on a recorded walk (lines, gyro, ring)",
        description="Check a calibration on a recorded walk: lines straight on the sphere, the "
        "gyro-vision rotation agreement after its [imu], and the mirror ring on the frames; "
        "exit 1 when one fails.",
    )
    p.add_argument("session", metavar="SESSION", help="recorded session (.mcap)")
    p.add_argument("--calib", metavar="FILE", required=True, help="the calibration to check")
    p.add_argument(
        "--every", type=int, default=30, metavar="K", help="lines and ring on every K-th frame"
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


def _lines(images, calib) -> dict:
    from pipeline.lines import BearingTable, LineConfig, extract_lines

    table = BearingTable.from_calibration(calib)
    sq, n_points, n_lines = 0.0, 0, 0
    for image in images:
        # the camera's own pixels: the calibration's straightness at its finest
        ls = extract_lines(image, table, LineConfig(working_pixel_deg=0.0))
        for i in range(len(ls)):
            if ls.arcs[i] < math.radians(MIN_ARC_DEG):
                continue
            b = ls.line_bearings(i)
            n = np.linalg.svd(b, full_matrices=False)[2][-1]  # its great circle's normal
            a = np.degrees(np.arcsin(np.clip(np.abs(b @ n), 0.0, 1.0)))
            sq += float(a @ a)
            n_points += len(a)
            n_lines += 1
    bound = LINES_BOUND_PX * math.degrees(float(np.median(table.pixel_angle[table.valid])))
    if not n_lines:
        return {
            "value": None,
            "passed": False,
            "bound": bound,
            "note": "no line of 15 degrees or more found",
        }
    rms = math.sqrt(sq / n_points)
    return {
        "value": rms,
        "passed": rms <= bound,
        "bound": bound,
        "lines": n_lines,
        "points": n_points,
    }


def _ring(images, calib) -> dict:
    from hal.mirror_ring import NoMirrorError, estimate_mirror_ring

    if calib.mirror is None:
        return {"value": None, "passed": None, "note": "skipped: the calibration has no [mirror]"}
    (cx, cy), (_, r1) = calib.mirror.center, calib.mirror.radius
    dc, dr, refused = [], [], 0
    for image in images:
        try:
            est = estimate_mirror_ring(image, prior=(cx, cy))
        except NoMirrorError:
            refused += 1
            continue
        dc.append(math.hypot(est.center[0] - cx, est.center[1] - cy))
        dr.append(abs(est.radius[1] / r1 - 1.0))
    if not dc:
        return {"value": None, "passed": False, "note": f"no ring found on {refused} frames"}
    c, r = float(np.median(dc)), float(np.median(dr))
    return {
        "value": c,
        "radius_rel": r,
        "passed": c <= RING_CENTER_BOUND_PX and r <= RING_RADIUS_BOUND,
        "frames": len(dc),
        "refused": refused,
    }


def _describe(name: str, c: dict) -> str:
    """One check's line: its figure and its bound."""
    bound = f"bound {c['bound']:.3g} {c['unit']}"
    if name == "lines":
        return f"RMS {c['value']:.3f} deg to great circles ({c['lines']} lines; {bound})"
    if name == "gyro":
        return f"RMS {c['value']:.2f} deg/s vision against the calibrated gyro ({bound})"
    return (
        f"centre {c['value']:.2f} px off, r_max {100 * c['radius_rel']:.1f} % off ({bound}, "
        f"{100 * RING_RADIUS_BOUND:g} %)"
    )


def run(args: argparse.Namespace) -> int:
    from device.commands._calib_imu import SessionData, vision_rotations
    from hal.calibration import load_calibration
    from pipeline.calibration.imu import camera_rates, rate_agreement

    if args.every < 1:
        raise ValueError(f"--every {args.every}: expected a frame step >= 1")
    calib = load_calibration(args.calib)
    data = SessionData(args.session)
    kept: list = []
    t, R_wc, ok = vision_rotations(data, calib, args.every, kept)
    n_frames = len(t)
    rates = camera_rates(t, R_wc, ok)
    # frames GYRO_WINDOW_S apart (measured ones): vision's rotation noise weighs less on the
    # rate over a window, a rotation error of the calibration as much
    step = max(1, round(GYRO_WINDOW_S / (float(np.median(np.diff(t))) * 1e-9)))
    sel = np.flatnonzero(ok)[::step]
    window = (t[sel], R_wc[sel])
    images = [im for _, im in kept]
    checks: dict[str, dict] = {}
    checks["lines"] = _lines(images, calib) | {"unit": "deg"}
    gyro: dict
    if calib.imu is None:
        gyro = {"value": None, "passed": None, "note": "skipped: the calibration has no [imu]"}
    else:
        try:
            gyro_t, g = data.imu()
        except ValueError as exc:
            gyro = {"value": None, "passed": None, "note": f"skipped: {exc}"}
        else:
            ag = rate_agreement(
                rates, gyro_t, g, calib.imu.rotation, calib.imu.time_offset_s, window
            )
            gyro = {
                "value": ag.rms_deg_s,
                "median": ag.median_deg_s,
                "passed": ag.rms_deg_s <= GYRO_BOUND_DEG_S,
                "intervals": ag.intervals,
                "gyro_bias_deg_s": (ag.gyro_bias / (math.pi / 180)).tolist(),
            }
    checks["gyro"] = gyro | {"bound": GYRO_BOUND_DEG_S, "unit": "deg/s"}
    checks["ring"] = _ring(images, calib) | {
        "bound": RING_CENTER_BOUND_PX,
        "unit": "px",
        "radius_bound": RING_RADIUS_BOUND,
    }
    failed = [k for k, c in checks.items() if c["passed"] is False]
    if args.json:
        print_json({"checks": checks, "frames": n_frames, "passed": not failed})
    else:
        print(f"{args.calib} on {args.session} ({n_frames} frames):")
        for name, c in checks.items():
            verdict = {True: "pass", False: "FAIL", None: "skip"}[c["passed"]]
            if c["value"] is None:
                print(f"  {name:<6} {verdict}  {c.get('note', '')}")
                continue
            print(f"  {name:<6} {verdict}  {_describe(name, c)}")
    return 1 if failed else 0
