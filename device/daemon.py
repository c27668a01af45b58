"""The helmet daemon: sensors through the HAL's stream, the pipeline's stages, events to sinks.

Threads::

    sensor threads (hal.stream.SensorStream, one per device, supervised devices inside)
        -> the camera's queue ([daemon] queue_size frames; the IMU's and GPS's own queues)
        -> processing loop (this thread): FrameBundle(frame, imu since the last frame, gps)
           -> stages in order -> events -> EventBus -> sinks
           + recording, health every few seconds, WATCHDOG=1
           + the wearer's commands (WearerInput.drain)
    stage threads ([daemon] overlap_stages, device.scheduler.Pipeline): one per filled slot,
        each stage's frames in order, frame k's place beside frame k + 1's odometry; the frame's
        events, recording and counts are done by the last stage's thread, in frame order
    wearer-input thread (the button) and the events socket's thread -> command queue
    recorder thread (``--record``, device.recorder.RecorderThread): the loop only queues the
        frame's work; its encoding and writing are done there, in order

One queue between the camera and the stages, the stream's (``SensorStream(...,
queue_size={"camera": queue_size})``, built by :func:`device.runtime.run`): with live sources it
holds ``queue_size`` frames and drops the oldest, counted in the stream's drops (the IMU samples
and fixes of a dropped frame go to the next bundle, once, so the gyro integration and GPS
reports lose nothing); with unpaced sources (replay) it waits, so a replay processes every frame
and gives the same events each time.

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
import functools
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
from device.scheduler import Pipeline
from device.supervisor import FAILED, OK, SupervisedDevice
from device.wearer_input import WearerInput
from device.work import FrameWork
from hal.device import Device
from hal.types import GpsFix

log = logging.getLogger(__name__)

FRAME, PLACE_CHANGE = "frame", "place_change"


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
        Builds the iterable of ``FrameBundle(frame, imu, gps)`` (called once, iterated by the
        loop), None items when no frame came for a while (the loop's turn for health and the
        watchdog): normally ``SensorStream(...).frames(timeout=0.25)``.
    slots
        The stage slots, in order (odometry, place, layout).
    bus
        Where events go.
    config
        Loop tunables.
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
        Samples the sensor stream dropped per sensor kind (its live queues; the camera's are
        the frames the pipeline skipped to stay on the newest ones), for health.
    imu_unused
        Why an IMU that is there is not used (the calibration has no ``[imu]``), for health;
        None: used (or none).
    clock
        Monotonic seconds (tests inject one).
    wearer
        The wearer's commands (button, socket): run on each turn of the loop, in this thread
        (issue 18 item 4); None: no commands.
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
        sensors: Mapping[str, Device] | None = None,
        notifier: Notifier | None = None,
        recorder: Callable[[FrameWork], None] | None = None,
        health_events: bool = True,
        on_progress: Callable[[int], None] | None = None,
        stream_drops: Callable[[], Mapping[str, int]] | None = None,
        imu_unused: str | None = None,
        clock: Callable[[], float] = time.monotonic,
        wearer: WearerInput | None = None,
        speech: Any = None,
    ) -> None:
        self._bundles = bundles
        self.wearer = wearer
        self.slots = list(slots)
        self.bus = bus
        self.config = config or DaemonConfig()
        self.sensors = dict(sensors or {})
        self.notifier = notifier or Notifier({})
        self.recorder = recorder
        self.health_events = health_events
        self.on_progress = on_progress
        self._stream_drops = stream_drops or dict
        self.imu_unused = imu_unused
        self._clock = clock
        # every emit, from this thread, the last stage's thread and the supervisors': the sinks
        # (and the speech policy behind them) see one event at a time
        self._emit_lock = threading.RLock()
        self.speech = speech  # the announcer, polled by the loop
        self.stats = RunStats()
        self.record_error: str | None = None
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
        self.notifier.ready(self._status_line())
        next_health = self._clock() + self.config.health_interval_s
        max_frames = self.config.max_frames
        bundles = iter(self._bundles())
        runner = self._runner()
        submitted = 0
        try:
            while not stop.is_set():
                try:
                    item = next(bundles)
                except StopIteration:
                    if stop.is_set() or self._failed_sensors():
                        break
                    self.stats.reason = "the sources ended"
                    break
                except Exception as exc:  # reported as an event; the traceback goes to the log
                    log.exception("sensor stream failed")
                    if self._failed_sensors():
                        break
                    self.stats.exit_status = 1
                    self.stats.reason = f"sensor stream failed: {exc}"
                    self._error("stream", str(exc), self._now_ns())
                    break
                if item is not None:
                    work = self._begin(item)
                    if runner is None:
                        for slot in self.slots:
                            self._run_slot(slot, work)
                        self._finish(work)
                    else:
                        runner.submit(work)  # waits while the first stage is busy
                    submitted += 1
                    self.notifier.watchdog()
                    if max_frames is not None and submitted >= max_frames:
                        self.stats.reason = f"--max-frames {max_frames}"
                        break
                elif self._camera_down():
                    self.notifier.watchdog()  # the degraded loop is alive: health goes on
                # wearer input (issue 18): the commands queued by the button and the socket
                # run here, at least every 0.25 s, in the thread that drives the announcer
                if self.wearer is not None:
                    for event in self.wearer.drain():
                        self._emit(event)
                self._speech_turn()  # what is due is said (never waits for audio)
                if self._failed_sensors():
                    break
                if self._clock() >= next_health:
                    self._health()
                    next_health = self._clock() + self.config.health_interval_s
        finally:
            if runner is not None:
                runner.close()  # the frames inside go through the stages and are emitted
            stop.set()
            self.notifier.stopping()
            if self.speech is not None:  # "navigation stopped" (urgent)
                self._emit_speech(self.speech.announcer.shutdown(self._now_ns()))
            close = getattr(bundles, "close", None)
            if close is not None:
                close()  # a generator's finally (the stream's close) runs now
        if not self.stats.reason:
            self.stats.reason = "stopped by a signal"
        if self.health_events:
            self._health()
        self.stats.dropped = self._dropped()
        self.stats.events = dict(self.bus.counts)
        self.stats.wall_s = self._clock() - start
        return self.stats

    def _dropped(self) -> int:
        """Frames the camera's queue dropped (the pipeline was behind)."""
        return int(self._stream_drops().get("camera", 0))

    def _failed_sensors(self) -> bool:
        """True (and the exit status set) when a sensor failed past the supervisor's limit."""
        failed = [k for k, d in self.sensors.items() if getattr(d, "state", OK) == FAILED]
        if failed:
            self.stats.exit_status = 1
            self.stats.reason = f"{', '.join(failed)}: failed past the limit"
        return bool(failed)

    def _camera_down(self) -> bool:
        camera = self.sensors.get("camera")
        return camera is not None and getattr(camera, "state", OK) != OK

    def _now_ns(self) -> int:
        return time.monotonic_ns()

    def _runner(self) -> Pipeline | None:
        """The stage threads (``[daemon] overlap_stages`` and more than one filled slot), or
        None: the stages run one after the other on the loop's thread."""
        slots = [slot for slot in self.slots if slot.stage is not None]
        if not self.config.overlap_stages or len(slots) < 2:
            return None
        return Pipeline(
            [(slot.name, functools.partial(self._run_slot, slot)) for slot in slots],
            sink=self._finish,
        )

    def _begin(self, bundle: Any) -> FrameWork:
        """The frame's work, its sensors counted and its fixes' events first in its events."""
        work = FrameWork(bundle.frame, tuple(bundle.imu), tuple(bundle.gps))
        work.started = time.perf_counter()
        self._sensor_counts["camera"] += 1
        self._sensor_counts["imu"] += len(work.imu)
        self._sensor_counts["gps"] += len(work.gps)
        work.events.extend(gps_event(fix) for fix in work.gps)
        return work

    def _run_slot(self, slot: StageSlot, work: FrameWork) -> None:
        """One stage on one frame (any thread: a slot's frames come one at a time, in order)."""
        if slot.stage is None or (slot.trigger == PLACE_CHANGE and not work.place_changed):
            return
        s0 = time.perf_counter()
        try:
            slot.stage.process(work)
        except Exception as exc:  # one bad frame must not end the helmet's run
            slot.failures += 1
            if slot.failures in (1, 10, 100) or slot.failures % 1000 == 0:
                log.exception("stage %s failed on frame %d", slot.name, work.frame.seq)
            work.events.append(
                {
                    "type": "error",
                    "t_ns": work.t_ns,
                    "source": f"stage {slot.name}",
                    "message": f"{type(exc).__name__}: {exc}",
                }
            )
            return
        ms = (time.perf_counter() - s0) * 1e3
        slot.runs += 1
        slot.times_ms.append(ms)
        work.timings_ms[slot.name] = ms

    def _finish(self, work: FrameWork) -> None:
        """The frame's events, recording and counts (the loop's or the last stage's thread,
        frames in order)."""
        with self._emit_lock:
            for name, ms in work.timings_ms.items():
                self.stats.stage_ms.setdefault(name, []).append(ms)
            for event in work.events:
                event.setdefault("t_ns", work.t_ns)
                self.bus.emit(event)
            if self.recorder is not None:
                try:
                    self.recorder(work)
                except Exception as exc:  # disk full, card removed: the helmet goes on
                    log.error("recording failed, the pipeline goes on without it: %s", exc)
                    self.recorder = None
                    self.record_error = str(exc)
                    self._error("record", str(exc), work.t_ns)
            latency = (time.perf_counter() - work.started) * 1e3
            self.stats.frames += 1
            self.stats.latency_ms.append(latency)
            self._interval_frames += 1
            self._interval_latency.append(latency)
        if self.on_progress is not None:
            self.on_progress(self.stats.frames)

    def _emit(self, event: dict[str, Any]) -> None:
        with self._emit_lock:
            self.bus.emit(event)

    # the announcer's turn; its events go to the sinks and into the recording
    def _speech_turn(self) -> None:
        if self.speech is None:
            return
        states = {k: getattr(d, "state", OK) for k, d in self.sensors.items()}
        with self._emit_lock:
            events = self.speech.poll(self._now_ns(), states)
            self._emit_speech(events)
        if any(e["type"] == "error" for e in events):
            self._health()  # a voice that cannot play is in health now, not at the next interval

    def _emit_speech(self, events: list[dict[str, Any]]) -> None:
        with self._emit_lock:
            for event in events:
                self.bus.emit(event)
                self._record_event(event)

    def _record_event(self, event: dict[str, Any]) -> None:
        """A speech or health event into the recording (under the emit lock)."""
        if self.recorder is not None and hasattr(self.recorder, "write_event"):
            try:
                self.recorder.write_event(event)
            except Exception as exc:
                log.error("recording a %s event failed: %s", event.get("type"), exc)

    def _error(self, source: str, message: str, t_ns: int) -> None:
        self._emit({"type": "error", "t_ns": t_ns, "source": source, "message": message})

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
            # dropped by the stream's queue: for the camera, the frames the pipeline skipped to
            # stay on the newest ones
            state["drops"] = int(self._stream_drops().get(kind, 0))
            if kind == "imu" and self.imu_unused:
                state["unused"] = self.imu_unused
            sensors[kind] = state
        lat = self._interval_latency
        event: dict[str, Any] = {
            "type": "health",
            "t_ns": self._now_ns(),
            "fps": round(self._interval_frames / span, 2),
            "frames": self.stats.frames,
            "dropped": self._dropped(),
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
        with self._emit_lock:  # the interval's counts are the last stage's thread's too
            event = self.health()
            if self.health_events:
                self.bus.emit(event)
                self._record_event(event)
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
    "RunStats",
    "Stage",
    "StageSlot",
    "gps_event",
    "warm_up",
]
