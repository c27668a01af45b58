"""Buttons as Linux input devices: ``/dev/input/event*`` read in the kernel's own event layout.

A USB or Bluetooth media button, a headset's remote (BlueZ turns AVRCP keys into a uinput
device) or a GPIO key through the kernel's ``gpio-keys`` driver are all event devices; no
library is needed to read them.

URI format::

    evdev:///dev/input/event3?grab=1          (a bare /dev/input/... path means the same)
    evdev:///dev/omnihelm-button              (the udev rule's stable name, systemd/)

``grab=1`` takes the device for this reader alone (``EVIOCGRAB``): a desktop session on the
same board then does not also act on the media keys. Default off.

Layout: ``struct input_event`` is a ``struct timeval`` (two C longs: seconds, microseconds)
then ``__u16 type``, ``__u16 code``, ``__s32 value``: 24 bytes on a 64-bit board (the helmet's
aarch64), 16 on a 32-bit one. The kernel hands out whole events only; a pipe may cut one, so a
cut event waits for its rest.

The path may also be a pipe (a helper program, or a test, writing packed events: the same
parser runs) or a regular file of packed events (a finite source: its end is ``EOFError``). On
a character device the open checks that it is an event device with keys and asks for
``CLOCK_MONOTONIC`` timestamps (``EVIOCSCLOCKID``), so that hold times do not jump with the
wall clock.

Faults: a missing node or one the user may not open is a :class:`DeviceInitError` saying what
to fix; an unplugged device (``ENODEV``), or a pipe whose writer went away (ready but empty), is
a :class:`DeviceIOError`. Reopening is the supervisor's job (:mod:`device.supervisor`).
"""

from __future__ import annotations

import errno as _errno
import fcntl
import logging
import os
import select
import stat
import struct
import time
from collections import deque

from hal.device import deadline, remaining
from hal.errors import DeviceInitError, DeviceIOError, wrap_os_error
from hal.input.base import Input, InputEvent
from hal.input.codes import EV_KEY
from hal.uri import DeviceUri, parse_bool

log = logging.getLogger(__name__)

#: ``struct input_event`` in the board's native layout (timeval of two C longs)
EVENT = struct.Struct("@llHHi")
#: events taken per read
BATCH = 64


def _ioc(direction: int, nr: int, size: int) -> int:
    """``_IOC(dir, 'E', nr, size)`` of ``linux/input.h`` (dir: 1 write, 2 read)."""
    return (direction << 30) | (size << 16) | (ord("E") << 8) | nr


def EVIOCGNAME(size: int) -> int:  # noqa: N802 - the kernel's macro name
    return _ioc(2, 0x06, size)


def EVIOCGBIT(ev: int, size: int) -> int:  # noqa: N802
    return _ioc(2, 0x20 + ev, size)


EVIOCGRAB = _ioc(1, 0x90, 4)
EVIOCSCLOCKID = _ioc(1, 0xA0, 4)
CLOCK_MONOTONIC = 1


