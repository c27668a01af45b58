"""The helmet daemon: sensors through the HAL's stream, the pipeline's stages, events to sinks.

Threads::

    sensor threads (hal.stream.SensorStream, one per device, supervised devices inside)
        -> feeder thread: FrameBundle(frame, imu since the last frame, gps) -> handoff queue
        -> processing loop (this thread): stages in order -> events -> EventBus -> sinks
                                          + recording, health every few seconds, WATCHDOG=1

The handoff between the stream and the stages keeps the pipeline on the newest frame: with live
sources it holds ``queue_size`` bundles and drops the oldest, counted (its IMU samples and fixes
are carried over into the next bundle, so the gyro integration and GPS reports lose nothing);
with unpaced sources (replay) it waits, so a replay processes every frame and gives the same
events each time.

Stages (:class:`Stage`) are small objects driven frame by frame; each :class:`StageSlot` holds one
or is empty with the reason (then the daemon emits no events of that kind and says so in every
``health`` event). ``trigger`` says when a slot runs: ``frame`` (every frame: odometry, place) or
``place_change`` (layout: only on a frame whose filtered place changed).

Watchdog: ``WATCHDOG=1`` is sent after a frame went through every stage, or, while the camera is
known to be down (the supervisor is reopening it), after each turn of the degraded loop (which
still sends health events); a loop that hangs sends nothing and systemd restarts the service.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from device.config import DaemonConfig
from device.events import EventBus
from device.notify import Notifier
from device.supervisor import FAILED, OK, SupervisedDevice
from hal.device import Device
from hal.types import Frame, GpsFix, ImuSample

log = logging.getLogger(__name__)

FRAME, PLACE_CHANGE = "frame", "place_change"


@dataclass
class FrameWork:
    """What one frame carries through the stages; each stage reads and fills its part.

    Attributes
    ----------
    frame
        The camera frame (``image`` uint8 (H, W)).
    imu
        IMU samples since the previous processed frame, time order.
    gps
        GPS fixes since the previous processed frame.
    t_ns
        The frame's host monotonic time, ns (the ``t_ns`` of its events).
    results
        Stage name -> its result object (the pipeline's own types).
    place_changed
        Set by the place stage when the filtered place changed on this frame.
    events
        Events the stages made for this frame (dicts without ``t_ns``: the daemon adds it).
    timings_ms
        Stage name -> wall time of its ``process``, ms.
    """

    frame: Frame
    imu: tuple[ImuSample, ...] = ()
    gps: tuple[GpsFix, ...] = ()
    results: dict[str, Any] = field(default_factory=dict)
    place_changed: bool = False
    events: list[dict[str, Any]] = field(default_factory=list)
    timings_ms: dict[str, float] = field(default_factory=dict)

    @property
    def t_ns(self) -> int:
        return int(self.frame.t_host_ns)


class Stage(Protocol):
    """One pipeline stage as the daemon drives it (no threads, no files of its own)."""

    name: str

    def warm_up(self) -> None:
        """Compile or load its numba kernels (before READY=1), e.g. on a blank frame."""

    def process(self, work: FrameWork) -> None:
        """Process one frame: store the result in ``work.results[name]``, append events."""


@dataclass
class StageSlot:
    """A place for one stage: ``stage`` None means the slot is empty, for ``reason``."""

    name: str
    stage: Stage | None
    trigger: str = FRAME
    reason: str = ""
    runs: int = 0
    failures: int = 0
    times_ms: collections.deque = field(default_factory=lambda: collections.deque(maxlen=2000))

    def health(self) -> dict[str, Any]:
        if self.stage is None:
            return {"state": "missing", "reason": self.reason}
        out: dict[str, Any] = {"state": "running", "runs": self.runs, "failures": self.failures}
        if self.times_ms:
            out["median_ms"] = round(float(np.median(self.times_ms)), 3)
        return out


@dataclass
class RunStats:
    """What a run did (the summary of ``omnihelm run`` / ``replay``)."""

    frames: int = 0
    dropped: int = 0
    events: dict[str, int] = field(default_factory=dict)
    latency_ms: list[float] = field(default_factory=list)
    stage_ms: dict[str, list[float]] = field(default_factory=dict)
    wall_s: float = 0.0
    exit_status: int = 0
    reason: str = ""


class _End:
    """The feeder's end marker, with the exception that ended the stream (None: it ended)."""

    def __init__(self, error: BaseException | None) -> None:
        self.error = error


class _Handoff:
    """The bundles between the stream and the stages: live = drop the oldest (its IMU samples
    and fixes are kept for the next one), unpaced = wait for room."""

    def __init__(self, size: int, live: bool) -> None:
        self._cond = threading.Condition()
        self._items: collections.deque = collections.deque()
        self._size = max(1, size)
        self._live = live
        self.dropped = 0
        self._closed = False

    def put(self, item: Any) -> None:
        with self._cond:
            if not isinstance(item, _End):
                while not self._live and len(self._items) >= self._size and not self._closed:
                    self._cond.wait(0.1)
                if self._live and len(self._items) >= self._size:
                    old = self._items.popleft()
                    self.dropped += 1
                    item = _merge_dropped(old, item)
            self._items.append(item)
            self._cond.notify_all()

    def get(self, timeout: float) -> Any | None:
        with self._cond:
            if not self._items:
                self._cond.wait(timeout)
            if not self._items:
                return None
            item = self._items.popleft()
            self._cond.notify_all()
            return item

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()


def _merge_dropped(old, new):
    """``new`` with the IMU samples and fixes of the dropped ``old`` bundle in front."""
    imu = tuple(getattr(old, "imu", ())) + tuple(getattr(new, "imu", ()))
    gps = tuple(getattr(old, "gps", ())) + tuple(getattr(new, "gps", ()))
    return type(new)(new.frame, imu, gps)


def warm_up(slots: Iterable[StageSlot]) -> None:
    """Compile (or load from the numba cache) every stage's kernels (before READY=1)."""
    for slot in slots:
        if slot.stage is not None:
            t0 = time.perf_counter()
            slot.stage.warm_up()
            log.info("%s: warmed up in %.2f s", slot.name, time.perf_counter() - t0)


def _percentile(values: Sequence[float], q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q)) if len(values) else 0.0


