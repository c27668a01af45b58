"""The simulated building: a deterministic Manhattan floor plan generated from an integer seed.

Layout (world frame: x east, y north, z up, metres; ground floor at z = 0)::

       y ^   north rooms (offices, labs, halls; some L-shaped)      | stairwell | lobby+cabin |
         |   ============ corridor (split into ~10 m segments) ==================== entrance ->
         |   south rooms                                                            street (opt.)
         +------------------------------------------------------------------------------> x

Two storeys (``STOREY_H`` apart) share the corridor, the stairwell and the elevator; the room
partition differs per storey. The stairwell is a switchback: flight A rises north in the west half
to a mid landing, flight B rises south in the east half to the upper landing, above the lower one.
The elevator is a cabin with sliding doors behind a lobby open to the corridor.

Geometry representation (what the renderer traces): a **2.5D grid per storey band**. Band ``k``
covers ``z`` in ``[k H, (k + 1) H)`` (band 0 reaches down to ``-BAND0_BOTTOM``); each square cell
(``CELL`` = 5 cm) holds one floor height and one ceiling height, so walls are solid cells
(``floor = +BIG``), steps are per-cell floor heights, lintels are lower ceilings and a shaft or
stairwell is "open" (``floor = -BIG`` / ``ceiling = +BIG``: the ray continues into the band below
or above). Every wall coordinate is a multiple of ``CELL``, so the grid is exact, not a
voxelisation. The elevator shaft is drawn with the cabin where the camera is (see
:meth:`Building.cabin_floor_z`). Furniture, door leaves and street objects are a list of
rotated boxes and vertical cylinders (:class:`Clutter`), intersected analytically by the
renderer in the cells they cover. Rooms are furnished like the shared real lab image (desks
with monitors and chairs, tables turned at random angles with chairs round them and things on
them, cabinets and shelves, box piles, a bin, plants: 12-70 objects a room, see
:data:`FURNITURE`), corridors have bins, benches, plants, cabinets, radiators, chairs and boxes
along their walls clear of the doors (:func:`_furnish_corridor`). The furniture of every room
and corridor has its own random generator, so furnishing never changes the layout, and it
keeps clear of the door swings and of the walkways the routes use.

Places (``PLACES``): ``corridor``, ``room``, ``door`` (a zone of the opening's width reaching
``DOOR_ZONE`` into both sides), ``stairs`` (the stairwell), ``elevator`` (lobby and cabin;
the lobby's outline takes in the sliding-door opening, so no point between them is placeless),
``outdoor`` (entrance area and street, optional per building).
"""

from __future__ import annotations

import heapq
import logging
import math
from dataclasses import dataclass, field

import numpy as np

from hal.sim import kernels as kern
from hal.sim.constants import (  # noqa: F401 - these names stay importable from hal.sim.world
    CL_CAR,
    CL_CARDBOARD,
    CL_DOOR,
    CL_FABRIC,
    CL_METAL,
    CL_PLANT,
    CL_WOOD,
    KIND_ELEV_DOOR,
    KIND_NORMAL,
    KIND_SHAFT,
    MAT_BRICK,
    MAT_CONCRETE,
    MAT_FRAME,
    MAT_PAINT,
    MAT_STEEL,
    MAT_WINDOW,
    STOREY_H,
)

log = logging.getLogger(__name__)

PLACES = ("corridor", "room", "door", "stairs", "elevator", "outdoor")

#: grid cell size, m (every wall coordinate is a multiple of it)
CELL = 0.05
#: thickness of a floor slab, m
SLAB = 0.2
#: marker for "solid" (floor) / "open" (floor below the band): larger than any coordinate
BIG = 1.0e6
#: height of a doorway (lintel underside) above its floor, m
DOOR_H = 2.1
#: helmet (camera) height above the floor used for the elevator cabin and routes, m
EYE_HEIGHT = 1.75
#: how far a door zone reaches into the spaces on both sides of the opening, m
DOOR_ZONE = 0.6
#: band 0 reaches this far below z = 0 (street level below the pavement)
BAND0_BOTTOM = 10.0
#: interior / exterior wall thickness, m
WALL = 0.15
WALL_EXT = 0.30
#: stairs: riser count per half flight, tread depth, flight and landing sizes, m
RISERS_HALF = 9
TREAD = 0.30
FLIGHT_W = 1.2
MEDIAN_W = 0.2
LANDING = 1.5
#: elevator cabin inner size (square) and its ceiling height, m
CABIN = 1.8
CABIN_H = 2.3


def _snap(v: float) -> float:
    """Round a coordinate to the grid (so walls fall exactly on cell borders)."""
    return round(v / CELL) * CELL


@dataclass
class Space:
    """One place of the building: a floor polygon on one storey.

    Attributes
    ----------
    id : int
        Index in :attr:`Building.spaces`.
    category : str
        One of :data:`PLACES`.
    polygon : (K, 2) float64
        Floor outline, world xy in metres, counter-clockwise.
    floor_z, ceiling_z : float
        Floor and ceiling heights, m (stairs: the lowest floor and the highest ceiling).
    storey : int
        Storey index (0 = ground).
    name : str
        Kind of space: office, lab, hall, corridor, doorway, stairwell, lobby, cabin, entrance,
        street.
    """

    id: int
    category: str
    polygon: np.ndarray
    floor_z: float
    ceiling_z: float
    storey: int
    name: str = ""

    @property
    def bbox(self) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) of the polygon."""
        p = self.polygon
        return (
            float(p[:, 0].min()),
            float(p[:, 1].min()),
            float(p[:, 0].max()),
            float(p[:, 1].max()),
        )

    def contains(self, x: float, y: float) -> bool:
        """True if (x, y) lies inside the polygon or on its border."""
        return _point_in_polygon(self.polygon, x, y)


def _point_in_polygon(poly: np.ndarray, x: float, y: float) -> bool:
    """Even-odd rule; points on an edge count as inside (the polygons are axis-aligned)."""
    n = len(poly)
    inside = False
    for i in range(n):
        x0, y0 = poly[i]
        x1, y1 = poly[(i + 1) % n]
        # on the edge (axis-aligned edges only need a bounding test)
        if (
            min(x0, x1) - 1e-9 <= x <= max(x0, x1) + 1e-9
            and min(y0, y1) - 1e-9 <= y <= max(y0, y1) + 1e-9
            and abs((x1 - x0) * (y - y0) - (y1 - y0) * (x - x0)) < 1e-9
        ):
            return True
        if (y0 > y) != (y1 > y):
            xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
            if x < xc:
                inside = not inside
    return inside


def _rect_poly(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


@dataclass
class Clutter:
    """A piece of furniture or street object: a rotated box or a vertical cylinder.

    Attributes
    ----------
    shape : str
        ``"box"`` (centre, half sizes, yaw) or ``"cylinder"`` (centre, radius in ``half[0]``).
    center : (2,) float64
        Footprint centre, world xy, m.
    half : (2,) float64
        Half sizes along the box's own axes (``half[0]`` = radius of a cylinder), m.
    yaw : float
        Rotation of the box about world z, rad.
    z0, z1 : float
        Bottom and top heights, m.
    material : int
        Texture index (see :mod:`hal.sim.textures`: wood, cardboard, metal, plant, fabric).
    storey : int
        Band the object is stored in.
    """

    shape: str
    center: np.ndarray
    half: np.ndarray
    yaw: float
    z0: float
    z1: float
    material: int
    storey: int

    def corners(self) -> np.ndarray:
        """(4, 2) footprint corners of a box, world xy, counter-clockwise."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        hx, hy = self.half
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + self.center


