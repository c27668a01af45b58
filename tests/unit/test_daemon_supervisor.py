"""device.supervisor: reopen with capped backoff, silence = failure, give up past a limit."""

from __future__ import annotations

import pytest

from device.config import SupervisorConfig
from device.supervisor import FAILED, OK, REOPENING, SensorGaveUpError, SupervisedDevice
from hal.device import Device
from hal.errors import DeviceInitError, DeviceIOError


class Clock:
    def __init__(self):
        self.t = 100.0
        self.slept: list[float] = []

    def __call__(self):
        return self.t

    def sleep(self, s):
        self.slept.append(round(s, 6))
        self.t += s


class Script(Device):
    """A device whose behaviour per read is scripted: a value, None (timeout) or an exception.

    ``opens`` scripts each open: True works, an exception fails."""

    def __init__(self, world):
        super().__init__()
        self.world = world
        self.uri = "fake:"

    def _open(self):
        result = self.world["opens"].pop(0) if self.world["opens"] else True
        self.world["open_calls"] += 1
        if isinstance(result, Exception):
            raise result

    def _close(self):
        self.world["closes"] += 1

    def _read(self, timeout):
        step = self.world["reads"].pop(0) if self.world["reads"] else None
        if isinstance(step, BaseException):
            raise step
        if step is None:
            self.world["clock"].t += timeout or 0.0
        return step


def _make(config=None, **world):
    clock = Clock()
    w = {"opens": [], "reads": [], "open_calls": 0, "closes": 0, "clock": clock}
    w.update(world)
    errors = []
    dev = SupervisedDevice(
        "camera",
        lambda: Script(w),
        config or SupervisorConfig(),
        clock=clock,
        sleep=clock.sleep,
        on_error=lambda k, m: errors.append((k, m)),
    )
    return dev, w, clock, errors


def test_fault_closes_and_reopens_with_doubling_capped_backoff():
    cfg = SupervisorConfig(backoff_initial_s=0.5, backoff_max_s=2.0, max_failures=0)
    dev, w, clock, errors = _make(cfg)
    dev.open()
    assert dev.state == OK
    w["reads"] = ["a", DeviceIOError("unplugged", errno=19)]
    assert dev.read(1.0) == "a"
    assert dev.read(1.0) is None  # the fault is absorbed
    assert dev.state == REOPENING and w["closes"] == 1
    assert errors == [("camera", "unplugged [ENODEV]")]
    # the reopen fails four times: waits 0.5, 1, 2, 2 (capped)
    w["opens"] = [DeviceInitError("absent")] * 4
    for _ in range(20):
        if dev.state == OK:
            break
        dev.read(10.0)
    assert clock.slept == [0.5, 1.0, 2.0, 2.0, 2.0]
    assert dev.state == OK and dev.reopens == 5
    w["reads"] = ["b"]
    assert dev.read(1.0) == "b"


def test_silence_counts_as_a_failure():
    cfg = SupervisorConfig(silence_s=3.0)
    dev, w, clock, errors = _make(cfg)
    dev.open()
    w["reads"] = [None, None, None, None]
    for _ in range(4):
        dev.read(1.0)
    assert dev.state == REOPENING
    assert "no sample for" in errors[0][1]


def test_gives_up_past_the_limit():
    cfg = SupervisorConfig(backoff_initial_s=0.1, backoff_max_s=0.1, max_failures=3)
    dev, w, clock, errors = _make(cfg, opens=[True] + [DeviceInitError("gone")] * 10)
    dev.open()
    w["reads"] = [DeviceIOError("io")]
    with pytest.raises(SensorGaveUpError, match="gave up after 4 consecutive failures"):
        for _ in range(20):
            dev.read(1.0)
    assert dev.state == FAILED
    with pytest.raises(SensorGaveUpError):
        dev.read(1.0)


def test_healthy_period_resets_the_count():
    cfg = SupervisorConfig(backoff_initial_s=0.1, healthy_s=5.0, max_failures=2)
    dev, w, clock, errors = _make(cfg)
    dev.open()
    for _ in range(5):  # fails, comes back, delivers for > healthy_s, fails again...
        w["reads"] = [DeviceIOError("io")]
        dev.read(1.0)
        while not dev.inner.is_open or dev.state != OK:
            dev.read(1.0)
        for _ in range(6):
            w["reads"] = ["x"]
            clock.t += 1.0
            assert dev.read(1.0) == "x"
        assert dev.failures == 0
    assert dev.total_failures == 5 and dev.state == OK


def test_absent_at_start_is_not_fatal():
    dev, w, clock, errors = _make(opens=[DeviceInitError("no such device")])
    dev.open()
    assert dev.is_open and dev.state == REOPENING
    assert dev.read(5.0) is None  # waits out the backoff, reopens
    assert dev.state == OK


def test_end_of_a_file_source_passes_through():
    dev, w, clock, errors = _make()
    dev.open()
    w["reads"] = [EOFError()]
    with pytest.raises(EOFError):
        dev.read(1.0)
    assert dev.total_failures == 0
