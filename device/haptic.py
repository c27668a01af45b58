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

from dataclasses import dataclass
from typing import Protocol

from hal.input.ff import RumbleMotor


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


__all__ = ["PATTERNS", "Haptic", "Pulses", "RumbleHaptic", "haptic_pattern"]