def pack_event(type_: int, code: int, value: int, t_ns: int) -> bytes:
    """One ``struct input_event`` as the kernel writes it (for pipes, files and tests)."""
    sec, ns = divmod(int(t_ns), 1_000_000_000)
    return EVENT.pack(sec, ns // 1000, type_, code, value)


def unpack_events(data: bytes, t_host_ns: int) -> tuple[list[InputEvent], bytes]:
    """The whole events in ``data`` and the bytes of a cut last one.

    Parameters
    ----------
    data
        Bytes read from the device, possibly ending inside an event.
    t_host_ns
        Host monotonic time of the read, ns.
    """
    whole = len(data) - len(data) % EVENT.size
    events = [
        InputEvent(type_, code, value, sec * 1_000_000_000 + usec * 1000, t_host_ns)
        for sec, usec, type_, code, value in EVENT.iter_unpack(data[:whole])
    ]
    return events, data[whole:]


class EvdevInput(Input):
    """A button on a Linux event device, a pipe or a file of packed events.

    Parameters
    ----------
    uri
        Parsed URI (see the module docstring).

    Raises
    ------
    ValueError
        An unknown URI option or no path.
    """

    def __init__(self, uri: DeviceUri) -> None:
        super().__init__()
        self.uri = uri.text
        self.path = uri.path or uri.authority
        if not self.path:
            raise ValueError(f"input URI {uri.text!r}: no device path; expected /dev/input/eventN")
        self.grab = uri.take_options({"grab": parse_bool}).get("grab", False)
        self.name = self.path
        self._fd = -1
        self._poller: select.poll | None = None
        self._finite = False
        self._rest = b""
        self._pending: deque[InputEvent] = deque()

    def _open(self) -> None:
        what = f"opening button {self.path}"
        try:
            fd = os.open(self.path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
        except FileNotFoundError as exc:
            raise DeviceInitError(
                f"{what}: no such device (plugged in, paired? `omnihelm probe` lists the "
                "input devices)",
                errno=exc.errno,
            ) from exc
        except PermissionError as exc:
            raise DeviceInitError(
                f"{what}: permission denied (the daemon's user needs the input group, and the "
                "unit DeviceAllow=char-input: systemd/omnihelm.service)",
                errno=exc.errno,
            ) from exc
        except OSError as exc:
            raise wrap_os_error(exc, what, DeviceInitError) from exc
        try:
            mode = os.fstat(fd).st_mode
            if stat.S_ISCHR(mode):
                self.name = _check_event_device(fd, what)
                _set_clock(fd, self.path)
                if self.grab:
                    _grab(fd, what)
            elif not (stat.S_ISFIFO(mode) or stat.S_ISREG(mode)):
                raise DeviceInitError(f"{what}: not an event device, a pipe or a file of events")
        except BaseException:
            os.close(fd)
            raise
        self._finite = stat.S_ISREG(mode)
        self._fd = fd
        self._poller = select.poll()  # poll, not select: any fd number
        self._poller.register(fd, select.POLLIN)
        self._rest = b""
        self._pending.clear()
        log.info("button %s (%s) open", self.path, self.name)

    def _close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)  # also releases a grab
            self._fd = -1
            self._poller = None

    def _read(self, timeout: float | None) -> InputEvent | None:
        until = deadline(timeout)
        while not self._pending:
            left = remaining(until)
            ready = self._poller.poll(None if left is None else left * 1000.0)
            if not ready:
                return None
            try:
                data = os.read(self._fd, BATCH * EVENT.size)
            except (BlockingIOError, InterruptedError):
                continue  # another reader of the same device took them
            except OSError as exc:
                gone = " (unplugged?)" if exc.errno == _errno.ENODEV else ""
                raise wrap_os_error(exc, f"reading button {self.path}{gone}") from exc
            if not data:
                if self._finite:
                    raise EOFError(f"{self.path}: end of the events")
                raise DeviceIOError(
                    f"reading button {self.path}: closed (ready but empty: unplugged, or the "
                    "pipe's writer went away)",
                    errno=_errno.EIO,
                )
            events, self._rest = unpack_events(self._rest + data, time.monotonic_ns())
            self._pending.extend(events)
        return self._pending.popleft()


def _check_event_device(fd: int, what: str) -> str:
    """The device's name; DeviceInitError when it is not an event device with keys."""
    name = bytearray(256)
    try:
        fcntl.ioctl(fd, EVIOCGNAME(len(name)), name)
    except OSError as exc:
        raise DeviceInitError(
            f"{what}: not an input event device (expected /dev/input/eventN)", errno=exc.errno
        ) from exc
    types = bytearray(4)
    try:
        fcntl.ioctl(fd, EVIOCGBIT(0, len(types)), types)
    except OSError as exc:
        raise wrap_os_error(exc, f"{what}: asking its event types", DeviceInitError) from exc
    text = bytes(name).split(b"\0", 1)[0].decode("utf-8", "replace")
    if not int.from_bytes(types, "little") & (1 << EV_KEY):
        raise DeviceInitError(f"{what}: {text!r} has no keys (not a button)")
    return text


def _set_clock(fd: int, path: str) -> None:
    try:
        fcntl.ioctl(fd, EVIOCSCLOCKID, struct.pack("@i", CLOCK_MONOTONIC))
    except OSError as exc:  # kernels before 3.4: wall-clock stamps (hold times may jump)
        log.debug("button %s: timestamps stay on the wall clock: %s", path, exc)


def _grab(fd: int, what: str) -> None:
    try:
        fcntl.ioctl(fd, EVIOCGRAB, 1)
    except OSError as exc:
        raise DeviceInitError(
            f"{what}: cannot take it for this reader alone (grab=1): another program holds it",
            errno=exc.errno,
        ) from exc
