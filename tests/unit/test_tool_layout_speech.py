"""tools.layout_speech: the figures per layout_confidence from rows (no rendering here)."""

from __future__ import annotations

from tools.layout_speech import table


def _row(confidence, consistency, iou, size_right, found, right):
    return {
        "group": "room",
        "confidence": confidence,
        "consistency": consistency,
        "iou": iou,
        "size_right": size_right,
        "openings_found": found,
        "openings_right": right,
    }


def test_each_threshold_keeps_the_layouts_whose_confidence_is_at_or_above_it():
    # the box score runs against the IoU here: the thresholds must follow the confidence
    rows = [
        _row(0.4, 1.08, 0.5, False, 2, 0),
        _row(0.75, 1.0, 0.8, True, 1, 1),
        _row(0.95, 0.97, 0.9, True, 3, 1),
    ]
    out = table(rows)
    assert out["layouts"] == 3 and out["confidence"]["min"] == 0.4
    by = {t["layout_confidence"]: t for t in out["thresholds"]}
    assert by[0.3]["layouts"] == 3 and by[0.3]["size_within_1m"] == 0.667
    assert by[0.3]["iou_at_least_0.6"] == 0.667
    assert by[0.7] == {
        "layout_confidence": 0.7,
        "layouts": 2,
        "mean_iou": 0.85,
        "iou_at_least_0.6": 1.0,
        "size_within_1m": 1.0,
        "openings_found": 4,
        "openings_right": 2,
    }
    assert by[0.9]["layouts"] == 1
    assert out["corr_confidence_iou"] > 0.9 and out["corr_consistency_iou"] < -0.5


def test_rows_without_a_size_or_openings_give_none_not_zero():
    # the real rooms' rows: only the IoU is measured there
    rows = [dict(_row(c, 1.0, iou, None, None, None)) for c, iou in ((0.5, 0.3), (0.8, 0.7))]
    by = {t["layout_confidence"]: t for t in table(rows)["thresholds"]}
    assert by[0.5]["iou_at_least_0.6"] == 0.5 and by[0.8]["iou_at_least_0.6"] == 1.0
    assert by[0.5]["size_within_1m"] is None and by[0.5]["openings_found"] is None
    assert by[0.9]["layouts"] == 0 and by[0.9]["mean_iou"] is None
    assert table(rows)["corr_consistency_iou"] is None  # the same box score twice: no correlation
