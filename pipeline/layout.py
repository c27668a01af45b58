"""Room layout from one frame's vanishing-point-classified lines: the floor plan around the wearer.

Method (after Omedes et al. and López-Nicolás et al., layout from a single catadioptric image
with the floor-ceiling symmetry; the same steps and priors for every place):

1. **Frame.** The vertical vanishing point gives ``up`` (its sign from ``down_cam``, the IMU's
   gravity, else the camera's nominal down); VP2 projected on the horizontal plane gives the
   axis ``a``, and ``b = up x a``.
2. **Wall candidates.** A horizontal line (class VP2 or VP3) whose bearings all lie below the
   horizon is taken as a wall-floor boundary on the floor plane ``z = -h`` (h = the camera's
   height above the floor); one all above the horizon as a wall-ceiling boundary on ``z = +c``,
   ``c`` unknown. A VP2 line is a wall ``b = const`` along ``a``; a VP3 line a wall ``a = const``.
   Its offset is the median of its points' perpendicular coordinates, its extent their span
   along the wall; lines within ``min_elevation_deg`` of the horizon are left out (their
   distance is ill-conditioned).
3. **Ceiling height.** A floor and a ceiling candidate on the same side of the same axis that
   overlap in azimuth are the bottom and top of one wall: their ratio of offsets is ``c``. The
   weighted mode of these ratios (log domain) is the frame's ``c``; every ceiling candidate
   then becomes metric. Without such a pair, ``LayoutConfig.ceiling_height_m`` (a known ceiling
   height, if configured) gives ``c``; else only the floor candidates count.
4. **Walls.** Candidates of one side of one axis whose offsets agree (``merge_m``, or
   ``merge_rel`` of the distance) are one wall: offset the weighted mean, extent the union.
   Walls supported by fewer than ``min_wall_pixels`` edge pixels are dropped (clutter).
   A wall's end is carried to a perpendicular wall that it nearly meets (``corner_gap_m``), so
   that a corner the mirror ring or furniture hides still closes.
5. **Floor polygon.** The plane is cut into cells by the walls' offsets and ends; the floor is
   the cells connected to the camera's cell without crossing a wall (a flood fill), its outline
   a rectilinear (Manhattan) polygon: rectangles, L-shapes and more. Sides with no wall stay
   open up to the farthest evidence (corridor ends), listed in ``open_sides``.
6. **Openings.** Gaps of ``opening_min_m`` to ``opening_max_m`` in a wall's evidence are
   reported as openings (doorways); a wall over a door often continues at the ceiling, so an
   opening is found only where the whole height of the gap lacks edges.

Assumptions: a Manhattan world (walls along two orthogonal horizontal directions), a flat floor
parallel to the ceiling, a known camera height. When they fail the result is "no layout" with the
reason (:attr:`Layout.reason`), never a made-up polygon.

Coordinates: metres on the floor plane, origin below the camera; ``x`` is the camera's x axis
projected on the floor plane (along the vertical), ``y = up x x``: the camera frame's x and y
(up to the sign of y) when its optical axis is vertical.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from pipeline.lines import LineSet
from pipeline.vanishing import HORIZONTAL_1, HORIZONTAL_2, VanishingPoints

#: the camera's nominal "down" by calibration model (a catadioptric camera under its mirror sees
#: its own reflection, straight down, at the centre: the unified model's +z; a pinhole camera's
#: image rows run down its +y)
NOMINAL_DOWN = {"omni": (0.0, 0.0, 1.0), "ocam": (0.0, 0.0, 1.0), "pinhole": (0.0, 1.0, 0.0)}


@dataclass(frozen=True)
class LayoutConfig:
    """Tunables of :func:`recover_layout` (see the module docstring for the steps).

    Attributes
    ----------
    min_elevation_deg
        Lines with a point closer than this to the horizon are not used (3 deg).
    min_line_pixels
        Shorter candidate lines are not used (12 edge pixels).
    max_range_m
        Candidates farther than this from the camera are not used (20 m).
    ceiling_bin
        Bin width of the ceiling-ratio histogram, relative (0.04 = 4 %).
    ceiling_height_m
        The ceiling's height above the floor when it is known (installation setting); used only
        when no wall is seen at both floor and ceiling. None: unknown.
    merge_m, merge_rel
        Candidates on one side of one axis closer than ``max(merge_m, merge_rel * distance)``
        are one wall (0.2 m, 6 %).
    min_wall_pixels
        A wall needs this many edge pixels in all (30).
    corner_gap_m
        A wall's end within this of a perpendicular wall is carried to it (1.0 m).
    opening_min_m, opening_max_m
        Gaps of this length in a wall's evidence are openings (0.6 m, 2.5 m).
    """

    min_elevation_deg: float = 3.0
    min_line_pixels: int = 12
    max_range_m: float = 20.0
    ceiling_bin: float = 0.04
    ceiling_height_m: float | None = None
    merge_m: float = 0.2
    merge_rel: float = 0.06
    min_wall_pixels: int = 30
    corner_gap_m: float = 1.0
    opening_min_m: float = 0.6
    opening_max_m: float = 2.5

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_elevation_deg < 45.0:
            raise ValueError(f"min_elevation_deg: expected 0..45, got {self.min_elevation_deg}")
        for name in ("max_range_m", "ceiling_bin", "merge_m", "corner_gap_m", "opening_max_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: expected > 0, got {getattr(self, name)}")
        if self.ceiling_height_m is not None and not self.ceiling_height_m > 0:
            raise ValueError(f"ceiling_height_m: expected > 0 m, got {self.ceiling_height_m}")
        if not 0 <= self.opening_min_m < self.opening_max_m:
            raise ValueError("opening_min_m: expected 0 <= opening_min_m < opening_max_m")


@dataclass(frozen=True)
class Wall:
    """One wall on the floor plan, floor frame, metres.

    ``start``/``end`` are its ends (along its axis), ``axis`` 0 when it runs along the layout's
    first direction ``a``, 1 along ``b``; ``pixels`` the edge pixels that support it.
    """

    start: tuple[float, float]
    end: tuple[float, float]
    axis: int
    pixels: int


@dataclass(frozen=True)
class Layout:
    """The layout of one frame.

    Attributes
    ----------
    floor_polygon : (K, 2) float64 or None
        The floor's outline, counter-clockwise, metres, floor frame; None: no layout.
    reason : str
        Why there is no layout ("" when there is one).
    walls : list of Wall
    openings : list of ((x, y), (x, y))
        Gaps in the walls (doorways), their two ends.
    open_sides : list of str
        Sides with no wall seen, by the layout axes: ``"+a"``, ``"-a"``, ``"+b"``, ``"-b"``.
    boundary_px : (M, 2) float64
        Image pixels of the lines used as wall-floor (and wall-ceiling) boundaries.
    axes : (3, 3) float64
        Rows ``a``, ``b``, ``up`` in the camera frame.
    ceiling_m : float or None
        The ceiling's height above the camera, when known.
    timings : dict of str to float
        ``total_ms``.
    """

    floor_polygon: np.ndarray | None
    reason: str = ""
    walls: list[Wall] = field(default_factory=list)
    openings: list[tuple[tuple[float, float], tuple[float, float]]] = field(default_factory=list)
    open_sides: list[str] = field(default_factory=list)
    boundary_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    axes: np.ndarray | None = None
    ceiling_m: float | None = None
    timings: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The JSON of ``omnihelm layout`` (see the README)."""
        if self.floor_polygon is None:
            return {"floor_polygon": None, "reason": self.reason}
        return {
            "floor_polygon": _round(self.floor_polygon),
            "walls": [{"from": _round(w.start), "to": _round(w.end)} for w in self.walls],
            "openings": [{"from": _round(p), "to": _round(q)} for p, q in self.openings],
            "open_sides": list(self.open_sides),
            "ceiling_height_above_camera_m": None
            if self.ceiling_m is None
            else round(float(self.ceiling_m), 3),
            "boundary_px": _round(self.boundary_px, 1),
        }