@dataclass
class Grid:
    """The 2.5D grids of all storey bands (arrays shaped (n_bands, ny, nx), row = y, column = x).

    Attributes
    ----------
    origin : (2,) float64
        World xy of the corner of cell (0, 0), m.
    floor, ceil : float32
        Floor / ceiling heights per cell, m; ``+BIG`` floor = solid, ``-BIG`` floor = open below,
        ``+BIG`` ceiling = open above.
    space : int16
        Index of the space a cell belongs to (-1 for solid cells).
    kind : uint8
        ``KIND_*`` per cell.
    mat : uint8
        ``MAT_*`` of solid cells.
    rect_id, rects, rect_fc, rect_kind, rect_obj
        The split of every band into rectangles of identical cells that the ray marcher steps
        through (see :mod:`hal.sim.kernels`).
    band_z : (n_bands + 1,) float64
        Band borders; band k spans ``[band_z[k], band_z[k + 1])``.
    """

    origin: np.ndarray
    floor: np.ndarray
    ceil: np.ndarray
    space: np.ndarray
    kind: np.ndarray
    mat: np.ndarray
    rect_id: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 0), np.int32))
    rects: np.ndarray = field(default_factory=lambda: np.zeros((0, 5), np.int32))
    rect_fc: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    rect_kind: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint8))
    rect_obj: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int32))
    band_z: np.ndarray = field(default_factory=lambda: np.zeros(0))
    obj_start: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    obj_list: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.floor.shape  # type: ignore[return-value]

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """(row, column) of the cell holding world (x, y) (may lie outside the grid)."""
        return (
            int(math.floor((y - self.origin[1]) / CELL)),
            int(math.floor((x - self.origin[0]) / CELL)),
        )

    def rect_slices(self, x0: float, y0: float, x1: float, y1: float) -> tuple[slice, slice]:
        """Row and column slices of the cells inside the world rectangle (grid-aligned)."""
        c0 = round((x0 - self.origin[0]) / CELL)
        c1 = round((x1 - self.origin[0]) / CELL)
        r0 = round((y0 - self.origin[1]) / CELL)
        r1 = round((y1 - self.origin[1]) / CELL)
        return slice(r0, r1), slice(c0, c1)


@dataclass
class Waypoint:
    """A point of a route, on the floor.

    Attributes
    ----------
    position : (3,) float64
        World position on the floor (z = floor height there), m.
    place : str
        Category of the place at the waypoint.
    action : str
        How the wearer gets here from the previous waypoint: ``"walk"``; ``"ride"`` (elevator
        between storeys, same xy); ``"stop"`` (stand still here for ``duration`` seconds; the
        position repeats the previous one).
    duration : float
        Seconds of a ``"stop"``; 0 otherwise.
    """

    position: np.ndarray
    place: str
    action: str = "walk"
    duration: float = 0.0


@dataclass
class Stairwell:
    """Where the stairs are (all storeys share it). Rectangles are (x0, y0, x1, y1), world m."""

    rect: tuple[float, float, float, float]
    door_x: tuple[float, float]
    rise: float


@dataclass
class Elevator:
    """The elevator: cabin interior, lobby and sliding-door opening (world rectangles)."""

    cabin: tuple[float, float, float, float]
    lobby: tuple[float, float, float, float]
    door: tuple[float, float, float, float]


class Building:
    """A generated building (use :func:`generate_building`).

    Attributes
    ----------
    seed : int
        The seed it was generated from.
    spaces : list of Space
        Every place; ``spaces[i].id == i``.
    n_storeys : int
    grid : Grid
        The traced geometry.
    clutter : list of Clutter
    stairwell : Stairwell
    elevator : Elevator
    has_outdoor : bool
    """

    def __init__(
        self,
        seed: int,
        spaces: list[Space],
        n_storeys: int,
        grid: Grid,
        clutter: list[Clutter],
        stairwell: Stairwell,
        elevator: Elevator,
        has_outdoor: bool,
        route_graph: dict,
    ) -> None:
        self.seed = seed
        self.spaces = spaces
        self.n_storeys = n_storeys
        self.grid = grid
        self.clutter = clutter
        self.stairwell = stairwell
        self.elevator = elevator
        self.has_outdoor = has_outdoor
        self._graph = route_graph

    def __repr__(self) -> str:
        counts = {c: sum(s.category == c for s in self.spaces) for c in PLACES}
        return f"Building(seed={self.seed}, storeys={self.n_storeys}, spaces={counts})"

    # ------------------------------------------------------------------ queries
    def band_of_z(self, z: float) -> int:
        """Index of the storey band holding height ``z`` (clamped to the existing bands)."""
        k = int(math.floor(z / STOREY_H))
        return min(max(k, 0), self.n_storeys - 1)

    def in_cabin(self, x: float, y: float) -> bool:
        """True if (x, y) lies inside the elevator cabin's footprint."""
        x0, y0, x1, y1 = self.elevator.cabin
        return x0 <= x < x1 and y0 <= y < y1

    def cabin_floor_z(self, p: np.ndarray) -> float:
        """Floor of the elevator cabin for a helmet at ``p`` inside it, m.

        The cabin carries the wearer, so its floor is ``EYE_HEIGHT`` below the helmet, snapped to
        a storey floor within 0.25 m (standing at a storey: doors open) and clamped to the shaft.
        """
        zf = float(p[2]) - EYE_HEIGHT
        k = round(zf / STOREY_H)
        if abs(zf - k * STOREY_H) < 0.25:
            zf = k * STOREY_H
        return min(max(zf, 0.0), (self.n_storeys - 1) * STOREY_H)

    def cabin_at_storey(self, p: np.ndarray) -> int:
        """Storey where the cabin stands with its doors open, or -1 while it rides."""
        if self.in_cabin(float(p[0]), float(p[1])):
            zf = self.cabin_floor_z(p)
            k = round(zf / STOREY_H)
            return k if abs(zf - k * STOREY_H) < 1e-9 else -1
        fz = self.floor_z_at(p)
        return self.storey_of_z(fz) if math.isfinite(fz) else self.band_of_z(float(p[2]))

    def storey_of_z(self, floor_z: float) -> int:
        """Storey of a floor height (a step just below the next storey belongs to this one)."""
        if not math.isfinite(floor_z):
            raise ValueError(f"floor height must be finite, got {floor_z}")
        k = int(math.floor((floor_z + 0.05) / STOREY_H))
        return min(max(k, 0), self.n_storeys - 1)

    def floor_z_at(self, p: np.ndarray) -> float:
        """Height of the floor under the helmet at ``p`` (x, y, z), m.

        On stairs it is the step under the helmet; in the elevator the cabin floor; ``nan``
        outside the building's grid or inside a wall.
        """
        x, y, z = float(p[0]), float(p[1]), float(p[2])
        if self.in_cabin(x, y):
            return self.cabin_floor_z(p)
        g = self.grid
        r, c = g.cell_of(x, y)
        nb, ny, nx = g.shape
        if not (0 <= r < ny and 0 <= c < nx):
            return math.nan
        k = self.band_of_z(z)
        while k >= 0:
            f = float(g.floor[k, r, c])
            if f <= -BIG / 2:  # open: look in the band below
                k -= 1
                continue
            if f >= BIG / 2:
                return math.nan
            return f
        return math.nan

    def space_at(self, p: np.ndarray) -> Space | None:
        """The space holding the helmet at ``p`` (door zones win over the spaces they overlap)."""
        fz = self.floor_z_at(p)
        if math.isnan(fz):
            storey = self.band_of_z(float(p[2]) - EYE_HEIGHT)
        else:
            storey = self.storey_of_z(fz)
        x, y = float(p[0]), float(p[1])
        best = None
        for s in self.spaces:
            if s.storey != storey or not s.contains(x, y):
                continue
            if s.category == "door":
                return s
            if best is None:
                best = s
        return best

    def place_at(self, p: np.ndarray) -> str:
        """Place category at the helmet position ``p``; ``"outdoor"`` outside every space."""
        s = self.space_at(p)
        return s.category if s is not None else "outdoor"

    # ------------------------------------------------------------------ routes
    def plan_route(self, seed: int) -> list[Waypoint]:
        """A survey walk through the building that visits every place category present.

        On every storey it visits, the wearer walks the corridor from end to end and back
        (turning on the spot at the far end), entering one room per end-to-end traversal (a
        few rooms, not every room) with a short stop in it. The tour starts in a ground-floor
        room or on the street, covers the ground storey, goes up by the elevator or the stairs
        (by ``seed``), covers the upper storey, comes down the other way, covers the ground
        storey again and ends in a room or out on the street. So the stairs are taken once and
        the elevator once, and a building with a street always has its street on the route.
        See :data:`ROUTE_ROOM_STOP`, :data:`ROUTE_TURN_STOP` for the stop durations and
        :mod:`hal.sim.walk` for the speeds; together they give corridor-dominated place
        proportions like the LIS paper's sequences (corridor 61-70 %, elevator 2-4 %).

        Parameters
        ----------
        seed
            Chooses the rooms, the way up, the start and end and the stop durations
            (deterministic).

        Returns
        -------
        list of Waypoint
        """
        return _plan_route(self, np.random.default_rng([self.seed, seed, 7]))


# ====================================================================== generator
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


