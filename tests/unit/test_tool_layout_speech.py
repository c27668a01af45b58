"""tools.layout_speech: the figures per layout_confidence from rows (no rendering here)."""

from __future__ import annotations

from tools.layout_speech import table


def _row(consistency, iou, size_right, found, right):
    return {
        "group": "room",
        "consistency": consistency,
        "iou": iou,
        "size_right": size_right,
        "openings_found": found,
        "openings_right": right,
    }


def test_each_threshold_keeps_the_layouts_at_or_above_it():
    rows = [_row(0.97, 0.5, False, 2, 0), _row(1.01, 0.8, True, 1, 1), _row(1.05, 0.9, True, 3, 1)]
    out = table(rows)
    assert out["layouts"] == 3 and out["consistency"]["min"] == 0.97
    by = {t["layout_confidence"]: t for t in out["thresholds"]}
    assert by[0.75]["layouts"] == 3 and by[0.75]["size_within_1m"] == 0.667
    assert by[1.0] == {
        "layout_confidence": 1.0,
        "layouts": 2,
        "mean_iou": 0.85,
        "size_within_1m": 1.0,
        "openings_found": 4,
        "openings_right": 2,
    }
    assert by[1.04]["layouts"] == 1 and out["corr_consistency_iou"] > 0.9