def _round(a, digits: int = 3) -> list:
    return np.round(np.asarray(a, dtype=np.float64), digits).tolist()


@dataclass
class _Candidate:
    axis: int  # 0: wall along a (b = offset), 1: wall along b (a = offset)
    offset: float  # perpendicular coordinate (m, or per unit ceiling distance)
    lo: float  # extent along the wall
    hi: float
    az_lo: float  # azimuth interval of its points, rad (unwrapped around its mean)
    az_hi: float
    weight: int
    ceiling: bool
    line: int


def floor_frame(vps: VanishingPoints, down_cam) -> np.ndarray:
    """Rows ``a``, ``b``, ``up`` (camera frame) of the layout axes; ``down_cam`` fixes the sign.

    Raises ValueError when a direction is missing (no horizontal vanishing point).
    """
    v = np.asarray(vps.vertical, dtype=np.float64)
    d = np.asarray(down_cam, dtype=np.float64)
    up = -v if v @ d > 0 else v
    up = up / np.linalg.norm(up)
    h = np.asarray(vps.horizontal, dtype=np.float64)
    if not np.all(np.isfinite(h[0])):
        raise ValueError("no horizontal vanishing point: the walls' directions are unknown")
    a = h[0] - (h[0] @ up) * up
    a /= np.linalg.norm(a)
    return np.stack([a, np.cross(up, a), up])


