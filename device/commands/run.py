"""``omnihelm run``: the helmet daemon (the product's main command).

With no arguments it runs the simulated helmet on a built-in route (building 1, real-time pace)
through the whole pipeline. On a terminal it prints a line per place change and layout and a
status line every few seconds; ``--json`` prints every event as a JSON line instead. Under
systemd it is ``Type=notify``: ``READY=1`` once kernels and sensors are ready, ``WATCHDOG=1``
after progress (see ``systemd/omnihelm.service``). Stops at ``--max-frames``, when the sources
end, or on SIGTERM/SIGINT (the recording is then closed complete). Exit status 1 when a sensor
failed past the supervisor's limit (systemd restarts the service), 2 for a bad configuration.
``--live [HOST:]PORT`` serves the recording's channels to Foxglove as they are made, with or
without ``--record`` (docs/live.md; the ``live`` extra).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from pathlib import Path

from device.config import Config, load_config
from device.runtime import Session
from device.runtime import run as run_daemon

log = logging.getLogger(__name__)


def add_source_arguments(parser: argparse.ArgumentParser) -> None:
    """``--config``, ``--max-frames``, ``--events``, ``--json`` (shared by run and replay)."""
    parser.add_argument("--config", type=Path, metavar="FILE", help="TOML configuration")
    parser.add_argument("--max-frames", metavar="N", help="stop after N frames")
    parser.add_argument("--events", metavar="FILE", help="append the events as JSON lines")
    parser.add_argument("--json", action="store_true", help="events as JSON lines on stdout")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``omnihelm run``."""
    parser = subparsers.add_parser(
        "run",
        description=__doc__.split("\n\n", 1)[1],
    )
    add_source_arguments(parser)
    parser.add_argument("--camera", metavar="URI", help="camera URI (default: simulated)")
    parser.add_argument("--imu", metavar="URI", help='IMU URI ("" for none)')
    parser.add_argument("--gps", metavar="URI", help='GPS URI ("" for none)')
    parser.add_argument("--record", metavar="S.mcap", help="record sensors and results")
    parser.add_argument("--force", action="store_true", help="replace --record if it exists")
    parser.add_argument("--socket", metavar="PATH", help="serve events on a Unix socket")
    parser.add_argument(
        "--live",
        metavar="[HOST:]PORT",
        help="serve the recording's channels to Foxglove (WebSocket; host 127.0.0.1 unless given; "
        "docs/live.md)",
    )
    parser.set_defaults(func=run)


def config_from_args(args: argparse.Namespace, extra: dict | None = None) -> Config:
    """Load the configuration with the command line as its top layer."""
    cli = {
        ("devices", "camera"): getattr(args, "camera", None),
        ("devices", "imu"): getattr(args, "imu", None),
        ("devices", "gps"): getattr(args, "gps", None),
        ("daemon", "max_frames"): args.max_frames,
        ("sinks", "events_file"): args.events,
        ("sinks", "socket"): getattr(args, "socket", None),
        ("record", "path"): getattr(args, "record", None),
        ("live", "listen"): getattr(args, "live", None),
    }
    if args.json:
        cli["sinks", "json"] = True
    cli.update(extra or {})
    return load_config(cli, config_file=args.config)


def run_with_signals(config: Config, **kwargs) -> Session:
    """Run the daemon; SIGTERM and SIGINT stop it cleanly (files closed complete)."""
    stop = threading.Event()
    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, lambda *_: stop.set())
    try:
        return run_daemon(config, stop=stop, **kwargs)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def print_summary(session: Session, *, to=None) -> None:
    """What ran, in a few lines (stderr with ``--json`` so stdout stays JSON lines)."""
    out = to or sys.stdout
    s = session.stats
    fps = s.frames / s.wall_s if s.wall_s > 0 else 0.0
    print(
        f"{s.frames} frames in {s.wall_s:.1f} s ({fps:.1f} frames/s), {s.dropped} dropped; "
        f"stopped: {s.reason}",
        file=out,
    )
    events = ", ".join(f"{n} {k}" for k, n in sorted(s.events.items())) or "none"
    print(f"events: {events}", file=out)
    for slot in session.slots:
        if slot.stage is None:
            print(f"stage {slot.name}: not run ({slot.reason})", file=out)
    for name, note in session.notes.items():
        print(f"{name}: {note}", file=out)
    if session.record_error:
        print(f"recording: {session.record_error}", file=out)


def run(args: argparse.Namespace) -> int:
    """Run ``omnihelm run``; the exit status of the daemon."""
    config = config_from_args(args)
    if config.record.path is not None and config.record.path.exists() and not args.force:
        raise ValueError(f"--record {config.record.path}: exists; use --force to replace it")
    session = run_with_signals(config)
    print_summary(session, to=sys.stderr if config.sinks.json else sys.stdout)
    return session.stats.exit_status
