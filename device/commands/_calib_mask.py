"""``omnihelm calib mask``: the rig's self-occlusion mask from a recorded walk.

Usage::

    omnihelm calib mask SESSION.mcap [--calib FILE] [--mask rig-mask.png] [--out FILE] [--json]

SESSION is a recorded walk (``omnihelm record``; or simulated: ``omnihelm sim --walk route``) of
at least a minute, walking through rooms and corridors and turning the head: the pixels that do
not change while the helmet moves are the rig's (:mod:`pipeline.calibration.rig_mask`). The mask
is written as a PNG (``--mask``, default ``rig-mask.png`` beside ``--out``, else in the current
folder; 0 = rig, 255 = scene, :mod:`hal.calibration.rig_mask`); ``--out FILE`` writes the
calibration with ``[mirror] rig_mask`` naming it (a path relative to the calibration's folder),
which every stage then leaves out of the ring. It prints how much of the ring the rig covers.
A walk with too few frames in motion is refused (exit 2). ``--json`` prints
``{"coverage", "frames", "kept", "components", "noise_sigma", "mask", "written"}``.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from device.commands._common import print_json


def register(sub) -> None:
    """Add ``calib mask`` to the ``calib`` subcommands."""
    p = sub.add_parser(
        "mask",
        help="the rig's self-occlusion mask from a recorded walk",
        description="Find the pixels of the mirror ring that do not change while the helmet "
        "moves (the rig: the mirror's support rod, cables, the visor) on a recorded walk, write "
        "them as a mask PNG and, with --out, the calibration that names it.",
    )
    p.add_argument("session", metavar="SESSION", help="recorded walk (.mcap)")
    p.add_argument(
        "--calib", metavar="FILE", help="the camera's calibration (the session's own by default)"
    )
    p.add_argument(
        "--mask",
        metavar="PNG",
        help="the mask file to write (rig-mask.png beside --out, else in the current folder)",
    )
    p.add_argument(
        "--out", metavar="FILE", help="write the calibration with [mirror] rig_mask naming it"
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


def _session_calibration(path: str):
    """The calibration a session carries (its ``calibration.toml`` attachment)."""
    from hal.recording import SessionReader

    with SessionReader(path) as reader:
        calib = reader.calibration()
    if calib is None:
        raise ValueError(f"{path}: the session carries no calibration (give --calib FILE)")
    return calib


def run(args: argparse.Namespace) -> int:
    from device.commands._calib_imu import SessionData
    from hal.calibration import load_calibration, save_calibration
    from hal.calibration.rig_mask import write_rig_mask
    from pipeline.calibration.rig_mask import find_rig_mask

    data = SessionData(args.session)
    calib = load_calibration(args.calib) if args.calib else _session_calibration(args.session)
    if calib.mirror is None:
        raise ValueError(
            f"{args.calib or args.session}: no [mirror] ring "
            "(expected the ring first: omnihelm calib ring)"
        )
    out = Path(args.out) if args.out else None
    if out is not None and (out.is_dir() or not out.parent.is_dir()):
        raise ValueError(f"--out {args.out}: expected a file in an existing folder")
    mask = Path(args.mask) if args.mask else (out.parent if out else Path(".")) / "rig-mask.png"
    if mask.suffix.lower() != ".png" or not mask.parent.is_dir():
        raise ValueError(f"--mask {mask}: expected a .png file in an existing folder")
    result = find_rig_mask((im for im, _ in data.frames(calib.size)), calib.mirror)
    write_rig_mask(result.scene, mask)
    if out is not None:
        save_calibration(
            calib.with_mirror(replace(calib.mirror, rig_mask=str(mask.resolve()))), out
        )
    if args.json:
        print_json(result.to_dict() | {"mask": str(mask), "written": args.out})
        return 0
    print(
        f"{args.session}: {result.kept} of {result.frames} frames in motion; the rig covers "
        f"{100 * result.coverage:.2f} % of the ring ({result.components} part"
        f"{'' if result.components == 1 else 's'})"
    )
    print(f"wrote {mask}")
    if out is not None:
        print(f"wrote {out} with [mirror] rig_mask")
    else:
        print(f'add to the calibration\'s [mirror] table: rig_mask = "{mask}"')
    return 0