def recover_layout(
    lines: LineSet,
    labels: np.ndarray,
    vps: VanishingPoints,
    camera_height: float,
    *,
    down_cam=None,
    model: str = "omni",
    config: LayoutConfig = LayoutConfig(),
    clock=time.perf_counter,
) -> Layout:
    """The layout of one frame (see the module docstring).

    Parameters
    ----------
    lines, labels, vps
        From :func:`pipeline.lines.extract_lines` and :func:`pipeline.vanishing.classify_lines`.
    camera_height
        The camera's height above the floor, m (> 0).
    down_cam : (3,) float, optional
        Gravity (down) in the camera frame, e.g. from the IMU; sets which side of the horizon is
        the floor. None: the model's nominal down (:data:`NOMINAL_DOWN`).
    model
        The calibration's model name, for the nominal down.
    """
    t0 = clock()
    if not (camera_height > 0 and math.isfinite(camera_height)):
        raise ValueError(f"camera_height: expected a positive number of metres, got {camera_height}")
    labels = np.asarray(labels)
    if labels.shape != (len(lines),):
        raise ValueError(f"labels: expected shape ({len(lines)},), got {labels.shape}")
    if down_cam is None:
        down_cam = NOMINAL_DOWN.get(model, (0.0, 0.0, 1.0))
    try:
        axes = floor_frame(vps, down_cam)
    except ValueError as exc:
        return _none(str(exc), t0, clock)
    cands = _candidates(lines, labels, axes, float(camera_height), config)
    if not cands:
        return _none("no horizontal line below or above the horizon", t0, clock, axes)
    ceiling = _ceiling_distance(cands, float(camera_height), config)
    metric = [c for c in cands if not c.ceiling]
    if ceiling is not None:
        for c in cands:
            if c.ceiling:
                c.offset, c.lo, c.hi = c.offset * ceiling, c.lo * ceiling, c.hi * ceiling
                metric.append(c)
    metric = [
        c for c in metric if abs(c.offset) <= config.max_range_m and c.hi - c.lo > 0 and c.offset
    ]
    walls = _merge(metric, config)
    sides = {(w["axis"], w["offset"] > 0) for w in walls}
    if not any((ax, s) in sides for ax in (0, 1) for s in (True, False)) or len(walls) < 2:
        return _none(
            "fewer than two walls seen"
            + ("" if ceiling is not None else " (and the ceiling height is unknown)"),
            t0,
            clock,
            axes,
        )
    if not ({(0, True), (0, False)} <= sides or {(1, True), (1, False)} <= sides):
        return _none("no two opposite walls seen: the floor is not enclosed", t0, clock, axes)
    _close_corners(walls, config)
    poly, open_sides = _floor_polygon(walls)
    if poly is None:
        return _none("the walls do not enclose the camera", t0, clock, axes)
    openings = _openings(walls, config)
    to_xy = _plan_rotation(axes)
    used = {c.line for c in metric}
    boundary = (
        np.concatenate([lines.line_pixels(i) for i in sorted(used)])
        if used
        else np.zeros((0, 2))
    )
    return Layout(
        floor_polygon=poly @ to_xy.T,
        walls=[
            Wall(
                tuple(to_xy @ _point(w, w["lo"])),
                tuple(to_xy @ _point(w, w["hi"])),
                w["axis"],
                w["weight"],
            )
            for w in walls
        ],
        openings=[(tuple(to_xy @ p), tuple(to_xy @ q)) for p, q in openings],
        open_sides=open_sides,
        boundary_px=boundary,
        axes=axes,
        ceiling_m=ceiling,
        timings={"total_ms": 1e3 * (clock() - t0)},
    )


def _none(reason: str, t0: float, clock, axes=None) -> Layout:
    return Layout(None, reason=reason, axes=axes, timings={"total_ms": 1e3 * (clock() - t0)})


