"""``omnihelm eval layout [--json]``: floor polygons against the simulator's truth.

Per group of frames (room, cluttered room, L-shaped room, corridor; see
:mod:`pipeline.eval.layout`): share of frames with a layout, mean 2D IoU (a frame without a
layout counts 0), median corner error, corridor width within 10 %, median ms per layout; with
``--route-frames N`` also the layout runs of the trigger on a route against the true place changes.
"""

from __future__ import annotations

import argparse

from device.commands._common import add_exposure_option, print_json, rig_mask_option


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "layout",
        help="room layout against simulated ground truth",
        description="Recover the layout of simulated route frames; IoU, corner error, corridor "
        "width and ms against the simulator's floor polygons.",
    )
    p.add_argument(
        "--buildings", type=int, nargs="+", default=[1, 2, 3], metavar="SEED", help="(1 2 3)"
    )
    p.add_argument("--frames", type=int, default=80, help="frames per route (80)")
    p.add_argument("--size", default="1024x768", help="WIDTHxHEIGHT (1024x768)")
    p.add_argument(
        "--route-frames",
        type=int,
        default=0,
        metavar="N",
        help="also count the trigger's layout runs on a route of N frames at 2 fps (0: skip)",
    )
    p.add_argument(
        "--groups",
        nargs="+",
        metavar="GROUP",
        help="score only these groups (quoted: 'room' 'cluttered room' 'L-shaped room' "
        "'corridor'); the others' frames are not rendered (all)",
    )
    p.add_argument(
        "--rig-mask",
        metavar="PNG",
        help="the rig's mask (omnihelm calib mask on a simulated walk of --size) as the "
        "calibration's [mirror] rig_mask (none)",
    )
    add_exposure_option(p)
    p.add_argument("--json", action="store_true", help="print JSON (with every frame's row)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.eval.layout import GROUPS, LayoutEvalConfig
    from pipeline.eval.layout import run as evaluate
    from sim.session import parse_size

    if args.frames < 1 or args.route_frames < 0:
        raise ValueError("--frames must be positive and --route-frames not negative")
    unknown = sorted(set(args.groups or ()) - set(GROUPS))
    if unknown:
        raise ValueError(f"--groups: unknown {unknown}, expected some of {list(GROUPS)}")
    cfg = LayoutEvalConfig(
        buildings=tuple(args.buildings),
        frames=args.frames,
        size=parse_size(args.size),
        route_frames=args.route_frames,
        groups=tuple(args.groups) if args.groups else None,
        rig_mask=rig_mask_option(args.rig_mask, parse_size(args.size)),
        exposure=args.exposure,
    )
    out = evaluate(cfg, mapper=getattr(args, "mapper", None))
    if args.json:
        print_json(out)
        return 0
    blur = f", exposure {cfg.exposure:g} s" if cfg.exposure > 0 else ""
    seeds = " ".join(map(str, cfg.buildings))
    print(f"buildings {seeds}, {args.frames} frames each, {args.size}{blur}")
    head = f"{'group':<15} {'frames':>6} {'layout':>7} {'IoU':>6} {'IoU|lay':>8} {'corner m':>9}"
    print(head + f" {'width<=10%':>10} {'ms':>6} {'doors true/found/matched':>25}")

    def f(x, fmt):
        return "-" if x is None else format(x, fmt)

    for mode, summary in out["summary"].items():
        print(f"ceiling {mode}:")
        for r in summary:
            print(
                f"{r['group']:<15} {r['frames']:>6} {100 * r['with_layout']:>6.0f}% "
                f"{f(r['mean_iou'], '>6.2f')} {f(r['mean_iou_of_layouts'], '>8.2f')} "
                f"{f(r['median_corner_m'], '>9.2f')} {f(r['width_within_10pct'], '>10.0%')} "
                f"{r['median_ms']:>6.1f} "
                f"{r['openings_true']:>11}/{r['openings_found']}/{r['openings_matched']}"
            )
    if "route" in out:
        r = out["route"]
        print(
            f"route: {r['frames']} frames at {r['fps']} fps, {r['true_changes']} true place "
            f"changes, {r['layout_runs']} layout runs ({r['runs_per_change']:.2f} per change), "
            f"{r['changes_with_a_run_within_1s']} changes with a run within 1 s"
        )
    return 0
