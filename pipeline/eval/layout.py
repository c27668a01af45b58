"""The layout experiment (``omnihelm eval layout``): floor polygons against the simulator's truth.

Frames come from simulated route walks (catadioptric camera, the helmet's true camera height, as
the product has it from its configuration). Each frame is scored against the floor polygon of the
space the camera stands in, turned into the layout's floor frame (camera x projected on the
floor, origin below the camera) with the true camera pose:

- **IoU**: 2D intersection over union of the two polygons (rasterised at 2 cm);
- **corner error**: mean distance from each true corner to the nearest corner of the estimate, m;
- **corridor width**: a corridor's truth polygon is a stretch of the corridor, so it is scored by
  its width (the shorter side of its truth) against the distance between the estimate's two
  walls parallel to the truth's long side, relative error; a frame without a layout or without
  those two walls is a miss;
- **openings**: the doorways of the space's outline (where a door zone crosses it) against the
  layout's openings; a found opening matches a true one when it is parallel to it and its
  midpoint is within 0.5 m of the true one's; counted per group (true, found, matched);
- **ms per call** of :func:`pipeline.layout.recover_layout` (lines and vanishing points apart).

Frames are grouped as ``room`` (a rectangular room with at most one piece of furniture per
m^2, things on tables included), ``cluttered room`` (more), ``L-shaped room`` (a truth polygon
of 6 corners) and ``corridor`` (IoU and corners are not scored there: its truth is a stretch of
the corridor, not what the camera sees of it). Door zones, stairwells, the cabin and the street
are left out. Each frame is scored twice: with the ceiling estimated from the lines, and with it
known (an installation setting; here the space's true ceiling height). The route part runs
the place stage (a LIS model trained on another walk of the same building) and the layout
through :class:`pipeline.frontend.FrontEnd` over a route and counts the layout runs against the
true place changes.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.calibration.rig_mask import with_rig_mask
from pipeline.layout import LayoutConfig, polygon_iou, recover_layout
from pipeline.lines import BearingTable, extract_lines
from pipeline.tasks import Mapper, chunks, serial_map
from pipeline.vanishing import classify_lines

#: furniture pieces per m^2 of floor above which a room counts as cluttered
CLUTTERED_PER_M2 = 1.0


@dataclass(frozen=True)
class LayoutEvalConfig:
    """What ``omnihelm eval layout`` runs.

    Attributes
    ----------
    buildings
        Building seeds of the route walks.
    frames
        Frames per route (spread over the whole route).
    size
        Image (width, height).
    route_frames
        Frames of the route of the trigger count (0: skip it); at ``route_fps``.
    groups
        The groups scored (None: all of :data:`GROUPS`); frames of the others are not rendered.
    rig_mask
        A rig mask file (``omnihelm calib mask`` on a simulated walk of the eval's size) given
        to the simulator's calibration as its ``[mirror] rig_mask``, or None.
    exposure
        The camera's exposure, s: every frame blurred by the head's motion over it (the
        ``sim:`` camera's ``exposure``, :mod:`sim.motion_blur`), and what the route's frames
        report to the front end; 0: sharp.
    """

    buildings: tuple[int, ...] = (1, 2, 3)
    frames: int = 80
    size: tuple[int, int] = (1024, 768)
    route_frames: int = 0
    route_fps: float = 2.0
    groups: tuple[str, ...] | None = None
    rig_mask: str | None = None
    exposure: float = 0.0

    def __post_init__(self) -> None:
        from sim.session import MAX_EXPOSURE_S

        if not 0.0 <= self.exposure <= MAX_EXPOSURE_S:
            raise ValueError(
                f"exposure: expected seconds within 0..{MAX_EXPOSURE_S:g}, got {self.exposure}"
            )


def floor_frame_polygon(polygon_world: np.ndarray, floor_z: float, R_wc, t_wc, axes) -> np.ndarray:
    """(K, 2): a world floor polygon in the layout's floor frame (see :mod:`pipeline.layout`)."""
    P = np.c_[np.asarray(polygon_world, np.float64), np.full(len(polygon_world), floor_z)]
    C = (P - np.asarray(t_wc)) @ np.asarray(R_wc)  # camera frame
    up = axes[2]
    x = np.array([1.0, 0.0, 0.0]) - up[0] * up
    x /= np.linalg.norm(x)
    y = np.cross(up, x)
    return np.c_[C @ x, C @ y]


def corner_error(truth: np.ndarray, estimate: np.ndarray) -> float:
    """Mean distance from each true corner to the nearest estimated corner, m."""
    d = np.linalg.norm(truth[:, None, :] - estimate[None, :, :], axis=2)
    return float(d.min(1).mean())


def corridor_width(estimate_layout, along) -> float | None:
    """The distance between the estimate's two walls parallel to the corridor, m.

    ``along`` (2,) is the corridor's direction in the floor frame (from its truth). The walls
    across the corridor (its ends, or false ends) are not widths; with fewer than two walls along
    it there is no width (None, scored as a miss).
    """
    along = np.asarray(along, np.float64) / np.linalg.norm(along)
    n = np.array([-along[1], along[0]])
    offsets = []
    for w in estimate_layout.walls:
        d = np.asarray(w.end) - np.asarray(w.start)
        if abs(d @ along) >= 0.9 * np.linalg.norm(d):  # within 26 deg of the corridor
            offsets.append(float(np.asarray(w.start) @ n))
    if not (any(o > 0 for o in offsets) and any(o < 0 for o in offsets)):
        return None
    return min(o for o in offsets if o > 0) - max(o for o in offsets if o < 0)


def true_openings(space, building) -> list[np.ndarray]:
    """The doorways of ``space``'s outline: [(2, 2) world xy of the two jambs, m, ...].

    A door zone (a ``door`` space: the opening widened across its wall) that an edge of the
    outline crosses holds a doorway; the part of that edge inside the zone is the opening.
    """
    out = []
    poly = np.asarray(space.polygon, np.float64)
    edges = zip(poly, np.roll(poly, -1, axis=0), strict=True)
    for p, q in edges:
        axis = 0 if abs(q[1] - p[1]) < 1e-9 else 1  # the edge runs along x (0) or y (1)
        lo, hi = sorted((p[axis], q[axis]))
        for d in building.spaces:
            if d.category != "door" or d.storey != space.storey:
                continue
            x0, y0, x1, y1 = d.bbox
            zlo, zhi = ((x0, x1), (y0, y1))[axis]  # the zone along the edge
            clo, chi = ((x0, x1), (y0, y1))[1 - axis]  # and across it
            if not (clo < p[1 - axis] < chi):
                continue
            a, b = max(lo, zlo), min(hi, zhi)
            if b - a > 0.3:  # a doorway, not a corner of a zone touching the edge
                seg = np.array([[a, p[1 - axis]], [b, p[1 - axis]]])
                out.append(seg if axis == 0 else seg[:, ::-1])
    return out


def opening_matches(truth: list[np.ndarray], found: list, tol_m: float = 0.5) -> int:
    """How many true openings (floor-frame segments (2, 2)) a found one matches: parallel and
    with its midpoint within ``tol_m``; each found opening matches one true one at most."""
    used: set[int] = set()
    n = 0
    for t in truth:
        t = np.asarray(t, np.float64)
        dt = t[1] - t[0]
        for i, f in enumerate(found):
            f = np.asarray(f, np.float64)
            df = f[1] - f[0]
            parallel = abs(dt @ df) >= 0.9 * np.linalg.norm(dt) * np.linalg.norm(df)
            near = np.linalg.norm(t.mean(0) - f.mean(0)) <= tol_m
            if i not in used and parallel and near:
                used.add(i)
                n += 1
                break
    return n


def _group(space, building) -> str:
    if space.category == "room":
        if len(space.polygon) > 4:
            return "L-shaped room"
        x0, y0, x1, y1 = space.bbox
        area = (x1 - x0) * (y1 - y0)
        inside = sum(
            1
            for c in building.clutter
            if x0 <= c.center[0] <= x1 and y0 <= c.center[1] <= y1 and c.storey == space.storey
        )
        return "cluttered room" if inside / area > CLUTTERED_PER_M2 else "room"
    return space.category


def frame_keys(config: LayoutEvalConfig) -> list[tuple[int, int]]:
    """``(building, frame)`` of every evaluation frame (in a space of a scored group, with a
    camera height), in order; nothing is rendered."""
    from sim.session import SimOptions, get_session

    keys = []
    for b in config.buildings:
        s = get_session(
            SimOptions(building=b, walk="route", frames=config.frames, size=config.size)
        )
        view = s.view()
        for k in range(s.walk.n_frames):
            truth = view.truth(k)
            space = s.building.space_at(np.asarray(truth["position"]))
            if space is None or truth["camera_height"] is None:
                continue
            if _group(space, s.building) in (config.groups or GROUPS):
                keys.append((b, k))
    return keys


def frame_case(config: LayoutEvalConfig, building: int, k: int) -> dict:
    """Frame ``k`` of ``building``'s route (one of :func:`frame_keys`), rendered: a dict of
    image, calibration, camera height, pose, space, group, and ``turn_deg``, how far the camera
    turned during the exposure (0 when sharp)."""
    from sim.session import SimOptions, get_session

    s = get_session(
        SimOptions(building=building, walk="route", frames=config.frames, size=config.size)
    )
    view = s.view()
    truth = view.truth(k)
    space = s.building.space_at(np.asarray(truth["position"]))
    R_wc, t_wc = view.camera_pose(k)
    e = config.exposure
    t = float(s.walk.frame_t[k])
    R_e, _ = s.walk.camera_pose(np.array([t - e / 2, t + e / 2]), view.R_bc)
    cos = np.clip((np.trace(R_e[0].T @ R_e[1]) - 1.0) / 2.0, -1.0, 1.0)
    return {
        "building": building,
        "frame": k,
        "image": view.render(k, lines=False, exposure_s=e).image,
        "turn_deg": float(np.degrees(np.arccos(cos))),
        "calibration": with_rig_mask(view.calibration, config.rig_mask),
        "camera_height": truth["camera_height"],
        "R_wc": R_wc,
        "t_wc": t_wc,
        "polygon": space.polygon,
        "floor_z": space.floor_z,
        "ceiling_height": space.ceiling_z - space.floor_z,
        "group": _group(space, s.building),
        "openings": true_openings(space, s.building),
    }


def frames(config: LayoutEvalConfig) -> Iterator[dict]:
    """The evaluation frames (:func:`frame_case` of each of :func:`frame_keys`), rendered one
    at a time."""
    for b, k in frame_keys(config):
        yield frame_case(config, b, k)


_tables: dict[str, BearingTable] = {}


def score_frames(config: LayoutEvalConfig, keys: Sequence[tuple[int, int]]) -> list[dict]:
    """Render and score the frames ``keys``: per frame ``{"estimated": row, "known": row}``
    (the two ceiling modes, :data:`CEILING_MODES`). A piece of work of :func:`run`."""
    out = []
    for b, k in keys:
        case = frame_case(config, b, k)
        key = repr(case["calibration"].to_dict())
        if key not in _tables:
            _tables.clear()  # one camera at a time
            _tables[key] = BearingTable.from_calibration(case["calibration"])
        known = LayoutConfig(ceiling_height_m=case["ceiling_height"])
        out.append(
            {
                "estimated": score_frame(case, _tables[key]),
                "known": score_frame(case, _tables[key], known),
            }
        )
    return out


#: the groups scored, in the order of the table
GROUPS = ("room", "cluttered room", "L-shaped room", "corridor")


def score_frame(case: dict, table: BearingTable, config: LayoutConfig | None = None) -> dict:
    """One frame's layout and its scores (``iou``, ``corner_m``, ``width_rel``, ``ms``)."""
    config = config or LayoutConfig()
    lines = extract_lines(case["image"], table)
    vps, labels = classify_lines(lines)
    layout = recover_layout(
        lines, labels, vps, case["camera_height"], model=table.model, config=config
    )
    return score_layout(case, layout)


def score_layout(case: dict, layout) -> dict:
    """The scores of one frame's :class:`pipeline.layout.Layout` against its case's truth."""
    row = {
        "group": case["group"],
        "building": case["building"],
        "frame": case["frame"],
        "turn_deg": case.get("turn_deg"),
        "ms": layout.timings["total_ms"],
        "layout": layout.floor_polygon is not None,
        "reason": layout.reason,
        "iou": 0.0 if case["group"] != "corridor" else None,
        "corner_m": None,
        "width_rel": None,
        "openings_true": len(case.get("openings", [])),
        "openings_found": len(layout.openings),
        "openings_matched": 0,
    }
    if layout.floor_polygon is None:
        return row
    truth = floor_frame_polygon(
        case["polygon"], case["floor_z"], case["R_wc"], case["t_wc"], layout.axes
    )
    doors = [
        floor_frame_polygon(d, case["floor_z"], case["R_wc"], case["t_wc"], layout.axes)
        for d in case.get("openings", [])
    ]
    row["openings_matched"] = opening_matches(doors, layout.openings)
    if case["group"] != "corridor":
        row["iou"] = polygon_iou(layout.floor_polygon, truth)
        row["corner_m"] = corner_error(truth, layout.floor_polygon)
    else:
        true_width, along = _corridor_axis(truth)
        width = corridor_width(layout, along)
        if width is not None:
            row["width_rel"] = abs(width - true_width) / true_width
    return row


def _corridor_axis(truth: np.ndarray) -> tuple[float, np.ndarray]:
    """A rectangular stretch of corridor (4, 2): its width, m, and its direction (2,)."""
    e = np.diff(np.vstack([truth, truth[:1]]), axis=0)[:2]
    lengths = np.linalg.norm(e, axis=1)
    return float(lengths.min()), e[int(np.argmax(lengths))] / lengths.max()


def summarise(rows: list[dict]) -> list[dict]:
    """Per group: frames, share with a layout, mean IoU (no layout = 0), median corner error,
    corridor width within 10 % (of all corridor frames) and share with a width, median ms, and
    the doorways (true, found, matched: see :func:`opening_matches`)."""
    out = []
    for g in GROUPS:
        r = [x for x in rows if x["group"] == g]
        if not r:
            continue
        corners = [x["corner_m"] for x in r if x["corner_m"] is not None]
        ious = [x["iou"] for x in r if x["iou"] is not None]
        laid = [x["iou"] for x in r if x["iou"] is not None and x["layout"]]
        widths = [x["width_rel"] for x in r if x["width_rel"] is not None]
        out.append(
            {
                "group": g,
                "frames": len(r),
                "with_layout": sum(x["layout"] for x in r) / len(r),
                "mean_iou": float(np.mean(ious)) if ious else None,
                "mean_iou_of_layouts": float(np.mean(laid)) if laid else None,
                "median_corner_m": float(np.median(corners)) if corners else None,
                # over every corridor frame: no layout or no two walls along it is a miss
                "width_within_10pct": (
                    float(
                        np.mean([w is not None and w <= 0.10 for w in (x["width_rel"] for x in r)])
                    )
                    if g == "corridor"
                    else None
                ),
                "width_measured": (len(widths) / len(r) if g == "corridor" else None),
                "median_width_rel": float(np.median(widths)) if widths else None,
                "median_ms": float(np.median([x["ms"] for x in r])),
                # doorways: true ones in the frames, found ones, found ones on a true one
                "openings_true": sum(x["openings_true"] for x in r),
                "openings_found": sum(x["openings_found"] for x in r),
                "openings_matched": sum(x["openings_matched"] for x in r),
            }
        )
    return out


#: the two ways the ceiling is had: estimated from the lines, or known (an installation setting,
#: here the simulated space's true ceiling height)
CEILING_MODES = ("estimated", "known")


#: frames per piece of work (rendering and scoring one is about a second at 1024x768)
CHUNK = 4


def run(
    config: LayoutEvalConfig = LayoutEvalConfig(),
    progress=None,
    mapper: Mapper | None = None,
) -> dict:
    """The whole experiment: ``{"config", "rows", "summary", "route"}``; rows and summary per
    ceiling mode (:data:`CEILING_MODES`). The frames are rendered and scored in pieces of
    :data:`CHUNK` by ``mapper`` (default: here, one after the other; ``omnihelm batch eval``:
    on a cluster); the figures are the same either way (but the timings)."""
    keys = frame_keys(config)
    pieces = [(config, tuple(keys[a:b])) for a, b in chunks(len(keys), CHUNK)]
    rows: dict[str, list[dict]] = {m: [] for m in CEILING_MODES}
    for done in (mapper or serial_map)(score_frames, pieces):
        for pair in done:
            for mode in CEILING_MODES:
                rows[mode].append(pair[mode])
            if progress:
                progress(1)
    result = {
        "config": {
            "buildings": list(config.buildings),
            "frames": config.frames,
            "size": list(config.size),
            "groups": list(config.groups or GROUPS),
            "rig_mask": config.rig_mask,
        },
        "rows": rows,
        "summary": {m: summarise(r) for m, r in rows.items()},
    }
    if config.route_frames:
        result["route"] = route_triggers(config)
    return result


def route_triggers(config: LayoutEvalConfig) -> dict:
    """Layout runs of the trigger on a route against the true place changes.

    A LIS model is trained on a route of the same building with another seed (every frame), then
    the place stage and the trigger run over the test route; a true change is matched when a
    layout run falls within 1 s after it; ``lags_s`` is each change's delay to its first run
    (None: no run before the next change); ``changes_with_the_1nn_label_within_1s`` counts the
    changes after which a frame within 1 s has the right 1-NN label (the evidence a trigger
    acting before the filter confirms could have).
    """
    from pipeline.descriptors import LisDescriber
    from pipeline.eval.frames import imu_per_frame
    from pipeline.frontend import FrontEnd
    from pipeline.place import PlaceModel
    from pipeline.settings import StageSettings
    from sim.session import SimOptions, get_session

    b = config.buildings[0]
    n_train = max(config.route_frames, 100)
    train = get_session(
        SimOptions(building=b, walk="route", frames=n_train, seed=b + 1000, size=config.size)
    )
    tv = train.view()
    calibration = with_rig_mask(tv.calibration, config.rig_mask)
    table = BearingTable.from_calibration(calibration)
    describer = LisDescriber(table, 8)
    descs, labels = [], []
    for k in range(train.walk.n_frames):
        descs.append(describer.frame(tv.render(k, lines=False).image).descriptor.values)
        labels.append(tv.truth(k)["place"])
    model = PlaceModel.from_describer(describer, np.stack(descs), labels, calibration)
    test = get_session(
        SimOptions(
            building=b,
            walk="route",
            frames=config.route_frames,
            fps=config.route_fps,
            size=config.size,
            visit=1,
        )
    )
    view = test.view()
    # the helmet's wiring: the calibration's [imu] and gravity, the configured camera height
    fe = FrontEnd(with_rig_mask(view.calibration, config.rig_mask), StageSettings(), model)
    imu = imu_per_frame(test.imu, test.walk.frame_t_ns)
    runs, true_changes, last = [], [], None
    seen = []  # (t, the 1-NN label, the true place) of every frame
    for k in range(test.walk.n_frames):
        truth = view.truth(k)
        t = truth["t_ns"] / 1e9
        if truth["place"] != last:
            if last is not None:
                true_changes.append(t)
            last = truth["place"]
        image = view.render(k, lines=False, exposure_s=config.exposure).image
        fi = fe.prepare(image, truth["t_ns"], imu[k], k, exposure_s=config.exposure)
        update = fe.place(fi)
        seen.append((t, update.result.label, truth["place"]))
        if fe.layout(fi, update) is not None:  # no pose: the place changes' layouts only
            runs.append(t)
    matched = sum(any(0 <= r - c <= 1.0 for r in runs) for c in true_changes)
    # per true change, the delay of the first run after it and before the next change, s
    ends = true_changes[1:] + [float("inf")]
    lags = [
        min((round(r - c, 2) for r in runs if c <= r < e), default=None)
        for c, e in zip(true_changes, ends, strict=True)
    ]
    # what a trigger fed by the place stage could know at best: a frame within 1 s after the
    # change whose own 1-NN label is already the place it is in
    nn_within = sum(
        any(0 <= t - c <= 1.0 and label == now for t, label, now in seen) for c in true_changes
    )
    return {
        "frames": test.walk.n_frames,
        "fps": config.route_fps,
        "true_changes": len(true_changes),
        "layout_runs": len(runs),
        "runs_per_change": len(runs) / max(len(true_changes), 1),
        "changes_with_a_run_within_1s": matched,
        "changes_with_the_1nn_label_within_1s": nn_within,
        "lags_s": lags,
        "median_layout_ms": fe.layout_stats.median_ms,
    }