def _door_leaf(
    b: _Builder,
    hinge: tuple[float, float],
    along: float,
    into: float,
    width: float,
    z0: float,
    angle: float,
    storey: int,
) -> None:
    """An open door leaf: a thin box turned ``angle`` rad from the wall about its hinge.

    ``along`` (+-1) is the direction from the hinge to the far jamb along x, ``into`` (+-1) the
    y direction into the room it opens into.
    """
    # direction of the leaf from the hinge: closed = along x, open = turning towards the room
    dx = along * math.cos(angle)
    dy = into * math.sin(angle)
    cx = hinge[0] + dx * width / 2
    cy = hinge[1] + dy * width / 2
    yaw = math.atan2(dy, dx)
    b.clutter.append(
        Clutter(
            "box",
            np.array([cx, cy]),
            np.array([width / 2, 0.02]),
            yaw,
            z0,
            z0 + DOOR_H - 0.03,
            CL_DOOR,
            storey,
        )
    )


class _Furnisher:
    """Places the furniture of one room (or the pieces along one corridor) without overlaps.

    Every piece claims an axis-aligned rectangle of floor (``claimed``) before it is added, so
    pieces never interpenetrate and the rectangles given as ``keep_clear`` (the door swing, the
    walkway from the door to the room's centre where the route goes) stay empty.
    """

    def __init__(
        self,
        b: _Builder,
        rng: np.random.Generator,
        rect: tuple[float, float, float, float],
        z0: float,
        storey: int,
        keep_clear: list[tuple[float, float, float, float]],
    ) -> None:
        self.b = b
        self.rng = rng
        self.rect = rect
        self.z0 = z0
        self.storey = storey
        self.claimed = list(keep_clear)

    def free(self, box: tuple[float, float, float, float], inset: float = 0.05) -> bool:
        """True if ``box`` lies inside the room (``inset`` from its walls) and touches no claim."""
        x0, y0, x1, y1 = self.rect
        bx0, by0, bx1, by1 = box
        if bx0 < x0 + inset or bx1 > x1 - inset or by0 < y0 + inset or by1 > y1 - inset:
            return False
        return not any(
            bx1 > kx0 and bx0 < kx1 and by1 > ky0 and by0 < ky1
            for kx0, ky0, kx1, ky1 in self.claimed
        )

    def spot(self, r: float, tries: int = 25) -> np.ndarray | None:
        """A random free centre for a piece within radius ``r``; claims its square."""
        x0, y0, x1, y1 = self.rect
        if x1 - x0 <= 2 * r + 0.1 or y1 - y0 <= 2 * r + 0.1:
            return None
        for _ in range(tries):
            cx = float(self.rng.uniform(x0 + r + 0.05, x1 - r - 0.05))
            cy = float(self.rng.uniform(y0 + r + 0.05, y1 - r - 0.05))
            box = (cx - r, cy - r, cx + r, cy + r)
            if self.free(box):
                self.claimed.append(box)
                return np.array([cx, cy])
        return None

    def add(self, shape: str, c, half, yaw: float, z0: float, z1: float, mat: int) -> None:
        """One clutter object (heights relative to the room's floor)."""
        self.b.clutter.append(
            Clutter(
                shape,
                np.asarray(c, dtype=np.float64).copy(),
                np.asarray(half, dtype=np.float64),
                float(yaw),
                self.z0 + z0,
                self.z0 + z1,
                mat,
                self.storey,
            )
        )

    @staticmethod
    def local(c: np.ndarray, yaw: float, lx: float, ly: float) -> np.ndarray:
        """World xy of the point (lx, ly) in the frame of a piece at ``c`` turned ``yaw``."""
        cs, sn = math.cos(yaw), math.sin(yaw)
        return c + np.array([cs * lx - sn * ly, sn * lx + cs * ly])

    # ------------------------------------------------------------------ pieces
    def table(self, c: np.ndarray, w: float, d: float, yaw: float, h: float = 0.74) -> None:
        """A table top on four legs, ``w`` x ``d`` m, ``h`` m high."""
        self.add("box", c, (w / 2, d / 2), yaw, h - 0.04, h, CL_WOOD)
        for sx in (-1, 1):
            for sy in (-1, 1):
                p = self.local(c, yaw, sx * (w / 2 - 0.06), sy * (d / 2 - 0.06))
                self.add("box", p, (0.025, 0.025), yaw, 0.0, h - 0.04, CL_METAL)

    def chair(self, c: np.ndarray, yaw: float) -> None:
        """An office chair (seat, back, central column) facing along ``yaw`` + 90 degrees: its
        back is on the local -y side."""
        self.add("box", c, (0.23, 0.23), yaw, 0.42, 0.48, CL_FABRIC)
        self.add("box", self.local(c, yaw, 0.0, -0.21), (0.22, 0.025), yaw, 0.48, 0.95, CL_FABRIC)
        self.add("cylinder", c, (0.03, 0.03), 0.0, 0.0, 0.42, CL_METAL)

    def items_on(self, c: np.ndarray, w: float, d: float, yaw: float, top: float, n: int) -> None:
        """``n`` things lying on a table top (books, binders, boxes, equipment), each turned by
        its own angle: short non-aligned edges like the real lab images' table tops."""
        for _ in range(n):
            hx = float(self.rng.uniform(0.08, 0.22))
            hy = float(self.rng.uniform(0.06, min(0.18, d / 2 - 0.08)))
            lx = float(self.rng.uniform(-(w / 2 - hx - 0.05), w / 2 - hx - 0.05))
            ly = float(self.rng.uniform(-(d / 2 - hy - 0.05), d / 2 - hy - 0.05))
            mat = int(self.rng.choice([CL_CARDBOARD, CL_METAL, CL_FABRIC, CL_WOOD]))
            self.add(
                "box",
                self.local(c, yaw, lx, ly),
                (hx, hy),
                yaw + float(self.rng.uniform(-0.8, 0.8)),
                top,
                top + float(self.rng.uniform(0.03, 0.35)),
                mat,
            )

    def table_group(self, w: float, d: float, n_chairs: int, n_items: int) -> bool:
        """A table turned by a random angle with chairs along its long sides and things on it."""
        yaw = float(self.rng.uniform(-0.6, 0.6))
        reach = d / 2 + (0.65 if n_chairs else 0.1)
        c = self.spot(math.hypot(w / 2 + (0.3 if n_chairs else 0.0), reach) + 0.05)
        if c is None:
            return False
        self.table(c, w, d, yaw)
        self.items_on(c, w, d, yaw, 0.74, n_items)
        slots = [(sx * w / 4, sy) for sy in (-1, 1) for sx in (-1, 1)]
        order = self.rng.permutation(len(slots))
        for i in order[:n_chairs]:
            lx, sy = slots[i]
            p = self.local(c, yaw, lx + float(self.rng.uniform(-0.1, 0.1)), sy * (d / 2 + 0.3))
            # the chair faces the table (its back away from it), pushed back at an angle
            face = yaw + (0.0 if sy < 0 else math.pi)
            self.chair(p, face + float(self.rng.uniform(-0.5, 0.5)))
        return True

    def box_pile(self) -> None:
        """A cardboard box on the floor, sometimes a smaller one on top turned differently."""
        s = float(self.rng.uniform(0.25, 0.55))
        c = self.spot(s * 0.75 + 0.05)
        if c is None:
            return
        yaw = float(self.rng.uniform(0, math.pi))
        h = float(self.rng.uniform(0.25, 0.55))
        self.add("box", c, (s / 2, s * 0.35), yaw, 0.0, h, CL_CARDBOARD)
        if self.rng.random() < 0.4:
            s2 = s * float(self.rng.uniform(0.5, 0.8))
            self.add(
                "box",
                c,
                (s2 / 2, s2 * 0.35),
                yaw + float(self.rng.uniform(-0.6, 0.6)),
                h,
                h + float(self.rng.uniform(0.15, 0.35)),
                CL_CARDBOARD,
            )

    def plant(self, c: np.ndarray, pot: float = 0.18, crown: float = 0.32) -> None:
        """A potted plant: pot and foliage as two vertical cylinders."""
        self.add("cylinder", c, (pot, pot), 0.0, 0.0, 0.4, CL_CARDBOARD)
        top = float(self.rng.uniform(0.9, 1.5))
        self.add("cylinder", c, (crown, crown), 0.0, 0.4, top, CL_PLANT)

    def against_wall(self, width: float, depth: float, wall: str) -> np.ndarray | None:
        """Centre of a free ``width`` x ``depth`` spot against ``wall`` (north, south, east,
        west); claims it."""
        x0, y0, x1, y1 = self.rect
        for _ in range(15):
            if wall in ("north", "south"):
                if x1 - x0 < width + 0.2:
                    return None
                cx = float(self.rng.uniform(x0 + width / 2 + 0.06, x1 - width / 2 - 0.06))
                cy = (y1 - depth / 2 - 0.06) if wall == "north" else (y0 + depth / 2 + 0.06)
                box = (cx - width / 2, cy - depth / 2, cx + width / 2, cy + depth / 2)
            else:
                if y1 - y0 < width + 0.2:
                    return None
                cy = float(self.rng.uniform(y0 + width / 2 + 0.06, y1 - width / 2 - 0.06))
                cx = (x1 - depth / 2 - 0.06) if wall == "east" else (x0 + depth / 2 + 0.06)
                box = (cx - depth / 2, cy - width / 2, cx + depth / 2, cy + width / 2)
            if self.free(box, inset=0.0):
                self.claimed.append(box)
                return np.array([cx, cy])
        return None


