"""Furnishing of the simulated building: door leaves, room furniture, corridor clutter along the
walls and street objects. Every room and corridor has its own random generator, so furnishing
never changes the layout."""

from __future__ import annotations

import math

import numpy as np

from sim.builder import _Builder
from sim.geometry import DOOR_H, Clutter
from sim.kernels import (
    CL_CAR,
    CL_CARDBOARD,
    CL_DOOR,
    CL_FABRIC,
    CL_METAL,
    CL_PLANT,
    CL_WOOD,
)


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
