"""``omnihelm eval lis-speed [--json]``: LIS per frame (Canny to descriptor) at 640x480 and
1024x768 on one core, and 1-NN against 20,000 descriptors (see :mod:`pipeline.eval.lis_speed`)."""

from __future__ import annotations

import argparse

from device.commands._common import print_json


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "lis-speed",
        help="LIS time per frame and 1-NN time (benchmark)",
        description="Median times of the LIS pipeline on simulated frames, one core.",
    )
    p.add_argument("--frames", type=int, default=12, help="frames per size (12)")
    p.add_argument("--repeats", type=int, default=3, help="runs per frame (3)")
    p.add_argument("--n", type=int, default=8, help="LIS n (8)")
    p.add_argument("--train", type=int, default=20000, help="training descriptors (20000)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.eval.lis_speed import SpeedConfig, lis_speed

    if min(args.frames, args.repeats, args.train) < 1:
        raise ValueError("--frames, --repeats and --train must be positive")
    out = lis_speed(
        SpeedConfig(frames=args.frames, repeats=args.repeats, n=args.n, train_size=args.train)
    )
    if args.json:
        print_json(out)
        return 0
    targets = {"640x480": 8.0, "1024x768": 15.0}
    for size, t in out["lis"].items():
        tgt = targets.get(size)
        print(
            f"LIS {size}: total {t['total_ms']:.2f} ms median, CPU {t['cpu_ms']:.2f} ms "
            f"(lines {t['lines_ms']:.2f}, "
            f"vanishing {t['vanishing_ms']:.2f}, describe {t['describe_ms']:.2f}; "
            f"{t['lines']:.0f} lines)" + (f"   target <= {tgt:g} ms" if tgt else "")
        )
    nn = out["nearest"]
    print(
        f"1-NN against {nn['train']} x {nn['size']}: {nn['kernel_ms']:.3f} ms median, CPU "
        f"{nn['cpu_ms']:.3f} ms (numpy brute force {nn['numpy_brute_force_ms']:.2f} ms)"
        "   target <= 2 ms"
    )
    return 0
