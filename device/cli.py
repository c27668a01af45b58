"""The ``omnihelm`` command line.

Each subcommand lives in its own module under ``device/commands/`` and exposes
``register(subparsers) -> None``, which adds its parser and sets ``func(args) -> int`` as default.
The commands and their one-line helps are the table ``device.commands.COMMANDS``: only the module
of the command that runs is imported (``omnihelm --help`` imports none, so neither numpy, numba
nor OpenCV), so adding a command never touches this file.

Exit status: 0 success, 1 runtime failure (a device fault, a full disk), 2 bad input (usage, a
missing, unreadable or invalid file).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import re
import sys
from collections.abc import Sequence

from device.commands import COMMANDS, module_name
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


#: reST markup of the docstrings that descriptions are made from, and its plain-text form
_REST = (
    (re.compile(r":[a-z]+:`~?([^`]+)`"), r"\1"),  # :func:`x`, :data:`x`
    (re.compile(r"``([^`]+)``"), r"\1"),
    (re.compile(r"::$", re.MULTILINE), ":"),  # a literal block's marker
)


def plain(text: str) -> str:
    """``text`` without the docstrings' reST markup (``--help`` is read on a terminal)."""
    for pattern, repl in _REST:
        text = pattern.sub(repl, text)
    return text


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose description and option helps are plain text (made so before
    they are wrapped); the subparsers of one are of this class too."""

    def __init__(self, *args, description: str | None = None, **kwargs) -> None:
        super().__init__(*args, description=plain(description or "") or None, **kwargs)

    def add_argument(self, *args, **kwargs):
        if isinstance(kwargs.get("help"), str):
            kwargs["help"] = plain(kwargs["help"])
        return super().add_argument(*args, **kwargs)


class _VersionAction(argparse.Action):
    """``--version``: the installed package's version (read only when asked: it costs imports)."""

    def __init__(self, option_strings, dest, **kwargs) -> None:
        super().__init__(option_strings, dest, nargs=0, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        from importlib.metadata import PackageNotFoundError, version

        try:
            text = version("omnihelm")
        except PackageNotFoundError:  # run from a source tree that was never installed
            text = "unknown (not installed: pip install -e .)"
        print(f"omnihelm {text}")
        parser.exit()


def command_of(argv: Sequence[str]) -> str | None:
    """The subcommand named in ``argv`` (its first word that is not an option), or None.

    The top-level options take no value, so the first such word is the command."""
    return next((a for a in argv if not a.startswith("-")), None)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser: every subcommand of :data:`device.commands.COMMANDS` listed with its help;
    ``command`` (when one of them) registered in full from its module, the others not imported.
    """
    parser = _Parser(
        prog="omnihelm",
        description="Helmet-mounted omnidirectional camera for indoor navigation assistance.",
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    parser.add_argument("--version", action=_VersionAction, help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, text in COMMANDS.items():
        if name == command:
            importlib.import_module(module_name(name)).register(sub)
        else:
            sub.add_parser(name, help=text, add_help=False)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one ``omnihelm`` command; returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(command_of(argv))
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