def _plan_rotation(axes: np.ndarray) -> np.ndarray:
    """(2, 2): (a, b) coordinates -> the output floor frame (camera x projected, y = up x x)."""
    a, b, up = axes
    x = np.array([1.0, 0.0, 0.0]) - up[0] * up
    if np.linalg.norm(x) < 1e-6:  # camera x vertical: use its z instead
        x = np.array([0.0, 0.0, 1.0]) - up[2] * up
    x /= np.linalg.norm(x)
    y = np.cross(up, x)
    return np.array([[a @ x, b @ x], [a @ y, b @ y]])


def _point(w: dict, t: float) -> np.ndarray:
    """The (a, b) point at position ``t`` along wall ``w``."""
    return np.array([t, w["offset"]]) if w["axis"] == 0 else np.array([w["offset"], t])


def _candidates(
    lines: LineSet, labels: np.ndarray, axes: np.ndarray, h: float, config: LayoutConfig
) -> list[_Candidate]:
    sin_min = math.sin(math.radians(config.min_elevation_deg))
    out = []
    for i in np.flatnonzero((labels == HORIZONTAL_1) | (labels == HORIZONTAL_2)):
        B = lines.line_bearings(int(i)) @ axes.T  # (K, 3): a, b, up
        if len(B) < config.min_line_pixels:
            continue
        up = B[:, 2]
        if np.all(up < -sin_min):
            scale, ceiling = h / -up, False
        elif np.all(up > sin_min):
            scale, ceiling = 1.0 / up, True
        else:
            continue
        P = B[:, :2] * scale[:, None]
        axis = 0 if labels[i] == HORIZONTAL_1 else 1  # VP2 lines run along a
        along, across = P[:, axis], P[:, 1 - axis]
        az = np.arctan2(B[:, 1], B[:, 0])
        mean = math.atan2(np.sin(az).mean(), np.cos(az).mean())
        az = (az - mean + math.pi) % (2 * math.pi) - math.pi + mean
        out.append(
            _Candidate(
                axis,
                float(np.median(across)),
                float(along.min()),
                float(along.max()),
                float(az.min()),
                float(az.max()),
                len(B),
                ceiling,
                int(i),
            )
        )
    return out


def _overlap(p: _Candidate, q: _Candidate) -> bool:
    """Do the azimuth intervals of ``p`` and ``q`` overlap (on the circle)?"""
    cp, cq = (p.az_lo + p.az_hi) / 2, (q.az_lo + q.az_hi) / 2
    d = (cq - cp + math.pi) % (2 * math.pi) - math.pi
    return abs(d) <= (p.az_hi - p.az_lo) / 2 + (q.az_hi - q.az_lo) / 2


def _tolerance(d, config: LayoutConfig):
    return np.maximum(config.merge_m, config.merge_rel * np.abs(d))


def _side_arrays(cands: list[_Candidate], axis: int, sign: float, ceiling: bool):
    sel = [c for c in cands if c.axis == axis and c.offset * sign > 0 and c.ceiling == ceiling]
    return (
        np.array([c.offset for c in sel], np.float64),
        np.array([c.weight for c in sel], np.float64),
        sel,
    )


#: the ceiling distances (above the camera, m) that :func:`_ceiling_distance` tries
CEILING_GRID = np.exp(np.linspace(np.log(0.3), np.log(6.0), 160))


def _ceiling_distance(cands: list[_Candidate], h: float, config: LayoutConfig) -> float | None:
    """The ceiling's height above the camera that makes most walls seen at both boundaries.

    For a trial ``c``, a side's best wall is the floor candidate with the largest geometric mean
    of its floor support and the ceiling support at ``offset / c``; the score of ``c`` sums the
    four sides. Clutter (on the floor or on the walls) rarely lines up at both boundaries of
    several walls for one ``c``; the walls do.
    """
    score = np.zeros(len(CEILING_GRID))
    for axis in (0, 1):
        for sign in (1.0, -1.0):
            Df, wf, _ = _side_arrays(cands, axis, sign, False)
            Ug, wg, _ = _side_arrays(cands, axis, sign, True)
            if not len(Df) or not len(Ug):
                continue
            tol = _tolerance(Df, config)
            sf = (wf[None, :] * (np.abs(Df[:, None] - Df[None, :]) < tol[:, None])).sum(1)
            near = np.abs(Ug[None, None, :] * CEILING_GRID[:, None, None] - Df[None, :, None])
            sg = (wg[None, None, :] * (near < tol[None, :, None])).sum(2)  # (nc, nf)
            score += np.sqrt(sf[None, :] * sg).max(1)
    if score.max() > 0:
        best = float(CEILING_GRID[int(np.argmax(score))])
        return best
    if config.ceiling_height_m is not None and config.ceiling_height_m > h:
        return config.ceiling_height_m - h
    return None


