"""``omnihelm eval NAME``: the evaluation experiments (matching, odometry, place, layout, ...).

Each experiment is its own module in this package exposing ``register(subparsers) -> None``, which
adds its parser and sets ``func(args) -> int``, as the top-level commands do (:mod:`device.cli`).
Modules are found by name, so adding an experiment never touches this file. The computation lives
in :mod:`pipeline.eval`; these modules only parse arguments and print tables or JSON.
"""

from __future__ import annotations

import importlib
import pkgutil


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "eval",
        description="Run one of the evaluation experiments and print its table (or --json).",
    )
    sub = p.add_subparsers(dest="experiment", metavar="EXPERIMENT", required=True)
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if not info.name.startswith("_"):
            importlib.import_module(f"{__name__}.{info.name}").register(sub)
