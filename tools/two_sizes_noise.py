"""The two-size figures of the real rooms beside their own noise (issue 17 item 5).

``python -m tools.two_sizes_noise [--data DIR] [--seeds 1 2 3] [--json]``: for each seed ``s``
of the lines' RANSAC (``[lines] seed``), :func:`pipeline.eval.real.two_sizes` of the shared
real rooms through helmet-640 against helmet-1280 (seed ``s`` at both), and through each of
the two alone, seed ``s`` against ``s + 1`` (one size, only the lines' random draws differ).
Printed per comparison, over the seeds (mean, min, max): the rooms whose layouts (ceiling
estimated / given) are within 5 % of each other of the rooms laid out, the median relative
difference, and the share of rooms with the same leave-one-room-out place label. Where one
size against itself is not within 5 % in every room, the two sizes cannot be either: the
layout's and the labels' sensitivity to the lines, not the image size, is what is left.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from pipeline.eval.real import SCALE_PAIR, load_rooms, two_sizes
from pipeline.eval.real_data import default_data_dir
from pipeline.eval.scale import TARGET_REL


def summary(two: dict) -> dict:
    """One comparison's figures: per ceiling mode ``[within, laid out, median rel]``, the
    share of the same labels and the long lines' median angular-length difference."""
    out = {
        mode: [
            two["layout"][mode]["within"],
            two["layout"][mode]["rooms"],
            two["layout"][mode]["rel_median"],
        ]
        for mode in ("estimated", "given")
    }
    out["same_label"] = two["place"]["same_label"]
    out["arc_rel_median_long"] = two["lines"]["arc_rel_median_long"]
    return out


def spread(rows: list[dict]) -> dict:
    """Mean, min and max over the seeds of each figure of :func:`summary` (None left out)."""

    def stats(values) -> list | None:
        v = [float(x) for x in values if x is not None]
        return [float(np.mean(v)), min(v), max(v)] if v else None

    out = {}
    for mode in ("estimated", "given"):
        out[mode] = {
            "within": stats(r[mode][0] for r in rows),
            "laid_out": stats(r[mode][1] for r in rows),
            "rel_median": stats(r[mode][2] for r in rows),
        }
    out["same_label"] = stats(r["same_label"] for r in rows)
    out["arc_rel_median_long"] = stats(r["arc_rel_median_long"] for r in rows)
    return out


def run(data_dir: Path, seeds: list[int]) -> dict:
    """``{comparison: {"seeds": [...], "per_seed": [summary...], "spread": spread}}`` for the
    two sizes and each size against itself with the next seed."""
    rooms = load_rooms(data_dir)
    a, b = SCALE_PAIR
    arms = {
        f"{a} vs {b}": lambda s: two_sizes(data_dir, rooms, SCALE_PAIR, (s, s)),
        f"{a} vs itself": lambda s: two_sizes(data_dir, rooms, (a, a), (s, s + 1)),
        f"{b} vs itself": lambda s: two_sizes(data_dir, rooms, (b, b), (s, s + 1)),
    }
    out = {}
    for name, compare in arms.items():
        rows = [summary(compare(s)) for s in seeds]
        out[name] = {"seeds": list(seeds), "per_seed": rows, "spread": spread(rows)}
    return out


def _fmt(stat, pct: bool = False) -> str:
    if stat is None:
        return "-"
    f = (lambda x: f"{100 * x:.1f} %") if pct else (lambda x: f"{x:.1f}")
    return f"{f(stat[0])} ({f(stat[1])}..{f(stat[2])})"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.two_sizes_noise", description=__doc__)
    p.add_argument("--data", type=Path, default=None, help="the shared data folder")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3], help="RANSAC seeds")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    try:
        out = run(args.data or default_data_dir(), args.seeds)
    except (OSError, ValueError) as exc:
        print(f"two_sizes_noise: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"within {TARGET_REL:.0%}: rooms of those laid out, mean (min..max), seeds {args.seeds}")
    for name, row in out.items():
        s = row["spread"]
        parts = [
            f"{mode} {_fmt(s[mode]['within'])} of {_fmt(s[mode]['laid_out'])} "
            f"(median {_fmt(s[mode]['rel_median'], True)})"
            for mode in ("estimated", "given")
        ]
        print(f"{name}: {', '.join(parts)}; same label {_fmt(s['same_label'], True)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
