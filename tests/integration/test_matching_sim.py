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
        "MI": ev.ours(MatchConfig(measure="mi", proximity=False)),
        "MID": ev.ours(MatchConfig(measure="mi")),
        "CC": ev.ours(MatchConfig(measure="cc", proximity=False)),
        "CCD": ev.ours(MatchConfig(measure="cc")),
    }
    res = ev.evaluate(pairs, methods, HarrisConfig())
    # measured 0.71-0.75 with proximity, 0.40-0.63 without (3 pairs of building 2)
    for m in ("MI", "CC"):
        assert res[m + "D"]["good_rate"] >= 0.62, res
        assert res[m + "D"]["good_rate"] >= res[m]["good_rate"] + 0.05, res
        assert res[m + "D"]["precision"] >= 0.65, res
        assert res[m + "D"]["points"] >= 600


def test_rotation_compensation_helps_a_fast_head_turn():
    pairs = list(ev.sim_pairs("pinhole", 0.0, 2, building=2, headturn=True))
    cfg = MatchConfig(measure="cc")
    res = ev.evaluate(pairs, {"CCD": ev.ours(cfg), "gyro": ev.ours(cfg, rotation=True)},
                      HarrisConfig())  # fmt: skip
    assert res["gyro"]["good_rate"] >= res["CCD"]["good_rate"] + 0.2, res
