"""A vibration motor as a Linux force-feedback event device (``FF_RUMBLE``).

The kernel's vibrator drivers (``gpio-vibra`` for a motor on a GPIO, ``pwm-vibra``, the TI
DRV260x haptic drivers) are "memoryless" force-feedback devices on ``/dev/input/eventN``: an
effect is uploaded once (``EVIOCSFF``: a ``struct ff_effect`` of type ``FF_RUMBLE`` with its
length and delay in ms) and played by writing an ``EV_FF`` event whose value is the number of
repetitions. The kernel times the pulses itself (each repetition waits the effect's delay,
then runs its length), so a pattern of equal pulses costs one write and no thread here.

``struct ff_effect``: ``__u16 type; __s16 id; __u16 direction; struct ff_trigger {__u16
button, interval}; struct ff_replay {__u16 length, delay};`` then a union whose largest member
(``ff_periodic_effect``) holds a pointer: 16 + 24 + sizeof(void *) bytes (48 on a 64-bit board).
The rumble member is ``__u16 strong_magnitude, weak_magnitude`` at the union's start.
"""

from __future__ import annotations

import errno as _errno
import fcntl
import logging
import os
import struct

from hal.errors import DeviceInitError, DeviceIOError, wrap_os_error
from hal.input.codes import EV_FF, FF_RUMBLE
from hal.input.evdev import EVIOCGBIT, _ioc, pack_event

log = logging.getLogger(__name__)

#: bytes of ``struct ff_effect`` on this board
FF_EFFECT_SIZE = 16 + 24 + struct.calcsize("P")
EVIOCSFF = _ioc(1, 0x80, FF_EFFECT_SIZE)
EVIOCRMFF = _ioc(1, 0x81, 4)
_HEADER = struct.Struct("@HhHHHHH")  # type, id, direction, trigger (2), replay (2): 14 bytes
#: the longest pulse or gap the kernel's u16 milliseconds can hold, s
MAX_S = 0xFFFF / 1000.0


def pack_rumble(length_ms: int, delay_ms: int, strength: float, effect_id: int = -1) -> bytes:
    """A ``struct ff_effect`` of type ``FF_RUMBLE`` (id -1: the kernel picks one)."""
    magnitude = int(round(max(0.0, min(1.0, strength)) * 0xFFFF))
    head = _HEADER.pack(FF_RUMBLE, effect_id, 0, 0, 0, length_ms, delay_ms)
    body = struct.pack("@HH", magnitude, magnitude)
    return head.ljust(16, b"\0") + body.ljust(FF_EFFECT_SIZE - 16, b"\0")


class RumbleMotor:
    """A vibration motor on an event device.

    Parameters
    ----------
    path
        ``/dev/input/eventN`` of the motor (``omnihelm probe`` shows ``rumble``).

    Attributes
    ----------
    uri
        ``evdev://`` URI of the device, for messages.
    """

    def __init__(self, path: str) -> None:
        self.path = path
        self.uri = f"evdev://{path}"
        self._fd = -1
        self._effects: dict[tuple[int, int, int], int] = {}  # (length, delay, magnitude) -> id

    def open(self) -> None:
        """Open the motor and check that it rumbles.

        Raises
        ------
        DeviceInitError
            Missing, not permitted (the ``input`` group), or not a rumble device.
        """
        what = f"opening vibration motor {self.path}"
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_NONBLOCK | os.O_CLOEXEC)
        except OSError as exc:
            raise wrap_os_error(exc, what, DeviceInitError) from exc
        bits = bytearray(16)  # FF_MAX = 0x7f: 128 bits
        try:
            fcntl.ioctl(fd, EVIOCGBIT(EV_FF, len(bits)), bits)
        except OSError as exc:
            os.close(fd)
            raise DeviceInitError(
                f"{what}: not an input event device (expected /dev/input/eventN)", errno=exc.errno
            ) from exc
        if not int.from_bytes(bits, "little") >> FF_RUMBLE & 1:
            os.close(fd)
            raise DeviceInitError(f"{what}: it has no rumble effect (FF_RUMBLE)")
        self._fd = fd
        self._effects.clear()

    def close(self) -> None:
        """Close the motor (the kernel erases this reader's effects); safe twice."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def play(self, count: int, on_s: float, off_s: float, strength: float = 1.0) -> None:
        """``count`` pulses of ``on_s`` seconds, each after ``off_s`` of rest; returns at once.

        Raises
        ------
        ValueError
            A count below 1 or a time outside 0..65.5 s.
        DeviceIOError
            The device refused the effect or the write (unplugged: ``ENODEV``).
        """
        if count < 1 or not (0 < on_s <= MAX_S and 0 <= off_s <= MAX_S):
            raise ValueError(f"rumble of {count} x {on_s} s / {off_s} s: expected 1+ x 0..65 s")
        if self._fd < 0:
            raise DeviceIOError(f"vibration motor {self.path}: not open")
        effect_id = self._upload(int(round(on_s * 1000)), int(round(off_s * 1000)), strength)
        self._write(pack_event(EV_FF, effect_id, count, 0), "playing")

    def stop(self) -> None:
        """Stop every effect that is playing."""
        for effect_id in self._effects.values():
            self._write(pack_event(EV_FF, effect_id, 0, 0), "stopping")

    def _upload(self, length_ms: int, delay_ms: int, strength: float) -> int:
        key = (length_ms, delay_ms, int(round(strength * 0xFFFF)))
        if key in self._effects:
            return self._effects[key]
        buf = bytearray(pack_rumble(length_ms, delay_ms, strength))
        try:
            fcntl.ioctl(self._fd, EVIOCSFF, buf)
        except OSError as exc:
            if exc.errno != _errno.ENOSPC or not self._effects:
                raise wrap_os_error(exc, f"vibration motor {self.path}: uploading") from exc
            # the driver's effect slots are full (16 for memoryless ones): free the oldest
            oldest = self._effects.pop(next(iter(self._effects)))
            try:
                fcntl.ioctl(self._fd, EVIOCRMFF, oldest)
            except OSError as exc2:
                raise wrap_os_error(exc2, f"vibration motor {self.path}: erasing") from exc2
            return self._upload(length_ms, delay_ms, strength)
        effect_id = _HEADER.unpack_from(buf)[1]
        self._effects[key] = effect_id
        return effect_id

    def _write(self, data: bytes, what: str) -> None:
        try:
            os.write(self._fd, data)
        except OSError as exc:
            raise wrap_os_error(exc, f"vibration motor {self.path}: {what}") from exc

    def __enter__(self) -> RumbleMotor:
        self.open()
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<RumbleMotor {self.uri!r} {'open' if self._fd >= 0 else 'closed'}>"
