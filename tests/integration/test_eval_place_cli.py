"""``omnihelm eval place`` end to end on a tiny run: JSON, tables, plots, bad input."""

from __future__ import annotations

import json

import pytest

from device.cli import main


@pytest.mark.slow
def test_quick_run_json_and_plots(tmp_path, capsys):
    plots = tmp_path / "plots"
    argv = ["eval", "place", "--quick", "--frames", "12", "--json", "--plots", str(plots)]
    assert main([*argv, "--cache", str(tmp_path / "cache")]) == 0
    report = json.loads(capsys.readouterr().out)
    names = [m["name"] for m in report["methods"]]
    assert names == ["lis-n2", "lis-n4", "lis-n8", "lis-n16", "gist", "omnigist"]
    sizes = {m["name"]: m["size"] for m in report["methods"]}
    assert sizes == {
        "lis-n2": 48,
        "lis-n4": 192,
        "lis-n8": 768,
        "lis-n16": 3072,
        "gist": 512,
        "omnigist": 2048,
    }
    for m in report["methods"]:
        assert sum(map(sum, m["confusion"])) == report["shares"]["frames"]["test"] == 12
        assert 0.0 <= m["precision"] <= 1.0 and m["ms_median"] > 0
    rot = report["rotation"]
    assert len(rot["angles_deg"]) == 36 and rot["angles_deg"][-1] == 350.0
    for c in rot["methods"].values():
        assert c["distance"][0] == pytest.approx(0.0, abs=1e-6) and len(c["zscore"]) == 36
    assert [m["name"] for m in report["tilt"]["methods"]][:2] == [
        "lis-n8-upright",
        "lis-n8-gravity",
    ]
    assert {t["target"] for t in report["targets"]} >= {"precision lis-n8, raw 1-NN"}
    assert sorted(p.name for p in plots.iterdir()) == [
        "confusion.png",
        "precision_size.png",
        "rotation.png",
    ]


def test_bad_frame_count_is_one_line_exit_2(capsys):
    assert main(["eval", "place", "--quick", "--frames", "3", "--no-cache"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "train_frames must be >= 10" in err[0]
