"""``omnihelm bench --cores``: the stages through the pipelined runner, on fake stages."""

from __future__ import annotations

import numpy as np
import pytest

from device.cli import main
from device.commands.bench import _parse_cores, run_stages
from device.daemon import FRAME, PLACE_CHANGE, StageSlot
from hal.stream import FrameBundle
from hal.types import Frame


class Counter:
    """A stage that numbers the frames it sees (its state must follow the frame order)."""

    def __init__(self, name: str, change_every: int = 0) -> None:
        self.name = name
        self.seen: list[int] = []
        self.change_every = change_every

    def process(self, work) -> None:
        self.seen.append(int(work.frame.seq))
        work.results[self.name] = len(self.seen)
        if self.change_every and work.frame.seq % self.change_every == 0:
            work.place_changed = True


def _bundles(n: int) -> list[FrameBundle]:
    image = np.zeros((4, 4), np.uint8)
    return [FrameBundle(Frame(image, k, 1_000_000_000 + k * 33_000_000), (), ()) for k in range(n)]


@pytest.mark.parametrize("pipelined", [False, True], ids=["serial", "pipelined"])
def test_run_stages_every_frame_in_order_layout_on_changes_only(pipelined):
    odo, place, layout = Counter("odometry"), Counter("place", change_every=5), Counter("layout")
    slots = [
        StageSlot("odometry", odo, FRAME),
        StageSlot("place", place, FRAME),
        StageSlot("layout", layout, PLACE_CHANGE),
        StageSlot("missing", None, FRAME, "not in this build"),
    ]
    out = run_stages(_bundles(20), slots, pipelined=pipelined)
    assert odo.seen == place.seen == list(range(20))
    assert layout.seen == [0, 5, 10, 15]
    assert {k: v["frames"] for k, v in out["stages"].items()} == {
        "odometry": 20,
        "place": 20,
        "layout": 4,
    }
    assert out["fps"] > 0 and out["latency_ms"]["median"] >= 0
    assert out["stages"]["odometry"]["cpu_ms"]["median"] >= 0


@pytest.mark.parametrize("text", ["0", "1,x", "", "99999"])
def test_bad_core_counts_are_usage_errors(text, capsys):
    with pytest.raises(ValueError, match="--cores"):
        _parse_cores(text)
    assert main(["bench", "--cores", text]) == 2
    err = capsys.readouterr().err
    assert "--cores" in err and "expected core counts from 1 to" in err
