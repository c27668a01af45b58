"""``omnihelm doctor``: check this installation and say what is wrong and how to fix it.

One line per check (ok, warn or fail) with the fix under it: the configuration (and where each
value came from: default, file, environment variable, command line), the user and its sandbox,
the configured devices and their permissions (the group to join), the groups, the audio output
and one test utterance (``--no-sound`` skips it), the numba cache, the calibration and its
mirror ring on a live frame, the place model against the calibration and the settings. Exit
status 1 when a check fails (the daemon cannot work; a bad value in the configuration too), 0
otherwise (warnings included), 2 for a bad command line (a ``--config`` file that is not
there). ``--camera``, ``--imu``, ``--gps`` override the configuration as for ``omnihelm run``.
Under ``systemd/sandbox-run`` it checks what the service would see.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from device.commands._common import print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``omnihelm doctor``."""
    parser = subparsers.add_parser("doctor", description=__doc__.split("\n\n", 1)[1])
    parser.add_argument("--config", type=Path, metavar="FILE", help="TOML configuration")
    parser.add_argument("--camera", metavar="URI", help="camera URI instead of the configuration's")
    parser.add_argument("--imu", metavar="URI", help='IMU URI ("" for none)')
    parser.add_argument("--gps", metavar="URI", help='GPS URI ("" for none)')
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    parser.add_argument("--no-sound", action="store_true", help="skip the test utterance")
    parser.add_argument(
        "--all", action="store_true", help="list every configuration key, not only those set"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the checks and print them; returns the exit status."""
    from device.doctor import format_text, run_checks

    if args.config is not None and not args.config.is_file():  # the command line's, not a finding
        raise ValueError(f"--config {args.config}: no such file; expected a TOML configuration")
    cli = {("devices", k): getattr(args, k) for k in ("camera", "imu", "gps")}
    report = run_checks(cli, config_file=args.config, sound=not args.no_sound)
    if args.json:
        print_json(report.as_json())
    else:
        print(format_text(report, every_key=args.all), end="")
    return report.exit_status
