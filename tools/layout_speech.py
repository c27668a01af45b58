"""What the voice would say of the rooms' layouts, against the truth, per ``[speech]
layout_confidence``: ``python -m tools.layout_speech [--frames N] [--size WxH]``.

The room frames of ``omnihelm eval layout``'s route walks (rooms, cluttered rooms, L-shaped
rooms of buildings 1-3; the ceiling estimated, as the helmet runs) go through the product's
lines, vanishing points and layout; for each layout: its ``confidence`` (the share of the closed
walls' length under seen boundary lines, :attr:`pipeline.layout.Layout.confidence`, what the
voice gates on), its ``consistency`` (the box score, for comparison), the size the voice says
(:func:`device.speech.floor_size`, rounded to metres) against the true room's, and its openings
against the true doorways (:func:`pipeline.eval.layout.opening_matches`). Printed as JSON: the
confidence's spread, each score's correlation with the IoU, then per threshold on the confidence
the layouts kept, their mean IoU, the share whose spoken size is within 1 m on both sides, and
the openings found and right.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from device.speech import floor_size
from pipeline.eval.layout import (
    LayoutEvalConfig,
    floor_frame_polygon,
    frames,
    opening_matches,
)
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


def table(found: list[dict]) -> dict:
    """The confidence's spread and the figures per threshold of :data:`THRESHOLDS`."""
    c = np.array([r["confidence"] for r in found])
    iou = [r["iou"] for r in found]
    per = []
    for th in THRESHOLDS:
        kept = [r for r in found if r["confidence"] >= th]
        n_open = sum(r["openings_found"] for r in kept)
        per.append(
            {
                "layout_confidence": th,
                "layouts": len(kept),
                "mean_iou": round(float(np.mean([r["iou"] for r in kept])), 3) if kept else None,
                "size_within_1m": round(float(np.mean([r["size_right"] for r in kept])), 3)
                if kept
                else None,
                "openings_found": n_open,
                "openings_right": sum(r["openings_right"] for r in kept),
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
        "corr_confidence_iou": round(float(np.corrcoef(c, iou)[0, 1]), 2),
        "corr_consistency_iou": round(
            float(np.corrcoef([r["consistency"] for r in found], iou)[0, 1]), 2
        ),
        "thresholds": per,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.layout_speech", description=__doc__)
    ap.add_argument("--frames", type=int, default=240, help="frames per route (default 240)")
    ap.add_argument("--size", type=parse_size, default=(640, 480), help="default 640x480")
    args = ap.parse_args(argv)
    groups = ("room", "cluttered room", "L-shaped room")
    config = LayoutEvalConfig(frames=args.frames, size=args.size, groups=groups)
    print(json.dumps(table(rows(config)), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
