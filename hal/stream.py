"""One time-ordered stream of camera, IMU and GPS samples: :class:`SensorStream`.

``SensorStream(camera, imu, gps)`` takes OPENED HAL devices (any of them may be None) and yields
their samples (:class:`~hal.types.Frame`, :class:`~hal.types.ImuSample`,
:class:`~hal.types.GpsFix`) oldest first by ``t_host_ns``; :meth:`SensorStream.frames` groups
them per frame (:class:`FrameBundle`: the frame and the IMU samples and GPS fixes since the
previous frame). In the spirit of python-can's ``Notifier`` / ``BufferedReader``:

- **Unpaced sources** (files, sessions, the simulator at ``rate=0``: ``Device.realtime`` False)
  wait to be read, so the merge loses nothing: it takes the oldest of the devices' next samples
  and reads that device again (a k-way merge; ``live=False``, in the caller's thread).
- **Live sources** (sensors, paced replays: ``realtime`` True) do not wait: one reader thread per
  device puts its samples in a bounded queue (``queue_size``) that drops its OLDEST sample when
  full and counts it in :attr:`SensorStream.drops`. Unpaced devices in the same stream get a
  thread too but wait for room instead (nothing dropped), and the merge waits for a sample (or
  the end) of every unpaced device still running before it hands out the oldest one; a live
  device whose queue is full is handed out without that wait (a live sensor is not held back by
  a replay's pace). ``live=None`` (default) picks threads when any device is live.

Ties (equal ``t_host_ns``) go IMU, then GPS, then the frame, so a frame's bundle holds the IMU
sample taken at its own instant.

**The daemon** (live sensors, a pipeline that must work on the newest frame) iterates
:meth:`SensorStream.frames` in its processing loop with the camera's queue set to its
``[daemon] queue_size`` (``SensorStream(cam, imu, gps, queue_size={"camera": n})``, default 2):
that queue is the only one between the camera and the stages. While the pipeline works on a
frame, the camera's reader keeps at most ``n`` newer frames and drops the oldest (each counted in
:attr:`SensorStream.drops`), so the next bundle is at most ``n`` frames old, and its IMU samples
and GPS fixes still cover every instant since the previous bundle (those of a dropped frame go
to the next bundle, once; the IMU queue, 2 s by default, must outlast the slowest frame).
``frames(timeout=...)`` yields None when no frame came for that long, so the loop can send its
health and watchdog while the camera is down. Use the stream in a ``with`` block (or call
:meth:`SensorStream.close`): its reader threads run until then.

**One timebase.** Live drivers and the simulator stamp ``t_host_ns`` with this host's monotonic
clock; recorded sessions keep the recording's host clock (all their topics share it). Files
without a host clock (a folder of frames, a video, an IMU CSV, an NMEA log:
``Device.clocked`` False) carry only their own time axis, e.g. an IMU CSV from 0 s beside
frames stamped ~2739 s after boot. The stream ANCHORS each of them to its start: it calls
``device.anchor(start_ns)`` before the first read, and from then on the device stamps each
sample ``start_ns`` plus the sample's time on its own schedule (its time after the source's
first sample, as it would be paced at ``rate=1``). So sources recorded together overlap, their
first samples taken as simultaneous (the files hold nothing that would say otherwise).
``start_ns`` is ``clock()`` when the stream starts (first read, or :meth:`SensorStream.start`).

Faults: a ``HalError`` (or a backend bug) from one device is logged and kept in
:attr:`SensorStream.faults`; that device stops, the others go on. The stream ends
(``EOFError`` from :meth:`SensorStream.read`, the end of iteration) when every device has ended,
or after :meth:`SensorStream.stop` once what was already read has been handed out;
:meth:`SensorStream.frames` ends when the camera has (an IMU alone gives no bundles).
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from hal.device import Device, read_until_end
from hal.errors import HalError
from hal.types import Frame, GpsFix, ImuSample

log = logging.getLogger(__name__)

Sample = Frame | ImuSample | GpsFix

#: device kinds, in the order of the constructor's arguments
KINDS = ("camera", "imu", "gps")
#: order of equal times: the IMU sample of a frame's instant comes before the frame
_RANK = {"imu": 0, "gps": 1, "camera": 2}
_KIND_OF = {Frame: "camera", ImuSample: "imu", GpsFix: "gps"}


def kind_of(sample: Sample) -> str:
    """``"camera"``, ``"imu"`` or ``"gps"`` for a sample of that type."""
    return _KIND_OF[type(sample)]


@dataclass(frozen=True)
class StreamConfig:
    """Tunables of :class:`SensorStream`.

    Attributes
    ----------
    queue_size
        Samples each device may have waiting before a live one drops its oldest (or an unpaced
        one waits): about 1 s of 30 fps frames, 2 s of 200 Hz IMU, 16 s of 1 Hz GPS.
    read_timeout
        Seconds a reader waits in ``device.read`` before it looks at the stop flag again.
    join_timeout
        Seconds to wait for a reader thread to end at a stop; after that its device is no
        longer waited for.
    imu_wait
        Seconds :meth:`SensorStream.frames` holds a live frame for an IMU sample at or after it
        (the IMU of a frame's interval may be read after the frame), counted from the frame's
        ``t_host_ns`` or, when that is later (a replay's recorded clock), from when it was
        read. Unpaced streams always wait for it (it comes without delay).
    bundle_max
        Samples per kind :meth:`SensorStream.frames` keeps for the next bundle; while the camera
        gives no frame (stalled) older ones are dropped and counted in ``drops``: 60 s of
        200 Hz IMU.
    """

    queue_size: Mapping[str, int] = field(
        default_factory=lambda: {"camera": 30, "imu": 400, "gps": 16}
    )
    read_timeout: float = 0.25
    join_timeout: float = 2.0
    imu_wait: float = 0.1
    bundle_max: int = 12_000


@dataclass(frozen=True, slots=True)
class FrameBundle:
    """A frame and what the other sensors gave since the previous frame.

    Attributes
    ----------
    frame
        The frame.
    imu
        IMU samples with ``t_host_ns`` after the previous frame's, up to and including this
        frame's, in time order (plus any sample that arrived too late for the previous bundle,
        so none is lost).
    gps
        GPS fixes of the same interval, in time order.
    """

    frame: Frame
    imu: tuple[ImuSample, ...] = ()
    gps: tuple[GpsFix, ...] = ()


def _key(kind: str, sample: Sample) -> tuple[int, int]:
    return (sample.t_host_ns, _RANK[kind])


class _Queues:
    """Per-device bounded queues behind one lock; the consumer takes the oldest head.

    Parameters
    ----------
    sizes
        Device kind -> queue size (samples, at least 1).
    realtime
        Device kind -> :attr:`hal.device.Device.realtime` (missing kinds: True).
    stop
        Set when the stream stops: an unpaced device then stops waiting for room.
    poll
        Seconds of each wait of an unpaced device for room (between two looks at ``stop``).
    """

    def __init__(
        self,
        sizes: Mapping[str, int],
        realtime: Mapping[str, bool] | None = None,
        stop: threading.Event | None = None,
        poll: float = 0.1,
    ) -> None:
        lock = threading.Lock()
        self._readable = threading.Condition(lock)  # the consumer waits here for samples
        self._room = threading.Condition(lock)  # unpaced devices wait here for room
        self._sizes = {kind: max(1, int(n)) for kind, n in sizes.items()}
        self._queues: dict[str, collections.deque] = {kind: collections.deque() for kind in sizes}
        realtime = realtime or {}
        self._unpaced = frozenset(kind for kind in sizes if not realtime.get(kind, True))
        self._ended: set[str] = set()
        self._stop = stop or threading.Event()
        self._poll = poll
        self.dropped: collections.Counter[str] = collections.Counter()

    def put(self, kind: str, sample: Any) -> None:
        """Queue ``sample``: when full, a live device drops its oldest, an unpaced one waits.
        After :meth:`end` (a reader no longer waited for at a stop) it is dropped, counted."""
        with self._readable:
            queue, size = self._queues[kind], self._sizes[kind]
            if kind in self._ended:
                self.dropped[kind] += 1
                return
            if kind in self._unpaced:
                while len(queue) >= size and not self._stop.is_set():
                    self._room.wait(self._poll)
                # at a stop it goes in even when full (one past the bound): it was read, so the
                # final drain hands it out
            elif len(queue) >= size:
                queue.popleft()
                self.dropped[kind] += 1
                if self.dropped[kind] in (1, 10, 100) or self.dropped[kind] % 1000 == 0:
                    log.warning(
                        "%s: consumer is behind, %d samples dropped", kind, self.dropped[kind]
                    )
            queue.append(sample)
            self._readable.notify()

    def end(self, kind: str) -> None:
        """``kind`` gives no more samples (ended, faulted, or no longer waited for)."""
        with self._readable:
            self._ended.add(kind)
            self._readable.notify_all()

    def exhausted(self, kind: str | None = None) -> bool:
        """True when ``kind`` (None: every device) has ended and its queue is empty."""
        with self._readable:
            kinds = self._queues if kind is None else (kind,)
            return all(k in self._ended and not self._queues[k] for k in kinds)

    def take(self, timeout: float) -> tuple[str, Any] | None:
        """The queued sample with the smallest ``(t_host_ns, kind rank)``, or None after
        ``timeout`` s. Before it takes one, it waits (up to ``timeout``) until every unpaced
        device that has not ended has a sample queued: one of them might still give an older
        one."""
        until = time.monotonic() + timeout
        with self._readable:
            while True:
                heads = [_key(k, q[0]) + (k,) for k, q in self._queues.items() if q]
                if heads and self._merge_ready():
                    break
                if not heads and len(self._ended) == len(self._queues):
                    return None
                left = until - time.monotonic()
                if left <= 0.0:
                    return None
                self._readable.wait(left)
            kind = min(heads)[2]
            sample = self._queues[kind].popleft()
            if kind in self._unpaced:
                self._room.notify_all()
            return kind, sample

    def _merge_ready(self) -> bool:
        """True when the oldest head may be handed out now (lock held)."""
        if all(self._queues[k] or k in self._ended for k in self._unpaced):
            return True
        # a live device about to drop is not held back by a replay's pace
        return any(
            len(q) >= self._sizes[k] for k, q in self._queues.items() if k not in self._unpaced
        )


class SensorStream:
    """The time-ordered merge of opened camera, IMU and GPS devices (see the module docstring).

    Parameters
    ----------
    camera, imu, gps
        OPENED devices (:class:`hal.device.Device`), or None. The stream never opens or closes
        them; :meth:`close` (or the end of a ``with`` block) stops its reader threads.
    live
        True: one reader thread per device with bounded queues (live devices drop their oldest,
        unpaced ones wait); False: the caller's thread reads the devices, a lossless k-way merge
        (``read`` then blocks on the devices); None: True when any device is ``realtime``.
    queue_size
        Queue size per device: one int for all, or ``{"camera": 30, ...}`` (missing kinds: the
        config's). Used with reader threads only.
    clock
        Host clock in ns (``time.monotonic_ns``); gives the stream's start, the anchor of
        unclocked sources, and the IMU wait of :meth:`frames`. Inject one in tests.
    config
        The other tunables (:class:`StreamConfig`).

    Attributes
    ----------
    counts
        Samples read per device kind (dropped ones included).
    drops
        Samples dropped per device kind (live queues full).
    faults
        Device kind -> the message of the fault that stopped it.
    start_ns
        ``clock()`` at the start, or None before it.

    Raises
    ------
    ValueError
        No device, or a device that is not open.
    """

    def __init__(
        self,
        camera: Device | None = None,
        imu: Device | None = None,
        gps: Device | None = None,
        *,
        live: bool | None = None,
        queue_size: int | Mapping[str, int] | None = None,
        clock: Callable[[], int] = time.monotonic_ns,
        config: StreamConfig | None = None,
    ) -> None:
        given = {"camera": camera, "imu": imu, "gps": gps}
        self.devices: dict[str, Device] = {k: d for k, d in given.items() if d is not None}
        if not self.devices:
            raise ValueError("SensorStream: give at least one of camera, imu, gps")
        closed = [k for k, d in self.devices.items() if not d.is_open]
        if closed:
            raise ValueError(f"SensorStream: open the {', '.join(closed)} device(s) first")
        self.config = config or StreamConfig()
        sizes = dict(self.config.queue_size)
        if isinstance(queue_size, int):
            sizes = dict.fromkeys(KINDS, queue_size)
        elif queue_size is not None:
            sizes.update(queue_size)
        self._sizes = {k: int(sizes.get(k, 1)) for k in self.devices}
        self.live = any(d.realtime for d in self.devices.values()) if live is None else bool(live)
        self.clock = clock
        self.counts: collections.Counter[str] = collections.Counter()
        self.faults: dict[str, str] = {}
        self.start_ns: int | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._threads: list[threading.Thread] = []
        self._queues: _Queues | None = None
        self._joined = False
        # unthreaded merge: the next sample of each device (None: not read yet), ended devices
        self._heads: dict[str, Sample | None] = dict.fromkeys(self.devices)
        self._ended: set[str] = set()
        self._bundle_drops: collections.Counter[str] = collections.Counter()

    # ------------------------------------------------------------------------- life cycle
    def start(self) -> None:
        """Anchor the unclocked devices and start the readers (done by the first read)."""
        with self._lock:
            if self.start_ns is not None:
                return
            self.start_ns = int(self.clock())
            for kind, device in self.devices.items():
                if not getattr(device, "clocked", True):
                    device.anchor(self.start_ns)
                    log.info("%s: no host clock: anchored to the stream's start", kind)
            if not self.live:
                return
            self._queues = _Queues(
                self._sizes,
                realtime={k: d.realtime for k, d in self.devices.items()},
                stop=self._stop,
                poll=self.config.read_timeout,
            )
            for kind, device in self.devices.items():
                thread = threading.Thread(
                    target=self._reader, args=(kind, device), name=f"stream-{kind}", daemon=True
                )
                self._threads.append(thread)
                thread.start()

    def stop(self) -> None:
        """Stop reading (thread-safe, e.g. from a signal handler); what was read is still
        handed out, then the stream ends."""
        self._stop.set()

    @property
    def stopped(self) -> bool:
        """True once :meth:`stop` was called."""
        return self._stop.is_set()

    def close(self) -> None:
        """Stop and wait for the reader threads (``join_timeout`` each)."""
        self.stop()
        self._join()

    def __enter__(self) -> SensorStream:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    @property
    def drops(self) -> dict[str, int]:
        """Samples dropped per device kind (only kinds that dropped any): live queues full,
        and :meth:`frames` waiting past ``bundle_max`` for a frame."""
        dropped = collections.Counter(self._bundle_drops)
        if self._queues is not None:
            dropped.update(self._queues.dropped)
        return {k: n for k, n in dropped.items() if n}

    def exhausted(self, kind: str) -> bool:
        """True when device ``kind`` (or an absent one) will give no more samples."""
        if kind not in self.devices:
            return True
        if self._queues is not None:
            return self._queues.exhausted(kind)
        return kind in self._ended and self._heads.get(kind) is None

    # ---------------------------------------------------------------------------- reading
    def read(self, timeout: float | None = None) -> Sample | None:
        """The next sample in time order.

        Parameters
        ----------
        timeout
            Seconds to wait (reader threads; None: no deadline). The unthreaded merge blocks
            on the devices instead.

        Returns
        -------
        Frame, ImuSample, GpsFix or None
            None only when the timeout ran out.

        Raises
        ------
        EOFError
            Every device has ended (or the stream was stopped) and everything read was handed
            out.
        """
        self.start()
        if self._queues is None:
            return self._read_merge()
        until = None if timeout is None else time.monotonic() + timeout
        while True:
            if self._stop.is_set():
                self._join()
            wait = self.config.read_timeout if until is None else until - time.monotonic()
            item = self._queues.take(max(0.0, min(wait, self.config.read_timeout)))
            if item is not None:
                return item[1]
            if self._queues.exhausted():
                raise EOFError("every device has ended")
            if until is not None and time.monotonic() >= until:
                return None

    def __iter__(self) -> Iterator[Sample]:
        """Yield every sample in time order until the stream ends."""
        return read_until_end(self.read)

    def frames(self, timeout: float | None = None) -> Iterator[FrameBundle | None]:
        """Yield one :class:`FrameBundle` per frame, in time order, until the camera has ended.

        ``timeout``: seconds without a bundle after which None is yielded (reader threads
        only; the caller's loop may do its own work, then iterate on), even while other devices
        go on giving samples; None: wait.

        A frame is held until an IMU sample at or after its time has been read (or the IMU has
        ended, or, in a live stream, ``imu_wait`` s of ``clock`` have passed since the frame's
        time, or since it was read if that is earlier), so its bundle holds its whole interval.
        Samples after the last frame are not yielded; at most ``bundle_max`` of each kind wait
        for the next frame (older ones are dropped, counted in :attr:`drops`).

        Raises
        ------
        ValueError
            The stream has no camera.
        """
        if "camera" not in self.devices:
            raise ValueError("SensorStream.frames: the stream has no camera")
        keep = max(1, int(self.config.bundle_max))
        pending: collections.deque[tuple[Frame, int]] = collections.deque()  # (frame, due ns)
        waiting: dict[str, collections.deque] = {
            "imu": collections.deque(maxlen=keep),
            "gps": collections.deque(maxlen=keep),
        }
        last_imu_ns: int | None = None
        wait_ns = int(self.config.imu_wait * 1e9)

        def ready(frame: Frame, due_ns: int, ended: bool) -> bool:
            if ended or self.exhausted("imu"):
                return True
            if last_imu_ns is not None and last_imu_ns >= frame.t_host_ns:  # one IMU is in order
                return True
            return self.live and self.clock() >= due_ns

        def bundle(frame: Frame) -> FrameBundle:
            t = frame.t_host_ns
            mine = {}
            for kind, queue in waiting.items():
                mine[kind] = tuple(sorted((s for s in queue if s.t_host_ns <= t), key=_t))
                later = [s for s in queue if s.t_host_ns > t]
                queue.clear()
                queue.extend(later)
            return FrameBundle(frame, mine["imu"], mine["gps"])

        ended = False
        idle_since = time.monotonic()  # when the last bundle (or None) was yielded
        while not ended or pending:
            if not ended:
                wait = self.config.imu_wait if pending else None
                if timeout is not None and not pending:
                    wait = max(0.0, timeout - (time.monotonic() - idle_since))
                try:
                    sample = self.read(wait)
                except EOFError:
                    ended = True
                    sample = None
                if isinstance(sample, Frame):
                    read_ns = int(self.clock())
                    pending.append((sample, min(sample.t_host_ns, read_ns) + wait_ns))
                elif sample is not None:
                    kind = kind_of(sample)
                    queue = waiting[kind]
                    if len(queue) == keep:
                        self._bundle_drops[kind] += 1  # the deque drops its oldest
                    queue.append(sample)
                    if kind == "imu":
                        last_imu_ns = max(last_imu_ns or sample.t_host_ns, sample.t_host_ns)
                if not pending and self.exhausted("camera"):
                    return  # no frame will come: the IMU alone gives no bundles
                if timeout is not None and not pending and time.monotonic() - idle_since >= timeout:
                    yield None
                    idle_since = time.monotonic()
            while pending and ready(*pending[0], ended):
                yield bundle(pending.popleft()[0])
                idle_since = time.monotonic()

    # --------------------------------------------------------------------------- internals
    def _read_merge(self) -> Sample:
        """Unthreaded k-way merge: refill the heads handed out, give the oldest."""
        for kind, head in self._heads.items():
            if head is None and kind not in self._ended:
                self._heads[kind] = self._read_one(kind)
        live = [(_key(k, s), k) for k, s in self._heads.items() if s is not None]
        if not live:
            raise EOFError("every device has ended")
        kind = min(live)[1]
        sample, self._heads[kind] = self._heads[kind], None
        return sample

    def _read_one(self, kind: str) -> Sample | None:
        """The next sample of ``kind`` (the caller's thread), None once it ended or stopped."""
        device = self.devices[kind]
        timeout = self.config.read_timeout if device.realtime else None
        try:
            while not self._stop.is_set():
                sample = device.read(timeout)
                if sample is not None:
                    self.counts[kind] += 1
                    return sample
        except EOFError:
            log.info("%s: source ended", kind)
        except HalError as exc:
            self._fault(kind, str(exc))
        except Exception as exc:  # a backend bug: same outcome, but keep the traceback
            self._fault(kind, f"{type(exc).__name__}: {exc}", exc_info=True)
        self._ended.add(kind)
        return None

    def _reader(self, kind: str, device: Device) -> None:
        """Reader thread of one device."""
        queues = self._queues
        if not device.realtime:
            log.info("%s: unpaced: read without loss (it waits for the consumer)", kind)
        try:
            while not self._stop.is_set():
                try:
                    sample = device.read(self.config.read_timeout)
                except EOFError:
                    log.info("%s: source ended", kind)
                    return
                if sample is not None:
                    self.counts[kind] += 1
                    queues.put(kind, sample)
        except HalError as exc:
            self._fault(kind, str(exc))
        except Exception as exc:
            self._fault(kind, f"{type(exc).__name__}: {exc}", exc_info=True)
        finally:
            queues.end(kind)

    def _fault(self, kind: str, message: str, exc_info: bool = False) -> None:
        self.faults[kind] = message
        log.error(
            "%s: device fault, it stops (the others go on): %s", kind, message, exc_info=exc_info
        )

    def _join(self) -> None:
        """Wait for the readers after a stop; a reader that does not end is not waited for."""
        if self._joined or self._queues is None:
            return
        for thread in self._threads:
            thread.join(self.config.join_timeout)
        for kind in self.devices:
            self._queues.end(kind)
        self._joined = True


def _t(sample: Sample) -> int:
    return sample.t_host_ns
