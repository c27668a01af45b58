"""The daemon's stage threads (``[daemon] overlap_stages``): the same events, in the same order,
as the stages one after the other; a stage's failure is its frame's error event, in order; frames
inside the threads when the loop stops are finished, not lost. No sleeps: the stages are
scripted."""

from __future__ import annotations

import threading
from types import SimpleNamespace

from device.config import DaemonConfig
from device.daemon import FRAME, PLACE_CHANGE, Daemon, StageSlot
from device.events import EventBus
from hal.types import Frame


class Recorded:
    """A sink that keeps every event."""

    name = "recorded"

    def __init__(self):
        self.events = []

    def emit(self, event, line):
        self.events.append(dict(event))

    def close(self):
        pass


class Counting:
    """A stage that writes an event per frame, with what the stage before it left."""

    def __init__(self, name, before=None, fail_on=(), changes_on=()):
        self.name, self.before, self.fail_on, self.changes_on = name, before, fail_on, changes_on
        self.threads = set()

    def warm_up(self):
        pass

    def process(self, work):
        self.threads.add(threading.get_ident())
        seq = int(work.frame.seq)
        if seq in self.fail_on:
            raise RuntimeError(f"{self.name} broke on {seq}")
        work.results[self.name] = seq
        if seq in self.changes_on:
            work.place_changed = True
        seen = None if self.before is None else work.results.get(self.before)
        work.events.append({"type": self.name, "seq": seq, "before": seen})


def _bundles(n):
    def make():
        for k in range(n):
            frame = Frame(image=None, seq=k, t_host_ns=1_000 + k)
            yield SimpleNamespace(frame=frame, imu=(), gps=())

    return make


def _run(overlap, n=12, max_frames=None):
    odo = Counting("odometry")
    place = Counting("place", before="odometry", fail_on={5}, changes_on={3, 8})
    layout = Counting("layout", before="place")
    slots = [
        StageSlot("odometry", odo, FRAME),
        StageSlot("place", place, FRAME),
        StageSlot("layout", layout, PLACE_CHANGE),
    ]
    sink = Recorded()
    daemon = Daemon(
        _bundles(n),
        slots,
        EventBus([sink]),
        config=DaemonConfig(overlap_stages=overlap, max_frames=max_frames),
        health_events=False,
    )
    stats = daemon.run(threading.Event())
    return sink.events, stats, (odo, place, layout), slots


def test_overlapped_stages_give_the_events_of_the_serial_loop():
    serial, s_stats, _, _ = _run(False)
    overlapped, o_stats, stages, slots = _run(True)
    assert overlapped == serial and o_stats.frames == s_stats.frames == 12
    kinds = [(e["type"], e.get("seq")) for e in overlapped]
    # frame 5: place failed (its error event in its frame's place), so the layout saw no place
    assert kinds[:4] == [("odometry", 0), ("place", 0), ("odometry", 1), ("place", 1)]
    error = next(e for e in overlapped if e["type"] == "error")
    assert error["source"] == "stage place" and "broke on 5" in error["message"]
    assert kinds.index(("odometry", 5)) < overlapped.index(error) < kinds.index(("odometry", 6))
    assert [e["seq"] for e in overlapped if e["type"] == "layout"] == [3, 8]
    assert slots[1].failures == 1 and slots[2].runs == 2
    # each stage on its own thread, and not the loop's
    odo, place, layout = stages
    assert len(odo.threads | place.threads | layout.threads) == 3
    assert threading.get_ident() not in odo.threads | place.threads | layout.threads


def test_frames_inside_the_threads_at_max_frames_are_finished():
    events, stats, _, _ = _run(True, n=50, max_frames=7)
    assert stats.frames == 7 and stats.reason == "--max-frames 7"
    assert [e["seq"] for e in events if e["type"] == "odometry"] == list(range(7))


def test_one_filled_slot_runs_on_the_loops_thread():
    odo = Counting("odometry")
    daemon = Daemon(
        _bundles(3),
        [StageSlot("odometry", odo, FRAME), StageSlot("place", None, FRAME, "no model")],
        EventBus([Recorded()]),
        health_events=False,
    )
    daemon.run(threading.Event())
    assert odo.threads == {threading.get_ident()}