def _merge(cands: list[_Candidate], config: LayoutConfig) -> list[dict]:
    """One wall per side: the offset with the most support from (metric) candidates."""
    walls = []
    for axis in (0, 1):
        for sign in (1.0, -1.0):
            sel = [c for c in cands if c.axis == axis and c.offset * sign > 0]
            if not sel:
                continue
            D = np.array([c.offset for c in sel])
            w = np.array([c.weight for c in sel], np.float64)
            both = np.array([c.ceiling for c in sel])
            tol = _tolerance(D, config)
            close = np.abs(D[:, None] - D[None, :]) < tol[:, None]
            support_f = (close * (w * ~both)[None, :]).sum(1)
            support_g = (close * (w * both)[None, :]).sum(1)
            # a wall seen at both boundaries beats clutter seen at one
            score = np.sqrt(support_f * support_g) + 0.25 * (support_f + support_g)
            k = int(np.argmax(score))
            if support_f[k] + support_g[k] < config.min_wall_pixels:
                continue
            cl = [c for c, m in zip(sel, close[k], strict=True) if m]
            walls.append(
                {
                    "axis": axis,
                    "offset": float(
                        np.average([c.offset for c in cl], weights=[c.weight for c in cl])
                    ),
                    "lo": min(c.lo for c in cl),
                    "hi": max(c.hi for c in cl),
                    "spans": sorted((c.lo, c.hi) for c in cl),
                    "weight": int(sum(c.weight for c in cl)),
                }
            )
    return walls


def _close_corners(walls: list[dict], config: LayoutConfig) -> None:
    """Carry each wall's ends to a perpendicular wall they nearly meet (a hidden corner)."""
    for w in walls:
        for end in ("lo", "hi"):
            t = w[end]
            best = None
            for p in walls:
                if p["axis"] == w["axis"]:
                    continue
                gap = abs(p["offset"] - t)
                # p must reach w's line (its extent comes within the gap of w's offset)
                reach = min(abs(p["lo"] - w["offset"]), abs(p["hi"] - w["offset"]))
                inside = p["lo"] <= w["offset"] <= p["hi"]
                if gap < config.corner_gap_m and (inside or reach < config.corner_gap_m):
                    if best is None or gap < abs(best - t):
                        best = p["offset"]
            if best is not None:
                w[end] = min(w[end], best) if end == "lo" else max(w[end], best)
    for w in walls:  # and perpendicular walls reach each other's lines at a corner
        w["lo"], w["hi"] = min(w["lo"], w["hi"]), max(w["lo"], w["hi"])


def _floor_polygon(walls: list[dict]) -> tuple[np.ndarray | None, list[str]]:
    """Flood-fill the cells around the camera that no wall separates; their outline (a, b)."""
    xs = {0.0}
    ys = {0.0}
    for w in walls:
        (ys if w["axis"] == 0 else xs).add(w["offset"])
        (xs if w["axis"] == 0 else ys).update((w["lo"], w["hi"]))
    xs, ys = np.array(sorted(xs)), np.array(sorted(ys))
    nx, ny = len(xs) - 1, len(ys) - 1
    if nx < 1 or ny < 1:
        return None, []
    # blocked[i, j] edges: vertical edge at xs[i] between cells (i-1, j) and (i, j), etc.
    block_v = np.zeros((nx + 1, ny), bool)
    block_h = np.zeros((nx, ny + 1), bool)
    eps = 1e-9
    for w in walls:
        if w["axis"] == 1:  # a = offset: a vertical edge line
            i = int(np.searchsorted(xs, w["offset"] - eps))
            mid = (ys[:-1] + ys[1:]) / 2
            block_v[i, (mid > w["lo"]) & (mid < w["hi"])] = True
        else:
            j = int(np.searchsorted(ys, w["offset"] - eps))
            mid = (xs[:-1] + xs[1:]) / 2
            block_h[(mid > w["lo"]) & (mid < w["hi"]), j] = True
    i0 = int(np.searchsorted(xs, 0.0, side="right")) - 1
    j0 = int(np.searchsorted(ys, 0.0, side="right")) - 1
    i0, j0 = min(max(i0, 0), nx - 1), min(max(j0, 0), ny - 1)
    inside = np.zeros((nx, ny), bool)
    stack = [(i0, j0)]
    inside[i0, j0] = True
    while stack:
        i, j = stack.pop()
        for di, dj, blocked in (
            (1, 0, block_v[i + 1, j]),
            (-1, 0, block_v[i, j]),
            (0, 1, block_h[i, j + 1]),
            (0, -1, block_h[i, j]),
        ):
            k, m = i + di, j + dj
            if 0 <= k < nx and 0 <= m < ny and not blocked and not inside[k, m]:
                inside[k, m] = True
                stack.append((k, m))
    open_sides = []
    for name, edge in (
        ("+a", inside[-1, :] & ~block_v[-1, :]),
        ("-a", inside[0, :] & ~block_v[0, :]),
        ("+b", inside[:, -1] & ~block_h[:, -1]),
        ("-b", inside[:, 0] & ~block_h[:, 0]),
    ):
        if edge.any():
            open_sides.append(name)
    return _outline(inside, xs, ys), open_sides


