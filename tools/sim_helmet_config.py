"""Write ``configs/sim-helmet.toml``, the simulated helmet's settings (every key at its default):
``python -m tools.sim_helmet_config [--check]``.

The file is the defaults of :class:`device.config.Config` (:func:`device.config.to_toml`) under a
header; ``tests/unit/test_config.py`` checks that it is current. ``--check`` exits 1 (and says so)
when the file differs from what this would write, 0 when it is current.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from device.config import Config, to_toml

PATH = Path(__file__).resolve().parents[1] / "configs" / "sim-helmet.toml"

HEADER = """\
# The simulated helmet's settings: every key of every section at its default, as `omnihelm run`
# uses them without a configuration file (the simulated camera, IMU and GPS on building 1's route).
# Units, ranges and what each default was chosen on: the dataclasses' docstrings (device/config.py
# and the stages' pipeline/*.py); configs/helmet-example.toml is a real helmet's, commented.
# "" is None (no file, no limit, the measure's own threshold). [odometry.floor] angles are in rad,
# [odometry] gyro noises in rad/s (per sqrt(Hz)).
# Written by `python -m tools.sim_helmet_config` from the defaults; tests/unit/test_config.py
# checks that it is current.

"""


def text() -> str:
    """The file's content: the header and ``to_toml(Config())``."""
    return HEADER + to_toml(Config())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="only check that the file is current")
    args = parser.parse_args(argv)
    if args.check:
        if not PATH.is_file() or PATH.read_text(encoding="utf-8") != text():
            print(f"{PATH}: not current; run python -m tools.sim_helmet_config", file=sys.stderr)
            return 1
        return 0
    PATH.write_text(text(), encoding="utf-8")
    print(PATH)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
