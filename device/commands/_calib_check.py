"""``omnihelm calib check``: a calibration's health on a recorded walk.

Usage::

    omnihelm calib check SESSION.mcap --calib FILE [--every K] [--json]

Three checks, each with its bound (exit 1 when one fails, 0 when all that could run passed):

- **lines**: the frames' lines (every ``K``-th frame, 30) straight on the sphere: the RMS angle of
  their points to their great circles (lines spanning 15 degrees or more, refitted), at most
  :data:`LINES_BOUND_DEG`;
- **gyro**: the gyro-vision rotation agreement: vision-only odometry's rates against the gyro's
  after the calibration's ``[imu]`` rotation and time offset (the bias fitted), RMS at most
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

#: lines: RMS angle to their great circles, degrees (simulated 640x480 frames through the right
#: calibration: 0.28)
LINES_BOUND_DEG = 0.5
#: gyro: RMS of vision's rate minus the calibrated gyro's, deg/s (the simulated head turn with the
#: MPU-6050 through the right calibration: 2.6; with the rotation 3 degrees off: 5.6)
GYRO_BOUND_DEG_S = 4.0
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
        ls = extract_lines(image, table, LineConfig())
        for i in range(len(ls)):
            if ls.arcs[i] < math.radians(MIN_ARC_DEG):
                continue
            b = ls.line_bearings(i)
            n = np.linalg.svd(b, full_matrices=False)[2][-1]  # its great circle's normal
            a = np.degrees(np.arcsin(np.clip(np.abs(b @ n), 0.0, 1.0)))
            sq += float(a @ a)
            n_points += len(a)
            n_lines += 1
    if not n_lines:
        return {"value": None, "passed": False, "note": "no line of 15 degrees or more found"}
    rms = math.sqrt(sq / n_points)
    return {"value": rms, "passed": rms <= LINES_BOUND_DEG, "lines": n_lines, "points": n_points}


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


def run(args: argparse.Namespace) -> int:
    from device.commands._calib_imu import SessionData, vision_rates
    from hal.calibration import load_calibration
    from pipeline.calibration.imu import rate_agreement

    if args.every < 1:
        raise ValueError(f"--every {args.every}: expected a frame step >= 1")
    calib = load_calibration(args.calib)
    data = SessionData(args.session)
    kept: list = []
    rates, n_frames = vision_rates(data, calib, args.every, kept)
    images = [im for _, im in kept]
    checks: dict[str, dict] = {}
    checks["lines"] = _lines(images, calib) | {"bound": LINES_BOUND_DEG, "unit": "deg"}
    gyro: dict
    if calib.imu is None:
        gyro = {"value": None, "passed": None, "note": "skipped: the calibration has no [imu]"}
    else:
        try:
            gyro_t, g = data.imu()
        except ValueError as exc:
            gyro = {"value": None, "passed": None, "note": f"skipped: {exc}"}
        else:
            ag = rate_agreement(rates, gyro_t, g, calib.imu.rotation, calib.imu.time_offset_s)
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
            what = {
                "lines": f"RMS {c['value']:.3f} deg to great circles ({c['lines']} lines)",
                "gyro": f"RMS {c['value']:.2f} deg/s vision against the calibrated gyro",
                "ring": f"centre {c['value']:.2f} px off, r_max {100 * c['radius_rel']:.1f} % off",
            }[name]
            bound = f"bound {c['bound']:g} {c['unit']}"
            if name == "ring":
                bound += f", {100 * RING_RADIUS_BOUND:g} %"
            print(f"  {name:<6} {verdict}  {what} ({bound})")
    return 1 if failed else 0
