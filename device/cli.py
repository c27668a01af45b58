"""The ``omnihelm`` command line.

Each subcommand lives in its own module under ``device/commands/`` and exposes
``register(subparsers) -> None``, which adds its parser and sets ``func(args) -> int`` as default.
Modules are found by name, so adding a command never touches this file.

Exit status: 0 success, 1 runtime failure (a device fault, a full disk), 2 bad input (usage, a
missing, unreadable or invalid file).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import pkgutil
import sys
from collections.abc import Sequence

import device.commands as _commands
from hal.errors import CalibrationError, DriverNotAvailableError, HalError, RecordingError

log = logging.getLogger("omnihelm")

#: errors that mean "the input is wrong", reported in one line with exit status 2: a path that
#: does not exist, is a directory, or may not be opened is the user's input (SourceError and
#: CalibrationError are ValueErrors); any other OSError (a device failing mid-read, a full disk)
#: is a runtime fault, exit status 1
BAD_INPUT = (
    CalibrationError,
    RecordingError,
    DriverNotAvailableError,
    ValueError,
    FileNotFoundError,
    IsADirectoryError,
    NotADirectoryError,
    FileExistsError,
    PermissionError,
)


def build_parser() -> argparse.ArgumentParser:
    """The parser with every subcommand of ``device/commands/`` registered."""
    parser = argparse.ArgumentParser(
        prog="omnihelm",
        description="Helmet-mounted omnidirectional camera for indoor navigation assistance.",
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for info in sorted(pkgutil.iter_modules(_commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"device.commands.{info.name}")
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one ``omnihelm`` command; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(name)s: %(levelname)s: %(message)s")
    try:
        return int(args.func(args) or 0)
    except BrokenPipeError:
        # the reader of our output went away (`omnihelm gps ... | head`): not an error of ours
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except BAD_INPUT as exc:
        print(f"omnihelm {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (HalError, OSError) as exc:
        print(f"omnihelm {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
