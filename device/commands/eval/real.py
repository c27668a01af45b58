"""``omnihelm eval real``: the shared real panoramas seen through helmet calibrations.

    omnihelm eval real [--json] [--plots DIR] [--quick] [--calibrations NAME ...]
                       [--no-simulator] [--noise SIGMA] [--yaw-blur DEG] [--data DIR]

The real panoramas of ``../shared/data/panoramas`` (17 of ZInD's, 13 rooms, and LGT-Net's 2: a
bathroom and a hotel room) rendered through the simulated helmet's calibration (640x480 and
1280x1024), the helmet with the head pitched by 10 degrees, and the real ``outdoor_mei.yaml``
mirror; per calibration: the rotation ratio of LIS, Gist and OmniGist (a frame turned about the
mirror's axis by 10..350 degrees, over the distance between rooms, medians), the layout's mean 2D
IoU against the human floor polygon (no layout = 0) with the ceiling estimated and given, its
confidence's calibration, a static camera's stability (ten noisy frames per room through one front
end: width and length within 5 % of their median), and the place label agreement of the same room
through two calibrations; the same rooms at 640x480 and 1280x1024 (lines, layout, place label); the
mirror ring on the real mirror images, cut and brightened, against the photographs; beside them the
simulator's figures of the same measures (the eval that gives them is named). Each figure with its
target, "not reached" where not. ``--quick``: 3 rooms, the helmet at both sizes and the real
mirror, 5 turns, the static camera through the helmet, the ring's quick form, no simulator figures.
``--plots DIR`` writes the rotation distances as PNG (needs matplotlib). ``--noise SIGMA``: a
camera noisier than the panoramas, Gaussian sensor noise of SIGMA grey levels on every frame
(each its own draw; the static camera's when above its own 2). ``--yaw-blur DEG``: the head
yawing by DEG during each exposure, every frame but the static camera's blurred by it.
Computation: :mod:`pipeline.eval.real`.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

from device.commands._common import print_json


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "real",
        help="the shared real rooms through helmet calibrations: LIS rotation, layout, place",
        description=__doc__.split("\n\n", 2)[2],
    )
    p.add_argument("--json", action="store_true", help="one JSON document instead of tables")
    p.add_argument("--plots", metavar="DIR", type=Path, help="write PNG plots into DIR")
    p.add_argument("--quick", action="store_true", help="a small run (tests, smoke checks)")
    p.add_argument(
        "--calibrations",
        nargs="+",
        metavar="NAME",
        help="only these calibrations (helmet-640 helmet-1280 helmet-tilt10 mei-1230: all)",
    )
    p.add_argument(
        "--no-simulator",
        action="store_true",
        help="leave out the simulator's figures (they run its evals: minutes)",
    )
    p.add_argument(
        "--noise",
        metavar="SIGMA",
        type=float,
        default=0.0,
        help="sensor noise on every frame, Gaussian sigma in grey levels (default 0)",
    )
    p.add_argument(
        "--yaw-blur",
        metavar="DEG",
        type=float,
        default=0.0,
        help="the head's turn during each exposure, degrees: a motion blur (default 0)",
    )
    p.add_argument(
        "--data",
        metavar="DIR",
        type=Path,
        help="the shared data folder (default $OMNIHELM_SHARED/data, else ../shared/data)",
    )
    p.set_defaults(func=run)


def run(args) -> int:
    from pipeline.eval import real
    from pipeline.eval.real_data import default_data_dir

    if args.plots is not None:
        from pipeline.eval.place_report import check_plotting

        check_plotting()  # fail before minutes of work, not after
    data = args.data or default_data_dir()
    if not (data / "panoramas" / "zind" / "zind_data.json").is_file():
        raise ValueError(f"--data {data}: expected the shared data folder (panoramas/zind/...)")
    cfg = real.RealEvalConfig.quick(data) if args.quick else real.RealEvalConfig(data)
    if args.calibrations:
        unknown = [c for c in args.calibrations if c not in real.VIEW_NAMES]
        if unknown:
            raise ValueError(
                f"--calibrations {' '.join(unknown)}: expected some of {' '.join(real.VIEW_NAMES)}"
            )
        cfg = replace(cfg, views=tuple(args.calibrations))
    if args.no_simulator:
        cfg = replace(cfg, simulator=False)
    if args.noise:
        cfg = replace(cfg, noise=args.noise)  # checked by the config
    if args.yaw_blur:
        cfg = replace(cfg, yaw_blur_deg=args.yaw_blur)
    report = real.run(cfg, progress=lambda msg: print(f"eval real: {msg}", file=sys.stderr))
    if args.plots is not None:
        report["plots"] = [str(p) for p in real.write_plots(report, args.plots)]
    if args.json:
        print_json(report)
    else:
        sys.stdout.write(real.format_tables(report))
    return 0