class Daemon:
    """Run the pipeline's stages over a stream of frame bundles and emit events.

    Parameters
    ----------
    bundles
        Builds the iterable of ``FrameBundle(frame, imu, gps)`` (called once, in the feeder
        thread): normally ``SensorStream(...).frames``.
    slots
        The stage slots, in order (odometry, place, layout).
    bus
        Where events go.
    config
        Loop tunables.
    live
        True: live sources (drop the oldest bundle when behind); False: replay (lossless).
    sensors
        Kind -> device, for health (supervised devices report state and failures).
    notifier
        sd_notify client.
    recorder
        Called as ``recorder(work)`` after the stages (``--record``); None: no recording.
    health_events
        False: no ``health`` events (replay: their timings differ between runs).
    on_progress
        Called with the processed frame count after each frame (a progress bar).
    stream_drops
        Samples the sensor stream dropped per sensor kind (its live queues), for health.
    clock
        Monotonic seconds (tests inject one).
    speech
        The announcer's sink (:class:`device.speech.SpeechSink`): polled each turn of the loop
        for the ``speech`` events to emit and record; None: no speech.
    """

    def __init__(
        self,
        bundles: Callable[[], Iterable[Any]],
        slots: Sequence[StageSlot],
        bus: EventBus,
        *,
        config: DaemonConfig | None = None,
        live: bool = True,
        sensors: Mapping[str, Device] | None = None,
        notifier: Notifier | None = None,
        recorder: Callable[[FrameWork], None] | None = None,
        health_events: bool = True,
        on_progress: Callable[[int], None] | None = None,
        stream_drops: Callable[[], Mapping[str, int]] | None = None,
        clock: Callable[[], float] = time.monotonic,
        speech: Any = None,
    ) -> None:
        self._bundles = bundles
        self.slots = list(slots)
        self.bus = bus
        self.config = config or DaemonConfig()
        self.live = live
        self.sensors = dict(sensors or {})
        self.notifier = notifier or Notifier({})
        self.recorder = recorder
        self.health_events = health_events
        self.on_progress = on_progress
        self._stream_drops = stream_drops or dict
        self._clock = clock
        self.speech = speech  # voice: the announcer, polled by the loop
        self.stats = RunStats()
        self.record_error: str | None = None
        self._handoff = _Handoff(self.config.queue_size, live)
        self._sensor_counts: collections.Counter[str] = collections.Counter()
        self._interval_frames = 0
        self._interval_latency: list[float] = []
        self._interval_start = clock()
        self._interval_counts: collections.Counter[str] = collections.Counter()

    # ------------------------------------------------------------------ the loop
    def run(self, stop: threading.Event | None = None) -> RunStats:
        """Process until the sources end, ``max_frames``, ``stop``, or a sensor gives up.

        ``stats.exit_status`` is 0, or 1 when a sensor failed past its limit or the stream
        broke; the caller sends READY=1 before (after :meth:`warm_up` and opening the sensors).
        """
        stop = stop or threading.Event()
        start = self._clock()
        feeder = threading.Thread(target=self._feed, args=(stop,), name="feeder", daemon=True)
        feeder.start()
        self.notifier.ready(self._status_line())
        next_health = self._clock() + self.config.health_interval_s
        max_frames = self.config.max_frames
        try:
            while not stop.is_set():
                item = self._handoff.get(0.25)
                if isinstance(item, _End):
                    if stop.is_set():
                        break  # the feeder ended the stream because a stop was asked for
                    if self._failed_sensors():
                        break
                    if item.error is not None:
                        self.stats.exit_status = 1
                        self.stats.reason = f"sensor stream failed: {item.error}"
                        self._error("stream", str(item.error), self._now_ns())
                    else:
                        self.stats.reason = "the sources ended"
                    break
                if item is not None:
                    self._process(item)
                    self.notifier.watchdog()
                    if max_frames is not None and self.stats.frames >= max_frames:
                        self.stats.reason = f"--max-frames {max_frames}"
                        break
                elif self._camera_down():
                    self.notifier.watchdog()  # the degraded loop is alive: health goes on
                self._speech_turn()  # voice: what is due is said (never waits for audio)
                if self._failed_sensors():
                    break
                if self._clock() >= next_health:
                    self._health()
                    next_health = self._clock() + self.config.health_interval_s
        finally:
            stop.set()
            self._handoff.close()
            self.notifier.stopping()
            if self.speech is not None:  # voice: "navigation stopped" (urgent)
                self._emit_speech(self.speech.announcer.shutdown(self._now_ns()))
            feeder.join(2.0)
        if not self.stats.reason:
            self.stats.reason = "stopped by a signal"
        if self.health_events:
            self._health()
        self.stats.dropped = self._handoff.dropped
        self.stats.events = dict(self.bus.counts)
        self.stats.wall_s = self._clock() - start
        return self.stats

    def _failed_sensors(self) -> bool:
        """True (and the exit status set) when a sensor failed past the supervisor's limit."""
        failed = [k for k, d in self.sensors.items() if getattr(d, "state", OK) == FAILED]
        if failed:
            self.stats.exit_status = 1
            self.stats.reason = f"{', '.join(failed)}: failed past the limit"
        return bool(failed)

    def _feed(self, stop: threading.Event) -> None:
        error: BaseException | None = None
        try:
            for bundle in self._bundles():
                if stop.is_set():
                    break
                self._handoff.put(bundle)
        except BaseException as exc:  # reported by the loop; the traceback goes to the log
            log.exception("sensor stream failed")
            error = exc
        self._handoff.put(_End(error))

    def _camera_down(self) -> bool:
        camera = self.sensors.get("camera")
        return camera is not None and getattr(camera, "state", OK) != OK

    def _now_ns(self) -> int:
        return time.monotonic_ns()

    def _process(self, bundle: Any) -> None:
        t0 = time.perf_counter()
        work = FrameWork(bundle.frame, tuple(bundle.imu), tuple(bundle.gps))
        self._sensor_counts["camera"] += 1
        self._sensor_counts["imu"] += len(work.imu)
        self._sensor_counts["gps"] += len(work.gps)
        for fix in work.gps:
            self.bus.emit(gps_event(fix))
        for slot in self.slots:
            if slot.stage is None or (slot.trigger == PLACE_CHANGE and not work.place_changed):
                continue
            s0 = time.perf_counter()
            try:
                slot.stage.process(work)
            except Exception as exc:  # one bad frame must not end the helmet's run
                slot.failures += 1
                if slot.failures in (1, 10, 100) or slot.failures % 1000 == 0:
                    log.exception("stage %s failed on frame %d", slot.name, work.frame.seq)
                self._error(f"stage {slot.name}", f"{type(exc).__name__}: {exc}", work.t_ns)
                continue
            ms = (time.perf_counter() - s0) * 1e3
            slot.runs += 1
            slot.times_ms.append(ms)
            work.timings_ms[slot.name] = ms
            self.stats.stage_ms.setdefault(slot.name, []).append(ms)
        for event in work.events:
            event.setdefault("t_ns", work.t_ns)
            self.bus.emit(event)
        if self.recorder is not None:
            try:
                self.recorder(work)
            except Exception as exc:  # disk full, card removed: the helmet goes on without it
                log.error("recording failed, the pipeline goes on without it: %s", exc)
                self.recorder = None
                self.record_error = str(exc)
                self._error("record", str(exc), work.t_ns)
        latency = (time.perf_counter() - t0) * 1e3
        self.stats.frames += 1
        self.stats.latency_ms.append(latency)
        self._interval_frames += 1
        self._interval_latency.append(latency)
        if self.on_progress is not None:
            self.on_progress(self.stats.frames)

    # voice: the announcer's turn; its events go to the sinks and into the recording
    def _speech_turn(self) -> None:
        if self.speech is None:
            return
        states = {k: getattr(d, "state", OK) for k, d in self.sensors.items()}
        events = self.speech.poll(self._now_ns(), states)
        self._emit_speech(events)
        if any(e["type"] == "error" for e in events):
            self._health()  # a voice that cannot play is in health now, not at the next interval

    def _emit_speech(self, events: list[dict[str, Any]]) -> None:
        for event in events:
            self.bus.emit(event)
            if self.recorder is not None and hasattr(self.recorder, "write_event"):
                try:
                    self.recorder.write_event(event)
                except Exception as exc:
                    log.error("recording a speech event failed: %s", exc)

    def _error(self, source: str, message: str, t_ns: int) -> None:
        self.bus.emit({"type": "error", "t_ns": t_ns, "source": source, "message": message})

    def report_sensor_error(self, kind: str, message: str) -> None:
        """Supervisor callback: a sensor failed (an ``error`` event)."""
        self._error(kind, message, self._now_ns())

    def health(self) -> dict[str, Any]:
        """The ``health`` event of the interval since the previous one (and starts a new one)."""
        now = self._clock()
        span = max(now - self._interval_start, 1e-9)
        sensors: dict[str, Any] = {}
        for kind, dev in self.sensors.items():
            state = dev.health() if isinstance(dev, SupervisedDevice) else {"state": OK}
            n = self._sensor_counts[kind] - self._interval_counts[kind]
            state["fps"] = round(n / span, 2)
            # dropped by the stream's queue (a reader fell behind), plus, for the camera, the
            # frames the pipeline skipped to stay on the newest one
            state["drops"] = int(self._stream_drops().get(kind, 0))
            if kind == "camera":
                state["drops"] += self._handoff.dropped
            sensors[kind] = state
        lat = self._interval_latency
        event: dict[str, Any] = {
            "type": "health",
            "t_ns": self._now_ns(),
            "fps": round(self._interval_frames / span, 2),
            "frames": self.stats.frames,
            "dropped": self._handoff.dropped,
            "latency_ms": (
                {"median": round(_percentile(lat, 50), 3), "p99": round(_percentile(lat, 99), 3)}
                if lat
                else None
            ),
            "sensors": sensors,
            "stages": {slot.name: slot.health() for slot in self.slots},
            "sinks": [sink.name for sink in self.bus.sinks],
        }
        if self.speech is not None:  # voice: "failed" with the reason when audio does not play
            event["speech"] = self.speech.health()
        self._interval_start = now
        self._interval_frames = 0
        self._interval_latency = []
        self._interval_counts = self._sensor_counts.copy()
        return event

    def _health(self) -> None:
        event = self.health()
        if self.health_events:
            self.bus.emit(event)
        self.notifier.status(self._status_line(event))

    def _status_line(self, event: dict[str, Any] | None = None) -> str:
        if event is None:
            return "started"
        return f"{event['fps']:.1f} frames/s, {event['frames']} frames, {event['dropped']} dropped"


def gps_event(fix: GpsFix) -> dict[str, Any]:
    """The ``gps`` event of one fix (null fields stay null)."""
    return {
        "type": "gps",
        "t_ns": int(fix.t_host_ns),
        "utc": None if fix.utc is None else fix.utc.isoformat(),
        "lat": fix.lat,
        "lon": fix.lon,
        "alt": fix.alt,
        "mode": int(fix.mode),
        "sats": fix.sats,
        "hdop": fix.hdop,
    }


__all__ = [
    "FRAME",
    "PLACE_CHANGE",
    "Daemon",
    "FrameWork",
    "RunStats",
    "Stage",
    "StageSlot",
    "gps_event",
    "warm_up",
]