#: pieces of furniture per room kind: (tables, chairs per table, things per table, desks,
#: floor box piles, loose chairs, wall cabinets and shelves); ranges are [lo, hi] inclusive.
#: Offices: 1-3 desks with a chair each and a meeting table; labs: benches with equipment,
#: boxes and cabinets all round (the shared lab image: tables, chairs, cabinets, boxes); halls:
#: a large table and rows of chairs.
FURNITURE = {
    "office": {
        "tables": (1, 1),
        "chairs": (1, 3),
        "items": (1, 3),
        "desks": (1, 3),
        "boxes": (1, 3),
        "loose": (0, 1),
        "cabinets": (1, 2),
    },
    "lab": {
        "tables": (2, 3),
        "chairs": (1, 3),
        "items": (2, 4),
        "desks": (1, 3),
        "boxes": (2, 5),
        "loose": (1, 2),
        "cabinets": (2, 3),
    },
    "hall": {
        "tables": (1, 2),
        "chairs": (2, 4),
        "items": (0, 2),
        "desks": (0, 1),
        "boxes": (1, 3),
        "loose": (2, 4),
        "cabinets": (1, 2),
    },
}


def _furnish_room(
    b: _Builder,
    rng: np.random.Generator,
    rect: tuple[float, float, float, float],
    z0: float,
    storey: int,
    kind: str,
    keep_clear: list[tuple[float, float, float, float]],
    far_side: str = "north",
) -> None:
    """Desks, tables with chairs and things on them, cabinets, shelves, boxes, a bin, plants.

    The amounts per room kind are in :data:`FURNITURE`. Tables, chairs, the things on the
    tables and the boxes are turned by random angles (the non-aligned lines of the scene);
    cabinets, shelves and desks stand square against the walls (the aligned ones).
    ``far_side`` names the wall opposite the door, where the desks stand; ``keep_clear``
    (the door swing and the walkway to the room's centre) stays empty.
    """
    f = _Furnisher(b, rng, rect, z0, storey, keep_clear)
    spec = FURNITURE[kind]

    def count(key: str) -> int:
        lo, hi = spec[key]
        return int(rng.integers(lo, hi + 1))

    # desks against the far wall, each with a monitor, a keyboard and a chair turned to it
    far_top = far_side == "north"
    toward = -1.0 if far_top else 1.0  # from the far wall into the room
    for _ in range(count("desks")):
        dw = float(rng.uniform(1.2, 1.6))
        c = f.against_wall(dw, 0.72, far_side)
        if c is None:
            break
        # the chair in front of the desk stays within the room's free floor
        chair_c = c + np.array([float(rng.uniform(-0.3, 0.3)), toward * 0.75])
        chair_box = (chair_c[0] - 0.33, chair_c[1] - 0.33, chair_c[0] + 0.33, chair_c[1] + 0.33)
        f.add("box", c, (dw / 2, 0.35), 0.0, 0.71, 0.75, CL_WOOD)
        for sx in (-1, 1):
            f.add("box", c + [sx * (dw / 2 - 0.03), 0.0], (0.02, 0.33), 0.0, 0.0, 0.71, CL_WOOD)
        f.add(
            "box",
            c + [float(rng.uniform(-0.2, 0.2)), -toward * 0.15],
            (0.26, 0.03),
            float(rng.uniform(-0.25, 0.25)),
            0.9,
            1.22,
            CL_METAL,
        )
        f.add("box", c + [0.0, -toward * 0.15], (0.04, 0.04), 0.0, 0.75, 0.9, CL_METAL)
        f.add(
            "box",
            c + [float(rng.uniform(-0.15, 0.15)), toward * 0.12],
            (0.22, 0.07),
            float(rng.uniform(-0.3, 0.3)),
            0.75,
            0.78,
            CL_METAL,
        )
        if rng.random() < 0.6:  # a box, binder or printer at the end of the desk
            f.items_on(c + [toward * 0.0, 0.0], dw, 0.7, 0.0, 0.75, 1)
        if f.free(chair_box):
            f.claimed.append(chair_box)
            yaw = float(rng.uniform(-0.8, 0.8)) + (0.0 if far_top else math.pi)
            f.chair(chair_c, yaw)
    # tables turned by random angles, with chairs round them and things on them
    for _ in range(count("tables")):
        w, d = float(rng.uniform(1.0, 1.8)), float(rng.uniform(0.6, 0.9))
        if not f.table_group(w, d, count("chairs"), count("items")):
            f.table_group(w * 0.75, d, 0, count("items"))  # a smaller one without chairs
    # cabinets and shelf units square against the side walls and the far wall
    walls = ["east", "west", far_side]
    for _ in range(count("cabinets")):
        wall = walls[int(rng.integers(len(walls)))]
        cw, cd = float(rng.uniform(0.8, 1.6)), float(rng.uniform(0.35, 0.5))
        c = f.against_wall(cw, cd, wall)
        if c is None:
            continue
        half = (cw / 2, cd / 2) if wall in ("north", "south") else (cd / 2, cw / 2)
        mat = CL_WOOD if rng.random() < 0.5 else CL_METAL
        f.add("box", c, half, 0.0, 0.0, float(rng.uniform(0.9, 2.0)), mat)
    for _ in range(count("boxes")):
        f.box_pile()
    # chairs left anywhere, turned any way
    for _ in range(count("loose")):
        c = f.spot(0.36)
        if c is not None:
            f.chair(c, float(rng.uniform(0, 2 * math.pi)))
    # a waste bin and (often) a plant
    c = f.spot(0.2)
    if c is not None:
        r = float(rng.uniform(0.13, 0.18))
        f.add("cylinder", c, (r, r), 0.0, 0.0, float(rng.uniform(0.35, 0.5)), CL_METAL)
    if rng.random() < 0.7:
        c = f.spot(0.35)
        if c is not None:
            f.plant(c)


#: corridor clutter: one piece every CORRIDOR_PIECE_GAP m of wall on average (both walls), kept
#: CORRIDOR_DOOR_CLEAR m from the jambs of the doors on the same wall and no deeper than
#: CORRIDOR_DEPTH_MAX m from the wall (a chair's depth) nor closer than 0.3 m to the centre line,
#: so the walk along the corridor's centre line and into the doors passes them with room to spare
CORRIDOR_PIECE_GAP = (2.0, 5.0)
CORRIDOR_DOOR_CLEAR = 0.7
CORRIDOR_DEPTH_MAX = 0.62


