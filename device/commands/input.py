"""``omnihelm input [--device URI] [--count N] [--duration S] [--json]``: the wearer's button, live.

Prints each press the daemon would act on and its command (``KEY_PLAYPAUSE (long) -> where``),
with the key tables and hold times of ``[input]`` (the configuration's layers: ``--config``,
``/etc/omnihelm/omnihelm.toml``, ``OMNIHELM_INPUT_*``), and each key that has no command with
its code, to put in ``[input.keys]``. Nothing is said: this checks the button and its mapping
(stop the daemon first if the button is opened with ``grab=1``). With ``--json`` a line per
press: ``command``, ``source``, ``t_ns``; a key without a command: ``key``, ``code``.
URI: ``/dev/omnihelm-button``, ``/dev/input/eventN``, ``evdev:///dev/input/eventN?grab=1``; a
pipe or a file of packed events works too. Default: ``[input] device``.
"""

from __future__ import annotations

import argparse
import sys
import time

from device.commands._common import check_limits, print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``input`` subcommand."""
    parser = subparsers.add_parser(
        "input",
        description=__doc__.split("\n\n", 1)[1],
    )
    parser.add_argument("--device", metavar="URI", help="the button (default: [input] device)")
    parser.add_argument("--config", metavar="FILE", help="configuration file")
    parser.add_argument("--count", type=int, metavar="N", help="stop after N presses")
    parser.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    parser.add_argument("--json", action="store_true", help="JSON lines")
    parser.set_defaults(func=run)


class _Shown:
    """The commands' target here: nothing is said, each command is only printed."""

    def repeat(self) -> None:
        pass

    def where_am_i(self) -> None:
        pass

    def mute(self) -> None:
        pass

    def unmute(self) -> None:
        pass

    def volume(self, delta: int) -> None:
        pass

    def verbosity(self, delta: int) -> None:
        pass


def run(args: argparse.Namespace) -> int:
    """Read the button until it ends, ``--count`` presses or ``--duration``."""
    from device.config import load_config
    from device.wearer_input import WearerInput
    from hal.input import open_input
    from hal.input.codes import EV_KEY, KEY_PRESS, key_name

    check_limits(args.count, args.duration)
    config = load_config(config_file=args.config).input
    uri = args.device or config.device
    if not uri:
        raise ValueError("no button: give --device URI or set [input] device")
    wearer = WearerInput(_Shown(), config, device=open_input(uri))
    mapped = set(config.keys) | set(config.long_keys)
    stop = None if args.duration is None else time.monotonic() + args.duration
    shown = 0
    with wearer.device:
        print(f"{uri}: {wearer.device.name}; press the keys (Ctrl-C ends)", file=sys.stderr)
        while args.count is None or shown < args.count:
            left = None if stop is None else stop - time.monotonic()
            if left is not None and left <= 0:
                break
            try:
                event = wearer.step(wearer.timeout() if left is None else min(left, 0.25))
            except EOFError:
                break
            if (
                event is not None
                and event.type == EV_KEY
                and event.value == KEY_PRESS
                and event.code not in mapped
            ):
                name = key_name(event.code)
                if args.json:
                    print_json({"key": name, "code": event.code})
                else:
                    print(f"{name} (code {event.code}): no command", flush=True)
            for press in wearer.drain():
                shown += 1
                if args.json:
                    print_json({k: press[k] for k in ("command", "source", "t_ns")})
                else:
                    print(f"{press['source'].removeprefix('button ')} -> {press['command']}")
    return 0
