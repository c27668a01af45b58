"""``omnihelm lines IMAGE --calib FILE``: the scene lines of one image and their vanishing points.

``--json``: ``{"lines": [{"normal": [x, y, z], "class": "vertical" | "horizontal" | "none",
"pixels": K, "arc_deg": A}, ...], "pixel_deg": P, "vanishing_points": {"vertical": [x, y, z],
"horizontal": [[x, y, z] | null, [x, y, z] | null]}}`` (camera frame; a missing horizontal VP
is null; ``arc_deg`` the angle a line spans, ``pixel_deg`` the camera's median pixel angle, deg:
the unit the ``[lines]`` and ``[odometry]`` angles are turned into pixels with).
``--overlay OUT.png`` draws the lines coloured by class (vertical red, horizontal blue and green,
none magenta). The settings are the configuration's ``[lines]`` and ``[place.vanishing]``
(``--config FILE``, else the system's): the way to try them on a camera's images.
"""

from __future__ import annotations

import argparse

import numpy as np

from device.commands._common import check_image_out, print_json
from device.commands._vision import (
    add_calib_argument,
    add_config_argument,
    load_calib,
    parse_gravity,
    place_settings,
    read_image,
    table_for,
)

#: BGR colours of the overlay by label (none, vertical, horizontal 1, horizontal 2)
COLOURS = ((255, 0, 255), (0, 0, 255), (255, 64, 0), (0, 200, 0))


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "lines",
        description="Extract the scene lines of an image (great circles on the sphere), classify "
        "them by vanishing point.",
    )
    p.add_argument("image", metavar="IMAGE", help="image file (read as gray)")
    add_calib_argument(p)
    p.add_argument(
        "--gravity",
        nargs=3,
        type=float,
        metavar=("X", "Y", "Z"),
        help="the vertical in the camera frame (e.g. from the IMU); default: the upright camera",
    )
    p.add_argument("--overlay", metavar="OUT.png", help="write the lines drawn on the image")
    add_config_argument(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


def draw_overlay(image: np.ndarray, lines, labels: np.ndarray) -> np.ndarray:
    """BGR copy of ``image`` with each line's pixels in its class colour."""
    import cv2

    out = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    px = np.rint(lines.pixels).astype(np.int64)
    lab = np.repeat(labels.astype(np.int64), np.diff(lines.offsets))
    colours = np.asarray(COLOURS, dtype=np.uint8)
    for du in (0, 1):  # 2 px wide so that they show on large images
        u = np.clip(px[:, 0] + du, 0, image.shape[1] - 1)
        out[px[:, 1], u] = colours[lab]
    return out


def run(args: argparse.Namespace) -> int:
    from pipeline.lines import extract_lines
    from pipeline.vanishing import LABEL_NAMES, classify_lines

    check_image_out(args.overlay)
    calib = load_calib(args.calib)
    image = read_image(args.image, calib)  # its size is checked before the table is built
    table = table_for(calib)
    place = place_settings(args.config)  # [lines] and [place.vanishing]
    lines = extract_lines(image, table, place.lines)
    vps, labels = classify_lines(lines, parse_gravity(args.gravity), place.vanishing)
    if args.overlay:
        import cv2

        if not cv2.imwrite(args.overlay, draw_overlay(image, lines, labels)):
            raise ValueError(f"--overlay {args.overlay}: cannot write the image there")
    rows = [
        {
            "normal": [float(x) for x in lines.normals[i]],
            "class": LABEL_NAMES[int(labels[i])],
            "pixels": int(lines.lengths[i]),
            "arc_deg": float(np.degrees(lines.arcs[i])),
        }
        for i in range(len(lines))
    ]
    if args.json:
        print_json({"lines": rows, "pixel_deg": table.pixel_deg, "vanishing_points": vps.to_dict()})
        return 0
    counts = dict.fromkeys(("vertical", "horizontal", "none"), 0)
    for r in rows:
        counts[r["class"]] += 1
    print(f"{len(rows)} lines: " + ", ".join(f"{v} {k}" for k, v in counts.items()))
    work = table.working(place.lines.working_pixel_deg)
    print(f"pixel angle   {table.pixel_deg:.4f} deg (median; the settings' angles are in it)")
    if work.factor > 1:
        w, h = work.size
        print(
            f"lines found   at {w}x{h} ({work.pixel_deg:.4f} deg): the frame reduced by "
            f"{work.factor} ([lines] working_pixel_deg {place.lines.working_pixel_deg:g})"
        )
    d = vps.to_dict()
    fmt = lambda v: "-" if v is None else "[" + ", ".join(f"{x:+.4f}" for x in v) + "]"  # noqa: E731
    print(
        f"vertical VP   {fmt(d['vertical'])}" + (" (the prior)" if vps.vertical_from_prior else "")
    )
    for k, h in enumerate(d["horizontal"], start=1):
        print(f"horizontal VP{k} {fmt(h)}")
    return 0