def _furnish_corridor(
    b: _Builder,
    rng: np.random.Generator,
    rect: tuple[float, float, float, float],
    z0: float,
    storey: int,
    doors: list[tuple[float, float, str]],
) -> None:
    """Waste bins, benches, plants, cabinets, radiators, a stray chair or a pile of boxes along
    both walls of a corridor.

    ``rect`` is (x0, y0, x1, y1): the stretch of corridor that may be furnished (its ends are
    left free for the turn there) between its south (``y0``) and north (``y1``) walls;
    ``doors`` lists the openings (x0, x1, side) that stay clear.
    """
    x0, y0, x1, y1 = rect
    width = y1 - y0
    depth_max = min(CORRIDOR_DEPTH_MAX, width / 2 - 0.3)
    f = _Furnisher(b, rng, (x0, y0, x1, y1), z0, storey, [])
    for side in ("north", "south"):
        wall_y = y1 if side == "north" else y0
        inward = -1.0 if side == "north" else 1.0
        x = x0 + float(rng.uniform(0.0, CORRIDOR_PIECE_GAP[1]))
        while x < x1:
            kind = str(
                rng.choice(
                    ["bin", "bench", "plant", "cabinet", "radiator", "chair", "boxes"],
                    p=[0.2, 0.15, 0.15, 0.15, 0.15, 0.1, 0.1],
                )
            )
            half_len = {"bench": 0.75, "cabinet": 0.5, "radiator": 0.6}.get(kind, 0.35)
            gap = float(rng.uniform(*CORRIDOR_PIECE_GAP))
            clear = all(
                x + half_len < dx0 - CORRIDOR_DOOR_CLEAR or x - half_len > dx1 + CORRIDOR_DOOR_CLEAR
                for dx0, dx1, dside in doors
                if dside == side
            )
            if not clear or x + half_len > x1 or x - half_len < x0:
                x += gap
                continue

            def at(d: float, x: float = x, wall_y: float = wall_y, inward: float = inward):
                """The point ``d`` m out from the wall at ``x``."""
                return np.array([x, wall_y + inward * d])

            if kind == "bin":
                r = 0.18
                f.add("cylinder", at(0.04 + r), (r, r), 0.0, 0.0, 0.62, CL_METAL)
            elif kind == "bench":
                f.add("box", at(0.22), (0.7, 0.18), 0.0, 0.4, 0.46, CL_WOOD)
                for sx in (-0.6, 0.6):
                    f.add("box", at(0.22) + [sx, 0.0], (0.03, 0.16), 0.0, 0.0, 0.4, CL_METAL)
            elif kind == "plant":
                f.plant(at(0.28), pot=0.15, crown=min(0.25, depth_max - 0.28))
            elif kind == "cabinet":  # a locker or a display case
                d = min(0.45, depth_max)
                h = float(rng.uniform(1.0, 1.9))
                f.add("box", at(d / 2 + 0.01), (0.5, d / 2), 0.0, 0.0, h, CL_METAL)
            elif kind == "radiator":
                f.add("box", at(0.07), (0.6, 0.05), 0.0, 0.15, 0.75, CL_METAL)
            elif kind == "chair":  # a chair put against the wall, not quite square to it
                turn = float(rng.uniform(-0.3, 0.3))
                reach = 0.235 * (math.cos(turn) + abs(math.sin(turn)))
                if 0.03 + 2 * reach > depth_max:  # a narrow corridor: square to the wall
                    turn, reach = 0.0, 0.235
                face = (0.0 if side == "south" else math.pi) + turn
                f.chair(at(0.03 + reach), face)
            else:  # boxes put out in the corridor, not square to the wall
                s = float(rng.uniform(0.3, 0.45))
                yaw = float(rng.uniform(-0.35, 0.35))
                d = s * 0.35 * math.cos(yaw) + s / 2 * abs(math.sin(yaw))
                f.add("box", at(d + 0.03), (s / 2, s * 0.35), yaw, 0.0, 0.4, CL_CARDBOARD)
                if rng.random() < 0.5:
                    f.add(
                        "box",
                        at(d + 0.03),
                        (s * 0.35, s * 0.25),
                        yaw + float(rng.uniform(-0.5, 0.5)),
                        0.4,
                        0.4 + float(rng.uniform(0.15, 0.3)),
                        CL_CARDBOARD,
                    )
            x += gap + half_len


