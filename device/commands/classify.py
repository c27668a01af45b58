"""``omnihelm classify --model MODEL [--calib FILE] IMAGE...``: the place of each image (1-NN).

One JSON line per image with ``--json``: ``{"image": PATH, "label": LABEL, "distance": D}``; with
``--temporal`` the images are a sequence in the given order and each line also has
``filtered_label`` and ``changed`` (:class:`pipeline.place.TemporalFilter`). Without ``--calib``
the calibration stored in the model is used; with it, it must be the model's.
"""

from __future__ import annotations

import argparse

from device.commands._common import print_json
from device.commands._vision import (
    calibration_from_dict,
    load_calib,
    parse_gravity,
    read_image,
    table_for,
)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "classify",
        help="place category of images with a trained model",
        description="Classify images with a place model (omnihelm train): nearest neighbour.",
    )
    p.add_argument("images", nargs="+", metavar="IMAGE", help="image files")
    p.add_argument("--model", required=True, metavar="MODEL", help="model file (.npz)")
    p.add_argument("--calib", metavar="FILE", help="calibration (default: the model's)")
    p.add_argument(
        "--gravity", nargs=3, type=float, metavar=("X", "Y", "Z"), help="vertical, camera frame"
    )
    p.add_argument(
        "--temporal", action="store_true", help="also run the temporal filter over the images"
    )
    p.add_argument("--json", action="store_true", help="print JSON lines")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.descriptors import make_describer
    from pipeline.lines import calibration_fingerprint
    from pipeline.place import PlaceModel, TemporalFilter, nearest

    model = PlaceModel.load(args.model)
    if args.calib:
        calib = load_calib(args.calib)
        model.check_compatible(
            descriptor=model.descriptor,
            n=model.n,
            fingerprint=calibration_fingerprint(calib),
            what=f"{args.model} with --calib {args.calib}",
        )
    else:
        calib = calibration_from_dict(model.calibration)
    table = table_for(calib)
    describer = make_describer(model.descriptor, table, model.n)
    gravity = parse_gravity(args.gravity)
    filt = TemporalFilter(model.classes) if args.temporal else None
    for path in args.images:
        image = read_image(path, table)
        label, distance = nearest(model, describer.describe(image, gravity))
        row = {"image": path, "label": label, "distance": distance}
        if filt is not None:
            row["filtered_label"], row["changed"] = filt.update(label)
        if args.json:
            print_json(row)
        else:
            extra = f"  {row['filtered_label']}" if filt is not None else ""
            print(f"{path}  {label}  {distance:.3f}{extra}")
    return 0
