"""Floor shapes beyond the box, for :mod:`pipeline.layout`: L-shaped rooms and doorways.

**L.** A room seen from one of its legs gives a best box that is that leg (the walls the camera
sees in full), or one spanning both legs at a compromise distance. In an L one side of the box
is stepped: its wall stands at one distance over part of the side and at another over the rest,
the two joined by a short wall across (the step, at ``v = t`` along the side). So after the
box, each closed side is tried stepped: both distances among the side's strongest candidates and
the box's own, ``t`` where a candidate line of the side ends or where a line across the side
lies (the step's own wall, when it is in view); the other three sides stay the box's. That is
the box with one rectangle added beyond a wall or cut from it. It is scored as the boxes are:
each edge pixel's ray meets one surface and is consistent when its line's class can lie there
(numba kernel :func:`pipeline.kernels.layout._stepped_side_scores`), plus the boundary term (the
candidate lines the walls explain as their floor or ceiling boundaries, here only over the part
of the side each wall covers). Only the rays that can reach the stepped side before the floor,
the ceiling and the other walls meet another surface in one hypothesis than in another, so only
they are scored. The L is taken when it explains clearly more than the box: a gain above
:attr:`ShapeConfig.margin` of the evidence. A true box room has no boundary lines off its walls
in the rays that meet them (only clutter or a door's view), so it stays a box.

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
from typing import NamedTuple

import numpy as np

from pipeline.kernels.layout import _stepped_side_scores
from pipeline.tunables import check_ranges, tunable

#: line classes (as :mod:`pipeline.vanishing` labels them)
_VERTICAL, _ALONG_A, _ALONG_B = 1, 2, 3


@dataclass(frozen=True)
class ShapeConfig:
    """Tunables of the shapes beyond the box (``[layout.shapes]``; chosen on the simulator's
    L-shaped rooms, ``omnihelm eval layout``).

    Attributes
    ----------
    l_shapes
        Try L-shapes at all (True).
    min_leg_m
        An extension narrower or shallower than this is not tried (1.0 m): a niche or a door's
        view, not a leg of the room.
    margin
        The L is taken when it explains more than this share of the evidence beyond the box
        (0.03).
    distances, steps
        Per side, the wall distances (the strongest candidates' besides the box's) and the
        step positions tried at most (5, 8).
    """

    l_shapes: bool = True
    min_leg_m: float = tunable(1.0, gt=0)
    margin: float = tunable(0.03, ge=0)
    distances: int = tunable(5, ge=1)
    steps: int = tunable(8, ge=1)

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


def extend_box(box, extent, ceiling: float, observed: bool, cands, B, cls, h: float, config):
    """The best L from the box (see the module docstring), or None when none gains enough.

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
    sc = config.shapes
    if not sc.l_shapes or not len(B):
        return None
    usable = _metric([x for x in cands if observed or not x.ceiling], ceiling)
    sup_scale = config.boundary_weight * len(B) / max(sum(x.weight for x in cands), 1)
    best = None
    for side in range(4):
        if not math.isfinite(box[side]):
            continue
        n = 0 if side < 2 else 1  # the wall's normal axis
        sn = 1.0 if side % 2 == 0 else -1.0
        hi_side = 2 if n == 0 else 0  # the sides whose walls are at v = v_hi, v = v_lo
        frame = _side_frame(n, sn, extent, box, hi_side)
        found = _step_side(frame, float(box[side]), usable, ceiling, B, cls, h, sup_scale, config)
        if found is not None and (best is None or found[0] > best[0]):
            best = (*found, frame, side, hi_side)
    if best is None or best[0] <= sc.margin * len(B):
        return None
    gain, t, near, far, f, side, hi_side = best
    # canonical outline (counter-clockwise in (u, v)) and which edges are walls
    U = np.array(
        [[f.u_lo, f.v_lo], [near, f.v_lo], [near, t], [far, t], [far, f.v_hi], [f.u_lo, f.v_hi]]
    )
    closed = np.array(
        [
            math.isfinite(box[hi_side + 1]),
            True,
            True,
            True,
            math.isfinite(box[hi_side]),
            math.isfinite(box[side + 1 if side % 2 == 0 else side - 1]),
        ]
    )
    V = np.empty_like(U)
    V[:, f.n] = f.sn * U[:, 0]
    V[:, 1 - f.n] = U[:, 1]
    if _signed_area(V) < 0:  # a reflection: keep the outline counter-clockwise
        V, closed = V[::-1], np.roll(closed[::-1], -1)
    return Shape(V, closed, gain / len(B))


class _SideFrame(NamedTuple):
    """The canonical frame of one side: ``u = sn * (a, b)[n]`` towards it, ``v = (a, b)[1 - n]``
    along it; the box's extent there and the ``v`` of its walls along u (+-inf: open)."""

    n: int
    sn: float
    u_lo: float
    v_lo: float
    v_hi: float
    wall_lo: float
    wall_hi: float


def _side_frame(n: int, sn: float, extent, box, hi_side: int) -> _SideFrame:
    u_lo = min(sn * extent[n][0], sn * extent[n][1])
    v_lo, v_hi = extent[1 - n]
    return _SideFrame(n, sn, u_lo, v_lo, v_hi, -box[hi_side + 1], box[hi_side])


