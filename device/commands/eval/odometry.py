"""``omnihelm eval odometry``: ATE, RPE and heading error on a simulated route, with the IMU
(the simulated MPU-6050, turn-on bias included) and vision only, in one run.

    omnihelm eval odometry [--building SEED] [--distance M] [--fps F] [--camera omni|pinhole]
                           [--noise SIGMA] [--json]

The default walks 60 m (a few minutes); ``--distance 200`` is the issue's 200 m route. The
odometry runs through the helmet's front end with the configuration's ``[pipeline]
camera_height`` (as ``omnihelm run`` does). The computation is :mod:`pipeline.eval.odometry`;
this module prints its table.
"""

from __future__ import annotations

import argparse
import sys

from device.commands._common import print_json


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "odometry",
        help="trajectory errors of the odometry on a simulated route, with and without IMU",
        description="Render a simulated route and run the odometry on it twice (with the "
        "simulated MPU-6050's gyro, and vision only): ATE after rigid alignment (no scale "
        "fix), RPE per metre, final heading error, ms per frame.",
    )
    p.add_argument("--building", type=int, default=1, metavar="SEED", help="building (1)")
    p.add_argument("--distance", type=float, default=60.0, metavar="M", help="metres (60)")
    p.add_argument("--fps", type=float, default=10.0, metavar="F", help="frame rate (10)")
    p.add_argument("--camera", choices=("omni", "pinhole"), default="omni", help="camera (omni)")
    p.add_argument("--noise", type=float, default=0.0, metavar="SIGMA", help="image noise (0)")
    p.add_argument(
        "--rig-mask",
        metavar="PNG",
        help="the rig's mask (omnihelm calib mask on a simulated 640x480 walk) as the "
        "calibration's [mirror] rig_mask (none)",
    )
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from device.commands._common import rig_mask_option
    from device.config import load_config
    from pipeline.eval.odometry import OdometryEvalConfig, format_table
    from pipeline.eval.odometry import run as run_eval

    if not args.distance > 0:
        raise ValueError(f"--distance {args.distance}: expected a positive number of metres")
    if not args.fps > 0:
        raise ValueError(f"--fps {args.fps}: expected a positive frame rate")
    if not 0 <= args.noise <= 255:
        raise ValueError(f"--noise {args.noise}: expected a sigma in gray levels (0..255)")
    config = OdometryEvalConfig(
        building=args.building,
        distance=args.distance,
        fps=args.fps,
        camera=args.camera,
        noise=args.noise,
        camera_height=load_config().pipeline.camera_height,
        rig_mask=rig_mask_option(args.rig_mask, OdometryEvalConfig().size),
    )
    bar = None
    progress = None
    if not args.json and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(unit="frame", file=sys.stderr)

        def progress(k: int, n: int) -> None:
            bar.total = n
            bar.update(k - bar.n)

    try:
        summary = run_eval(config, progress)
    finally:
        if bar is not None:
            bar.close()
    if args.json:
        print_json(summary)
    else:
        print(format_table(summary))
    return 0