def generate_building(seed: int) -> Building:
    """Generate the building of ``seed`` (same seed, identical building).

    Parameters
    ----------
    seed
        Any integer.

    Returns
    -------
    Building
    """
    rng = np.random.default_rng([int(seed), 20261213])
    n_storeys = 2
    H = STOREY_H
    wc = float(rng.choice([1.8, 2.0, 2.2, 2.4]))
    Lx = _snap(rng.uniform(28.0, 42.0))
    ds = _snap(rng.uniform(4.0, 6.0))
    dn = _snap(rng.uniform(5.6, 7.0))
    has_outdoor = bool(rng.random() < 0.6)
    street_w = _snap(rng.uniform(12.0, 16.0)) if has_outdoor else 0.0

    ys0 = 0.0  # south rooms y range [0, ds]
    yc0 = ds + WALL  # corridor
    yc1 = yc0 + wc
    yn0 = yc1 + WALL  # north rooms
    yn1 = yn0 + dn
    yc = (yc0 + yc1) / 2
    margin = 1.0
    gx0, gy0 = -WALL_EXT - margin, ys0 - WALL_EXT - margin - (6.0 if has_outdoor else 0.0)
    gx1 = Lx + WALL_EXT + margin + street_w
    gy1 = yn1 + WALL_EXT + margin + (6.0 if has_outdoor else 0.0)
    b = _Builder(n_storeys, _snap(gx0), _snap(gy0), _snap(gx1), _snap(gy1))
    g = b.grid

    # fixed parts: stairwell at the west end north, elevator lobby + cabin beside it
    st_w = 2 * FLIGHT_W + MEDIAN_W
    st_len = 2 * LANDING + (RISERS_HALF - 1) * TREAD
    sx0, sy0 = 0.0, yn0
    sx1, sy1 = sx0 + st_w, sy0 + st_len
    rise = H / 2 / RISERS_HALF
    lob_x0 = sx1 + WALL
    lob_x1 = lob_x0 + 2.0
    lob_y1 = yn0 + 1.6
    cab_x0 = lob_x0 + 0.1
    cab_x1 = cab_x0 + CABIN
    cab_y0 = lob_y1 + WALL
    cab_y1 = cab_y0 + CABIN
    edoor = (cab_x0 + 0.4, lob_y1, cab_x1 - 0.4, cab_y0)
    rooms_x0_north = lob_x1 + WALL
    stair_door = (sx0 + 0.3, sx0 + 0.3 + 1.0)

    nseg = max(1, round(Lx / 10.0))
    seg_x = [_snap(Lx * i / nseg) for i in range(nseg + 1)]

    # door openings per storey: (x0, x1, side) of every room door, kept clear of corridor clutter
    door_spans: dict[int, list[tuple[float, float, str]]] = {k: [] for k in range(n_storeys)}
    for k in range(n_storeys):
        z = k * H
        # ---- corridor segments
        seg_ids = []
        for i in range(nseg):
            r = (seg_x[i], yc0, seg_x[i + 1], yc1)
            s = b.add_space("corridor", _rect_poly(*r), z, z + 2.5, k, "corridor")
            b.paint(k, r, z, z + 2.5, s.id)
            seg_ids.append(s.id)
        # corridor route nodes at every x of interest, linked in order later
        cor_x: list[float] = [0.6, Lx - 0.6]

        # ---- stairwell (band k holds the flights from storey k to k + 1)
        stair_poly = (
            _rect_poly(sx0, sy0, sx1, sy1) if k == 0 else _rect_poly(sx0, sy0, sx1, sy0 + LANDING)
        )
        st = b.add_space("stairs", stair_poly, z, (n_storeys - 1) * H + 2.8, k, "stairwell")
        top = k == n_storeys - 1
        land = (sx0, sy0, sx1, sy0 + LANDING)
        b.paint(k, land, z, (z + 2.8) if top else (z + H - SLAB), st.id)
        if not top:
            fa_x = (sx0, sx0 + FLIGHT_W)
            fb_x = (sx1 - FLIGHT_W, sx1)
            for i in range(RISERS_HALF - 1):
                ty0 = sy0 + LANDING + i * TREAD
                fa = z + (i + 1) * rise
                fb = z + H / 2 + (RISERS_HALF - 1 - i) * rise
                b.paint(k, (fa_x[0], ty0, fa_x[1], ty0 + TREAD), fa, BIG, st.id)
                b.paint(k, (fb_x[0], ty0, fb_x[1], ty0 + TREAD), fb, BIG, st.id)
                # median parapet between the flights, 0.9 m above the higher tread
                par = max(fa, fb) + 0.9
                b.paint(k, (fa_x[1], ty0, fb_x[0], ty0 + TREAD), min(par, BIG), BIG, st.id)
                b.set_mat(k, (fa_x[1], ty0, fb_x[0], ty0 + TREAD), MAT_CONCRETE)
                if par > (k + 1) * H:  # the parapet reaches into the band above
                    b.paint(
                        k + 1, (fa_x[1], ty0, fb_x[0], ty0 + TREAD), par, (k + 1) * H + 2.8, st.id
                    )
            mid = (sx0, sy1 - LANDING, sx1, sy1)
            b.paint(k, mid, z + H / 2, BIG, st.id)
        if k > 0:
            # band above the flights: open down to them; rail at the landing over flight A
            zb = k * H
            for i in range(RISERS_HALF - 1):
                ty0 = sy0 + LANDING + i * TREAD
                for xa, xb in ((sx0, sx0 + FLIGHT_W), (sx1 - FLIGHT_W, sx1)):
                    b.paint(k, (xa, ty0, xb, ty0 + TREAD), -BIG, zb + 2.8, st.id)
            b.paint(k, (sx0, sy1 - LANDING, sx1, sy1), -BIG, zb + 2.8, st.id)
            rs, cs = g.rect_slices(sx0 + FLIGHT_W, sy0 + LANDING, sx1 - FLIGHT_W, sy1 - LANDING)
            med_f = g.floor[k, rs, cs]
            solid = med_f >= BIG / 2
            med_f[solid] = -BIG
            g.ceil[k, rs, cs][solid] = zb + 2.8
            g.space[k, rs, cs][solid] = st.id
            b.paint(
                k,
                (sx0, sy0 + LANDING - 0.1, sx0 + FLIGHT_W, sy0 + LANDING),
                zb + 0.9,
                zb + 2.8,
                st.id,
            )
        # stair door from the corridor to the landing
        dz = _add_door(b, k, (stair_door[0], yc1, stair_door[1], yn0), z, "y+")
        cor_x.append(sum(stair_door) / 2)
        dname = f"s{k}"
        b.node(f"{dname}_land", sum(stair_door) / 2, sy0 + 0.9, z, "stairs")
        b.node(f"{dname}_door", sum(stair_door) / 2, (yc1 + yn0) / 2, z, "door")
        b.link(f"{dname}_door", f"{dname}_land")
        b.node(f"c{k}_{sum(stair_door) / 2:.2f}", sum(stair_door) / 2, yc, z, "corridor")
        b.link(f"c{k}_{sum(stair_door) / 2:.2f}", f"{dname}_door")
        del dz

        # ---- elevator lobby (open to the corridor) and cabin behind sliding doors
        # the lobby's outline takes in the sliding-door opening up to the cabin
        lob_poly = np.array(
            [
                [lob_x0, yc1],
                [lob_x1, yc1],
                [lob_x1, lob_y1],
                [edoor[2], lob_y1],
                [edoor[2], cab_y0],
                [edoor[0], cab_y0],
                [edoor[0], lob_y1],
                [lob_x0, lob_y1],
            ],
            dtype=np.float64,
        )
        lob = b.add_space("elevator", lob_poly, z, z + 2.5, k, "lobby")
        b.paint(k, (lob_x0, yc1, lob_x1, lob_y1), z, z + 2.5, lob.id)
        cab = b.add_space(
            "elevator", _rect_poly(cab_x0, cab_y0, cab_x1, cab_y1), z, z + CABIN_H, k, "cabin"
        )
        b.paint(k, (cab_x0, cab_y0, cab_x1, cab_y1), -BIG, BIG, cab.id, KIND_SHAFT)
        b.paint(k, edoor, z, z + DOOR_H, cab.id, KIND_ELEV_DOOR)
        b.set_mat(k, (edoor[0] - 0.1, edoor[1], edoor[2] + 0.1, edoor[3]), MAT_STEEL)
        ex = (lob_x0 + lob_x1) / 2
        cor_x.append(ex)
        b.node(f"e{k}_lobby", ex, (yc1 + lob_y1) / 2, z, "elevator")
        b.node(f"e{k}_cabin", (cab_x0 + cab_x1) / 2, (cab_y0 + cab_y1) / 2, z, "elevator")
        b.link(f"e{k}_lobby", f"e{k}_cabin")
        b.node(f"c{k}_{ex:.2f}", ex, yc, z, "corridor")
        b.link(f"c{k}_{ex:.2f}", f"e{k}_lobby")

        # ---- rooms on both sides
        for side in ("north", "south"):
            xs = rooms_x0_north if side == "north" else 0.0
            ry0, ry1 = (yn0, yn1) if side == "north" else (ys0, ds)
            xpos = xs
            while Lx - xpos > 2.5:
                kind = str(
                    rng.choice(["office", "office", "lab", "hall"], p=[0.35, 0.25, 0.25, 0.15])
                )
                w = {"office": (3.0, 4.5), "lab": (5.0, 7.0), "hall": (8.0, 11.0)}[kind]
                width = _snap(rng.uniform(*w))
                if Lx - (xpos + width + WALL) < 2.5:
                    width = Lx - xpos
                rx0, rx1 = _snap(xpos), _snap(xpos + width)
                xpos = rx1 + WALL
                ceil = z + (2.7 if kind == "office" else 2.8)
                rect = (rx0, ry0, rx1, ry1)
                poly = _rect_poly(*rect)
                notch = None
                if width >= 5.0 and rng.random() < 0.5:
                    nw = _snap(rng.uniform(1.5, min(3.0, width - 2.5)))
                    nd = _snap(rng.uniform(1.5, (ry1 - ry0) - 2.5))
                    left = bool(rng.random() < 0.5)
                    nx0, nx1 = (rx0, rx0 + nw) if left else (rx1 - nw, rx1)
                    ny0, ny1 = (ry1 - nd, ry1) if side == "north" else (ry0, ry0 + nd)
                    notch = (nx0, ny0, nx1, ny1)
                    poly = _l_poly(rect, notch)
                s = b.add_space("room", poly, z, ceil, k, kind)
                b.paint(k, rect, z, ceil, s.id)
                if notch is not None:
                    b.paint(k, notch, BIG, -BIG, -1)
                # door towards the corridor
                dw = float(rng.choice([0.9, 1.0]))
                if rng.random() < 0.5:
                    dx0 = _snap(rx0 + rng.uniform(0.3, 0.6))
                else:
                    dx0 = _snap((rx0 + rx1) / 2 - dw / 2)
                dx1 = dx0 + dw
                if side == "north":
                    _add_door(b, k, (dx0, yc1, dx1, yn0), z, "y+")
                    wall_in = yn0
                    into = 1.0
                else:
                    _add_door(b, k, (dx0, ds, dx1, yc0), z, "y-")
                    wall_in = ds
                    into = -1.0
                dcx = (dx0 + dx1) / 2
                big = rect if notch is None else _big_part(rect, notch)
                mid_x = (big[0] + big[2]) / 2
                # the leaf is hinged on the jamb away from the room's centre and stands open at
                # about a right angle (held by a door stop), so the walk to the centre passes
                # the open leaf instead of running into it
                flip = bool(rng.random() < 0.5)
                hinge_left = mid_x > dcx + 0.3 or (abs(mid_x - dcx) <= 0.3 and flip)
                hinge = (
                    (dx0 + 0.02, wall_in + into * 0.03)
                    if hinge_left
                    else (dx1 - 0.02, wall_in + into * 0.03)
                )
                _door_leaf(
                    b,
                    hinge,
                    1.0 if hinge_left else -1.0,
                    into,
                    dw - 0.04,
                    z,
                    math.radians(rng.uniform(85, 100)),
                    k,
                )
                cor_x.append(dcx)
                door_spans[k].append((dx0, dx1, side))
                rn = f"r{s.id}"
                b.node(f"{rn}_door", dcx, wall_in - into * WALL / 2, z, "door")
                b.node(f"{rn}_in", dcx, wall_in + into * 1.0, z, "room")
                b.node(f"{rn}_mid", mid_x, (big[1] + big[3]) / 2, z, "room")
                b.node(f"c{k}_{dcx:.2f}", dcx, yc, z, "corridor")
                b.link(f"c{k}_{dcx:.2f}", f"{rn}_door")
                b.link(f"{rn}_door", f"{rn}_in")
                b.link(f"{rn}_in", f"{rn}_mid")
                b.room_nodes[s.id] = [f"{rn}_mid"]
                # keep the door swing and the walkway door -> centre clear of furniture
                clear = [
                    (
                        dx0 - 0.6,
                        min(wall_in, wall_in + into * 1.6),
                        dx1 + 0.6,
                        max(wall_in, wall_in + into * 1.6),
                    ),
                    (
                        min(dcx, (big[0] + big[2]) / 2) - 0.6,
                        min(wall_in, (big[1] + big[3]) / 2) - 0.6,
                        max(dcx, (big[0] + big[2]) / 2) + 0.6,
                        max(wall_in, (big[1] + big[3]) / 2) + 0.6,
                    ),
                ]
                # furniture has its own generator per room: the layout does not depend on it
                f_rng = np.random.default_rng([int(seed), 0xF0, s.id])
                _furnish_room(b, f_rng, big, z, k, kind, clear, side)

        # ---- entrance and street (ground floor only)
        if has_outdoor and k == 0:
            ent_w = min(1.8, wc)
            e0 = _snap(yc - ent_w / 2)
            _add_door(b, 0, (Lx, e0, Lx + WALL_EXT, e0 + ent_w), 0.0, "x+")
            ox0, ox1 = Lx + WALL_EXT, Lx + WALL_EXT + street_w
            oy0, oy1 = ys0 - WALL_EXT - 6.0, yn1 + WALL_EXT + 6.0
            ent = b.add_space(
                "outdoor", _rect_poly(ox0, oy0, ox0 + 3.0, oy1), 0.0, BIG, 0, "entrance"
            )
            street = b.add_space(
                "outdoor", _rect_poly(ox0 + 3.0, oy0, ox1, oy1), -0.12, BIG, 0, "street"
            )
            b.paint(0, (ox0, oy0, ox0 + 3.0, oy1), 0.0, BIG, ent.id)
            b.paint(0, (ox0 + 3.0, oy0, ox1, oy1), -0.12, BIG, street.id)
            for kk in range(1, n_storeys):
                b.paint(kk, (ox0, oy0, ox1, oy1), -BIG, BIG, ent.id)
                b.paint(kk, (ox0 + 3.0, oy0, ox1, oy1), -BIG, BIG, street.id)
            for kk in range(n_storeys):
                b.set_mat(kk, (Lx, gy0, Lx + WALL_EXT, gy1), MAT_BRICK)
                b.set_mat(kk, (ox1, gy0, gx1, gy1), MAT_BRICK)
                b.set_mat(kk, (Lx, gy0, ox1, oy0), MAT_BRICK)
                b.set_mat(kk, (Lx, oy1, ox1, gy1), MAT_BRICK)
            _street_clutter(b, np.random.default_rng([int(seed), 0x57]), (ox0, oy0, ox1, oy1), yc)
            b.node("o_in", Lx - 0.6, yc, 0.0, "corridor")
            b.node("o_door", Lx + WALL_EXT / 2, yc, 0.0, "door")
            b.node("o_front", ox0 + 1.5, yc, 0.0, "outdoor")
            b.node("o_n", ox0 + 1.5, oy1 - 2.0, 0.0, "outdoor")
            b.node("o_s", ox0 + 1.5, oy0 + 2.0, 0.0, "outdoor")
            b.link("o_door", "o_front")
            b.link("o_front", "o_n")
            b.link("o_front", "o_s")
            b.link("o_in", "o_door")
            cor_x.append(Lx - 0.6)

        # corridor furniture against the walls, clear of every door, the lobby and the ends
        busy = door_spans[k] + [
            (stair_door[0], stair_door[1], "north"),
            (lob_x0, lob_x1, "north"),
        ]
        _furnish_corridor(
            b,
            np.random.default_rng([int(seed), 0xC0, k]),
            (1.5, yc0, Lx - 1.5, yc1),
            z,
            k,
            busy,
        )

        # corridor chain
        names = []
        for x in sorted({round(v, 2) for v in cor_x}):
            n = f"c{k}_{x:.2f}"
            if n not in b.nodes:
                b.node(n, x, yc, z, "corridor")
            names.append(n)
        if has_outdoor and k == 0:
            b.edges.setdefault("o_in", [])
            # o_in sits at the same place as the corridor node at Lx - 0.6
            b.link("o_in", f"c0_{round(Lx - 0.6, 2):.2f}")
        for a, c in zip(names[:-1], names[1:], strict=True):
            b.link(a, c)

    # stairs graph: landing k -> flight A -> mid landing -> flight B -> landing k + 1
    cx_a = sx0 + FLIGHT_W / 2
    cx_b = sx1 - FLIGHT_W / 2
    ya0 = sy0 + LANDING
    ya1 = sy1 - LANDING
    for k in range(n_storeys - 1):
        z = k * H
        b.node(f"s{k}_a0", cx_a, ya0 - 0.15, z, "stairs")
        b.node(f"s{k}_a1", cx_a, ya1 + 0.3, z + H / 2, "stairs")
        b.node(f"s{k}_b0", cx_b, ya1 + 0.3, z + H / 2, "stairs")
        b.node(f"s{k}_b1", cx_b, ya0 - 0.3, z + H, "stairs")
        b.link(f"s{k}_land", f"s{k}_a0")
        b.link(f"s{k}_a0", f"s{k}_a1")
        b.link(f"s{k}_a1", f"s{k}_b0")
        b.link(f"s{k}_b0", f"s{k}_b1")
        b.link(f"s{k}_b1", f"s{k + 1}_land")
        b.link(f"e{k}_cabin", f"e{k + 1}_cabin")

    # exterior walls of the rooms carry windows (not the stairwell / elevator / entrance side)
    for k in range(n_storeys):
        b.set_mat(k, (rooms_x0_north, yn1, Lx, yn1 + WALL_EXT), MAT_WINDOW)
        b.set_mat(k, (0.0, ys0 - WALL_EXT, Lx, ys0), MAT_WINDOW)
        b.set_mat(k, (-WALL_EXT, ys0, 0.0, ds), MAT_WINDOW)
    g.band_z = np.array(
        [-BAND0_BOTTOM] + [k * H for k in range(1, n_storeys + 1)], dtype=np.float64
    )
    _finish_grid(g, b.clutter)
    building = Building(
        seed=int(seed),
        spaces=b.spaces,
        n_storeys=n_storeys,
        grid=g,
        clutter=b.clutter,
        stairwell=Stairwell((sx0, sy0, sx1, sy1), stair_door, rise),
        elevator=Elevator((cab_x0, cab_y0, cab_x1, cab_y1), (lob_x0, yc1, lob_x1, lob_y1), edoor),
        has_outdoor=has_outdoor,
        route_graph={"nodes": b.nodes, "edges": b.edges, "rooms": b.room_nodes},
    )
    log.debug("generated %r", building)
    return building


