"""``omnihelm describe IMAGE --calib FILE [--config FILE] [--n 8] [--descriptor lis]``: one
image's descriptor, with the configuration's ``[lines]`` and ``[place]`` settings as ``train``
describes it (``--config``, else the system's; ``--n`` over ``[place.lis] n``).

``--json``: ``{"descriptor": [...], "n": 8, "orientation_deg": THETA}`` (``orientation_deg`` is
null for descriptors without a rotation reference).
"""

from __future__ import annotations

import argparse

from device.commands._common import print_json
from device.commands._vision import (
    add_calib_argument,
    add_config_argument,
    add_descriptor_arguments,
    describer_for,
    load_calib,
    parse_gravity,
    place_settings,
    read_image,
    table_for,
)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "describe",
        description="Compute the whole-image descriptor of one image.",
    )
    p.add_argument("image", metavar="IMAGE", help="image file (read as gray)")
    add_calib_argument(p)
    add_descriptor_arguments(p, configured=True)
    add_config_argument(p)
    p.add_argument(
        "--gravity", nargs=3, type=float, metavar=("X", "Y", "Z"), help="vertical, camera frame"
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    calib = load_calib(args.calib)
    image = read_image(args.image, calib)  # its size is checked before the table is built
    place = place_settings(args.config, args.n)
    table = table_for(calib)
    describer = describer_for(args.descriptor, table, place)
    d = describer.describe(image, parse_gravity(args.gravity))
    theta = None if d.orientation_deg is None else float(d.orientation_deg)
    values = [float(x) for x in d.values]
    if args.json:
        print_json({"descriptor": values, "n": int(describer.n), "orientation_deg": theta})
        return 0
    nz = sum(1 for v in values if v)
    print(f"{args.descriptor} n={describer.n}: {len(values)} values ({nz} non-zero)")
    print("orientation: " + ("-" if theta is None else f"{theta:.1f} deg"))
    return 0
