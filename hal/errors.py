"""The error tree of the HAL.

Every fault a backend meets becomes one of these, with the OS ``errno`` kept when there is one::

    HalError
    +-- DriverNotAvailableError   (also NotImplementedError): SDK missing, backend unknown
    +-- DeviceInitError           device absent, wrong chip, refused configuration
    |   +-- SourceError           (also ValueError): a file source missing or not what it names
    +-- DeviceIOError             a read or write failed after the device was opened
    +-- DeviceTimeoutError        a deadline passed inside a driver operation
    +-- CalibrationError          a calibration file is missing, malformed or out of range
    +-- RecordingError            a recording cannot be written or read back
"""

from __future__ import annotations

import errno as _errno


class HalError(Exception):
    """Base of every HAL error.

    Parameters
    ----------
    message
        One line that names the thing and what was expected.
    errno
        The OS error number behind the fault, or None.
    """

    def __init__(self, message: str, errno: int | None = None) -> None:
        super().__init__(message)
        self.errno = errno

    def __str__(self) -> str:
        text = super().__str__()
        if self.errno is not None:
            name = _errno.errorcode.get(self.errno, str(self.errno))
            return f"{text} [{name}]"
        return text


class DriverNotAvailableError(HalError, NotImplementedError):
    """A backend cannot be used here: unknown URI scheme, or its SDK is missing or broken."""


class DeviceInitError(HalError):
    """The device could not be opened or configured."""


class SourceError(DeviceInitError, ValueError):
    """A file source is missing, a directory, unreadable or not what its URI names: bad input
    (exit status 2), unlike a device that fails to open (1)."""


class DeviceIOError(HalError):
    """A read or write to an opened device failed (disconnect, bus error, XLink error)."""


class DeviceTimeoutError(HalError):
    """A driver operation passed its deadline (not raised by ``read`` when its timeout runs out)."""


class CalibrationError(HalError, ValueError):
    """A calibration file is unreadable, incomplete or physically impossible."""


class RecordingError(HalError):
    """A recording could not be written, or is damaged when read back."""


def wrap_os_error(exc: OSError, what: str, cls: type[HalError] = DeviceIOError) -> HalError:
    """Turn an ``OSError`` into a HAL error that keeps its errno.

    Parameters
    ----------
    exc
        The OS error.
    what
        What was being done, e.g. ``"reading /dev/i2c-1 address 0x68"``.
    cls
        The HAL error class to build.
    """
    reason = exc.strerror or str(exc)
    return cls(f"{what}: {reason}", errno=exc.errno)
