"""device.scheduler: the pipelined runner, on fake stages synchronised by events (no sleeps)."""

from __future__ import annotations

import threading

import pytest

from device.scheduler import Pipeline, PipelineClosedError, StageError

#: every wait of these tests has a deadline: a broken runner fails instead of hanging
WAIT = 10.0


class Gate:
    """A stage that records its calls and, for the items in ``hold``, signals ``entered[k]``
    and waits for ``release[k]`` before returning."""

    def __init__(self, name: str, log: list, hold=()) -> None:
        self.name = name
        self.log = log
        self.entered = {k: threading.Event() for k in hold}
        self.release = {k: threading.Event() for k in hold}
        self.threads: set[str] = set()

    def __call__(self, item: dict) -> None:
        k = item["k"]
        self.threads.add(threading.current_thread().name)
        self.log.append((self.name, k, "start"))
        if k in self.entered:
            self.entered[k].set()
            assert self.release[k].wait(WAIT), f"{self.name} {k} never released"
        item.setdefault("seen", []).append(self.name)
        self.log.append((self.name, k, "end"))


def test_items_pass_every_stage_in_order_and_reach_the_sink_in_order():
    log: list = []
    a, b = Gate("odometry", log), Gate("place", log)
    out: list = []
    with Pipeline([("odometry", a), ("place", b)], sink=out.append, depth=2) as p:
        for k in range(20):
            p.submit({"k": k})
    assert [x["k"] for x in out] == list(range(20))
    assert all(x["seen"] == ["odometry", "place"] for x in out)
    for name in ("odometry", "place"):
        assert [k for n, k, e in log if n == name and e == "start"] == list(range(20))
        assert p.stats[name].calls == 20
        assert len(p.stats[name].cpu_ms) == len(p.stats[name].wall_ms) == 20
    # each stage on its own thread, never on the caller's
    assert a.threads == {"stage-odometry"} and b.threads == {"stage-place"}


def test_next_frames_odometry_overlaps_this_frames_place():
    log: list = []
    a = Gate("odometry", log, hold=[1])
    b = Gate("place", log, hold=[0])
    out: list = []
    p = Pipeline([("odometry", a), ("place", b)], sink=out.append)
    p.submit({"k": 0})
    p.submit({"k": 1})
    # place is inside frame 0 while odometry is inside frame 1: both calls at once
    assert b.entered[0].wait(WAIT) and a.entered[1].wait(WAIT)
    assert out == []
    a.release[1].set()
    b.release[0].set()
    p.close()
    assert [x["k"] for x in out] == [0, 1]


def test_bounded_submit_refuses_when_the_first_inbox_is_full():
    log: list = []
    a = Gate("odometry", log, hold=[0])
    p = Pipeline([("odometry", a), ("place", Gate("place", log))], depth=1)
    assert p.submit({"k": 0})
    assert a.entered[0].wait(WAIT)  # item 0 is in the call, the inbox is empty
    assert p.submit({"k": 1}, block=False)  # waits in the inbox (depth 1)
    assert not p.submit({"k": 2}, block=False)  # full: refused, not queued
    assert p.submitted == 2
    a.release[0].set()
    p.close()
    assert [k for n, k, e in log if n == "place" and e == "end"] == [0, 1]


def test_a_stage_error_names_the_stage_and_stops_the_pipeline():
    def place(item):
        if item["k"] == 2:
            raise ZeroDivisionError("no lines")

    out: list = []
    p = Pipeline([("odometry", lambda item: None), ("place", place)], sink=out.append)
    for k in range(3):
        p.submit({"k": k})
    with pytest.raises(StageError, match=r"stage 'place' failed on item 2: ZeroDivisionError"):
        p.close()
    err = p._error
    assert err.stage == "place" and err.index == 2 and isinstance(err.__cause__, ZeroDivisionError)
    assert [x["k"] for x in out] == [0, 1]
    assert not any(t.is_alive() for t in p._threads)
    with pytest.raises(StageError):
        p.submit({"k": 3})


def test_on_error_reports_and_the_item_goes_on():
    errors: list = []

    def odometry(item):
        if item["k"] == 1:
            raise ValueError("bad frame")

    out: list = []
    with Pipeline(
        [("odometry", odometry), ("place", lambda item: item.update(place=True))],
        sink=out.append,
        on_error=lambda name, item, exc: errors.append((name, item["k"], str(exc))),
    ) as p:
        for k in range(3):
            p.submit({"k": k})
    assert errors == [("odometry", 1, "bad frame")]
    assert [x["k"] for x in out] == [0, 1, 2] and all(x["place"] for x in out)
    assert p.stats["odometry"].failures == 1


def test_cancel_drops_what_waits_and_joins():
    log: list = []
    release = threading.Event()
    holder: dict = {}

    def odometry(item):
        log.append(item["k"])
        if item["k"] == 0:
            assert release.wait(WAIT)
            holder["p"].cancel()  # inside the call: items 1 and 2 are still waiting

    p = holder["p"] = Pipeline([("odometry", odometry), ("place", lambda item: None)], depth=2)
    p.submit({"k": 0})
    p.submit({"k": 1})
    p.submit({"k": 2})
    release.set()
    p.cancel()
    assert not any(t.is_alive() for t in p._threads)
    assert log == [0] and p.stats["place"].calls == 0
    with pytest.raises(PipelineClosedError):
        p.submit({"k": 3})


def test_a_blocked_submit_is_woken_by_a_failing_stage():
    a_entered, a_release = threading.Event(), threading.Event()

    def odometry(item):
        if item["k"] == 0:
            a_entered.set()
            assert a_release.wait(WAIT)
            raise RuntimeError("camera gone")

    p = Pipeline([("odometry", odometry)], depth=1)
    p.submit({"k": 0})
    assert a_entered.wait(WAIT)
    p.submit({"k": 1})  # fills the inbox
    raised = []

    def producer():
        try:
            p.submit({"k": 2})  # blocks: the inbox is full
        except StageError as exc:
            raised.append(exc)

    t = threading.Thread(target=producer)
    t.start()
    a_release.set()
    t.join(WAIT)
    assert not t.is_alive() and raised and raised[0].stage == "odometry"
    with pytest.raises(StageError):
        p.close()


@pytest.mark.parametrize(
    ("stages", "kwargs", "message"),
    [
        ([], {}, "at least one"),
        ([("a", print), ("a", print)], {}, "unique"),
        ([("a", 3)], {}, "not callable"),
        ([("a", print)], {"depth": 0}, "depth"),
    ],
    ids=["empty", "duplicate", "not-callable", "depth"],
)
def test_bad_arguments(stages, kwargs, message):
    with pytest.raises(ValueError, match=message):
        Pipeline(stages, **kwargs)
