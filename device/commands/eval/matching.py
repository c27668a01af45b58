"""``omnihelm eval matching``: seed 000's experiment (Tables 1-4) and the peers side by side.

    omnihelm eval matching [--pairs N] [--json]     good correspondence rates, peers, head turns
    omnihelm eval matching --bench [--json]         timings of the matcher (400 x 400 points)

The computation is :mod:`pipeline.eval.matching`; this module prints its tables.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from device.commands._common import print_json


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "matching",
        help="good correspondence rates of MI/CC matching vs the paper and the peers",
        description="Simulated consecutive pairs (perspective and catadioptric, noise 0 and 25), "
        "fast head turns and the real RGB-D frames: MI/CC with and without proximity, "
        "ORB, SIFT and KLT on the same pairs.",
    )
    p.add_argument(
        "--pairs", type=int, default=8, metavar="N", help="simulated pairs per cell (default 8)"
    )
    p.add_argument("--building", type=int, default=0, metavar="SEED", help="simulated building")
    p.add_argument(
        "--points",
        type=int,
        metavar="N",
        help="interest points per image (default: the paper's, 113 perspective, 196 omni)",
    )
    p.add_argument("--bench", action="store_true", help="time the matcher instead")
    p.add_argument("--repeats", type=int, default=30, metavar="N", help="bench repetitions")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.set_defaults(func=run)


def _shared_rgbd() -> Path | None:
    root = Path(__file__).resolve().parents[3]
    shared = Path(os.environ.get("OMNIHELM_SHARED", root.parent / "shared"))
    rgbd = shared / "data" / "rgbd"
    return rgbd if (rgbd / "pose.txt").is_file() else None


def _pct(x: float) -> str:
    return "   -  " if x is None or not math.isfinite(x) else f"{100 * x:5.1f}%"


def _print_rows(title: str, rows: list[dict]) -> None:
    print(f"\n{title}")
    print(
        f"  {'camera':8} {'noise':>5}  {'method':19} {'good rate':>9} {'precision':>9} "
        f"{'matches':>8} {'ms/pair':>8}  {'no truth':>8} {'false m.':>8} {'refused':>8}"
    )
    for r in rows:
        print(
            f"  {r['camera']:8} {r['noise']:5.0f}  {r['method']:19} {_pct(r['good_rate']):>9} "
            f"{_pct(r['precision']):>9} {r['matches_per_pair']:8.1f} {r['ms_per_pair']:8.1f}  "
            f"{_pct(r['no_truth']):>8} {_pct(r['false_match']):>8} {_pct(r['refused']):>8}"
        )


def _paper_table(rows: list[dict]) -> list[dict]:
    from pipeline.eval.matching import PAPER, PAPER_NOISE_GAIN

    rate = {(r["camera"], r["noise"], r["method"]): r["good_rate"] for r in rows}
    table = []
    for camera in ("pinhole", "omni"):
        for measure in ("mi", "cc"):
            m = measure.upper()
            cell = {"camera": camera, "measure": measure}
            for noise in (0.0, 25.0):
                without, with_ = rate.get((camera, noise, m)), rate.get((camera, noise, m + "D"))
                gain = (with_ - without) / without if without else math.nan
                cell[f"noise{noise:g}"] = {"without": without, "with": with_, "gain": gain}
            p = PAPER[(camera, 0.0, measure)]
            cell["paper"] = {
                "without": p[0],
                "with": p[1],
                "gain": (p[1] - p[0]) / p[0],
                "gain_noise25": PAPER_NOISE_GAIN[(camera, measure)],
            }
            table.append(cell)
    return table


def _print_paper(table: list[dict]) -> None:
    print("Good correspondence rate, without -> with proximity (ours | the paper, Tables 1-4)")
    print(
        f"  {'images':8} {'meas':4}  {'noise 0 (ours)':>24}  {'sigma 25 (ours)':>24}  "
        f"{'paper, noise 0':>24}  {'paper gain s25':>14}"
    )
    for c in table:
        a, b, p = c["noise0"], c["noise25"], c["paper"]

        def cell(x):
            return f"{_pct(x['without'])} -> {_pct(x['with'])} ({x['gain']:+.1%})"

        print(
            f"  {c['camera']:8} {c['measure']:4}  {cell(a):>24}  {cell(b):>24}  "
            f"{cell(p):>24}  {p['gain_noise25']:+14.1%}"
        )


def run(args: argparse.Namespace) -> int:
    from pipeline.eval import matching as ev

    if args.pairs < 1 or args.repeats < 1 or (args.points is not None and args.points < 1):
        raise ValueError("--pairs, --repeats and --points: expected positive numbers")
    from pipeline.features import HarrisConfig

    harris = None
    if args.points is not None:
        harris = HarrisConfig(max_points=args.points)
    if args.bench:
        out = ev.bench(repeats=args.repeats)
        if args.json:
            print_json(out)
        else:
            n1, n2 = out["points"]
            print(f"MI/CC matcher on one simulated catadioptric pair, {n1} x {n2} points,")
            print(f"both directions + second chance, median of {out['repeats']} runs:")
            print("  (wall ms / thread CPU ms, medians)")
            r = out["radius_px"]
            for key, label, target in (
                ("mi", "MI, one thread", "  (target <= 20 ms)"),
                ("mi_parallel", "MI, parallel", ""),
                ("mi_radius", f"MI, radius {r:g} px", "  (target <= 3 ms)"),
                ("cc", "CC, one thread", ""),
                ("cc_parallel", "CC, parallel", ""),
                ("cc_radius", f"CC, radius {r:g} px", ""),
            ):
                cpu = out.get(f"{key}_cpu_ms")
                cpu_s = f" / {cpu:6.2f}" if cpu is not None else ""
                print(f"  {label:18s} {out[f'{key}_ms']:7.2f}{cpu_s}{target}")
            print(f"  ORB+cross-check    {out['orb_crosscheck_ms']:7.2f} ms (detection included)")
            print(f"  Harris, one frame  {out['harris_ms']:7.2f} ms (Gaussian, the default)")
            print(f"  Harris, box 7x7    {out['harris_box_ms']:7.2f} ms (the alternative)")
            runs = ", ".join(f"{x:.2f}" for x in out["warm_start_runs_s"])
            print(f"  warm start to the first matched pair {out['warm_start_s']:.2f} s ({runs})")
            print(f"  cold start (empty numba cache)       {out['cold_start_s']:.2f} s")
            print(
                f"  (load average {out['load_average']:.1f} at the start, {os.cpu_count()} cores)"
            )
        return 0
    paper_rows = ev.paper_experiment(args.pairs, harris, building=args.building)
    head_rows = ev.headturn_experiment(args.pairs, harris, building=args.building)
    rgbd = _shared_rgbd()
    rgbd_rows = ev.rgbd_experiment(rgbd, harris) if rgbd else []
    rgbd_check = ev.rgbd_truth_check(rgbd) if rgbd else []
    omni_dir = rgbd.parent / "catadioptric" if rgbd else None
    real_omni = (
        ev.real_omni_experiment(omni_dir)
        if omni_dir and (omni_dir / ev.REAL_OMNI[0]).is_file()
        else []
    )
    table = _paper_table(paper_rows)
    if args.json:
        print_json(
            _finite(
                {
                    "pairs": args.pairs,
                    "paper_table": table,
                    "simulated": paper_rows,
                    "headturn": head_rows,
                    "rgbd": rgbd_rows,
                    "rgbd_truth_check": rgbd_check,
                    "real_omni_turned": real_omni,
                }
            )
        )
        return 0
    pts = "113 / 196 (the paper's)" if args.points is None else str(args.points)
    print(f"Interest points per image: {pts} (Gaussian Harris); building {args.building}")
    print("  ('box' rows: the box 7x7 Harris and thresholds 0.3 / 0.6, the library's defaults)")
    _print_paper(table)
    _print_rows(f"All methods on the same simulated pairs ({args.pairs} per cell)", paper_rows)
    _print_rows(
        f"Fast head turns, 60-120 deg/s ({args.pairs} pairs per camera); +gyro: proximity "
        f"from the rotation-predicted position (gyro error {ev.GYRO_ERROR_DPS:g} deg/s)",
        head_rows,
    )
    if rgbd_rows:
        _print_rows(
            "Real RGB-D frames (shared/data/rgbd, 4 pairs; +gyro: true rotation)", rgbd_rows
        )
        print("  truth check per pair (median |landing - match| of ORB RANSAC inliers):")
        for k, c in enumerate(rgbd_check, 1):
            print(
                f"    {k}-{k + 1}: rotation {c['rotation_deg']:.1f} deg, "
                f"{c['with_truth']} inliers with truth, {c['median_truth_error_px']:.2f} px"
            )
    else:
        print("\nReal RGB-D frames: shared/data/rgbd not found (set OMNIHELM_SHARED)")
    if real_omni:
        _print_rows(
            "Real catadioptric image (shared/data/catadioptric, outdoor) and itself turned about "
            "the mirror's axis; 'noise' column = the turn, deg; 300 points",
            real_omni,
        )
    return 0


def _finite(obj):
    """NaN -> None, so the JSON is strict."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    return obj
