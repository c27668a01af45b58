"""A place change below half its filter's posterior: confirmed once when the posterior reaches it,
as the place stage's second event (what lets the announcer say a place the filter holds)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from device.events import StdoutSink
from device.stages import PlaceStage, _Shared
from device.work import FrameWork
from hal.types import Frame
from pipeline.frontend import CONFIRMED_POSTERIOR, Confirmation, PlaceUpdate


def test_a_change_below_half_is_confirmed_once_when_its_posterior_reaches_half():
    assert CONFIRMED_POSTERIOR == 0.5
    c = Confirmation()
    frames = [
        (True, 0.36),  # a change below half
        (False, 0.42),
        (False, 0.5),  # reached: confirmed
        (False, 0.9),
        (True, 0.7),  # a change above half: nothing to confirm
        (False, 0.95),
        (True, 0.4),
        (True, 0.3),  # another change before the first was confirmed: only it waits
        (False, 0.6),
        (False, 0.2),
        (False, 0.7),
    ]
    got = [c.update(changed, p) for changed, p in frames]
    assert got == [False, False, True, False, False, False, False, False, True, False, False]


class ScriptedFrontEnd:
    """The place stage's front end: each frame's update from a script."""

    def __init__(self, updates):
        self.updates = iter(updates)

    def prepare(self, image, t_ns, imu, seq, exposure_s):
        return None

    def place(self, fi):
        return next(self.updates)


def _update(changed, confidence, confirmed=False, previous="door"):
    result = SimpleNamespace(label="corridor", distance=100.0, filtered_label="corridor")
    return PlaceUpdate(result, confidence, changed, previous, confirmed)


def test_the_place_stage_gives_a_change_and_its_confirmation_and_layout_runs_on_the_change_only():
    script = [_update(True, 0.36), _update(False, 0.42), _update(False, 0.51, confirmed=True)]
    stage = PlaceStage(_Shared(ScriptedFrontEnd(script)))
    works = []
    for k in range(3):
        work = FrameWork(Frame(np.zeros((4, 4), np.uint8), k, (k + 1) * 100_000_000))
        stage.process(work)
        works.append(work)
    assert [w.place_changed for w in works] == [True, False, False]
    (change,), (), (confirmation,) = (w.events for w in works)
    assert change["category"] == confirmation["category"] == "corridor"
    assert change["confidence"] == 0.36 and "confirmed" not in change
    assert confirmation["confidence"] == 0.51 and confirmation["confirmed"] is True
    assert confirmation["previous"] == "door"  # the place before the change it confirms
    console = StdoutSink()
    console.format({"type": "place", "t_ns": 0, **change})
    line = console.format({"type": "place", "t_ns": 2 * 10**9, **confirmation})
    assert line == "   2.0 s  place: corridor, confidence 0.51 (confirmed)"
