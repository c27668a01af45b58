"""``omnihelm sim``: simulate the helmet in a generated building and write a data set.

Usage::

    omnihelm sim --building SEED --walk route|rotation|pairs|head-turn --frames N
                 --camera omni|pinhole [--size WxH] [--noise SIGMA] [--exposure S]
                 [--visit K] [--fps F]
                 [--seed S] [--imu MODEL] [--imu-rotation ROLL PITCH YAW] [--imu-time-offset S]
                 [--out DIR | --out SESSION.mcap [--no-range]]
                 [--preview OUT.png [--preview-frame K]] [--json]

``--out DIR`` writes the folder described in :mod:`sim.dataset` (frames, range maps,
calibration, truth, TUM trajectory, lines, layout, IMU CSV, NMEA, README); ``--out X.mcap`` writes
the same session in the recording format with the truth on ``/truth/...`` channels. A progress
bar goes to stderr on runs of 20 frames or more (when stderr is a terminal). ``--json`` prints a
summary: frames, place counts, duration, IMU samples, GPS epochs and fixes, paths, seconds.
``--preview OUT.png`` draws one frame with its GT lines (coloured by direction class) and floor
polygon beside the storey's plan with the route (:mod:`sim.preview`).

``--walk head-turn`` (600 frames, 30 s at 20 fps) is the camera-IMU calibration's motion
(``omnihelm calib imu``); ``--imu-rotation`` mounts the IMU turned by roll, pitch, yaw degrees on
the helmet and ``--imu-time-offset`` stamps its samples late by S seconds (IMU time = camera time
+ offset); the truth is in the metadata (``imu_truth``), the session's calibration keeps the
nominal extrinsics.
"""

from __future__ import annotations

import argparse
import sys
import time

from device.commands._common import add_exposure_option, check_image_out, print_json


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sim",
        description="Simulate the helmet (camera, IMU, GPS) walking through a generated "
        "building; write a data set folder with ground truth, an MCAP session, or a preview.",
    )
    from sim.walk import WALK_KINDS

    p.add_argument("--building", type=int, default=0, metavar="SEED", help="building seed (0)")
    p.add_argument("--walk", choices=WALK_KINDS, default="route", help="kind of walk (route)")
    p.add_argument(
        "--frames",
        type=int,
        metavar="N",
        help="frames (route 300, rotation 36, pairs 100, head-turn 600)",
    )
    p.add_argument("--camera", choices=("omni", "pinhole"), default="omni", help="camera (omni)")
    p.add_argument("--size", type=_size, default=(640, 480), metavar="WxH", help="640x480")
    p.add_argument("--noise", type=float, default=0.0, metavar="SIGMA", help="image noise (0)")
    add_exposure_option(p)
    p.add_argument("--visit", type=int, default=0, metavar="K", help="visit: textures, lighting")
    p.add_argument(
        "--fps", type=float, metavar="F", help="frame rate (default: frames spread over the route)"
    )
    p.add_argument("--seed", type=int, metavar="S", help="route and sensor seed (building seed)")
    p.add_argument(
        "--imu",
        choices=("mpu6050", "mpu6050-calibrated", "perfect"),
        default="mpu6050",
        help="IMU error model (mpu6050: datasheet noise and turn-on bias)",
    )
    p.add_argument(
        "--imu-rotation",
        nargs=3,
        type=float,
        default=(0.0, 0.0, 0.0),
        metavar=("ROLL", "PITCH", "YAW"),
        help="the IMU mounted turned on the helmet, degrees (0 0 0)",
    )
    p.add_argument(
        "--imu-time-offset",
        type=float,
        default=0.0,
        metavar="S",
        help="IMU clock ahead of the camera's, s (IMU time = camera time + S; 0)",
    )
    p.add_argument("--out", metavar="DIR|FILE.mcap", help="data set folder or .mcap session")
    p.add_argument(
        "--preview",
        metavar="OUT.png",
        help="draw one frame with its GT lines and floor polygon beside the plan and route",
    )
    p.add_argument(
        "--preview-frame", type=int, default=0, metavar="K", help="frame of the preview (0)"
    )
    p.add_argument(
        "--no-range", action="store_true", help="MCAP only: leave out the /truth/range channel"
    )
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=run)


def _size(text: str) -> tuple[int, int]:
    from sim.session import parse_size

    try:
        return parse_size(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _progress(total: int):
    """A tqdm bar on stderr for long runs; returns (callback, close)."""
    if total < 20:
        return None, lambda: None
    from tqdm import tqdm

    bar = tqdm(total=total, unit="frame", file=sys.stderr, disable=None, leave=False)

    def update(done: int) -> None:
        bar.update(done - bar.n)

    return update, bar.close


def run(args: argparse.Namespace) -> int:
    from sim.session import SimOptions, SimSession

    if not args.out and not args.preview:
        raise ValueError("sim: give --out DIR, --out FILE.mcap or --preview OUT.png")
    check_image_out(args.preview, "--preview")
    options = SimOptions(
        building=args.building,
        walk=args.walk,
        frames=args.frames,
        fps=args.fps,
        seed=args.seed,
        camera=args.camera,
        size=tuple(args.size),
        noise=args.noise,
        exposure=args.exposure,
        visit=args.visit,
        imu=args.imu,
        imu_rotation=tuple(args.imu_rotation),
        imu_time_offset=args.imu_time_offset,
    )
    t0 = time.perf_counter()
    session = SimSession(options)
    n = session.walk.n_frames
    if args.preview and not 0 <= args.preview_frame < n:
        raise ValueError(f"sim: --preview-frame {args.preview_frame} is not a frame (0..{n - 1})")
    summary: dict = {"frames": n}
    if args.out:
        update, close = _progress(n)
        try:
            if str(args.out).lower().endswith(".mcap"):
                from sim.dataset import write_mcap

                summary = write_mcap(
                    session, args.out, progress=update, include_range=not args.no_range
                )
            else:
                from sim.dataset import write_dataset

                summary = write_dataset(session, args.out, progress=update)
        finally:
            close()
    if args.preview:
        summary["preview"] = str(_write_preview(session, args.preview, args.preview_frame))
    summary["seconds"] = round(time.perf_counter() - t0, 3)
    if args.out:
        summary["seconds_per_frame"] = round(summary["seconds"] / max(1, n), 4)
    if args.json:
        print_json(summary)
        return 0
    if args.out:
        places = ", ".join(f"{k} {v}" for k, v in sorted(summary["places"].items()))
        print(
            f"wrote {n} frames ({places}), {summary['imu_samples']} IMU samples, "
            f"{summary['gps_epochs']} GPS epochs ({summary['gps_fixes']} fixes) to "
            f"{summary['out']} in {summary['seconds']:.1f} s"
        )
    if args.preview:
        print(f"wrote preview of frame {args.preview_frame} to {summary['preview']}")
    return 0


def _write_preview(session, path: str, k: int):
    """The preview (sim.preview) of frame ``k``: GT lines, floor polygon, plan and route."""
    from sim.preview import write_preview
    from sim.routes import plan_route

    view = session.view()
    R_wc, t_wc = view.camera_pose(k)
    result = view.render(k, session.options.noise, exposure_s=session.options.exposure)
    route = plan_route(session.building, session.options.walk_seed)
    return write_preview(path, view.renderer, R_wc, t_wc, route=route, result=result)
