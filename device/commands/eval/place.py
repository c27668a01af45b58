"""``omnihelm eval place``: the LIS paper's place-recognition experiments on simulated walks.

    omnihelm eval place [--quick] [--json] [--plots DIR] [--building SEED] [--frames N]
                        [--cache DIR | --no-cache] [--cameras]

Tables (or one JSON document) of: the class shares against the paper's Table 1; precision and
average class precision of LIS (n = 2, 4, 8, 16), Gist and OmniGist, raw 1-NN and with the
temporal filter, with descriptor sizes and ms per image (Fig. 9, 10); the rotation sweep
(Fig. 12); the head-tilt walk with the upright and the gravity prior; the issue's targets.
``--plots DIR`` writes the confusion matrices, precision against size and the rotation curves as
PNG (needs the ``plots`` extra: matplotlib). Computation: :mod:`pipeline.eval.place`.
``--cameras``: instead, one place model across cameras (the walks through the helmet's
calibration, another size, another mirror and a tilted head; each model tested through the
others: :mod:`pipeline.eval.place_cameras`).
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

from device.commands._common import print_json, rig_mask_option


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "place",
        help="place recognition: LIS vs Gist vs OmniGist on simulated walks (the LIS paper)",
        description=__doc__.split("\n\n", 2)[2],
    )
    p.add_argument("--json", action="store_true", help="one JSON document instead of tables")
    p.add_argument("--plots", metavar="DIR", type=Path, help="write PNG plots into DIR")
    p.add_argument("--quick", action="store_true", help="a small run (tests, smoke checks)")
    p.add_argument(
        "--rig-mask",
        metavar="PNG",
        help="the rig's mask (omnihelm calib mask on a simulated walk of the eval's size: "
        "640x480, --quick 320x240) as the calibration's [mirror] rig_mask (none)",
    )
    p.add_argument("--building", type=int, help="building seed (default 3)")
    p.add_argument(
        "--frames",
        type=int,
        metavar="N",
        help="frames of the training walk, and at most of the test stream",
    )
    p.add_argument(
        "--cameras",
        action="store_true",
        help="a model through one camera tested through the others (other size, mirror, tilt)",
    )
    cache = p.add_mutually_exclusive_group()
    cache.add_argument("--cache", metavar="DIR", type=Path, help="frame cache folder")
    cache.add_argument("--no-cache", action="store_true", help="render without caching")
    p.set_defaults(func=run)


def _config_kwargs(args) -> dict:
    """The eval config's keywords the two forms share: building, frames, cache folder."""
    kw = {}
    if args.building is not None:
        kw["building"] = args.building
    if args.frames is not None:
        kw["train_frames"] = kw["test_frames"] = args.frames
    if args.no_cache:
        kw["cache_dir"] = None
    elif args.cache is not None:
        kw["cache_dir"] = args.cache
    return kw


def run(args) -> int:
    from pipeline.eval import place, place_report

    if args.cameras:
        return _cameras(args)
    if args.plots is not None:
        place_report.check_plotting()  # fail before minutes of work, not after
    kw = _config_kwargs(args)
    cfg = place.PlaceEvalConfig.quick(**kw) if args.quick else place.PlaceEvalConfig(**kw)
    if args.rig_mask is not None:
        cfg = replace(cfg, rig_mask=rig_mask_option(args.rig_mask, cfg.size))
    report = place.run(
        cfg,
        progress=lambda msg: print(f"eval place: {msg}", file=sys.stderr),
        mapper=getattr(args, "mapper", None),
    )
    if args.plots is not None:
        report["plots"] = [str(p) for p in place_report.write_plots(report, args.plots)]
    if args.json:
        print_json(report)
    else:
        sys.stdout.write(place_report.format_tables(report))
    return 0


def _cameras(args) -> int:
    from pipeline.eval import place_cameras

    if args.plots is not None:
        raise ValueError("eval place --cameras: --plots is not available, only tables and --json")
    kw = _config_kwargs(args)
    cfg_cls = place_cameras.CamerasEvalConfig
    cfg = cfg_cls.quick(**kw) if args.quick else cfg_cls(**kw)
    report = place_cameras.run(
        cfg, progress=lambda msg: print(f"eval place --cameras: {msg}", file=sys.stderr)
    )
    if args.json:
        print_json(report)
    else:
        sys.stdout.write(place_cameras.format_tables(report))
    return 0