def _outline(inside: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray | None:
    """The counter-clockwise outer boundary of a set of grid cells, collinear points removed."""
    nx, ny = inside.shape
    pad = np.zeros((nx + 2, ny + 2), bool)
    pad[1:-1, 1:-1] = inside
    nxt: dict[tuple[int, int], tuple[int, int]] = {}
    for i, j in zip(*np.nonzero(inside), strict=True):
        ci, cj = i + 1, j + 1
        # directed edges with the cell on their left (counter-clockwise), vertex (i, j) = corner
        if not pad[ci, cj - 1]:
            nxt[(i, j)] = (i + 1, j)
        if not pad[ci + 1, cj]:
            nxt[(i + 1, j)] = (i + 1, j + 1)
        if not pad[ci, cj + 1]:
            nxt[(i + 1, j + 1)] = (i, j + 1)
        if not pad[ci - 1, cj]:
            nxt[(i, j + 1)] = (i, j)
    best, best_area = None, 0.0
    seen = set()
    for start in list(nxt):
        if start in seen:
            continue
        loop, v = [], start
        while v not in seen and v in nxt:
            seen.add(v)
            loop.append(v)
            v = nxt[v]
        if len(loop) < 4:
            continue
        P = np.array([[xs[i], ys[j]] for i, j in loop])
        area = 0.5 * float(np.sum(P[:, 0] * np.roll(P[:, 1], -1) - np.roll(P[:, 0], -1) * P[:, 1]))
        if area > best_area:
            best, best_area = P, area
    if best is None:
        return None
    keep = []
    n = len(best)
    for k in range(n):
        p, q, r = best[k - 1], best[k], best[(k + 1) % n]
        cross = (q[0] - p[0]) * (r[1] - q[1]) - (q[1] - p[1]) * (r[0] - q[0])
        if abs(cross) > 1e-12:
            keep.append(q)
    return np.array(keep)


def _openings(walls: list[dict], config: LayoutConfig) -> list[tuple[np.ndarray, np.ndarray]]:
    """Gaps in each wall's evidence of a doorway's length."""
    out = []
    for w in walls:
        reach = w["spans"][0][1]
        for lo, hi in w["spans"][1:]:
            gap = lo - reach
            if config.opening_min_m <= gap <= config.opening_max_m:
                out.append((_point(w, reach), _point(w, lo)))
            reach = max(reach, hi)
    return out


def polygon_iou(p: np.ndarray, q: np.ndarray, resolution_m: float = 0.02) -> float:
    """IoU of two simple polygons (K, 2) m, by rasterising both on a ``resolution_m`` grid."""
    import cv2

    p, q = np.asarray(p, np.float64), np.asarray(q, np.float64)
    lo = np.minimum(p.min(0), q.min(0)) - 2 * resolution_m
    hi = np.maximum(p.max(0), q.max(0)) + 2 * resolution_m
    size = np.ceil((hi - lo) / resolution_m).astype(int) + 1
    if size.prod() > 4e7:
        raise ValueError(f"polygons too large to compare at {resolution_m} m")
    masks = []
    for poly in (p, q):
        m = np.zeros((size[1], size[0]), np.uint8)
        pts = np.round((poly - lo) / resolution_m * 16).astype(np.int32)
        cv2.fillPoly(m, [pts], 1, lineType=cv2.LINE_8, shift=4)
        masks.append(m.astype(bool))
    union = np.logical_or(*masks).sum()
    return float(np.logical_and(*masks).sum() / union) if union else 0.0


__all__ = ["NOMINAL_DOWN", "Layout", "LayoutConfig", "Wall", "floor_frame", "polygon_iou", "recover_layout"]
