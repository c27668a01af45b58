"""``omnihelm batch``: a fleet's recordings on Dask (replay, train, eval).

    omnihelm batch replay SESSIONS... --out DIR [--scheduler ADDR | --workers N] [--force]
                          [--config FILE] [--json]
    omnihelm batch train [--labels L.csv ...] [--session S ...] --out MODEL [train's options]
                         [--scheduler ADDR | --workers N]
    omnihelm batch eval place|layout [the eval's options] [--scheduler ADDR | --workers N]

Each runs on a Dask cluster: the one whose scheduler is ``--scheduler tcp://HOST:PORT``, or a
``LocalCluster`` of ``--workers N`` processes on this machine (default: its cores). The workers
must see the client's files (a shared file system). Needs the ``cluster`` extra:
``pip install 'omnihelm[cluster]'``.

``replay``: SESSIONS are ``.mcap`` files, folders (every ``.mcap`` under them) or text files
listing them. Each session is replayed as ``omnihelm replay`` does into ``DIR/NAME/``
(``events.jsonl`` and ``trajectory.tum`` byte for byte, ``summary.json`` but its timings);
``DIR/results.csv`` and ``DIR/results.json`` hold one row per session (frames, places, layouts,
drops, ms per frame, error). A session already replayed (its ``summary.json`` is there) is
skipped unless ``--force``; one that fails is a row with its error, the others go on. Exit 1
when a session failed.

``train``: ``omnihelm train``'s model from the same inputs, byte for byte, the descriptors
computed in parallel. ``eval``: the experiment's frames rendered and scored as tasks, the same
accuracy figures as ``omnihelm eval NAME``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path

#: the eval experiments whose rendering and scoring run as tasks
EVALS = ("place", "layout")
INSTALL = "pip install 'omnihelm[cluster]'"


def require_dask() -> None:
    """Raise ValueError (exit 2, one line) when Dask's ``distributed`` cannot be imported."""
    try:
        import dask  # noqa: F401
        import distributed  # noqa: F401
    except ImportError as exc:
        raise ValueError(f"needs Dask ({exc.name} is not installed): {INSTALL}") from None


def _add_cluster_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--scheduler", metavar="ADDR", help="a running Dask scheduler, tcp://HOST:PORT")
    g.add_argument(
        "--workers", type=int, metavar="N", help="a LocalCluster of N worker processes (cores)"
    )


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``omnihelm batch`` and its three subcommands."""
    parser = subparsers.add_parser("batch", description=__doc__.split("\n\n", 1)[1])
    sub = parser.add_subparsers(dest="batch", metavar="KIND", required=True)

    p = sub.add_parser("replay", help="replay sessions, one task each, into DIR/NAME/")
    p.add_argument("sessions", nargs="+", metavar="SESSIONS", help=".mcap, folder or list file")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--force", action="store_true", help="replay sessions already replayed")
    p.add_argument("--config", type=Path, metavar="FILE", help="TOML configuration")
    p.add_argument("--json", action="store_true", help="print the rows as one JSON document")
    _add_cluster_arguments(p)
    p.set_defaults(func=run_replay)

    from device.commands import train

    p = sub.add_parser("train", help="omnihelm train with the descriptors computed in parallel")
    train.add_source_arguments(p)
    from device.commands._vision import add_config_argument, add_descriptor_arguments

    p.add_argument("--calib", metavar="FILE", help="calibration (required with --labels)")
    p.add_argument("--every", type=int, default=1, metavar="K", help="--session: every K-th frame")
    p.add_argument("--out", metavar="MODEL", required=True, help="model file to write (.npz)")
    add_descriptor_arguments(p, configured=True)
    add_config_argument(p)
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    _add_cluster_arguments(p)
    p.set_defaults(func=run_train, sim=False, camera="omni", size="640x480")

    p = sub.add_parser("eval", help="an eval experiment's frames as tasks (place, layout)")
    experiments = p.add_subparsers(dest="experiment", metavar="EXPERIMENT", required=True)
    for name in EVALS:
        module = importlib.import_module(f"device.commands.eval.{name}")
        module.register(experiments)
        _add_cluster_arguments(experiments.choices[name])
        experiments.choices[name].set_defaults(func=run_eval, eval_run=module.run)


def run_replay(args: argparse.Namespace) -> int:
    """Run ``omnihelm batch replay``."""
    require_dask()
    from device import batch
    from device.config import load_config

    sessions = batch.expand_sessions(args.sessions)
    # the events go to each session's files, not to the workers' stdout
    no_stdout = {("sinks", "json"): False, ("sinks", "stdout"): False}
    config = load_config(no_stdout, config_file=args.config)
    with batch.open_client(args.scheduler, args.workers) as client:
        _say_cluster(client, f"{len(sessions)} sessions")
        rows = batch.run_replay(client, config, sessions, args.out, force=args.force)
    if args.json:
        sys.stdout.write(json.dumps(rows) + "\n")
    else:
        sys.stdout.write(batch.format_table(rows))
        print(f"wrote {args.out / 'results.csv'}, {args.out / 'results.json'}")
    return 1 if any(r["status"] == "failed" for r in rows) else 0


def run_train(args: argparse.Namespace) -> int:
    """Run ``omnihelm batch train``: ``omnihelm train`` with a Dask mapper."""
    require_dask()
    from device import batch
    from device.commands import train

    with batch.open_client(args.scheduler, args.workers) as client:
        _say_cluster(client, "describing the training images")
        args.mapper = batch.dask_mapper(client, what="pieces")
        return train.run(args)


def run_eval(args: argparse.Namespace) -> int:
    """Run ``omnihelm batch eval NAME``: the eval command with a Dask mapper."""
    require_dask()
    from device import batch

    with batch.open_client(args.scheduler, args.workers) as client:
        _say_cluster(client, f"eval {args.experiment}")
        args.mapper = batch.dask_mapper(client, what="pieces")
        return args.eval_run(args)


def _say_cluster(client, what: str) -> None:
    from device import batch

    workers = len(client.scheduler_info().get("workers", {}))
    print(f"omnihelm batch: {what} on {workers} Dask workers", file=sys.stderr)
    link = batch.dashboard_line(client)
    if link:
        print(f"omnihelm batch: {link}", file=sys.stderr)
