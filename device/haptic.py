"""Haptic output beside the speaker: a vibration pattern per place kind.

:class:`Haptic` is the sink's interface (the speech policy calls it as it calls the
:class:`device.events.Speaker`); :class:`RumbleHaptic` drives a vibration motor that the
kernel exposes as a force-feedback event device (``gpio-vibra``, ``pwm-vibra``, DRV260x: see
:mod:`hal.input.ff`). Patterns are equal pulses (:class:`Pulses`), which the kernel times by
itself, so playing one never waits.

The patterns follow the earcons' shapes (:mod:`device.earcons`) so that a wearer learns one
code: the count of pulses tells the kind, a long pulse the lift, strong fast pulses the
stairs. 40 ms is about the shortest pulse a coin motor spins up for and is felt; gaps of
100 ms or more keep pulses apart on the skin (shorter ones fuse into one buzz).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from hal.errors import HalError
from hal.input.ff import RumbleMotor
from pipeline.tunables import check_ranges, tunable

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class HapticConfig:
    """``[haptic]``: a vibration motor beside the speaker.

    Attributes
    ----------
    device
        Its force-feedback event device (``/dev/input/eventN``, or the name a udev rule gives
        it; ``omnihelm probe`` marks it ``rumble``); ``""`` = none (default).
    retry_s
        Seconds between attempts to open it again after it failed or went away (default 5:
        a motor plugged back is used within seconds; an attempt is one ``open``).
    """

    device: str | None = None
    retry_s: float = tunable(5.0, gt=0)

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass(frozen=True, slots=True)
class Pulses:
    """``count`` pulses of ``on_s`` seconds, each after ``off_s`` of rest, at ``strength``
    (0..1 of the motor's drive)."""

    count: int
    on_s: float
    off_s: float = 0.1
    strength: float = 1.0


#: the pattern of each place kind (the keys of :data:`device.earcons.EARCONS`)
PATTERNS: dict[str, Pulses] = {
    "corridor": Pulses(1, 0.08, 0.0, 0.6),
    "room": Pulses(2, 0.08, 0.12, 0.6),
    "door": Pulses(2, 0.04, 0.10, 0.8),
    "elevator": Pulses(1, 0.40, 0.0, 0.8),
    "stairs": Pulses(3, 0.15, 0.10),
    "stairs up": Pulses(3, 0.10, 0.10),
    "stairs down": Pulses(3, 0.25, 0.10),
}


#: the pattern of an urgent utterance that is no place (a sensor lost, the board too hot or its
#: battery low, the daemon stopping): four long strong pulses, unlike every place's
URGENT_PATTERN = Pulses(4, 0.25, 0.12)


def haptic_pattern(kind: str) -> Pulses:
    """The pattern of a place kind.

    Raises
    ------
    ValueError
        Unknown kind.
    """
    try:
        return PATTERNS[kind]
    except KeyError:
        raise ValueError(
            f"haptic pattern {kind!r}: unknown place kind; expected one of {', '.join(PATTERNS)}"
        ) from None


class Haptic(Protocol):
    """Plays a vibration pattern without blocking the caller."""

    def play(self, pattern: Pulses) -> None:
        """Start ``pattern`` (a pattern still playing may be cut or overlapped)."""

    def stop(self) -> None:
        """Stop what is playing."""

    def close(self) -> None: ...


class RumbleHaptic:
    """:class:`Haptic` on a force-feedback vibration motor.

    Parameters
    ----------
    path
        Its event device (``/dev/input/eventN``; ``omnihelm probe`` marks it ``rumble``).

    Raises
    ------
    DeviceInitError
        The motor is missing, not permitted, or does not rumble (at construction).
    """

    def __init__(self, path: str) -> None:
        self.motor = RumbleMotor(path)
        self.motor.open()

    def play(self, pattern: Pulses) -> None:
        """Start ``pattern``.

        Raises
        ------
        DeviceIOError
            The motor went away or refused the effect.
        """
        self.motor.play(pattern.count, pattern.on_s, pattern.off_s, pattern.strength)

    def stop(self) -> None:
        self.motor.stop()

    def close(self) -> None:
        self.motor.close()


class HapticChannel:
    """The announcer's motor: its failures reported, itself reopened (module docstring).

    Parameters
    ----------
    path
        The motor's event device (``[haptic] device``).
    retry_s
        Seconds between attempts to open it again.
    opener
        Builds the :class:`Haptic` of ``path`` (default :class:`RumbleHaptic`); raises a
        :class:`hal.errors.HalError` when it cannot.

    Not thread-safe: the announcer calls it under its lock.
    """

    def __init__(
        self,
        path: str,
        *,
        retry_s: float = 5.0,
        opener: Callable[[str], Haptic] = RumbleHaptic,
    ) -> None:
        self.path = path
        self._opener = opener
        self._retry_ns = int(retry_s * 1e9)
        self._haptic: Haptic | None = None
        self._retry_at: int | None = None  # None: set at the next poll (no time known yet)
        self._reported: str | None = None
        self._pending: list[str] = []  # new failures, stamped and emitted by poll()
        self.error: str | None = None
        self.pulses = 0
        self.dropped = 0
        self.failures = 0
        self._open(None)  # at start: a missing motor is said at once, not at the first place

    def pulse(self, pattern: Pulses, now_ns: int, *, cut: bool = False) -> None:
        """Start ``pattern`` (``cut``: stop what plays first, for an urgent one); dropped while
        the motor is away."""
        if self._haptic is None:
            self.dropped += 1
            return
        try:
            if cut:
                self._haptic.stop()
            self._haptic.play(pattern)
        except HalError as exc:
            self.dropped += 1
            self._fail(str(exc), now_ns)
            return
        self.pulses += 1

    def poll(self, now_ns: int) -> list[dict[str, Any]]:
        """Open the motor again when it is due; the ``error`` events of new failures."""
        if self._haptic is None:
            if self._retry_at is None:
                self._retry_at = now_ns + self._retry_ns
            elif now_ns >= self._retry_at:
                self._open(now_ns)
        out = [
            {"type": "error", "t_ns": now_ns, "source": "haptic", "message": m}
            for m in self._pending
        ]
        self._pending.clear()
        return out

    def health(self) -> dict[str, Any]:
        """``state`` ok | failed (with ``error``), the device, pulses played and dropped."""
        out: dict[str, Any] = {
            "state": "failed" if self._haptic is None else "ok",
            "device": self.path,
            "pulses": self.pulses,
            "dropped": self.dropped,
            "failures": self.failures,
        }
        if self.error is not None:
            out["error"] = self.error
        return out

    def close(self) -> None:
        if self._haptic is not None:
            self._close_quietly()

    def _open(self, now_ns: int | None) -> None:
        try:
            self._haptic = self._opener(self.path)
        except HalError as exc:
            self._fail(str(exc), now_ns)
            return
        if self.error is not None:
            log.warning("haptic: vibration motor %s back", self.path)
        self.error = self._reported = None

    def _fail(self, message: str, now_ns: int | None) -> None:
        self.failures += 1
        self.error = message
        self._retry_at = None if now_ns is None else now_ns + self._retry_ns
        if self._haptic is not None:
            self._close_quietly()
        if message != self._reported:  # once per cause: the retries are not news
            self._reported = message
            log.error("haptic: %s", message)
            self._pending.append(message)

    def _close_quietly(self) -> None:
        haptic, self._haptic = self._haptic, None
        try:
            haptic.close()
        except (HalError, OSError) as exc:
            log.debug("haptic: closing %s: %s", self.path, exc)


__all__ = [
    "PATTERNS",
    "URGENT_PATTERN",
    "Haptic",
    "HapticChannel",
    "HapticConfig",
    "Pulses",
    "RumbleHaptic",
    "haptic_pattern",
]
