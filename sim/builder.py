"""The painter of the band grids while a building is generated (:mod:`sim.generate`), and
its route graph."""

from __future__ import annotations

import numpy as np

from sim.geometry import BIG, CELL, Clutter, Grid, Space
from sim.kernels import KIND_NORMAL


class _Builder:
    """Paints spaces into the band grids while the plan is generated."""

    def __init__(self, n_storeys: int, x0: float, y0: float, x1: float, y1: float) -> None:
        nx = round((x1 - x0) / CELL)
        ny = round((y1 - y0) / CELL)
        nb = n_storeys
        self.n_storeys = n_storeys
        self.grid = Grid(
            origin=np.array([x0, y0], dtype=np.float64),
            floor=np.full((nb, ny, nx), BIG, np.float32),
            ceil=np.full((nb, ny, nx), -BIG, np.float32),
            space=np.full((nb, ny, nx), -1, np.int16),
            kind=np.zeros((nb, ny, nx), np.uint8),
            mat=np.zeros((nb, ny, nx), np.uint8),
        )
        self.spaces: list[Space] = []
        self.clutter: list[Clutter] = []
        # route graph: node -> (pos (3,), place); edges as adjacency lists per node
        self.nodes: dict[str, tuple[np.ndarray, str]] = {}
        self.edges: dict[str, list[str]] = {}
        self.room_nodes: dict[int, list[str]] = {}

    def add_space(
        self,
        category: str,
        polygon: np.ndarray,
        floor_z: float,
        ceil_z: float,
        storey: int,
        name: str,
    ) -> Space:
        s = Space(len(self.spaces), category, polygon, floor_z, ceil_z, storey, name)
        self.spaces.append(s)
        return s

    def paint(
        self,
        band: int,
        rect: tuple[float, float, float, float],
        floor: float,
        ceil: float,
        space: int,
        kind: int = KIND_NORMAL,
    ) -> None:
        rs, cs = self.grid.rect_slices(*rect)
        self.grid.floor[band, rs, cs] = floor
        self.grid.ceil[band, rs, cs] = ceil
        self.grid.space[band, rs, cs] = space
        self.grid.kind[band, rs, cs] = kind

    def set_mat(self, band: int, rect: tuple[float, float, float, float], mat: int) -> None:
        rs, cs = self.grid.rect_slices(*rect)
        solid = self.grid.floor[band, rs, cs] >= BIG / 2
        self.grid.mat[band, rs, cs][solid] = mat

    def node(self, name: str, x: float, y: float, z: float, place: str) -> str:
        self.nodes[name] = (np.array([x, y, z], dtype=np.float64), place)
        self.edges.setdefault(name, [])
        return name

    def link(self, a: str, b: str) -> None:
        self.edges[a].append(b)
        self.edges[b].append(a)
