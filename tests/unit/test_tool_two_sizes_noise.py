"""``python -m tools.two_sizes_noise``: one comparison's figures and their spread over seeds."""

from __future__ import annotations

import pytest

from tools import two_sizes_noise as tool


def _two(within, laid, rel, same, arc):
    layout = {
        mode: {"within": w, "rooms": n, "rel_median": r}
        for mode, w, n, r in zip(("estimated", "given"), within, laid, rel, strict=True)
    }
    return {"layout": layout, "place": {"same_label": same}, "lines": {"arc_rel_median_long": arc}}


def test_summary_and_spread_over_seeds():
    rows = [
        tool.summary(_two((5, 8), (15, 15), (0.06, 0.05), 0.65, 0.036)),
        tool.summary(_two((3, 6), (16, 15), (0.08, None), 0.47, None)),
    ]
    assert rows[0] == {
        "estimated": [5, 15, 0.06],
        "given": [8, 15, 0.05],
        "same_label": 0.65,
        "arc_rel_median_long": 0.036,
    }
    s = tool.spread(rows)
    assert s["estimated"]["within"] == [4.0, 3.0, 5.0]
    assert s["estimated"]["laid_out"] == [15.5, 15.0, 16.0]
    assert s["given"]["rel_median"] == [0.05, 0.05, 0.05]  # None (no room laid at both) left out
    assert s["same_label"] == pytest.approx([0.56, 0.47, 0.65])
    assert s["arc_rel_median_long"] == [0.036, 0.036, 0.036]
    assert (
        tool.spread([tool.summary(_two((0, 0), (0, 0), (None, None), None, None))])["same_label"]
        is None
    )


def test_missing_data_folder_is_exit_2(tmp_path, capsys):
    assert tool.main(["--data", str(tmp_path), "--seeds", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "zind_data.json" in err[0]
