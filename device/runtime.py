"""Build and run the daemon from a :class:`device.config.Config` (``omnihelm run``, ``replay``).

Start-up order, so that ``READY=1`` means what systemd is told it means: sinks (a socket that
cannot be created is a bad configuration, exit 2, before any sensor is touched), sensors opened
through their supervisors, calibration, stages and their warm-up (numba kernels loaded from the
cache that :func:`warm_up` filled at set-up, ``NUMBA_CACHE_DIR`` under systemd), recording, then
the loop, which sends ``READY=1`` as it starts. Nothing is trained or compiled on this path when
the set-up step ran (``omnihelm train --sim``, ``omnihelm warm-up``).
"""

from __future__ import annotations

import logging
import math
import platform
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from device.config import Config, SinksConfig
from device.daemon import Daemon, RunStats, StageSlot
from device.daemon import warm_up as warm_up_slots
from device.events import EventBus, JsonlFileSink, Sink, SocketSink, StdoutSink
from device.live import LiveView, open_live
from device.notify import Notifier
from device.recorder import RecorderThread, ResultsRecorder
from device.retention import Retention
from device.speaker import Speaker
from device.speech import Announcer, SpeechSink, build_speaker
from device.stages import build_slots, stages_off
from device.supervisor import SupervisedDevice
from device.wearer_input import WearerControls, WearerInput
from hal.errors import HalError, RecordingError

log = logging.getLogger(__name__)

KINDS = ("camera", "imu", "gps")


def build_sinks(
    config: SinksConfig,
    *,
    speech: SpeechSink | None = None,
    extra: Iterable[Sink] = (),
    on_line: Callable[[str], str | None] | None = None,
) -> tuple[EventBus, dict[str, str]]:
    """The event bus and, per optional sink not used, why (for the log and the summary).

    Parameters
    ----------
    config
        The ``[sinks]`` section.
    speech
        The announcer's sink (:func:`build_speech`), or None.
    extra
        More sinks (tests, the replay's event file).
    on_line
        Takes the command lines the socket's clients write (:meth:`WearerInput.submit_line`);
        None: they are answered that the daemon takes no commands.

    Raises
    ------
    OSError, ValueError
        The events file or the socket cannot be created (bad path, unknown group).
    """
    sinks: list[Sink] = []
    notes: dict[str, str] = {}
    try:
        if config.stdout:
            sinks.append(StdoutSink(json_lines=config.json))
        if config.events_file is not None:
            sinks.append(JsonlFileSink(config.events_file))
        if config.socket is not None:
            sinks.append(
                SocketSink(
                    config.socket,
                    mode=config.socket_mode,
                    group=config.socket_group,
                    backlog=config.socket_backlog,
                    on_line=on_line,
                )
            )
        if speech is not None:
            sinks.append(speech)
        sinks.extend(extra)
    except BaseException:
        for sink in sinks:
            sink.close()
        raise
    return EventBus(sinks), notes


def build_speech(config: Config, speaker: Callable[[], Speaker] | None = None) -> SpeechSink:
    """The announcer of ``[speech]`` as a sink: espeak-ng (or ``speaker()``), the vibration
    motor of ``[haptic]``, the helmet's forward, the board's battery and temperatures, the
    recording's disk.

    A speaker that cannot play (no program, no device) or a motor that is missing is not an
    error here: the announcer reports each failure (``error`` event, ``health``) and retries.
    """
    from device.board import BoardMonitor
    from device.haptic import HapticChannel

    made = speaker() if speaker is not None else build_speaker(config.speech)
    record = config.record.path
    board = BoardMonitor(disk_path=None if record is None else Path(record).parent)
    simulated = any(str(getattr(config.devices, kind) or "").startswith("sim:") for kind in KINDS)
    haptic = None
    if config.haptic.device:
        haptic = HapticChannel(config.haptic.device, retry_s=config.haptic.retry_s)
    announcer = Announcer(
        made,
        config.speech,
        forward_cam=config.helmet.forward,
        board=board,
        simulated=simulated,
        haptic=haptic,
    )
    return SpeechSink(announcer)


def open_sensors(
    config: Config, on_error: Callable[[str, str], None] | None = None
) -> dict[str, SupervisedDevice]:
    """Build and open a supervised device per configured URI.

    Raises
    ------
    ValueError, DriverNotAvailableError
        A bad URI or a backend that cannot exist here (exit 2). A sensor that is absent is not an
        error: its supervisor keeps reopening it.
    """
    from hal.camera import open_camera
    from hal.gps import open_gps
    from hal.imu import open_imu

    openers = {"camera": open_camera, "imu": open_imu, "gps": open_gps}
    devices: dict[str, SupervisedDevice] = {}
    try:
        for kind in KINDS:
            uri = getattr(config.devices, kind)
            if not uri:
                continue
            device = SupervisedDevice(
                kind,
                lambda uri=uri, opener=openers[kind]: opener(uri),
                config.supervisor,
                on_error=on_error,
            )
            device.open()
            devices[kind] = device
    except BaseException:
        for device in devices.values():
            device.close()
        raise
    if "camera" not in devices:
        for device in devices.values():
            device.close()
        raise ValueError("[devices] camera: no camera URI; expected one (the pipeline needs it)")
    return devices


