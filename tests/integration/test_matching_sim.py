"""End to end on a few simulated pairs: Harris + MI/CC matching against the range-map truth."""

from __future__ import annotations

import pytest

from pipeline.eval import matching as ev
from pipeline.features import HarrisConfig
from pipeline.matching import MatchConfig


@pytest.mark.parametrize("camera", ["pinhole", "omni"])
def test_proximity_matching_rates_on_simulated_pairs(camera):
    pairs = list(ev.sim_pairs(camera, 0.0, 3, building=2))
    methods = {
        "MI": ev.ours(ev.match_config("mi", proximity=False)),
        "MID": ev.ours(ev.match_config("mi")),
        "CC": ev.ours(ev.match_config("cc", proximity=False)),
        "CCD": ev.ours(ev.match_config("cc")),
    }
    # the experiment's detector (Gaussian Harris) and thresholds, 300 points
    res = ev.evaluate(pairs, methods, HarrisConfig(integration="gaussian"))
    # measured 0.84-0.92 with proximity, 0.32-0.75 without, precision 0.93-0.96 with proximity
    # (3 pairs of building 2; 0.71-0.75 with the box Harris and thresholds 0.3 / 0.6)
    for m in ("MI", "CC"):
        assert res[m + "D"]["good_rate"] >= 0.76, res
        assert res[m + "D"]["good_rate"] >= res[m]["good_rate"] + 0.1, res
        assert res[m + "D"]["precision"] >= 0.85, res
        assert res[m + "D"]["points"] >= 500


def test_rotation_compensation_helps_a_fast_head_turn():
    pairs = list(ev.sim_pairs("pinhole", 0.0, 2, building=2, headturn=True))
    cfg = MatchConfig(measure="cc")
    res = ev.evaluate(pairs, {"CCD": ev.ours(cfg), "gyro": ev.ours(cfg, rotation=True)},
                      HarrisConfig())  # fmt: skip
    assert res["gyro"]["good_rate"] >= res["CCD"]["good_rate"] + 0.2, res
