"""``omnihelm warm-up``: compile every kernel the daemon runs into the numba cache, then exit.

The set-up step runs it (``make``'s venv target; ``systemd/README.md`` at install), so that
neither ``omnihelm run`` nor the first boot compiles while frames arrive: the daemon's stages of
the configuration (``--config``, as ``omnihelm run`` reads it) are built and warmed, and the
simulated sensors (``sim:`` URIs) are read once for the simulator's kernels. Real sensors are not
opened. The cache is numba's: beside the sources, or ``NUMBA_CACHE_DIR``. Prints one line per
stage; exit status 0 even when a slot is empty (the line says why), 2 for a bad configuration. The
kernels that are then cached are recorded (:mod:`device.kernel_cache`) for ``omnihelm doctor``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``omnihelm warm-up``."""
    parser = subparsers.add_parser("warm-up", description=__doc__.split("\n\n", 1)[1])
    parser.add_argument("--config", type=Path, metavar="FILE", help="TOML configuration")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from device.config import load_config
    from device.runtime import warm_up

    t0 = time.perf_counter()
    slots = warm_up(load_config({}, config_file=args.config))
    for slot in slots:
        state = "warm" if slot.stage is not None else f"slot empty: {slot.reason}"
        print(f"stage {slot.name}: {state}")
    from device.kernel_cache import write_record

    try:
        path, cached = write_record()
    except OSError as exc:  # the daemon still loads the cache; only doctor lacks the record
        print(f"warm-up record not written ({exc}): omnihelm doctor cannot check the cache")
    else:
        print(f"{len(cached)} kernels cached; recorded in {path} (omnihelm doctor checks it)")
    print(f"warmed up in {time.perf_counter() - t0:.1f} s")
    return 0