def probe_calibration(config: Config) -> Any:
    """``[pipeline] calibration`` when given, else the camera's own (the camera is opened for
    it and closed again; None when it has none).

    Raises
    ------
    CalibrationError
        A bad calibration file (exit 2).
    HalError
        No calibration file and the camera cannot be opened to ask (exit 1: systemd retries).
    """
    if config.pipeline.calibration is not None:
        from hal.calibration import load_calibration

        return load_calibration(config.pipeline.calibration)
    from hal.camera import open_camera

    uri = config.devices.camera
    if not uri:
        return None
    with open_camera(uri) as camera:
        return camera.calibration


def build_wearer_input(config: Config, controls: WearerControls) -> WearerInput:
    """The wearer's commands for ``controls``: from the ``[input] device`` button, if any (a
    supervised device: a button unplugged or not yet paired is reopened with the supervisor's
    backoff, without a silence limit, and never given up), and from the socket.

    Raises
    ------
    ValueError, DriverNotAvailableError
        A bad button URI (exit 2).
    """
    from hal.input import open_input

    wearer = WearerInput(controls, config.input)
    uri = config.input.device
    if uri:
        wearer.device = SupervisedDevice(
            "button",
            lambda: open_input(uri),
            # a button is quiet for hours: silence is no fault; and without it the helmet
            # still speaks, so it never makes the daemon give up
            replace(config.supervisor, silence_s=math.inf, max_failures=0),
            on_error=wearer.device_failed,
        )
    return wearer


def warm_up(config: Config) -> list[StageSlot]:
    """Compile every kernel the daemon of ``config`` runs into the numba cache (the set-up step).

    The stages are built and warmed as :func:`run` does; the simulated sensors (``sim:`` URIs)
    are opened and read once, so that the simulator's renderer and IMU compile too. Real sensors
    are not opened (an install must not need the hardware). Returns the slots (an empty one
    says why: a missing place model is made by ``omnihelm train --sim``).
    """
    calibration = probe_calibration(config)
    slots = build_slots(config.pipeline, calibration, config.stage_settings())
    warm_up_slots(slots)
    from hal.camera import open_camera
    from hal.gps import open_gps
    from hal.imu import open_imu

    for kind, opener in (("camera", open_camera), ("imu", open_imu), ("gps", open_gps)):
        uri = getattr(config.devices, kind)
        if uri and uri.startswith("sim:"):
            with opener(uri) as device:
                device.read(timeout=10.0)
    return slots


#: seconds the loop waits for a frame before its turn for health and the watchdog
LOOP_TIMEOUT_S = 0.25


def imu_unused_reason(config: Config, calibration: Any, sensors) -> str | None:
    """Why the IMU that is configured is not used (the calibration has no ``[imu]``), said as
    ``omnihelm odometry`` says it; None when it is used or there is none."""
    if "imu" not in sensors or calibration is None or getattr(calibration, "imu", None):
        return None
    from pipeline.frontend import IMU_MISSING

    where = config.pipeline.calibration or "the camera's calibration"
    return f"{where}: {IMU_MISSING} (no gyro, no gravity): add [imu] to the calibration"


@dataclass
class Session:
    """What :func:`run` started, for the caller's summary."""

    stats: RunStats
    slots: list[StageSlot]
    notes: dict[str, str]
    record_error: str | None = None


