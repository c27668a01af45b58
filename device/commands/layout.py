"""``omnihelm layout IMAGE --calib FILE --camera-height H``: the floor plan around the camera.

``--json``: ``{"floor_polygon": [[x, y], ...], "walls": [{"from": [x, y], "to": [x, y]}, ...],
"openings": [{"from": ..., "to": ...}, ...], "open_sides": [...], "ceiling_above_camera_m": C,
"consistency": F, "confidence": F, "boundary_px": [[u, v], ...]}`` (metres on the floor plane,
origin below the camera, x = the camera's x axis projected on the floor; see
:mod:`pipeline.layout`), or
``{"floor_polygon": null, "reason": "..."}`` when no layout fits. ``--overlay OUT.png`` draws the
boundary lines on the image and the floor plan beside it. The settings are the configuration's
``[lines]``, ``[place.vanishing]`` and ``[layout]`` (``--config FILE``, else the system's), the
daemon's; ``--ceiling-height`` over ``[layout] ceiling_height_m``.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from device.commands._common import check_image_out, print_json
from device.commands._vision import (
    add_calib_argument,
    add_config_argument,
    camera_for,
    load_calib,
    parse_gravity,
    read_image,
)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "layout",
        description="Recover the room's layout (floor polygon, walls, openings) from the "
        "vanishing-point-classified lines of one catadioptric image.",
    )
    p.add_argument("image", metavar="IMAGE", help="image file (read as gray)")
    add_calib_argument(p)
    add_config_argument(p, "[lines], [place.vanishing] and [layout]")
    p.add_argument(
        "--camera-height",
        type=float,
        required=True,
        metavar="H",
        help="the camera's height above the floor, m",
    )
    p.add_argument(
        "--ceiling-height",
        type=float,
        metavar="M",
        help="the ceiling's height above the floor, m, when known (default: estimated)",
    )
    p.add_argument(
        "--gravity",
        nargs=3,
        type=float,
        metavar=("X", "Y", "Z"),
        help="gravity (down) in the camera frame, e.g. from the IMU; default: the upright camera",
    )
    p.add_argument("--overlay", metavar="OUT.png", help="write the boundary and the floor plan")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from device.config import load_config
    from pipeline.layout import recover_layout
    from pipeline.lines import extract_lines
    from pipeline.vanishing import classify_lines

    check_image_out(args.overlay)
    if not (args.camera_height > 0 and np.isfinite(args.camera_height)):
        raise ValueError(f"--camera-height {args.camera_height}: expected a positive number of m")
    if args.ceiling_height is not None and not args.ceiling_height > args.camera_height:
        raise ValueError(
            f"--ceiling-height {args.ceiling_height}: expected more than the camera height"
        )
    calib = load_calib(args.calib)
    image = read_image(args.image, calib)
    camera = camera_for(calib)
    table = camera.table
    gravity = parse_gravity(args.gravity)
    # the daemon's settings (a helmet's [lines] working_pixel_deg, its [layout]), so that the
    # command gives the layout the helmet would
    settings = load_config(config_file=args.config).stage_settings()
    layout_config = settings.layout
    if args.ceiling_height is not None:
        layout_config = dataclasses.replace(layout_config, ceiling_height_m=args.ceiling_height)
    lines = extract_lines(image, table, settings.place.lines)
    vps, labels = classify_lines(lines, gravity, settings.place.vanishing)
    layout = recover_layout(
        lines,
        labels,
        vps,
        args.camera_height,
        down_cam=camera.down if gravity is None else gravity,
        model=camera.kind,
        config=layout_config,
    )
    if args.overlay:
        import cv2

        if not cv2.imwrite(args.overlay, draw_overlay(image, layout)):
            raise ValueError(f"--overlay {args.overlay}: cannot write the image there")
    doc = layout.to_dict()
    if args.json:
        print_json(doc)
        return 0
    print(summary(layout))
    if layout.floor_polygon is not None:
        for x, y in layout.floor_polygon:
            print(f"  corner {x:+7.2f} {y:+7.2f}")
    return 0


def summary(layout) -> str:
    """The text line of ``omnihelm layout`` for a :class:`pipeline.layout.Layout`."""
    if layout.floor_polygon is None:
        return f"no layout: {layout.reason}"
    p = layout.floor_polygon
    size = p.max(0) - p.min(0)
    opened = f", open towards {' '.join(layout.open_sides)}" if layout.open_sides else ""
    # the confidence counts the upper lines' walls only at a height measured on a wall: what an
    # installer can give instead is the building's ceiling height
    unmeasured = layout.evidence.get("height_measured") == 0.0
    why = (
        "; the ceiling's height measured on none of its walls: --ceiling-height M"
        if unmeasured
        else ""
    )
    return (
        f"floor {size[0]:.2f} x {size[1]:.2f} m, {len(layout.walls)} walls, "
        f"{len(layout.openings)} openings{opened} ({100 * layout.consistency:.0f}% consistent, "
        f"confidence {layout.confidence:.2f}{why})"
    )


def draw_overlay(image: np.ndarray, layout, plan_px: int | None = None) -> np.ndarray:
    """BGR: the image with the boundary pixels in yellow, and the floor plan drawn beside it
    (camera at the centre, 1 m grid, walls white, openings green, open sides dashed)."""
    import cv2

    h = image.shape[0]
    plan_px = plan_px or h
    left = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    for u, v in np.rint(layout.boundary_px).astype(np.int64):
        if 0 <= v < h and 0 <= u < image.shape[1]:
            cv2.circle(left, (int(u), int(v)), 1, (0, 255, 255), -1)
    plan = np.full((h, plan_px, 3), 32, np.uint8)
    if layout.floor_polygon is None:
        cv2.putText(plan, "no layout:", (10, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 255), 2)
        cv2.putText(
            plan, layout.reason[:60], (10, 60), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1
        )
        return np.hstack([left, plan])
    extent = max(float(np.abs(layout.floor_polygon).max()), 1.0) * 1.15
    scale = (min(h, plan_px) / 2) / extent

    def px(p):
        return (int(plan_px / 2 + p[0] * scale), int(h / 2 - p[1] * scale))

    for m in range(-int(extent), int(extent) + 1):  # 1 m grid
        cv2.line(plan, px((m, -extent)), px((m, extent)), (60, 60, 60), 1)
        cv2.line(plan, px((-extent, m)), px((extent, m)), (60, 60, 60), 1)
    cv2.fillPoly(plan, [np.array([px(p) for p in layout.floor_polygon])], (90, 70, 40))
    for w in layout.walls:
        cv2.line(plan, px(w.start), px(w.end), (255, 255, 255), 3)
    for p, q in layout.openings:
        cv2.line(plan, px(p), px(q), (0, 200, 0), 3)
    cv2.circle(plan, px((0.0, 0.0)), 5, (0, 0, 255), -1)
    return np.hstack([left, plan])
