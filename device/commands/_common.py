"""Helpers shared by the subcommands."""

from __future__ import annotations

import json
import logging
import os
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

#: a source silent this long gets a warning (it keeps being read)
SILENCE_WARN_S = 5.0


def print_json(obj: Any) -> None:
    """Write ``obj`` as one JSON document (or line) to stdout and flush it."""
    sys.stdout.write(json.dumps(obj, allow_nan=False) + "\n")
    sys.stdout.flush()


def check_image_out(path: str | os.PathLike | None, option: str = "--overlay") -> None:
    """Raise ValueError (one line) unless an image can be written at ``path``: an extension
    OpenCV writes and an existing, writable folder. Called before the work, so that a typo
    (``x.jpgg``) does not cost a run and a traceback. None: nothing to check."""
    if path is None:
        return
    import cv2

    p = Path(path)
    if not cv2.haveImageWriter(str(p)):
        kind = f"'{p.suffix}' images" if p.suffix else "a name without an extension"
        raise ValueError(f"{option} {path}: OpenCV cannot write {kind}; expected .png or .jpg")
    folder = p.parent
    if p.is_dir():
        raise ValueError(f"{option} {path}: is a folder; expected an image file name")
    if not folder.is_dir():
        raise ValueError(f"{option} {path}: no folder {folder}; expected an existing one")
    if not os.access(folder, os.W_OK):
        raise ValueError(f"{option} {path}: the folder {folder} is not writable")


def check_limits(count: int | None, duration: float | None) -> None:
    """Raise ValueError unless ``count`` >= 1 and ``duration`` > 0 (each when given)."""
    if count is not None and count < 1:
        raise ValueError(f"--count {count}: expected a positive number")
    if duration is not None and not duration > 0:
        raise ValueError(f"--duration {duration}: expected a positive number of seconds")


def read_samples(
    device, source: str, *, count: int | None = None, duration: float | None = None
) -> Iterator[Any]:
    """Yield the samples of an open HAL device until it ends, ``count`` samples or ``duration``.

    Parameters
    ----------
    device
        An open :class:`hal.device.Device`.
    source
        Its URI, for the warning logged when it stays silent for ``SILENCE_WARN_S``.
    count, duration
        Stop after this many samples / seconds (None: no limit); check them with
        :func:`check_limits` before the device is opened.
    """
    stop = None if duration is None else time.monotonic() + duration
    shown = 0
    last = time.monotonic()
    while count is None or shown < count:
        now = time.monotonic()
        if stop is not None and now >= stop:
            return
        try:
            sample = device.read(1.0 if stop is None else min(1.0, stop - now))
        except EOFError:
            return
        if sample is None:
            if time.monotonic() - last > SILENCE_WARN_S:
                log.warning("nothing from %s for %.0f s", source, SILENCE_WARN_S)
                last = time.monotonic()
            continue
        last = time.monotonic()
        shown += 1
        yield sample


def rig_mask_option(path: str | None, size: tuple[int, int]) -> str | None:
    """An eval's ``--rig-mask PNG``: its absolute path, checked against the eval's image size
    (``(width, height)``); None without one."""
    if path is None:
        return None
    from pathlib import Path

    from hal.calibration.rig_mask import read_rig_mask

    read_rig_mask(path, size)
    return str(Path(path).resolve())


def add_exposure_option(parser) -> None:
    """``--exposure S``: the simulated camera's exposure, frames blurred by the head's motion
    over it (``sim:``'s ``exposure``, within 0..``sim.session.MAX_EXPOSURE_S``: the options
    the command makes check it)."""
    parser.add_argument(
        "--exposure",
        type=float,
        default=0.0,
        metavar="S",
        help="the camera's exposure, s: frames blurred by the head's motion over it (0: sharp)",
    )