def run(
    config: Config,
    *,
    stop: threading.Event | None = None,
    notifier: Notifier | None = None,
    health_events: bool = True,
    extra_sinks: Iterable[Sink] = (),
    speaker: Callable[[], Speaker] | None = None,
    slots: list[StageSlot] | None = None,
    warmed: bool = False,
    on_progress: Callable[[int], None] | None = None,
    controls: WearerControls | None = None,
    live: LiveView | None = None,
) -> Session:
    """Run the daemon on ``config`` until its sources end, ``max_frames``, or ``stop``.

    Parameters
    ----------
    health_events
        False for replays (their timings differ run to run; the events must not).
    slots
        The stage slots (default: :func:`device.stages.build_slots`); tests and the bench pass
        their own.
    warmed
        The given ``slots`` were warmed up already (a batch worker's, reused across sessions):
        not warmed again.
    on_progress
        Called with the processed frame count after each frame (the replay's progress bar).
    speaker
        Builds the speaker (tests: a fake); default that of ``[speech]``.
    controls
        What the wearer's commands (``[input]`` button, socket lines) drive; default: the
        speech policy's announcer (none when ``[speech] enabled = false``).
    live
        The live view the session writer feeds (the caller's, closed by it: the bench's and
        the tests', on a port they know); default: that of ``[live]`` (none when it is off).

    Raises
    ------
    ConfigError, ValueError, OSError, HalError
        A bad configuration, URI, calibration or output path (before anything runs).
    """
    from hal.recording import SessionWriter

    notifier = notifier or Notifier()
    stop = stop or threading.Event()
    speech = build_speech(config, speaker) if config.speech.enabled else None
    if controls is None and speech is not None:
        controls = speech.announcer
    wearer = None if controls is None else build_wearer_input(config, controls)
    bus, notes = build_sinks(
        config.sinks,
        speech=speech,
        extra=extra_sinks,
        on_line=None if wearer is None else wearer.submit_line,
    )
    if speech is None:
        notes["speech"] = "off: [speech] enabled = false"
        if config.haptic.device:  # the announcer decides the pulses
            notes["haptic"] = "off: [speech] enabled = false"
    holder: dict[str, Daemon] = {}

    def on_error(kind: str, message: str) -> None:
        if "daemon" in holder:
            holder["daemon"].report_sensor_error(kind, message)

    sensors: dict[str, SupervisedDevice] = {}
    writer = None
    recorder: RecorderThread | None = None
    own_live = live is None
    try:
        if live is None:  # first: a port in use is said before the kernels load
            live = open_live(config.live)
        # stages first (their kernels load from the cache), so the sensors open just before the
        # loop and no stale backlog waits for it
        calibration = probe_calibration(config)
        if slots is None:
            slots = build_slots(config.pipeline, calibration, config.stage_settings())
        if not warmed:
            warm_up_slots(slots)
        if speech is not None:  # "place recognition off" at start: not a quiet building
            speech.announcer.stages_off(stages_off(slots))
        sensors = open_sensors(config, on_error)
        if config.record.path is not None or live is not None:
            description: dict[str, Any] = {
                kind: {"uri": dev.uri, "backend": type(dev.inner).__name__}
                for kind, dev in sensors.items()
            }
            description["host"] = platform.node()
            description["stages"] = {s.name: s.health() for s in slots}
            description["record"] = {"images": config.record.images}
            # the live view sees what the file gets; with no file, only the frames and lines
            # it sends are made
            writer = SessionWriter(
                config.record.path, calibration=calibration, device=description, listener=live
            )
            live_only = config.record.path is None
            retention = None
            if not live_only:
                retention = Retention.of(config.record.path, config.record)
                retention.apply()  # at the start; then at most every prune_interval_min
            # encoded and written on a thread of its own: the daemon's thread only queues
            recorder = RecorderThread(
                ResultsRecorder(
                    writer,
                    calibration,
                    config.stage_settings().camera_height,
                    images=config.record.images,
                    retention=retention,
                    wants=live.wants if live_only else None,
                )
            )
        from hal.stream import SensorStream

        imu_unused = imu_unused_reason(config, calibration, sensors)
        if imu_unused:
            log.warning("imu: %s", imu_unused)
            notes["imu"] = imu_unused  # the run's summary says it again
        # the one frame queue between the camera and the stages: the stream's camera queue. Its
        # readers are threads (a replay's decoding overlaps the stages); a live sensor drops its
        # oldest when the loop is behind, an unpaced one (a replay at rate 0) waits: lossless
        stream = SensorStream(**sensors, live=True, queue_size={"camera": config.daemon.queue_size})

        def bundles():
            try:
                yield from stream.frames(timeout=LOOP_TIMEOUT_S)
            finally:
                stream.close()

        daemon = Daemon(
            bundles,
            slots,
            bus,
            config=config.daemon,
            # the button's state (reopening, its last error) in health, beside the sensors
            sensors=sensors
            if wearer is None or wearer.device is None
            else {**sensors, "button": wearer.device},
            notifier=notifier,
            recorder=recorder,
            health_events=health_events,
            on_progress=on_progress,
            stream_drops=lambda: stream.drops,
            wearer=wearer,
            imu_unused=imu_unused,
            speech=speech,
        )
        holder["daemon"] = daemon
        if wearer is not None:
            wearer.start()
        stats = daemon.run(stop)
        if recorder is not None:
            try:
                recorder.close()  # what is queued is written
            except Exception as exc:  # the last frames' write failed
                log.error("recording failed: %s", exc)
                daemon.record_error = daemon.record_error or str(exc)
        record_error = daemon.record_error
    finally:
        if wearer is not None:
            wearer.close()
        if recorder is not None:
            try:
                recorder.close()
            except Exception as exc:
                log.error("recording failed: %s", exc)
        if writer is not None:
            try:
                writer.close()
            except RecordingError as exc:
                log.error("%s", exc)
        for device in sensors.values():
            try:
                device.close()
            except HalError as exc:
                log.warning("closing %s: %s", device.kind, exc)
        if live is not None:
            notes["live"] = live.summary()
            if own_live:
                live.close()
        bus.close()
        notifier.close()
    return Session(stats, slots, notes, record_error)