def _l_poly(
    rect: tuple[float, float, float, float], notch: tuple[float, float, float, float]
) -> np.ndarray:
    """Outline of ``rect`` minus the corner rectangle ``notch`` (six vertices, CCW)."""
    x0, y0, x1, y1 = rect
    nx0, ny0, nx1, ny1 = notch
    pts = []
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    for cx, cy in corners:
        in_notch = nx0 <= cx <= nx1 and ny0 <= cy <= ny1
        if not in_notch:
            pts.append((cx, cy))
            continue
        # replace the cut corner by the notch's three inner vertices in CCW order
        ix = nx1 if cx == nx0 else nx0
        iy = ny1 if cy == ny0 else ny0
        prev = pts[-1] if pts else corners[-1]
        if prev[0] == cx:  # coming along a vertical edge
            pts += [(cx, iy), (ix, iy), (ix, cy)]
        else:
            pts += [(ix, cy), (ix, iy), (cx, iy)]
    poly = np.array(pts, dtype=np.float64)
    # make sure of CCW orientation
    area = 0.5 * np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
    return poly if area > 0 else poly[::-1].copy()


def _big_part(
    rect: tuple[float, float, float, float], notch: tuple[float, float, float, float]
) -> tuple[float, float, float, float]:
    """The largest rectangle of an L-shaped room (the full-depth part beside the notch)."""
    x0, y0, x1, y1 = rect
    nx0, ny0, nx1, ny1 = notch
    if nx0 == x0:
        return (nx1, y0, x1, y1)
    return (x0, y0, nx0, y1)


def _add_door(
    b: _Builder, band: int, rect: tuple[float, float, float, float], z: float, facing: str
) -> Space:
    """Open a doorway through a wall: door cells with a lintel, frame material on the jambs.

    ``rect`` is the opening inside the wall (world rectangle); ``facing`` names the axis crossed
    (``"y+"``/``"y-"``: the opening crosses a wall along x; ``"x+"``: a wall along y).
    """
    x0, y0, x1, y1 = rect
    if facing in ("y+", "y-"):
        zone = _rect_poly(x0, y0 - DOOR_ZONE, x1, y1 + DOOR_ZONE)
        jambs = [(x0 - 0.1, y0, x0, y1), (x1, y0, x1 + 0.1, y1)]
    else:
        zone = _rect_poly(x0 - DOOR_ZONE, y0, x1 + DOOR_ZONE, y1)
        jambs = [(x0, y0 - 0.1, x1, y0), (x0, y1, x1, y1 + 0.1)]
    s = b.add_space("door", zone, z, z + DOOR_H, band, "doorway")
    b.paint(band, rect, z, z + DOOR_H, s.id)
    for j in jambs:
        b.set_mat(band, j, MAT_FRAME)
    return s


