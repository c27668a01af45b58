"""``omnihelm eval speech``: what the wearer would hear on simulated walks, against the truth.

    omnihelm eval speech [--json] [--plots DIR] [--building SEED ...] [--walk route|reverse ...]
                         [--frames N] [--fps F] [--earcons] [--verbosity 0|1|2]
                         [--cache DIR | --no-cache]

Per building's test walk: place utterances per minute, the share of utterances completed, the
filter's changes per minute against the truth's, each true change of place (lasting >= 3 s) and
how soon it was said, each urgent place (stairs, elevator) and how soon its word was said after
the filter's change and the true one, a camera loss's latency; then the issue's targets.
``--earcons`` and ``--verbosity`` set those of ``[speech]`` (the other settings are its
defaults): with earcons at verbosity 1 a place is its tones alone.
``--plots DIR`` writes a timeline per walk (true places, the filter's, what was said) as PNG
(needs the ``plots`` extra: matplotlib). Computation: :mod:`device.speech_eval`.
"""

from __future__ import annotations

import sys
from pathlib import Path

from device.commands._common import print_json


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "speech",
        help="the voice on simulated walks: what is said, when, against the true places",
        description=__doc__.split("\n\n", 2)[2],
    )
    p.add_argument("--json", action="store_true", help="one JSON document instead of tables")
    p.add_argument("--plots", metavar="DIR", type=Path, help="write a PNG timeline per walk")
    p.add_argument(
        "--building",
        type=int,
        action="append",
        metavar="SEED",
        help="a building seed (repeat it; default 1, 2 and 3)",
    )
    p.add_argument(
        "--walk",
        action="append",
        choices=("route", "reverse"),
        help="the test walks (repeat it; default both: the route and the route backwards)",
    )
    p.add_argument(
        "--frames",
        type=int,
        default=1400,
        metavar="N",
        help="at most N frames of each test walk (default 1400: the whole route at 5 fps)",
    )
    p.add_argument("--fps", type=float, default=5.0, help="test stream frame rate (default 5)")
    p.add_argument("--earcons", action="store_true", help="[speech] earcons = true")
    p.add_argument(
        "--verbosity", type=int, choices=(0, 1, 2), help="[speech] verbosity (default 2)"
    )
    cache = p.add_mutually_exclusive_group()
    cache.add_argument("--cache", metavar="DIR", type=Path, help="frame cache folder")
    cache.add_argument("--no-cache", action="store_true", help="render without caching")
    p.set_defaults(func=run)


def run(args) -> int:
    from dataclasses import replace

    from device import speech_eval
    from device.speech import SpeechConfig
    from pipeline.eval.frames import default_cache_dir

    if args.frames is not None and args.frames < 50:
        raise ValueError(f"--frames {args.frames}: expected at least 50")
    if not args.fps > 0:
        raise ValueError(f"--fps {args.fps}: expected a positive frame rate")
    if args.plots is not None:
        from pipeline.eval.place_report import check_plotting

        check_plotting()  # fail before minutes of work, not after
    cache = None if args.no_cache else (args.cache or default_cache_dir())
    config = replace(SpeechConfig(), earcons=args.earcons)
    if args.verbosity is not None:
        config = replace(config, verbosity=args.verbosity)
    report = speech_eval.run(
        tuple(args.building or (1, 2, 3)),
        walks=tuple(args.walk or ("route", "reverse")),
        frames=args.frames,
        fps=args.fps,
        cache_dir=cache,
        config=config,
        progress=lambda m: print(m, file=sys.stderr),
    )
    if args.plots is not None:
        for path in speech_eval.write_plots(report, args.plots):
            print(f"wrote {path}", file=sys.stderr)
    if args.json:
        print_json(report)
        return 0
    f = report["figures"]
    print(f"walks: {', '.join(report['walks'])}, {f['minutes']:.1f} min at {args.fps:g} fps")
    for name, w in report["walks"].items():
        print(
            f"  {name}: {w['place_utterances_per_minute']:.2f} place utterances/min, "
            f"{w['completed_share']:.1%} completed, filter {w['filter_changes']} changes for "
            f"{w['truth_changes']} true, urgent said {sum(u['said'] for u in w['urgent'])}"
            f"/{len(w['urgent'])}"
        )
    print(
        f"true changes (>= 3 s): {f['true_changes']}, said {f['true_changes_said_share']:.1%}, "
        f"within 2.5 s {f['true_changes_said_in_time_share']:.1%}, latency median "
        f"{f['true_change_latency_s_median']} s, p90 {f['true_change_latency_s_p90']} s"
    )
    print("targets:")
    for t in report["targets"]:
        mark = "reached" if t["reached"] else "NOT reached"
        print(f"  {t['target']}: {t['value']} ({t['bound']}): {mark}")
    return 0
