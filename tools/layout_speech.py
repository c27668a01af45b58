"""What the voice would say of the rooms' layouts, against the truth, per ``[speech]
layout_confidence``: ``python -m tools.layout_speech [--frames N] [--size WxH] [--real]``.

The room frames of ``omnihelm eval layout``'s route walks (rooms, cluttered rooms, L-shaped
rooms of buildings 1-3; the ceiling estimated, as the helmet runs) go through the product's
lines, vanishing points and layout; for each layout: its ``confidence`` (the share of the closed
walls' length under seen boundary lines lowered by the orientation map's disagreement below
0.915, :attr:`pipeline.layout.Layout.confidence`, what the
voice gates on), its ``consistency`` (the box score, for comparison), the size the voice says
(:func:`pipeline.geometry.floor_size`, rounded to metres) against the true room's, and its openings
against the true doorways (:func:`pipeline.eval.layout.opening_matches`). Printed as JSON: the
confidence's spread, each score's correlation with the IoU, then per threshold on the confidence
the layouts kept, their mean IoU, the share whose spoken size is within 1 m on both sides, and
the openings found and right, and the share with IoU >= 0.6 (issue 17's "right" layout).

``--real``: the same table over the real rooms instead (:mod:`pipeline.eval.real`, its layout
part: the real panoramas (ZInD's 17, LGT-Net's 2) through its four calibrations, the ceiling
estimated, the layouts of the panoramas taken inside their room; no size or openings there, only
the IoU; about 5 min).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from pipeline.eval import real
from pipeline.eval.layout import (
    LayoutEvalConfig,
    floor_frame_polygon,
    frames,
    opening_matches,
)
from pipeline.eval.real_data import default_data_dir
from pipeline.geometry import floor_size
from pipeline.layout import polygon_iou, recover_layout
from pipeline.lines import BearingTable, extract_lines
from pipeline.vanishing import classify_lines
from sim.session import parse_size

#: on ``Layout.confidence``; 0.3 is ``[layout] min_confidence`` (every layout given)
THRESHOLDS = (0.3, 0.5, 0.6, 0.7, 0.8, 0.9)


def rows(config: LayoutEvalConfig) -> list[dict]:
    """One row per room frame with a layout: confidence, consistency, IoU, spoken and true size,
    openings."""
    tables: dict[str, BearingTable] = {}
    out = []
    for case in frames(config):
        key = repr(case["calibration"].to_dict())
        table = tables.setdefault(key, BearingTable.from_calibration(case["calibration"]))
        lines = extract_lines(case["image"], table)
        vps, labels = classify_lines(lines)
        layout = recover_layout(lines, labels, vps, case["camera_height"], model=table.model)
        if layout.floor_polygon is None:
            continue
        pose = (case["floor_z"], case["R_wc"], case["t_wc"], layout.axes)
        truth = floor_frame_polygon(case["polygon"], *pose)
        doors = [floor_frame_polygon(d, *pose) for d in case["openings"]]
        said = [max(1, round(v)) for v in floor_size(layout.floor_polygon)]
        true = [max(1, round(v)) for v in floor_size(truth)]
        out.append(
            {
                "group": case["group"],
                "confidence": float(layout.confidence),
                "consistency": float(layout.consistency),
                "iou": float(polygon_iou(layout.floor_polygon, truth)),
                "size_right": all(abs(a - b) <= 1 for a, b in zip(said, true, strict=True)),
                "openings_found": len(layout.openings),
                "openings_right": opening_matches(doors, layout.openings),
            }
        )
    return out


def real_rows(data_dir=None) -> list[dict]:
    """One row per real room layout (panoramas taken inside their room, ceiling estimated, every
    view of :data:`pipeline.eval.real.VIEW_NAMES`): confidence, consistency, IoU; the size and
    openings None (not measured there)."""
    # one turn: the rotation figures are not wanted here, and the run needs one
    cfg = real.RealEvalConfig(data_dir or default_data_dir(), turns_deg=(90.0,), simulator=False)
    report = real.run(cfg)
    return [
        {
            "group": f"{view}/{r['pano']}",
            "confidence": r["confidence"],
            "consistency": r["consistency"],
            "iou": r["iou"],
            "size_right": None,
            "openings_found": None,
            "openings_right": None,
        }
        for view, v in report["views"].items()
        for r in v["layout"]["estimated"]["rooms"]
        if r["inside"] and r["reason"] == ""
    ]


def _share(values: list) -> float | None:
    values = [v for v in values if v is not None]
    return round(float(np.mean(values)), 3) if values else None


def _total(values: list) -> int | None:
    values = [v for v in values if v is not None]
    return int(sum(values)) if values else None


def _corr(a, b) -> float | None:
    """Pearson's correlation, or None where either side is constant (JSON has no NaN)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) < 2 or a.std() == 0 or b.std() == 0:
        return None
    return round(float(np.corrcoef(a, b)[0, 1]), 2)


def table(found: list[dict]) -> dict:
    """The confidence's spread and the figures per threshold of :data:`THRESHOLDS`."""
    c = np.array([r["confidence"] for r in found])
    iou = [r["iou"] for r in found]
    per = []
    for th in THRESHOLDS:
        kept = [r for r in found if r["confidence"] >= th]
        per.append(
            {
                "layout_confidence": th,
                "layouts": len(kept),
                "mean_iou": _share([r["iou"] for r in kept]),
                "iou_at_least_0.6": _share([r["iou"] >= real.CONFIDENT_IOU for r in kept]),
                "size_within_1m": _share([r["size_right"] for r in kept]),
                "openings_found": _total([r["openings_found"] for r in kept]),
                "openings_right": _total([r["openings_right"] for r in kept]),
            }
        )
    return {
        "layouts": len(found),
        "confidence": {
            "min": round(float(c.min()), 3),
            "p10": round(float(np.percentile(c, 10)), 3),
            "median": round(float(np.median(c)), 3),
            "p90": round(float(np.percentile(c, 90)), 3),
            "max": round(float(c.max()), 3),
        },
        "corr_confidence_iou": _corr(c, iou),
        "corr_consistency_iou": _corr([r["consistency"] for r in found], iou),
        "thresholds": per,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.layout_speech", description=__doc__)
    ap.add_argument("--frames", type=int, default=240, help="frames per route (default 240)")
    ap.add_argument("--size", type=parse_size, default=(640, 480), help="default 640x480")
    ap.add_argument("--real", action="store_true", help="the real rooms instead (about 5 min)")
    args = ap.parse_args(argv)
    if args.real:
        print(json.dumps(table(real_rows()), indent=2))
        return 0
    groups = ("room", "cluttered room", "L-shaped room")
    config = LayoutEvalConfig(frames=args.frames, size=args.size, groups=groups)
    print(json.dumps(table(rows(config)), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
