"""Floor shapes beyond the box, for :mod:`pipeline.layout`: Manhattan polygons and doorways.

**Polygons.** A room seen from one of its parts gives a best box that is that part (the walls the
camera sees in full), or one spanning several at a compromise distance. From the box, the floor
polygon is refined by *steps* (:func:`refine_shape`): a step moves a part ``[t0, t1]`` of one
wall to another offset ``d`` (numba kernel
:func:`pipeline.kernels.layout.stepped_polygon`): a rectangle added beyond the wall or cut
from the floor, at a corner of the polygon (an L: 2 corners more), inside the wall (a notch, a
T's stem: 4 more) or the whole wall moved; repeated, on any wall, it gives any rectilinear
polygon (a U, a T, steps at both ends of a side, several sides) up to
:attr:`ShapeConfig.max_corners`. Tried per wall: the offsets of its direction's strongest
candidate lines on its side of the camera, the parts' ends at the wall's ends, where a candidate
line of its direction ends or where a line across it lies (the step's own wall, when in view).
Each step is scored as the boxes are, against the current polygon
(:func:`pipeline.kernels.layout.step_gains`): each edge pixel's ray meets the polygon's
first wall and is consistent when its line's class can lie there, plus the boundary term (the
candidate lines on the walls, as the box search weighs them); only the rays that reach the
step's rectangle before they leave the polygon can change.

Which step is taken (model selection) is not a fitted margin on that gain but the walls' own
boundary evidence, the measure of :func:`pipeline.layout._confidence` (after the boundary
evidence of Lee et al. 2009 and Zhang et al.'s PanoContext): a wall that is there shows its
wall-floor or wall-ceiling boundary over the part of it in view, as the layout's own walls do
(their coverage ``rho``, at least ``min_confidence``); where there is none, nothing does. The
best step of positive gain is taken when its new walls, where the camera sees them (no other
wall in between; the boundary within the elevations its edge pixels span; over at least
``min_leg_m``), are covered at least ``rho``, and the wall part it removes less than ``rho / 2``
(the nearer of "a wall" and "none"); then the next step is searched from the new polygon. A true
box room has no boundary lines off its walls that cover a leg's walls, and its walls' own lines
forbid removing them, so it stays a box; a door's view through a wall keeps the wall around the
door, whose boundary forbids the step. The structure (line-based hypotheses verified against the
orientation of the lines, refined beyond the box into Manhattan polygons) follows the geometric
layout methods for omnidirectional images (Omedes et al.; Lopez-Nicolas et al.;
Fernandez-Labrador et al. 2018, "Layouts from panoramic images with geometry and deep
learning", whose geometric hypotheses go beyond boxes); the polygon as axis-aligned walls
fitted to boundary evidence is the Manhattan post-processing of LayoutNet (Zou et al. 2018).

**Doorways.** A door's wall goes on above it: its lintel, a horizontal edge on the wall's plane
between the camera and the ceiling (a door is higher than a helmet), and under it the wall's
floor boundary is missing. An upper line that, put on the wall's plane, lies below the ceiling,
is of a doorway's length and has the floor boundary missing under it is a doorway
(:func:`wall_openings`). A gap in the floor boundary alone is not: furniture in front of the
wall hides the boundary as well; nor is a gap at both the floor and the ceiling alone (a door's
ceiling boundary goes on above it).

Coordinates: the layout frame's (a, b) on the floor plane, m, as in :mod:`pipeline.layout`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.kernels.layout import (
    polygon_consistency,
    step_gains,
    stepped_polygon,
    wall_coverage,
)
from pipeline.tunables import check_ranges, tunable


@dataclass(frozen=True)
class ShapeConfig:
    """Tunables of the shapes beyond the box (``[layout.shapes]``; ``min_leg_m``, ``distances``,
    ``steps`` as chosen for the L-shapes on the simulator's L-shaped rooms, ``max_corners`` and
    ``checks`` not tuned: limits on the work).

    Attributes
    ----------
    polygons
        Try steps at all (True; False: the box).
    min_leg_m
        A step narrower or shallower than this is not tried (1.0 m): a niche or a door's view,
        not a part of the room.
    distances, steps
        Per wall, the new offsets (its direction's strongest candidate lines) and the step
        positions along it tried at most (5, 8).
    max_corners
        Corners at most (12).
    checks
        Steps of positive gain whose new walls are checked per round, best first (8).
    """

    polygons: bool = True
    min_leg_m: float = tunable(1.0, gt=0)
    distances: int = tunable(5, ge=1)
    steps: int = tunable(8, ge=1)
    max_corners: int = tunable(12, ge=4)
    checks: int = tunable(8, ge=1)

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass(frozen=True)
class Shape:
    """A Manhattan floor polygon in the layout frame.

    Attributes
    ----------
    vertices : (K, 2) float64
        (a, b), m, counter-clockwise.
    closed : (K,) bool
        Edge k (vertex k to k + 1) is a wall (else an open side: the floor stops at the
        evidence).
    gain : float
        The share of the evidence it explains beyond the box (0 for the box).
    """

    vertices: np.ndarray
    closed: np.ndarray
    gain: float = 0.0

    def edges(self):
        """Per edge: (axis it runs along (0: a, 1: b), offset across, lo, hi along, closed)."""
        V = self.vertices
        for k in range(len(V)):
            p, q = V[k], V[(k + 1) % len(V)]
            axis = 0 if abs(q[1] - p[1]) < 1e-9 else 1
            lo, hi = sorted((float(p[axis]), float(q[axis])))
            yield axis, float(p[1 - axis]), lo, hi, bool(self.closed[k])


def box_shape(box, extent) -> Shape:
    """The box (distances +a, -a, +b, -b; inf: open) over its extent [(a0, a1), (b0, b1)]."""
    (a0, a1), (b0, b1) = extent
    V = np.array([[a0, b0], [a1, b0], [a1, b1], [a0, b1]], np.float64)
    # edges: b = b0 (side -b), a = a1 (+a), b = b1 (+b), a = a0 (-a)
    closed = np.array([math.isfinite(box[i]) for i in (3, 0, 2, 1)])
    return Shape(V, closed)


def _scale(x, ceiling: float) -> float:
    return ceiling if x.ceiling else 1.0


def _tol(d: float, config) -> float:
    return max(config.merge_m, config.merge_rel * abs(d))


def refine_shape(box, extent, ceiling: float, observed: bool, cands, B, cls, h: float, config):
    """The floor polygon from the box by repeated steps (see the module docstring): the box's
    :class:`Shape` when no step is taken.

    Parameters
    ----------
    box : 4 floats
        The box's distances (+a, -a, +b, -b; inf: open).
    extent : [(a0, a1), (b0, b1)]
        Its floor's extent.
    ceiling : float
        The ceiling (the walls' upper lines) above the camera, m.
    observed : bool
        Whether ceiling candidates place walls (the ceiling was measured or known).
    cands : list of pipeline.layout._Candidate
    B : (P, 3) float64
        Edge-pixel bearings in the layout frame (a, b, up).
    cls : (P,) int8
        Their line classes.
    h : float
        The camera's height above the floor, m.
    config : pipeline.layout.LayoutConfig
    """
    shape = box_shape(box, extent)
    sc = config.shapes
    if not sc.polygons or not len(B):
        return shape
    usable = [x for x in cands if observed or not x.ceiling]
    M = _metric(usable, ceiling)
    if not len(M):
        return shape
    seen = _metric_seen(usable, ceiling)  # what the coverage counts: the stretches seen
    scale = config.boundary_weight * len(B) / max(sum(x.weight for x in cands), 1)
    params = np.array([config.min_wall_m, config.merge_m, config.merge_rel, scale])
    az = np.arctan2(B[:, 1], B[:, 0])
    order = np.argsort(az, kind="stable")
    rays = np.ascontiguousarray(np.r_[B[order], B[order]])
    k2 = np.ascontiguousarray(np.r_[cls[order], cls[order]]).astype(np.int8)
    w2 = np.ones(len(rays))
    az2 = np.r_[az[order], az[order] + 2 * math.pi]
    # the elevations the camera sees (its edge pixels'), for where a wall's boundary is in view
    view = (float(B[:, 2].min()), float(B[:, 2].max()))
    now, reach = np.empty(len(rays)), np.empty(len(rays))
    total = 0.0
    while len(shape.vertices) + 2 <= sc.max_corners:
        closed = np.ascontiguousarray(shape.closed, dtype=np.bool_)
        V = np.ascontiguousarray(shape.vertices, dtype=np.float64)
        polygon_consistency(rays, k2, w2, V, closed, h, ceiling, now, reach)
        steps = _steps(shape, M, config)
        if not len(steps):
            break
        gains = np.empty(len(steps))
        step_gains(V, closed, steps, rays, k2, w2, now, reach, az2, M, h, ceiling, params, gains)
        own = _coverage(shape, shape, seen, h, ceiling, view, config)[0]
        need = max(own, config.min_confidence)
        taken = None
        for i in np.argsort(-gains, kind="stable")[: sc.checks]:
            corners = _added(shape, steps[i])
            if len(shape.vertices) + corners > sc.max_corners:
                continue
            if not gains[i] > 0:
                continue
            new = _stepped(shape, steps[i], config)
            cov, length = _coverage(new, shape, seen, h, ceiling, view, config)
            # new walls in view over less than a leg (the least step tried) measure nothing
            if not (length >= sc.min_leg_m and cov >= need):
                continue
            removed, _ = _coverage(shape, new, seen, h, ceiling, view, config)
            if _measured(cov, removed, need):
                taken = new
                total += float(gains[i])
                break
        if taken is None:
            break
        shape = Shape(taken.vertices, taken.closed, total / len(B))
    return shape


def _measured(new: float, removed: float, rho: float) -> bool:
    """Whether a step's new walls are there and the wall part it takes away is not, by their
    boundary coverage where in view (:func:`_coverage`): ``new`` that of its new walls,
    ``removed`` that of the part it removes, ``rho`` what a wall of this layout shows (its
    walls' coverage, at least ``min_confidence``). A wall that is there shows about ``rho``,
    none shows nothing: the new walls must reach ``rho``, the removed part stay nearer to
    nothing (below ``rho / 2``)."""
    return new >= rho and removed < 0.5 * rho


def _added(shape: Shape, step) -> int:
    """The corners a step adds at most: 2 at a corner of the polygon, 4 for a notch, none for a
    whole wall moved."""
    _, _, lo, hi, _ = list(shape.edges())[int(step[0])]
    at_lo, at_hi = step[2] == lo, step[3] == hi
    return 0 if at_lo and at_hi else 2 if at_lo or at_hi else 4


def _stepped(shape: Shape, step, config) -> Shape:
    """The :class:`Shape` of one valid step (edge, offset, t0, t1)."""
    n = len(shape.vertices)
    out_v, out_c = np.empty((n + 4, 2)), np.empty(n + 4, np.bool_)
    V = np.ascontiguousarray(shape.vertices, dtype=np.float64)
    closed = np.ascontiguousarray(shape.closed, dtype=np.bool_)
    k, d, t0, t1 = int(step[0]), float(step[1]), float(step[2]), float(step[3])
    m = stepped_polygon(V, closed, k, d, t0, t1, config.min_wall_m, out_v, out_c)
    if m == 0:
        raise ValueError(f"step {tuple(step)}: not a valid floor")
    return Shape(out_v[:m].copy(), out_c[:m].copy(), shape.gain)


def _steps(shape: Shape, M: np.ndarray, config) -> np.ndarray:
    """(S, 4) float64: the steps tried (edge, new offset, t0, t1; m), per closed edge: the
    offsets of its direction's strongest candidate lines on its side of the camera (at least
    a leg from the edge), the part's ends at the edge's ends or where a candidate line of its
    direction ends or a line across it lies (the step's own wall), a leg from the ends."""
    sc = config.shapes
    out = []
    tol = lambda d: _tol(d, config)  # noqa: E731
    for k, (axis, D, lo, hi, closed) in enumerate(shape.edges()):
        if not closed or hi - lo < sc.min_leg_m:
            continue
        mine = (M[:, 0] == axis) & (M[:, 1] * D > 0)
        far = (
            mine & (np.abs(M[:, 1]) >= config.min_wall_m) & (np.abs(M[:, 1]) <= config.max_range_m)
        )
        far &= np.abs(M[:, 1] - D) >= sc.min_leg_m
        if not far.any():
            continue
        dists = _top(M[far, 1], M[far, 4], tol, sc.distances)
        across = M[:, 0] != axis
        near, reach = min(dists + [D]), max(dists + [D])
        spans = across & (M[:, 3] >= near) & (M[:, 2] <= reach)
        t_all = np.r_[M[mine, 2], M[mine, 3], M[spans, 1]]
        t_w = np.r_[M[mine, 4], M[mine, 4], M[spans, 4]]
        inside = (t_all >= lo + sc.min_leg_m) & (t_all <= hi - sc.min_leg_m)
        ts = sorted(_top(t_all[inside], t_w[inside], lambda _: config.merge_m, sc.steps))
        for t0 in [lo] + ts:
            for t1 in ts + [hi]:
                if t1 - t0 < sc.min_leg_m:
                    continue
                out += [(k, d, t0, t1) for d in dists]
    return np.array(out, np.float64).reshape(-1, 4)


def _coverage(shape: Shape, old: Shape, M: np.ndarray, h: float, ceiling: float, view, config):
    """(share, length m) of the walls of ``shape`` that are not walls of ``old`` (all of them
    when ``old`` is ``shape``) and are in view, under their boundary lines ``M``
    (:func:`_metric`, the usable ones).

    In view: the segment from the camera to the point crosses no other wall, and the wall's
    floor boundary there (or its ceiling boundary, when the ceiling candidates count) is within
    the elevations ``view`` (min, max of the sines of the edge pixels' elevations) the camera
    sees. Covered: within the extent of a candidate on the wall (its offset within the merge
    tolerance). Sampled every 5 cm (the kernel
    :func:`pipeline.kernels.layout.wall_coverage`).
    """
    edges = _edge_table(shape)
    olds = _edge_table(old) if old is not shape else np.zeros((0, 5))
    olds = olds[olds[:, 4] > 0]
    return wall_coverage(
        edges,
        np.ascontiguousarray(olds),
        np.ascontiguousarray(M, dtype=np.float64),
        h,
        ceiling,
        view[0],
        view[1],
        config.merge_m,
        config.merge_rel,
        0.05,
    )


def _edge_table(shape: Shape) -> np.ndarray:
    """(n, 5) float64: :meth:`Shape.edges` as rows (axis, offset, lo, hi, closed as 1.0 / 0.0)."""
    return np.array(list(shape.edges()), np.float64).reshape(-1, 5)


def _metric(cands, ceiling: float) -> np.ndarray:
    """(L, 5) float64: the candidates' axis, offset, lo, hi (m: a ceiling candidate's scaled
    by ``ceiling``) and weight."""
    out = np.zeros((len(cands), 5))
    for r, x in enumerate(cands):
        s = _scale(x, ceiling)
        out[r] = (x.axis, x.offset * s, x.lo * s, x.hi * s, x.weight)
    return out


def _metric_seen(cands, ceiling: float) -> np.ndarray:
    """As :func:`_metric`, a row per stretch of each candidate's extent seen
    (:meth:`pipeline.layout._Candidate.spans`: of a fused line, its pieces and the gaps no
    other wall stands in front of), for the coverage."""
    rows = []
    for x in cands:
        s = _scale(x, ceiling)
        rows += [(x.axis, x.offset * s, a * s, b * s, x.weight) for a, b in x.spans()]
    return np.array(rows, np.float64).reshape(-1, 5)


def _top(values, weights, tol_of, k: int) -> list[float]:
    """Up to ``k`` values, heaviest first, none within ``tol_of(value)`` of a heavier one."""
    out: list[float] = []
    for i in np.argsort(-np.asarray(weights, np.float64), kind="stable"):
        v = float(values[i])
        if all(abs(v - o) >= tol_of(o) for o in out):
            out.append(v)
        if len(out) == k:
            break
    return out


def ceiling_observed(cands, ceiling: float, config) -> bool:
    """Whether the ceiling ``ceiling`` (above the camera, m) is measured: known, or the ratio
    of a floor and a ceiling candidate of one side (a wall seen at both boundaries) within
    ``merge_rel`` of it. Otherwise it was only tried from a grid and the ceiling candidates'
    distances are not to be trusted."""
    if config.ceiling_height_m is not None:
        return True
    for axis in (0, 1):
        for sign in (1.0, -1.0):
            mine = [x for x in cands if x.axis == axis and x.offset * sign > 0]
            floors = [x.offset for x in mine if not x.ceiling]
            uppers = [x.offset for x in mine if x.ceiling]
            for f in floors:
                for g in uppers:
                    if abs(math.log(f / g / ceiling)) < config.merge_rel:
                        return True
    return False


def edge_support(shape: Shape, cands, ceiling: float, config) -> list[list]:
    """Per edge of ``shape``, the candidates on it: its direction, their distance within the
    tolerance and their extent touching the edge's span (open edges: none)."""
    out = []
    for axis, offset, lo, hi, closed in shape.edges():
        tol = _tol(offset, config)
        mine = []
        if closed:
            for x in cands:
                s = _scale(x, ceiling)
                if x.axis != axis or x.offset * offset <= 0 or abs(x.offset * s - offset) >= tol:
                    continue
                if x.hi * s >= lo - tol and x.lo * s <= hi + tol:
                    mine.append(x)
        out.append(mine)
    return out


def wall_openings(axis: int, offset: float, lo: float, hi: float, cands, ceiling: float, config):
    """The doorways of the wall along ``axis`` at ``offset`` over [lo, hi] (m): [(t0, t1), ...]
    along it (see the module docstring).

    A lintel is an upper line of the wall's direction and side that, put on the wall's plane,
    lies between the camera and the ceiling ``ceiling`` (above the camera, m), of a doorway's
    length (``opening_min_m`` to ``opening_max_m``); it is a doorway when the wall's floor
    boundary is missing under most (70 %) of it: a gap of at least ``opening_min_m`` in the
    floor lines on the wall (or between them and the wall's ends). Overlapping doorways are
    one. A wall with no floor line on it has no doorway (nothing says where the floor is
    missing).
    """
    tol = _tol(offset, config)
    mine = [x for x in cands if x.axis == axis and x.offset * offset > 0]
    on = sorted((x.lo, x.hi) for x in mine if not x.ceiling and abs(x.offset - offset) < tol)
    if not on:
        return []
    gaps, reach = [], lo
    for a, b in on + [(hi, hi)]:
        if a - reach >= config.opening_min_m:
            gaps.append((reach, min(a, hi)))
        reach = max(reach, b)
    found = []
    for x in mine:
        level = offset / x.offset  # its height above the camera, were it on the wall
        if not x.ceiling or not 0 < level < ceiling * (1 - config.merge_rel):
            continue
        p, q = x.lo * level, x.hi * level
        if not config.opening_min_m <= q - p <= config.opening_max_m:
            continue
        if any(min(q, g1) - max(p, g0) >= 0.7 * (q - p) for g0, g1 in gaps):
            found.append((p, q))
    merged: list[tuple[float, float]] = []
    for p, q in sorted(found):
        if merged and p <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(q, merged[-1][1]))
        else:
            merged.append((p, q))
    return [(p, q) for p, q in merged if q - p <= config.opening_max_m]
