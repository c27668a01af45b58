"""A picture of what was simulated: one frame with its ground truth beside the floor plan.

Left: the rendered frame with its GT line segments coloured by direction class (vertical red,
horizontal1 = world x green, horizontal2 = world y blue, other yellow) and the floor polygon of the
current space drawn on the floor (magenta where visible, dark magenta where hidden). Right: the
plan of the camera's storey: spaces filled by category, walls dark, clutter outlined, the route
(this storey's legs solid, others faint), the camera with the direction of its image x axis.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from sim.geometry import CELL, Building, Waypoint
from sim.render import Renderer, RenderResult

#: BGR colours of the direction classes
LINE_COLOURS = {
    "vertical": (40, 40, 255),
    "horizontal1": (40, 200, 40),
    "horizontal2": (255, 120, 30),
    "other": (0, 230, 255),
}
#: BGR fill colours of the place categories on the plan
PLACE_COLOURS = {
    "corridor": (200, 200, 160),
    "room": (210, 230, 240),
    "door": (60, 160, 255),
    "stairs": (200, 120, 200),
    "elevator": (120, 200, 120),
    "outdoor": (170, 210, 170),
}
_WALL = (60, 60, 60)
_FLOOR_POLY = (255, 0, 255)


def _floor_polygon_pixels(
    res: RenderResult, renderer: Renderer, R_wc: np.ndarray, t_wc: np.ndarray, floor_z: float
) -> tuple[np.ndarray, np.ndarray]:
    """Samples of the floor polygon's outline in the image: (N, 2) int pixels, (N,) visible."""
    poly = res.floor_polygon
    if len(poly) < 3 or renderer.model is None:
        return np.zeros((0, 2), int), np.zeros(0, bool)
    pts = []
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        n = max(2, int(np.linalg.norm(b - a) / 0.02))
        s = np.linspace(0.0, 1.0, n)[:, None]
        xy = a + s * (b - a)
        pts.append(np.column_stack([xy, np.full(n, floor_z)]))
    p = np.concatenate(pts)
    pix, valid = renderer.model.project((p - t_wc) @ R_wc)
    h, w = res.image.shape
    uv = np.rint(np.nan_to_num(pix[valid])).astype(int)
    ok = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    uv = uv[ok]
    d = np.linalg.norm(p[valid][ok] - t_wc, axis=1)
    rng = res.range[uv[:, 1], uv[:, 0]]
    seen = np.isfinite(rng) & (np.abs(rng - d) < 0.03 * d + 0.05)
    return uv, seen


def frame_panel(
    res: RenderResult, renderer: Renderer, R_wc: np.ndarray, t_wc: np.ndarray
) -> np.ndarray:
    """The frame (BGR uint8) with GT lines and the floor polygon drawn on it."""
    img = cv2.cvtColor(res.image, cv2.COLOR_GRAY2BGR)
    fz = renderer.building.floor_z_at(t_wc)
    if np.isfinite(fz):
        uv, seen = _floor_polygon_pixels(res, renderer, R_wc, t_wc, fz)
        img[uv[~seen, 1], uv[~seen, 0]] = (110, 0, 110)
        img[uv[seen, 1], uv[seen, 0]] = _FLOOR_POLY
    for ln in res.lines:
        img[ln.pixels[:, 1], ln.pixels[:, 0]] = LINE_COLOURS[ln.direction_class]
    return img


