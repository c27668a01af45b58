"""Ground-truth 3D line segments of the simulated building and their visible parts in a frame.

Edges come straight from the geometry the renderer traces, so they agree with the images:

- **grid edges** (:func:`building_edges`): along every cell border where the floor or ceiling
  height changes, the creases of the cross-section: the foot of a wall or riser (concave), the
  nosing of a step or the top of a parapet (convex), where a ceiling meets a wall (concave) and
  the underside of a lintel (convex); at grid vertices, vertical edges wherever the pattern of open
  cells around the vertex is a corner (1 or 3 of the 4 quadrants open, or a diagonal pair).
  Collinear neighbours are merged into one segment.
- **clutter edges**: the 12 edges of every box (tables, cabinets, door leaves, cars); vertical
  edges are "vertical", horizontal ones "horizontal1/2" if the box is axis-aligned, else "other".
  Cylinders have no straight edges except their view-dependent outlines, which are left out.
- the **elevator cabin** box at its current height, added per frame when the camera is inside.

Direction classes: ``vertical`` = world z, ``horizontal1`` = world x, ``horizontal2`` = world y,
``other``. A segment is visible where its samples, projected through the camera model, land on a
pixel whose range (3x3 neighbourhood, for edges on silhouettes) matches the sample's distance
within ``RANGE_TOL_REL`` * d + ``RANGE_TOL_ABS``; each run of visible samples becomes one
:class:`LineTruth`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from sim.geometry import CELL, Building
from sim.kernels import BIG, KIND_SHAFT

CLASSES = ("vertical", "horizontal1", "horizontal2", "other")
#: visibility tolerance on the range: relative part and absolute part, m
RANGE_TOL_REL = 0.03
RANGE_TOL_ABS = 0.03
#: segments farther than this from the camera are not tested, m
MAX_DISTANCE = 25.0
#: a visible part needs at least this many distinct pixels
MIN_PIXELS = 5
#: angular sample spacing along a segment, rad (about half a pixel of a 640x480 omni frame)
SAMPLE_ANGLE = 0.004


@dataclass
class LineTruth:
    """A visible part of a 3D line segment of the geometry.

    Attributes
    ----------
    p0, p1 : (3,) float64
        End points of the visible part, world frame, m.
    direction_class : str
        ``"vertical"`` (world z), ``"horizontal1"`` (world x), ``"horizontal2"`` (world y) or
        ``"other"``.
    pixels : (M, 2) int64
        ``(u, v)`` pixels where the part is visible, in order from ``p0`` to ``p1``.
    """

    p0: np.ndarray
    p1: np.ndarray
    direction_class: str
    pixels: np.ndarray


@njit(cache=True, nogil=True)
def _edge_slots(fa, ca, fb, cb, big, out):
    """The four crease heights between two neighbouring cells (NaN where there is none; ``big``:
    the grid's solid/open marker)."""
    nan = np.nan
    for k in range(4):
        out[k] = nan
    if fa != fb:
        lo = min(fa, fb)
        hi = max(fa, fb)
        c_low = ca if fa < fb else cb  # ceiling of the cell with the lower floor
        if lo > -big * 0.5:
            out[0] = lo
        if hi < big * 0.5 and hi < c_low and hi > -big * 0.5:
            out[1] = hi
    if ca != cb:
        hi = max(ca, cb)
        lo = min(ca, cb)
        f_high = fa if ca > cb else fb  # floor of the cell with the higher ceiling
        if hi < big * 0.5:
            out[2] = hi
        if lo > -big * 0.5 and lo > f_high and lo < big * 0.5:
            out[3] = lo


@njit(cache=True, nogil=True)
def _grid_edges(floor, ceil, kind, band_z, gx0, gy0, cell, big, shaft, out):
    """Write grid edges as rows ``[x0, y0, z0, x1, y1, z1, class]``; returns the count (or -1
    if ``out`` is too small). ``big``: the grid's solid/open marker, ``shaft``: the cell kind of
    an elevator shaft (open from bottom to top); passed in, as numba's cache would keep a
    global of another file at its old value."""
    nb, ny, nx = floor.shape
    n = 0
    slots = np.empty(4, np.float64)
    run_v = np.empty(4, np.float64)
    run_s = np.empty(4, np.int64)
    for b in range(nb):
        zlo = band_z[b]
        zhi = band_z[b + 1]
        # borders x = const between columns j-1 and j, running along y (class horizontal2)
        for direction in range(2):
            n_lines = nx if direction == 0 else ny
            n_along = ny if direction == 0 else nx
            for j in range(1, n_lines):
                for k in range(4):
                    run_v[k] = np.nan
                    run_s[k] = 0
                for i in range(n_along + 1):
                    if i < n_along:
                        if direction == 0:
                            ra, ca_, rb, cb_ = i, j - 1, i, j
                        else:
                            ra, ca_, rb, cb_ = j - 1, i, j, i
                        fa = floor[b, ra, ca_]
                        cla = ceil[b, ra, ca_]
                        fb = floor[b, rb, cb_]
                        clb = ceil[b, rb, cb_]
                        if kind[b, ra, ca_] == shaft:
                            fa, cla = -big, big
                        if kind[b, rb, cb_] == shaft:
                            fb, clb = -big, big
                        _edge_slots(fa, cla, fb, clb, big, slots)
                        for k in range(4):
                            if not (zlo <= slots[k] < zhi):
                                slots[k] = np.nan
                    else:
                        for k in range(4):
                            slots[k] = np.nan
                    for k in range(4):
                        v = slots[k]
                        same = v == run_v[k]
                        if not same:
                            if not math.isnan(run_v[k]) and i - run_s[k] >= 1:
                                if n >= out.shape[0]:
                                    return -1
                                a0 = run_s[k] * cell
                                a1 = i * cell
                                if direction == 0:
                                    x = gx0 + j * cell
                                    out[n, 0] = x
                                    out[n, 1] = gy0 + a0
                                    out[n, 3] = x
                                    out[n, 4] = gy0 + a1
                                    out[n, 6] = 2
                                else:
                                    y = gy0 + j * cell
                                    out[n, 0] = gx0 + a0
                                    out[n, 1] = y
                                    out[n, 3] = gx0 + a1
                                    out[n, 4] = y
                                    out[n, 6] = 1
                                out[n, 2] = run_v[k]
                                out[n, 5] = run_v[k]
                                n += 1
                            run_v[k] = v
                            run_s[k] = i
        # vertical edges at the grid vertices
        zs = np.empty(10, np.float64)
        fs = np.empty(4, np.float64)
        cs = np.empty(4, np.float64)
        for i in range(1, ny):
            for j in range(1, nx):
                m = 0
                for q in range(4):
                    r = i - 1 + (q // 2)
                    c = j - 1 + (q % 2)
                    f = floor[b, r, c]
                    cl = ceil[b, r, c]
                    if kind[b, r, c] == shaft:
                        f, cl = -big, big
                    fs[q] = f
                    cs[q] = cl
                if (fs[0] == fs[1] == fs[2] == fs[3]) and (cs[0] == cs[1] == cs[2] == cs[3]):
                    continue
                m = 0
                zs[m] = zlo
                m += 1
                zs[m] = zhi
                m += 1
                for q in range(4):
                    for v in (fs[q], cs[q]):
                        if zlo < v < zhi:
                            zs[m] = v
                            m += 1
                srt = np.sort(zs[:m])
                run_start = np.nan
                for s in range(m - 1):
                    z0 = srt[s]
                    z1 = srt[s + 1]
                    if z1 <= z0:
                        continue
                    zm = 0.5 * (z0 + z1)
                    cnt = 0
                    o0 = fs[0] < zm < cs[0]
                    o1 = fs[1] < zm < cs[1]
                    o2 = fs[2] < zm < cs[2]
                    o3 = fs[3] < zm < cs[3]
                    cnt = int(o0) + int(o1) + int(o2) + int(o3)
                    corner = cnt == 1 or cnt == 3 or (cnt == 2 and o0 == o3)
                    if corner and math.isnan(run_start):
                        run_start = z0
                    if not corner and not math.isnan(run_start):
                        if n >= out.shape[0]:
                            return -1
                        out[n, 0] = gx0 + j * cell
                        out[n, 1] = gy0 + i * cell
                        out[n, 2] = run_start
                        out[n, 3] = gx0 + j * cell
                        out[n, 4] = gy0 + i * cell
                        out[n, 5] = z0
                        out[n, 6] = 0
                        n += 1
                        run_start = np.nan
                if not math.isnan(run_start):
                    if n >= out.shape[0]:
                        return -1
                    out[n, 0] = gx0 + j * cell
                    out[n, 1] = gy0 + i * cell
                    out[n, 2] = run_start
                    out[n, 3] = gx0 + j * cell
                    out[n, 4] = gy0 + i * cell
                    out[n, 5] = srt[m - 1]
                    out[n, 6] = 0
                    n += 1
    return n


def _box_edges(corners: np.ndarray, z0: float, z1: float, aligned: bool) -> list[tuple]:
    """12 edges of a box with footprint ``corners`` (4, 2) as (p0, p1, class index)."""
    out = []
    for i in range(4):
        a = corners[i]
        b = corners[(i + 1) % 4]
        out.append(((a[0], a[1], z0), (a[0], a[1], z1), 0))
        if aligned:
            cls = 1 if abs(a[1] - b[1]) < 1e-9 else 2
        else:
            cls = 3
        for z in (z0, z1):
            out.append(((a[0], a[1], z), (b[0], b[1], z), cls))
    return out


class Edges:
    """All static edges of a building: ``p0``, ``p1`` (N, 3) float64 and ``cls`` (N,) int8."""

    def __init__(self, p0: np.ndarray, p1: np.ndarray, cls: np.ndarray) -> None:
        self.p0 = p0
        self.p1 = p1
        self.cls = cls

    def __len__(self) -> int:
        return len(self.cls)


def building_edges(building: Building) -> Edges:
    """Every static 3D edge of the building (grid creases and clutter boxes).

    Parameters
    ----------
    building
        A generated building.

    Returns
    -------
    Edges
    """
    g = building.grid
    cap = 200_000
    while True:
        out = np.empty((cap, 7), dtype=np.float64)
        n = _grid_edges(
            g.floor,
            g.ceil,
            g.kind,
            g.band_z,
            float(g.origin[0]),
            float(g.origin[1]),
            CELL,
            BIG,
            KIND_SHAFT,
            out,
        )
        if n >= 0:
            break
        cap *= 2
    rows = [out[:n]]
    extra = []
    for c in building.clutter:
        if c.shape != "box":
            continue
        aligned = abs(math.sin(2.0 * c.yaw)) < 1e-9
        for p0, p1, cls in _box_edges(c.corners(), c.z0, c.z1, aligned):
            extra.append([*p0, *p1, cls])
    if extra:
        rows.append(np.asarray(extra, dtype=np.float64))
    allr = np.concatenate(rows, axis=0)
    return Edges(
        np.ascontiguousarray(allr[:, 0:3]),
        np.ascontiguousarray(allr[:, 3:6]),
        allr[:, 6].astype(np.int8),
    )


def _cabin_edges(building: Building, cab: np.ndarray) -> list[list[float]]:
    x0, y0, x1, y1 = building.elevator.cabin
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    return [[*p0, *p1, c] for p0, p1, c in _box_edges(corners, cab[0], cab[1], True)]


def _segment_distance(p0: np.ndarray, p1: np.ndarray, t: np.ndarray) -> np.ndarray:
    d = p1 - p0
    L2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
    s = np.clip(np.einsum("ij,ij->i", t - p0, d) / L2, 0.0, 1.0)
    q = p0 + s[:, None] * d
    return np.linalg.norm(q - t, axis=1)


def visible_lines(
    edges: Edges,
    building: Building,
    cab: np.ndarray,
    R_wc: np.ndarray,
    t_wc: np.ndarray,
    model,
    range_map: np.ndarray,
) -> list:
    """The visible parts of the building's edges in one frame.

    Parameters
    ----------
    edges
        From :func:`building_edges`.
    building
        The building (for the elevator cabin).
    cab : (4,) float64
        Cabin state of the frame (:meth:`sim.render.Renderer.cabin_state`).
    R_wc, t_wc
        Camera pose (camera-to-world rotation, camera centre), world frame.
    model
        The camera model (``project``).
    range_map : (H, W) float32
        The frame's range map.

    Returns
    -------
    list of LineTruth
    """
    p0, p1, cls = edges.p0, edges.p1, edges.cls
    if building.in_cabin(float(t_wc[0]), float(t_wc[1])):
        extra = np.asarray(_cabin_edges(building, cab), dtype=np.float64)
        p0 = np.concatenate([p0, extra[:, 0:3]])
        p1 = np.concatenate([p1, extra[:, 3:6]])
        cls = np.concatenate([cls, extra[:, 6].astype(np.int8)])
    dist = _segment_distance(p0, p1, t_wc[None, :])
    keep = np.flatnonzero(dist < MAX_DISTANCE)
    if keep.size == 0:
        return []
    p0, p1, cls, dist = p0[keep], p1[keep], cls[keep], dist[keep]
    length = np.linalg.norm(p1 - p0, axis=1)
    n_samp = np.clip(np.ceil(length / (SAMPLE_ANGLE * np.maximum(dist, 0.05))) + 1, 2, 4000).astype(
        np.int64
    )
    seg_of = np.repeat(np.arange(len(keep)), n_samp)
    first = np.concatenate([[0], np.cumsum(n_samp)[:-1]])
    k_in = np.arange(seg_of.size) - first[seg_of]
    s = k_in / (n_samp[seg_of] - 1)
    pts = p0[seg_of] + s[:, None] * (p1 - p0)[seg_of]
    rel = pts - t_wc[None, :]
    d = np.linalg.norm(rel, axis=1)
    pc = rel @ R_wc  # = (R_wc^T rel^T)^T: camera frame
    pix, valid = model.project(pc)
    h, w = range_map.shape
    ok = valid & np.isfinite(pix[:, 0])
    u = np.zeros(pix.shape[0], np.int64)
    v = np.zeros(pix.shape[0], np.int64)
    u[ok] = np.rint(pix[ok, 0]).astype(np.int64)
    v[ok] = np.rint(pix[ok, 1]).astype(np.int64)
    ok &= (u >= 0) & (u < w) & (v >= 0) & (v < h)
    tol = RANGE_TOL_REL * d + RANGE_TOL_ABS
    best = np.full(pix.shape[0], np.inf)
    rm = np.where(np.isfinite(range_map), range_map, np.inf).astype(np.float64)
    for du in (-1, 0, 1):
        for dv in (-1, 0, 1):
            uu = np.clip(u + du, 0, w - 1)
            vv = np.clip(v + dv, 0, h - 1)
            best = np.minimum(best, np.abs(rm[vv, uu] - d))
    vis = ok & (best < tol)
    lines = []
    bounds = np.concatenate([first, [seg_of.size]])
    n_vis = np.bincount(seg_of, weights=vis, minlength=len(keep))
    for k in np.flatnonzero(n_vis >= MIN_PIXELS):
        a, b = bounds[k], bounds[k + 1]
        vk = vis[a:b]
        # runs of visible samples
        edges_ = np.diff(np.concatenate([[0], vk.astype(np.int8), [0]]))
        starts = np.flatnonzero(edges_ == 1)
        ends = np.flatnonzero(edges_ == -1)
        for s0, s1 in zip(starts, ends, strict=True):
            uu = u[a + s0 : a + s1]
            vv = v[a + s0 : a + s1]
            pxl = np.stack([uu, vv], axis=1)
            change = np.ones(len(pxl), bool)
            change[1:] = np.any(pxl[1:] != pxl[:-1], axis=1)
            pxl = pxl[change]
            if len(pxl) < MIN_PIXELS:
                continue
            lines.append(
                LineTruth(
                    p0=pts[a + s0].copy(),
                    p1=pts[a + s1 - 1].copy(),
                    direction_class=CLASSES[int(cls[k])],
                    pixels=pxl,
                )
            )
    return lines
