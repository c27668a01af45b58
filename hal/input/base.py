"""Base class and sample type of input devices (the wearer's buttons)."""

from __future__ import annotations

from dataclasses import dataclass

from hal.device import Device


@dataclass(frozen=True, slots=True)
class InputEvent:
    """One kernel input event (``struct input_event``).

    Attributes
    ----------
    type
        Event type (``EV_KEY``, ``EV_SYN``, ... in :mod:`hal.input.codes`).
    code
        Key or axis code (``KEY_PLAYPAUSE`` = 164 ...).
    value
        For ``EV_KEY``: 1 press, 0 release, 2 the kernel's auto-repeat while held.
    t_device_ns
        The kernel's timestamp of the event, ns: ``CLOCK_MONOTONIC`` once the driver could set it
        (``EVIOCSCLOCKID``), else the wall clock; for a pipe or a file, what its writer packed.
    t_host_ns
        Host monotonic time at which it was read, ns.
    """

    type: int
    code: int
    value: int
    t_device_ns: int
    t_host_ns: int


class Input(Device[InputEvent]):
    """A source of :class:`InputEvent`, in the order the kernel queued them.

    Attributes
    ----------
    name
        The device's name as the kernel reports it (``EVIOCGNAME``), else its path.
    """

    name: str = ""