def plan_panel(
    building: Building,
    storey: int,
    height: int,
    *,
    route: list[Waypoint] | None = None,
    t_wc: np.ndarray | None = None,
    R_wc: np.ndarray | None = None,
    floor_polygon: np.ndarray | None = None,
) -> np.ndarray:
    """The floor plan of one storey (BGR uint8, ``height`` pixels tall, north up)."""
    g = building.grid
    sp = g.space[storey]
    ny, nx = sp.shape
    cats = np.array([list(PLACE_COLOURS).index(s.category) for s in building.spaces], np.int64)
    palette = np.array(list(PLACE_COLOURS.values()), np.uint8)
    img = np.empty((ny, nx, 3), np.uint8)
    img[:] = _WALL
    known = sp >= 0
    img[known] = palette[cats[sp[known]]]
    img = img[::-1]  # north up
    scale = height / ny
    width = max(1, int(round(nx * scale)))
    img = cv2.resize(img, (width, height), interpolation=cv2.INTER_NEAREST)

    def to_px(xy: np.ndarray) -> np.ndarray:
        xy = np.atleast_2d(xy)
        u = (xy[:, 0] - g.origin[0]) / CELL * scale
        v = height - (xy[:, 1] - g.origin[1]) / CELL * scale
        return np.column_stack([u, v]).round().astype(np.int32)

    for c in building.clutter:
        if c.storey != storey:
            continue
        if c.shape == "box":
            cv2.polylines(img, [to_px(c.corners())], True, (90, 90, 140), 1, cv2.LINE_AA)
        else:
            cv2.circle(
                img,
                tuple(to_px(c.center)[0]),
                max(1, int(c.half[0] / CELL * scale)),
                (60, 140, 60),
                1,
                cv2.LINE_AA,
            )
    if floor_polygon is not None and len(floor_polygon) >= 3:
        cv2.polylines(img, [to_px(floor_polygon)], True, _FLOOR_POLY, 2, cv2.LINE_AA)
    if route:
        pts = np.array([w.position for w in route])
        st = np.array([building.storey_of_z(z) for z in pts[:, 2]])
        px = to_px(pts[:, :2])
        for i in range(len(pts) - 1):
            on = st[i] == storey and st[i + 1] == storey
            colour = (0, 0, 200) if on else (170, 170, 230)
            cv2.line(img, tuple(px[i]), tuple(px[i + 1]), colour, 2 if on else 1, cv2.LINE_AA)
    if t_wc is not None:
        c0 = tuple(to_px(t_wc[:2])[0])
        cv2.circle(img, c0, 5, (0, 0, 0), -1, cv2.LINE_AA)
        if R_wc is not None:
            ax = R_wc[:2, 0]
            if np.linalg.norm(ax) > 1e-6:
                tip = to_px(t_wc[:2] + 1.5 * ax / np.linalg.norm(ax))[0]
                cv2.arrowedLine(img, c0, tuple(tip), (0, 0, 0), 2, cv2.LINE_AA, tipLength=0.3)
    return img


def preview_image(
    renderer: Renderer,
    R_wc: np.ndarray,
    t_wc: np.ndarray,
    *,
    route: list[Waypoint] | None = None,
    result: RenderResult | None = None,
) -> np.ndarray:
    """Frame panel and plan panel side by side, with a legend (BGR uint8).

    Parameters
    ----------
    renderer
        The renderer of the building and camera (needs a camera model for the lines).
    R_wc, t_wc
        Camera pose of the frame shown.
    route
        Waypoints drawn on the plan (optional).
    result
        The frame's render result, if already rendered (else it is rendered noise-free).

    Returns
    -------
    (H, W, 3) uint8
    """
    R = np.asarray(R_wc, dtype=np.float64)
    t = np.asarray(t_wc, dtype=np.float64)
    res = result if result is not None else renderer.render(R, t)
    left = frame_panel(res, renderer, R, t)
    b = renderer.building
    fz = b.floor_z_at(t)
    storey = b.storey_of_z(fz) if np.isfinite(fz) else b.band_of_z(float(t[2]))
    right = plan_panel(
        b, storey, left.shape[0], route=route, t_wc=t, R_wc=R, floor_polygon=res.floor_polygon
    )
    out = np.hstack([left, np.full((left.shape[0], 4, 3), 255, np.uint8), right])
    legend = np.full((44, out.shape[1], 3), 255, np.uint8)
    x = 6
    for name, col in LINE_COLOURS.items():
        cv2.line(legend, (x, 14), (x + 22, 14), col, 3)
        cv2.putText(
            legend, name, (x + 26, 19), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA
        )
        x += 40 + 9 * len(name)
    cv2.line(legend, (x, 14), (x + 22, 14), _FLOOR_POLY, 3)
    cv2.putText(
        legend,
        "floor polygon",
        (x + 26, 19),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.45,
        (0, 0, 0),
        1,
        cv2.LINE_AA,
    )
    x = 6
    for name, col in PLACE_COLOURS.items():
        cv2.rectangle(legend, (x, 27), (x + 14, 39), col, -1)
        cv2.putText(
            legend, name, (x + 18, 38), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA
        )
        x += 30 + 9 * len(name)
    title = (
        f"building {b.seed}  storey {storey}  place {res.place}  "
        f"lines {len(res.lines)}  pos ({t[0]:.1f}, {t[1]:.1f}, {t[2]:.2f})"
    )
    cv2.putText(
        legend, title, (x + 10, 38), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 160), 1, cv2.LINE_AA
    )
    return np.vstack([out, legend])


def write_preview(
    path: str | Path,
    renderer: Renderer,
    R_wc: np.ndarray,
    t_wc: np.ndarray,
    *,
    route: list[Waypoint] | None = None,
    result: RenderResult | None = None,
) -> Path:
    """Write :func:`preview_image` as a PNG.

    Raises
    ------
    OSError
        The file cannot be written.
    """
    path = Path(path)
    img = preview_image(renderer, R_wc, t_wc, route=route, result=result)
    if not cv2.imwrite(str(path), img):
        raise OSError(f"cannot write preview image {path}")
    return path
