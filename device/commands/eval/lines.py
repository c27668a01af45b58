"""``omnihelm eval lines [--json]``: lines and the vertical VP against the simulator's truth.

Figures (see :mod:`pipeline.eval.lines`): recall of the GT lines longer than 40 px, line
precision, median vertical-VP error with the gravity prior and with the upright prior, label
agreement.
"""

from __future__ import annotations

import argparse
import logging

from device.commands._common import print_json

log = logging.getLogger(__name__)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "lines",
        help="line extraction and vertical VP against simulated ground truth",
        description="Render a simulated walk with its GT lines; measure line recall and the "
        "vertical vanishing point's error.",
    )
    p.add_argument("--building", type=int, default=1, help="building seed (default 1)")
    p.add_argument("--frames", type=int, default=300, help="frames of the route walk (300)")
    p.add_argument("--every", type=int, default=15, help="evaluate every K-th frame (15)")
    p.add_argument("--camera", choices=("omni", "pinhole"), default="omni")
    p.add_argument("--size", default="640x480", help="WIDTHxHEIGHT (640x480)")
    p.add_argument("--noise", type=float, default=0.0, help="extra image noise sigma (0)")
    p.add_argument("--visit", type=int, default=0, help="visit (textures, lighting) (0)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.eval.lines import LinesEvalConfig, evaluate_lines
    from sim.session import parse_size

    if args.every < 1 or args.frames < 1:
        raise ValueError("--frames and --every must be positive")
    cfg = LinesEvalConfig(
        building=args.building,
        frames=args.frames,
        every=args.every,
        camera=args.camera,
        size=parse_size(args.size),
        noise=args.noise,
        visit=args.visit,
    )
    out = evaluate_lines(cfg, progress=lambda k, m: log.info("frame %d: %s", k, m))
    if args.json:
        print_json(out)
        return 0
    vp = out["vertical_vp_error_deg"]

    def pct(x):
        return "-" if x is None else f"{100 * x:.1f} %"

    print(f"building {out['building']}, {out['camera']} {args.size}, {out['frames']} frames")
    print(f"GT lines > {out['min_gt_pixels']} px        {out['gt_lines_longer']}")
    print(f"recall                    {pct(out['recall'])}   (target >= 90 %)")
    print(f"recall, within 2 deg      {pct(out['recall_strict'])}")
    print(f"line precision            {pct(out['line_precision'])}")
    print(f"lines per frame           {out['lines_per_frame']:.1f}")
    print(
        f"vertical VP error, gravity median {vp['gravity_median']:.3f} deg, p90 "
        f"{vp['gravity_p90']:.3f}   (target median <= 1 deg)"
    )
    print(
        f"vertical VP error, upright median {vp['upright_median']:.3f} deg, p90 "
        f"{vp['upright_p90']:.3f}"
    )
    lab = out["labels"]
    print(f"GT vertical labelled vertical     {pct(lab['vertical_as_vertical'])}")
    print(f"GT horizontal labelled horizontal {pct(lab['horizontal_as_horizontal'])}")
    print(f"extract_lines median      {out['lines_ms_median']:.2f} ms")
    return 0
