"""``omnihelm classify --model MODEL [--calib FILE] IMAGE...``: the place of each image (1-NN).

One JSON line per image with ``--json``: ``{"image": PATH, "label": LABEL, "distance": D}``; with
``--temporal`` the images are a sequence in the given order, 10 frames/s (the filter's default),
and each line also has ``filtered_label`` (that image's place, smoothed with the images up to
0.5 s after it: :class:`pipeline.place.TemporalFilter`) and ``changed`` (it differs from the
previous line's); a line is printed once its label is final. Without ``--calib``
the calibration stored in the model is used; with it, a LIS model takes any calibration whose field
of view covers the model's band of elevations (refused in one line saying which elevations are
missing), the other descriptors only the model's calibration. A LIS is made with the
configuration's ``[lines]``, ``[place.vanishing]`` and ``[place.lis]`` settings (``--config``, else
the system's; ``n`` is the model's), which must be the model's (the error names the first that
differs); the temporal filter is ``[place.filter]``.
"""

from __future__ import annotations

import argparse

from device.commands._common import print_json
from device.commands._vision import (
    add_config_argument,
    describer_for,
    load_calib,
    parse_gravity,
    place_settings,
    read_image,
    table_for,
)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "classify",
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
    add_config_argument(p)
    p.add_argument("--json", action="store_true", help="print JSON lines")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hal.calibration import Calibration
    from pipeline.lis import field_of_view
    from pipeline.place import PlaceModel, TemporalFilter, nearest

    model = PlaceModel.load(args.model)
    place = place_settings(args.config, model.n)  # the model's n: its descriptors' size
    model.check_settings(place, what=args.model)
    if args.calib:
        calib = load_calib(args.calib)
        model.check_compatible(
            descriptor=model.descriptor,
            n=model.n,
            fingerprint=calib.fingerprint(),
            field_of_view=field_of_view(table_for(calib)) if model.descriptor == "lis" else None,
            what=f"{args.model} with --calib {args.calib}",
        )
    else:
        calib = Calibration.from_dict(model.calibration, source=f"{args.model}: calibration")
    place = place.for_model(model)  # a LIS model's band of elevations, on any camera
    table = table_for(calib)
    if model.descriptor == "lis":  # on the rings of the band the model and this camera both see
        model, rings = model.for_camera(field_of_view(table))
        describer = place.describer(table, rings=rings)
    else:
        describer = describer_for(model.descriptor, table, place)
    gravity = parse_gravity(args.gravity)
    filt = TemporalFilter(model.classes, place.filter) if args.temporal else None
    pending: list[dict] = []  # rows whose smoothed label may still change
    previous: list[str | None] = [None]

    def emit(row: dict) -> None:
        if filt is not None:
            row["changed"] = row["filtered_label"] != previous[0]
            previous[0] = row["filtered_label"]
        if args.json:
            print_json(row)
        else:
            extra = f"  {row['filtered_label']}" if filt is not None else ""
            print(f"{row['image']}  {row['label']}  {row['distance']:.3f}{extra}")

    first = 0  # index of pending[0]
    for path in args.images:
        image = read_image(path, table)
        label, distance = nearest(model, describer.describe(image, gravity))
        row = {"image": path, "label": label, "distance": distance}
        if filt is None:
            emit(row)
            continue
        pending.append(row)
        best, _ = filt.update(label)
        pending[filt.frame - first]["filtered_label"] = best
        while first < filt.frame:  # the frames before the reported one are final
            emit(pending.pop(0))
            first += 1
    if filt is not None:
        for i, best in filt.finish():
            pending[i - first]["filtered_label"] = best
        for row in pending:
            emit(row)
    return 0
