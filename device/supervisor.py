"""Sensor supervision: a device that fails or goes silent is closed and reopened with a capped
backoff, so that the daemon degrades instead of dying.

:class:`SupervisedDevice` wraps a HAL device factory and is itself a HAL device, so the sensor
stream reads it like any other: during an outage its ``read`` just returns None (nothing within
the timeout) while it waits and reopens. What the product does then follows from the stream:
no IMU = vision only, no GPS = nothing lost indoors, no camera = no frames, so the daemon only
sends ``health`` events until the camera is back.

Failure policy (our choice; the issue fixes only "capped backoff" and "exit past a limit"):

- a failure is a ``HalError`` from ``open`` or ``read``, or no sample for ``silence_s``;
- after the n-th consecutive failure the next open waits
  ``min(backoff_initial_s * 2**(n-1), backoff_max_s)``;
- ``healthy_s`` of samples after a reopen reset the count (a sensor that delivers one sample and
  dies again keeps counting);
- past ``max_failures`` consecutive failures ``read`` raises :class:`SensorGaveUpError`, the
  daemon exits with status 1 and systemd's ``Restart=on-failure`` restarts it (a USB reset of the
  whole process may succeed where reopening one device did not).

``EOFError`` (a file source ended) is not a failure: it passes through.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

from device.config import SupervisorConfig
from hal.device import Device
from hal.errors import DriverNotAvailableError, HalError

log = logging.getLogger(__name__)

#: states shown in health events
OK, STARTING, REOPENING, FAILED = "ok", "starting", "reopening", "failed"


class SensorGaveUpError(HalError):
    """A sensor failed more times in a row than ``max_failures``."""


class SupervisedDevice(Device):
    """A HAL device that reopens its inner device after faults and silences.

    Parameters
    ----------
    kind
        ``camera``, ``imu`` or ``gps`` (for messages and health).
    factory
        Builds a new, unopened inner device (``lambda: open_camera(uri)``); called at each open.
    config
        Backoff and limits.
    clock, sleep
        Monotonic seconds and a sleep function (tests inject a fake clock).
    on_error
        Called with ``(kind, message)`` at every failure (the daemon makes an ``error`` event).
    """

    def __init__(
        self,
        kind: str,
        factory: Callable[[], Device],
        config: SupervisorConfig | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        on_error: Callable[[str, str], None] | None = None,
    ) -> None:
        super().__init__()
        self.kind = kind
        self._factory = factory
        self.config = config or SupervisorConfig()
        self._clock = clock
        self._sleep = sleep
        self._on_error = on_error
        self.inner: Device = factory()
        self.uri = self.inner.uri
        self.realtime = self.inner.realtime
        self.clocked = getattr(self.inner, "clocked", True)
        self._origin_ns: int | None = None
        self.state = STARTING
        self.failures = 0  # consecutive
        self.total_failures = 0
        self.reopens = 0
        self.samples = 0
        self.last_error: str | None = None
        self._next_open = 0.0
        self._last_sample = 0.0
        self._healthy_since: float | None = None

    @property
    def calibration(self) -> Any:
        """The inner device's calibration (cameras), or None."""
        return getattr(self.inner, "calibration", None)

    def anchor(self, origin_ns: int) -> None:
        """Anchor an unclocked source (``hal.stream`` does); kept for the reopened devices."""
        self._origin_ns = int(origin_ns)
        self.inner.anchor(origin_ns)

    def health(self) -> dict[str, Any]:
        """State, failures and the last error, for ``health`` events."""
        return {
            "state": self.state,
            "failures": self.total_failures,
            "reopens": self.reopens,
            "error": self.last_error,
        }

    def _open(self) -> None:
        """Open the first time. A sensor absent at start is a failure like any other (reopened
        with backoff), so a helmet booted without its GPS plugged in still runs; a backend that
        cannot exist here (``DriverNotAvailableError``: SDK missing) raises."""
        try:
            self.inner.open()
        except DriverNotAvailableError:
            raise
        except HalError as exc:
            self._fail(f"open failed: {exc}")
            return
        self._mark_open()

    def _mark_open(self) -> None:
        self.state = OK
        now = self._clock()
        self._last_sample = now
        self._healthy_since = now

    def _close(self) -> None:
        self.inner.close()

    def _read(self, timeout: float | None):
        if self.state == FAILED:
            raise SensorGaveUpError(
                f"{self.kind} {self.uri}: gave up after {self.failures} failures"
            )
        if not self.inner.is_open:
            return self._try_reopen(timeout)
        try:
            sample = self.inner.read(timeout)
        except EOFError:
            raise
        except HalError as exc:
            self._fail(str(exc))
            return None
        now = self._clock()
        if sample is None:
            if now - self._last_sample > self.config.silence_s:
                self._fail(f"no sample for {now - self._last_sample:.1f} s")
            return None
        self.samples += 1
        self._last_sample = now
        if (
            self.failures
            and self._healthy_since is not None
            and now - self._healthy_since >= self.config.healthy_s
        ):
            log.info(
                "%s: healthy again for %.0f s, failure count reset",
                self.kind,
                now - self._healthy_since,
            )
            self.failures = 0
        return sample

    def _try_reopen(self, timeout: float | None):
        now = self._clock()
        wait = self._next_open - now
        if wait > 0:
            self._sleep(wait if timeout is None else min(wait, timeout))
            if self._clock() < self._next_open:
                return None
        self.reopens += 1
        try:
            self.inner = self._factory()
            self.inner.open()
            if self._origin_ns is not None:
                self.inner.anchor(self._origin_ns)
        except HalError as exc:
            self._fail(f"reopen failed: {exc}")
            return None
        log.warning("%s: reopened %s", self.kind, self.uri)
        self._mark_open()
        return None

    def _fail(self, message: str) -> None:
        self.failures += 1
        self.total_failures += 1
        self.last_error = message
        try:
            self.inner.close()
        except HalError as exc:
            log.debug("%s: close after failure: %s", self.kind, exc)
        c = self.config
        if c.max_failures and self.failures > c.max_failures:
            self.state = FAILED
            log.error("%s: %s; %d failures in a row: giving up", self.kind, message, self.failures)
        else:
            self.state = REOPENING
            delay = min(c.backoff_initial_s * 2 ** (self.failures - 1), c.backoff_max_s)
            self._next_open = self._clock() + delay
            log.warning("%s: %s; reopening in %.1f s", self.kind, message, delay)
        self._healthy_since = None
        if self._on_error is not None:
            self._on_error(self.kind, message)
        if self.state == FAILED:
            raise SensorGaveUpError(
                f"{self.kind} {self.uri}: {message}; gave up after "
                f"{self.failures} consecutive failures"
            )
