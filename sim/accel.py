"""The renderer's acceleration structure over a building's band grids: the split of every band
into rectangles of identical cells (:func:`sim.kernels._decompose`) that the ray marcher
steps through, and the cell lists of the static clutter.

Built once per building on the renderer's side (:func:`march_grid` caches it on the building),
not by the generator: the geometry (:class:`sim.geometry.Grid`) knows nothing of how it is
traced.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim import kernels as kern
from sim.geometry import CELL, Building, Clutter, Grid


@dataclass(frozen=True)
class MarchGrid:
    """Rectangles and clutter cell lists of a building's grid (arrays C-contiguous).

    Attributes
    ----------
    rect_id : (nb, ny, nx) int32
        Rectangle of every cell.
    rects : (n, 5) int32
        ``[c0, r0, c1, r1, band]`` inclusive cell bounds.
    rect_fc : (n, 2) float64
        Floor and ceiling of every rectangle, m.
    rect_kind : (n,) uint8
        ``KIND_*`` of every rectangle.
    rect_obj : (n, 2) int32
        ``[start, end)`` of the rectangle's clutter in ``obj_list``.
    obj_start : (nb * ny * nx + 1,) int32
        ``[start, end)`` of every cell's clutter in ``obj_list`` (flat cell index).
    obj_list : (K,) int32
        Clutter indices (into ``building.clutter``).
    """

    rect_id: np.ndarray
    rects: np.ndarray
    rect_fc: np.ndarray
    rect_kind: np.ndarray
    rect_obj: np.ndarray
    obj_start: np.ndarray
    obj_list: np.ndarray


def build_march_grid(g: Grid, clutter: list[Clutter]) -> MarchGrid:
    """Cell lists of the clutter (every cell a piece's footprint box touches, one cell of margin)
    and the rectangles of identical cells (floor, ceiling, kind and clutter set)."""
    nb, ny, nx = g.floor.shape
    pairs_cell: list[np.ndarray] = []
    pairs_obj: list[np.ndarray] = []
    for i, c in enumerate(clutter):
        if c.shape == "box":
            pts = c.corners()
        else:
            r = c.half[0]
            pts = np.array([c.center - r, c.center + r])
        lo = np.floor((pts.min(0) - g.origin) / CELL).astype(int) - 1
        hi = np.floor((pts.max(0) - g.origin) / CELL).astype(int) + 1
        cols = np.arange(max(lo[0], 0), min(hi[0], nx - 1) + 1)
        rows = np.arange(max(lo[1], 0), min(hi[1], ny - 1) + 1)
        rr, cc = np.meshgrid(rows, cols, indexing="ij")
        flat = (c.storey * ny + rr.ravel()) * nx + cc.ravel()
        pairs_cell.append(flat)
        pairs_obj.append(np.full(flat.size, i, np.int32))
    ncell = nb * ny * nx
    if pairs_cell:
        cells = np.concatenate(pairs_cell)
        objs = np.concatenate(pairs_obj)
        order = np.argsort(cells, kind="stable")
        cells, objs = cells[order], objs[order]
        counts = np.bincount(cells, minlength=ncell)
    else:
        objs = np.zeros(0, np.int32)
        counts = np.zeros(ncell, np.int64)
    start = np.zeros(ncell + 1, np.int32)
    np.cumsum(counts, out=start[1:])
    obj_list = np.ascontiguousarray(objs, dtype=np.int32)
    key = kern._object_keys(start, obj_list, nb, ny, nx)
    rect_id, rects = kern._decompose(g.floor, g.ceil, g.kind, key)
    bands, rows, cols = rects[:, 4], rects[:, 1], rects[:, 0]
    flat = (bands.astype(np.int64) * ny + rows) * nx + cols
    return MarchGrid(
        rect_id=np.ascontiguousarray(rect_id),
        rects=np.ascontiguousarray(rects),
        rect_fc=np.ascontiguousarray(
            np.stack([g.floor[bands, rows, cols], g.ceil[bands, rows, cols]], axis=1),
            dtype=np.float64,
        ),
        rect_kind=np.ascontiguousarray(g.kind[bands, rows, cols]),
        rect_obj=np.ascontiguousarray(
            np.stack([start[flat], start[flat + 1]], axis=1), dtype=np.int32
        ),
        obj_start=start,
        obj_list=obj_list,
    )


def march_grid(building: Building) -> MarchGrid:
    """The :class:`MarchGrid` of ``building``, built on first use and kept with it (renderers of
    the same building, for other cameras or visits, share it)."""
    mg = getattr(building, "_march_grid", None)
    if mg is None:
        mg = build_march_grid(building.grid, building.clutter)
        building._march_grid = mg
    return mg