def _signed_area(V: np.ndarray) -> float:
    x, y = V[:, 0], V[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _metric(cands, ceiling: float) -> np.ndarray:
    """(L, 5) float64: the candidates' axis, offset, lo, hi (m: a ceiling candidate's scaled
    by ``ceiling``) and weight."""
    out = np.zeros((len(cands), 5))
    for r, x in enumerate(cands):
        s = _scale(x, ceiling)
        out[r] = (x.axis, x.offset * s, x.lo * s, x.hi * s, x.weight)
    return out


def _canonical(M: np.ndarray, f: _SideFrame):
    """The candidates (:func:`_metric`) as walls in the side's frame, m: (offset, lo, hi,
    weight) arrays of the walls u = const (running along v, on the side: u > 0) and v = const
    (along u)."""
    runs_v = M[:, 0] == 1 - f.n
    U = M[runs_v & (f.sn * M[:, 1] > 0)][:, 1:]
    U[:, 0] *= f.sn
    V = M[~runs_v][:, 1:].copy()
    V[:, 1], V[:, 2] = (
        np.minimum(f.sn * V[:, 1], f.sn * V[:, 2]),
        np.maximum(f.sn * V[:, 1], f.sn * V[:, 2]),
    )
    return U, V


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


def _mostly_in(lo, hi, a, b):
    """Whether at least half of each [lo, hi] lies in [a, b] (broadcast)."""
    return np.minimum(hi, b) - np.maximum(lo, a) >= 0.5 * (hi - lo)


def _step_side(f: _SideFrame, D: float, M, ceiling, B, cls, h, sup_scale, config):
    """The best stepped wall for the side at ``D``: (gain over the box in evidence pixels,
    step v, near distance (v below the step), far distance (above)) or None."""
    sc = config.shapes
    walls_u, walls_v = _canonical(M, f)
    fits = (walls_u[:, 0] >= config.min_wall_m) & (walls_u[:, 0] <= config.max_range_m)
    walls_u = walls_u[fits]
    if not len(walls_u):
        return None
    tol = lambda d: _tol(d, config)  # noqa: E731
    dists = _top(walls_u[:, 0], walls_u[:, 3], tol, sc.distances)
    dists = [D] + [d for d in dists if abs(d - D) >= tol(D)]
    # the step: where the side's boundary lines end, or a line along u (the step's own wall)
    ends = np.r_[walls_u[:, 1], walls_u[:, 2]]
    end_w = np.r_[walls_u[:, 3], walls_u[:, 3]]
    reach = (walls_v[:, 2] >= min(dists)) & (walls_v[:, 1] <= max(dists))
    t_all = np.r_[ends, walls_v[reach, 0]]
    t_w = np.r_[end_w, walls_v[reach, 3]]
    inside = (t_all >= f.v_lo + sc.min_leg_m) & (t_all <= f.v_hi - sc.min_leg_m)
    steps = _top(t_all[inside], t_w[inside], lambda _: config.merge_m, sc.steps)
    if not steps or len(dists) < 2:
        return None
    S, d = np.array(steps), np.array(dists)
    # only the rays that reach the nearest wall tried before the floor, the ceiling and the
    # walls along u can meet another surface in one hypothesis than in another
    x, y, z = f.sn * B[:, f.n], B[:, 1 - f.n], B[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_near = np.where(x > 0, d.min() / x, np.inf)
        t_other = np.where(z < 0, -h / z, np.where(z > 0, ceiling / z, np.inf))
        t_other = np.minimum(
            t_other, np.where(y > 0, f.wall_hi / y, np.where(y < 0, f.wall_lo / y, np.inf))
        )
    keep = np.flatnonzero(t_near <= t_other)
    rays = np.ascontiguousarray(np.c_[x[keep], y[keep], z[keep]])
    k = cls[keep]
    if f.n == 1:  # along a is along v here, along b along u
        k = np.where(k == _ALONG_A, _ALONG_B, np.where(k == _ALONG_B, _ALONG_A, k)).astype(np.int8)
    px = np.zeros((len(S), len(d), len(d)))
    _stepped_side_scores(rays, k, np.ones(len(k)), f.wall_lo, f.wall_hi, S, d, d, h, ceiling, px)
    # boundary term: the side's lines on the part of the wall they lie along, the step's lines
    u, v = walls_u, walls_v
    at = np.abs(u[:, 0, None] - d[None, :]) < np.maximum(config.merge_m, config.merge_rel * d)
    w_at = u[:, 3, None] * at  # (L, D)
    below = _mostly_in(
        u[:, 1, None], u[:, 2, None], f.v_lo - config.merge_m, S[None, :] + config.merge_m
    )
    above = _mostly_in(
        u[:, 1, None], u[:, 2, None], S[None, :] - config.merge_m, f.v_hi + config.merge_m
    )
    sup = below.T.astype(float) @ w_at  # (S, D): near part
    sup = sup[:, :, None] + (above.T.astype(float) @ w_at)[:, None, :]
    lo = np.minimum(d[:, None], d[None, :]) - config.merge_m
    hi = np.maximum(d[:, None], d[None, :]) + config.merge_m
    on_step = np.abs(v[:, 0, None] - S[None, :]) < config.merge_m  # (K, S)
    spans = _mostly_in(v[:, 1, None, None], v[:, 2, None, None], lo[None], hi[None])  # (K, D, D)
    sup += np.einsum("k,ks,kij->sij", v[:, 3], on_step.astype(float), spans.astype(float))
    box_sup = float(
        w_at[
            _mostly_in(u[:, 1], u[:, 2], f.v_lo - config.merge_m, f.v_hi + config.merge_m), 0
        ].sum()
    )
    gain = px - px[0, 0, 0] + sup_scale * (sup - box_sup)
    # a step of less than a leg is no L
    valid = np.abs(d[:, None] - d[None, :]) >= sc.min_leg_m
    gain[:, ~valid] = -np.inf
    s, i, j = np.unravel_index(int(np.argmax(gain)), gain.shape)
    if not np.isfinite(gain[s, i, j]):
        return None
    return float(gain[s, i, j]), float(S[s]), float(d[i]), float(d[j])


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
