"""The wearer's buttons: Linux input event devices, chosen by URI.

URI format::

    evdev:///dev/input/event3?grab=1     (a bare /dev/... path means the same; see hal.input.evdev)
"""

from __future__ import annotations

from hal.input.base import Input, InputEvent
from hal.uri import DeviceUri, load_backend

BACKENDS: dict[str, tuple[str, str]] = {
    "evdev": ("hal.input.evdev", "EvdevInput"),
}


def open_input(uri: str) -> Input:
    """Build (not yet open) the input device ``uri`` names; a bare path is an event device.

    Raises
    ------
    DriverNotAvailableError
        Unknown scheme.
    ValueError
        Unknown or invalid URI option, or no path.
    """
    if uri.startswith("/"):
        uri = "evdev://" + uri
    parsed = DeviceUri.parse(uri)
    return load_backend(BACKENDS, parsed, "input")(parsed)


__all__ = ["BACKENDS", "Input", "InputEvent", "open_input"]