def _street_clutter(
    b: _Builder,
    rng: np.random.Generator,
    rect: tuple[float, float, float, float],
    entrance_y: float,
) -> None:
    """Lamp posts, litter bins, a bench and parked cars on the street.

    The walk on the street runs north-south 1.5 m in front of the facade and from the entrance
    (at ``entrance_y``) straight out to that line; bins stand against the facade or at the
    kerb and the bench at the kerb, none in front of the entrance, so the walk passes them.
    """
    x0, y0, x1, y1 = rect

    def off_entrance(y: float) -> float:
        if abs(y - entrance_y) < 1.6:
            y = entrance_y + math.copysign(1.6 + abs(y - entrance_y), y - entrance_y)
        return min(max(y, y0 + 1.0), y1 - 1.0)

    for i in range(int(rng.integers(3, 6))):
        y = y0 + (i + 0.5) * (y1 - y0) / 5 + rng.uniform(-1, 1)
        b.clutter.append(
            Clutter(
                "cylinder",
                np.array([x0 + 2.7, y]),
                np.array([0.06, 0.06]),
                0.0,
                0.0,
                3.5,
                CL_METAL,
                0,
            )
        )
    for _ in range(2):
        x = x0 + (rng.uniform(0.4, 0.6) if rng.random() < 0.5 else rng.uniform(2.35, 2.5))
        b.clutter.append(
            Clutter(
                "cylinder",
                np.array([x, off_entrance(rng.uniform(y0 + 1, y1 - 1))]),
                np.array([0.3, 0.3]),
                0.0,
                0.0,
                1.0,
                CL_METAL,
                0,
            )
        )
    b.clutter.append(
        Clutter(
            "box",
            np.array([x0 + 2.35, off_entrance(rng.uniform(y0 + 2, y1 - 2))]),
            np.array([0.9, 0.25]),
            float(rng.uniform(-0.2, 0.2)) + math.pi / 2,
            0.0,
            0.45,
            CL_WOOD,
            0,
        )
    )
    for _ in range(int(rng.integers(1, 3))):
        cx = x0 + 3.0 + rng.uniform(2.0, max(2.1, (x1 - x0) - 5.0))
        b.clutter.append(
            Clutter(
                "box",
                np.array([cx, rng.uniform(y0 + 3, y1 - 3)]),
                np.array([2.1, 0.9]),
                float(rng.uniform(-0.3, 0.3)) + math.pi / 2,
                -0.12,
                1.4,
                CL_CAR,
                0,
            )
        )


def _finish_grid(g: Grid, clutter: list[Clutter]) -> None:
    """Cell lists of the clutter and the rectangles the ray marcher steps through."""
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
    g.obj_start = start
    g.obj_list = np.ascontiguousarray(objs, dtype=np.int32)
    key = kern._object_keys(start, g.obj_list, nb, ny, nx)
    rect_id, rects = kern._decompose(g.floor, g.ceil, g.kind, key)
    g.rect_id = rect_id
    g.rects = rects
    bands, rows, cols = rects[:, 4], rects[:, 1], rects[:, 0]
    g.rect_fc = np.ascontiguousarray(
        np.stack([g.floor[bands, rows, cols], g.ceil[bands, rows, cols]], axis=1), dtype=np.float64
    )
    g.rect_kind = np.ascontiguousarray(g.kind[bands, rows, cols])
    flat = (bands.astype(np.int64) * ny + rows) * nx + cols
    g.rect_obj = np.ascontiguousarray(
        np.stack([start[flat], start[flat + 1]], axis=1), dtype=np.int32
    )


# ====================================================================== routes
def _shortest(graph: dict, a: str, b: str) -> list[str]:
    """Dijkstra over the route graph (edge length = 3D distance)."""
    nodes, edges = graph["nodes"], graph["edges"]
    dist = {a: 0.0}
    prev: dict[str, str] = {}
    heap = [(0.0, a)]
    while heap:
        d, n = heapq.heappop(heap)
        if n == b:
            break
        if d > dist.get(n, math.inf):
            continue
        for m in edges[n]:
            nd = (
                d
                + float(np.linalg.norm(nodes[n][0] - nodes[m][0]))
                + (0.0 if not (n.endswith("_cabin") and m.endswith("_cabin")) else 0.0)
            )
            if nd < dist.get(m, math.inf):
                dist[m] = nd
                prev[m] = n
                heapq.heappush(heap, (nd, m))
    if b not in dist:
        raise ValueError(f"no path from {a} to {b} in the route graph")
    path = [b]
    while path[-1] != a:
        path.append(prev[path[-1]])
    return path[::-1]


#: stop in a visited room (a look round, a word with someone), s: kept short so the sequence stays
#: a walk, as in the LIS paper's sequences where rooms are 12-19 % of the frames, but no shorter
#: than the standing turn it includes (the wearer leaves the way they came, see ROUTE_TURN_STOP)
ROUTE_ROOM_STOP = (1.5, 3.0)
#: standing turn (about 180 degrees) at the far end of a corridor, s: a turn on the spot at
#: 70-120 deg/s, the turning rate of unhurried adults
ROUTE_TURN_STOP = (1.5, 2.5)


def _plan_route(building: Building, rng: np.random.Generator) -> list[Waypoint]:
    """The waypoints of :meth:`Building.plan_route` (see there for the tour)."""
    graph = building._graph
    nodes = graph["nodes"]
    n = building.n_storeys
    top = n - 1
    rooms_by_storey: dict[int, list[int]] = {}
    for sid in sorted(graph["rooms"]):
        rooms_by_storey.setdefault(building.spaces[sid].storey, []).append(sid)

    def ends(k: int) -> tuple[str, str]:
        """West and east end nodes of the corridor of storey ``k``."""
        chain = [m for m in nodes if m.split("_")[0] == f"c{k}"]
        chain.sort(key=lambda m: float(nodes[m][0][0]))
        return chain[0], chain[-1]

    used: set[int] = set()

    def pick(k: int) -> int:
        """A room of storey ``k`` not visited yet (any room once all were)."""
        pool = [r for r in rooms_by_storey[k] if r not in used] or rooms_by_storey[k]
        sid = int(pool[int(rng.integers(len(pool)))])
        used.add(sid)
        return sid

    # stops: (node, seconds standing there), in walking order
    stops: list[tuple[str, float]] = []

    def traverse(k: int, east: bool, rooms: int = 1, to: str | None = None) -> None:
        """Walk the corridor of storey ``k`` to its east (or west) end, entering ``rooms``
        rooms on the way in corridor order. The walk ends at the far end with a standing turn
        (it comes back), or at node ``to`` near that end (the stairs, the elevator, the
        entrance), which it turns into without walking to the end first."""
        chosen = [pick(k) for _ in range(rooms)]
        chosen.sort(key=lambda sid: float(nodes[f"r{sid}_door"][0][0]), reverse=not east)
        for sid in chosen:
            stops.append((graph["rooms"][sid][0], float(rng.uniform(*ROUTE_ROOM_STOP))))
        if to is None:
            stops.append((ends(k)[1 if east else 0], float(rng.uniform(*ROUTE_TURN_STOP))))
        else:
            stops.append((to, 0.0))

    up_by_elevator = bool(rng.random() < 0.5)
    street_start = building.has_outdoor and bool(rng.random() < 0.5)
    street_end = building.has_outdoor and not street_start
    up = ("e0_cabin", f"e{top}_cabin") if up_by_elevator else ("s0_land", f"s{top}_land")
    down = (f"s{top}_land", "s0_land") if up_by_elevator else (f"e{top}_cabin", "e0_cabin")

    # ground storey: from the start to the east end (a room start) and the length back west
    if street_start:
        stops.append(("o_n", 0.0))  # the walk stands a moment at its start and end anyway
    else:
        stops.append((graph["rooms"][pick(0)][0], 0.0))
        traverse(0, east=True, rooms=0)
    traverse(0, east=False, to=up[0])
    # up, the upper storey's corridor there and back, down the other way
    stops.append((up[1], 0.0))
    traverse(top, east=True)
    traverse(top, east=False, to=down[0])
    stops.append((down[1], 0.0))
    # ground storey again: the length east, then out on the street or into a last room
    if street_end:
        traverse(0, east=True, to="o_s")
    else:
        traverse(0, east=True)
        stops.append((graph["rooms"][pick(0)][0], 0.0))

    route: list[Waypoint] = []

    def emit(name: str, action: str = "walk") -> None:
        pos = nodes[name][0]
        place = building.place_at(pos + np.array([0.0, 0.0, EYE_HEIGHT]))
        route.append(Waypoint(pos.copy(), place, action))

    emit(stops[0][0])
    if stops[0][1] > 0:
        route.append(Waypoint(route[-1].position.copy(), route[-1].place, "stop", stops[0][1]))
    for (a, _), (b, dur) in zip(stops[:-1], stops[1:], strict=True):
        if a == b:
            continue
        ride = a.endswith("_cabin") and b.endswith("_cabin")
        path = [a, b] if ride else _shortest(graph, a, b)
        for q in path[1:]:
            emit(q, "ride" if ride else "walk")
        if dur > 0:
            last = route[-1]
            route.append(Waypoint(last.position.copy(), last.place, "stop", dur))
    # drop exact repeats of walk points
    out = [route[0]]
    for w in route[1:]:
        if w.action == "walk" and np.allclose(w.position, out[-1].position):
            continue
        out.append(w)
    return out
