"""``omnihelm gps --source URI [--count N] [--duration S] [--json]``: print GPS fixes.

One line per epoch. With ``--json`` each line is a JSON object with ``utc`` (ISO 8601, UTC, ms,
``Z``), ``lat``, ``lon`` (degrees), ``alt`` (m above mean sea level), ``mode`` (gpsd's count:
0 unknown, 1 no fix, 2 = 2D, 3 = 3D), ``sats``, ``hdop``, ``speed`` (m/s), ``course`` (degrees)
and ``t_host_ns``; a field the receiver did not give is ``null``. URI: a serial port
(``/dev/ttyUSB0``, ``serial:///dev/ttyACM0?baudrate=4800``), any pyserial URL (``socket://``,
``loop://``, ``hwgrep://``, ``rfc2217://``), an NMEA log (``file:///path/log.nmea?rate=0``), or a
recorded session (``file:///path/session.mcap``).
"""

from __future__ import annotations

import argparse
import logging
import sys

from device.commands._common import check_limits, print_json, read_samples

log = logging.getLogger(__name__)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``gps`` subcommand."""
    parser = subparsers.add_parser(
        "gps",
        description=__doc__.split("\n\n", 1)[1],
    )
    parser.add_argument("--source", required=True, metavar="URI", help="GPS URI")
    parser.add_argument("--count", type=int, metavar="N", help="stop after N fixes")
    parser.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    parser.add_argument("--json", action="store_true", help="JSON lines")
    parser.set_defaults(func=run)


def format_text(fix) -> str:
    """One human-readable line for ``fix``."""
    from hal.gps.nmea import fix_to_json

    d = fix_to_json(fix)
    mode = {0: "unknown", 1: "no fix", 2: "2D", 3: "3D"}.get(d["mode"], "?")

    def num(value, fmt: str) -> str:
        return "-" if value is None else format(value, fmt)

    return (
        f"{d['utc'] or '-':24s} {mode:7s} lat {num(d['lat'], '.7f')} lon {num(d['lon'], '.7f')} "
        f"alt {num(d['alt'], '.1f')} m sats {num(d['sats'], 'd')} hdop {num(d['hdop'], '.1f')} "
        f"speed {num(d['speed'], '.2f')} m/s course {num(d['course'], '.1f')}"
    )


def run(args: argparse.Namespace) -> int:
    """Read and print fixes until the source ends, ``--count`` or ``--duration``."""
    from hal.gps import open_gps
    from hal.gps.nmea import fix_to_json

    check_limits(args.count, args.duration)  # before the device is opened
    shown = 0
    with open_gps(args.source) as gps:
        for fix in read_samples(gps, args.source, count=args.count, duration=args.duration):
            shown += 1
            if args.json:
                print_json(fix_to_json(fix))
            else:
                print(format_text(fix), flush=True)
        bad, good = gps.bad_sentences, gps.sentences
    if bad and not shown:
        raise ValueError(
            f"{args.source}: no valid NMEA epoch ({bad} bad sentences skipped); expected NMEA "
            "0183 (for a serial port: check the baud rate)"
        )
    if bad:
        print(
            f"omnihelm gps: warning: {args.source}: {bad} bad NMEA sentences skipped",
            file=sys.stderr,
        )
    elif not shown and good == 0:
        print(f"omnihelm gps: warning: {args.source}: no NMEA sentence", file=sys.stderr)
    return 0
