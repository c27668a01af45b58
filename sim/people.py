"""People in the simulated building: standing in rooms and corridors, walking along corridors.

Moving occluders for the odometry and clutter for the place recognition, as in every real
indoor sequence. Deterministic: who stands where and who walks which stretch depends on the
building's seed and the visit (other people on another day); where a walker is depends on the
time only.

A person is a handful of the renderer's primitives (clutter rows of
:func:`sim.render._clutter_array`, see :mod:`sim.kernels`): two legs (cylinders) that
swing with the gait, a torso (box), two arms (boxes) and a head (cylinder), clothes of a
per-person shade (the fractional part of the material column, see ``_obj_albedo``), skin and
hair. They are traced like the furniture, so the range map, the GT lines' visibility (which
reads the range map) and the image agree. The floor outlines (layout truth) and place labels
do not change: a person stands inside a space.

Choices where nothing says otherwise: walkers keep to a lane ``WALK_LANE`` m off the
corridor's centre line (the wearer's route follows the centre line) and turn at the ends of
their stretch, a stretch of their lane clear of furniture, walls and the people standing in the
corridor (a disc of ``BOUND_R`` round each walker); nobody stands on the walkway of a room (door
-> centre), within ``CLEAR_FURNITURE`` m of furniture, nor with any part over a wall or a step;
a person whose outline comes within ``CAMERA_CLEAR`` m of
the camera is left out of that frame (people step aside; the camera never sees the inside of
someone).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.geometry import CELL, STOREY_H, Building
from sim.kernels import CL_CLOTH, CL_SKIN, SHAPE_BOX, SHAPE_CYLINDER


@dataclass(frozen=True)
class PeopleConfig:
    """How many people, and how they walk.

    Attributes
    ----------
    room_p : float
        Chance of a person standing in a room (a second one with ``room_p / 2``).
    corridor_standing_p : float
        Chance of a person standing by the wall, per 10 m of corridor.
    walkers_per_corridor : tuple of int
        Walkers per storey's corridor, [lo, hi] inclusive.
    speed : tuple of float
        Walking speed range, m/s.
    """

    room_p: float = 0.4
    corridor_standing_p: float = 0.3
    walkers_per_corridor: tuple[int, int] = (1, 3)
    speed: tuple[float, float] = (0.9, 1.4)


#: distance of the walkers' lane from the corridor's centre line, m
WALK_LANE = 0.45
#: a standing person keeps this far from the footprint of furniture, m
CLEAR_FURNITURE = 0.25
#: a person whose outline comes this close to the camera (xy, m) is left out of the frame
CAMERA_CLEAR = 0.35
#: primitives per person (legs, torso, arms, neck, head)
PARTS = 7
#: radius of a person's bounding cylinder, m (arms swinging included)
BOUND_R = 0.42
#: shortest stretch of a corridor a walker walks to and fro, m
MIN_STRETCH = 3.0


@dataclass(frozen=True)
class Person:
    """One person: stands at ``a`` (``a == b``) or walks to and fro between ``a`` and ``b``.

    ``a``, ``b`` world xy (m); ``z`` the floor; ``yaw`` the facing of a standing person;
    ``height`` m; ``shade`` clothes (shirt, trousers) and ``skin`` in [0, 1).
    """

    a: tuple[float, float]
    b: tuple[float, float]
    z: float
    storey: int
    speed: float
    phase: float
    yaw: float
    height: float
    width: float
    shirt: float
    trousers: float
    skin: float

    @property
    def walking(self) -> bool:
        return self.a != self.b


class People:
    """The people of a building on one visit.

    Parameters
    ----------
    building
        The generated building.
    visit
        Visit number: other people, elsewhere.
    config
        See :class:`PeopleConfig`.
    """

    def __init__(self, building: Building, visit: int = 0, config: PeopleConfig | None = None):
        self.building = building
        self.config = config or PeopleConfig()
        rng = np.random.default_rng([building.seed, int(visit), 0x9E0])
        self.persons: list[Person] = []
        fp = [
            (c.storey, float(c.center[0]), float(c.center[1]), float(np.hypot(*c.half)))
            for c in building.clutter
        ]
        self._clutter = np.array(fp, dtype=np.float64).reshape(-1, 4)
        # axis-aligned footprints [storey, x0, y0, x1, y1, z0] of the furniture
        boxes = []
        for c in building.clutter:
            cs, sn = abs(math.cos(c.yaw)), abs(math.sin(c.yaw))
            hx, hy = float(c.half[0]), float(c.half[1])
            ex, ey = (hx, hx) if c.shape != "box" else (cs * hx + sn * hy, sn * hx + cs * hy)
            cx, cy = float(c.center[0]), float(c.center[1])
            boxes.append((c.storey, cx - ex, cy - ey, cx + ex, cy + ey, c.z0))
        self._boxes = np.array(boxes, dtype=np.float64).reshape(-1, 6)
        self._walkways = self._room_walkways()
        for s in building.spaces:
            if s.category == "room":
                n = int(rng.random() < self.config.room_p)
                n += int(n and rng.random() < self.config.room_p / 2)
                for _ in range(n):
                    self._stand_in(rng, s.bbox, s.storey, s.floor_z, margin=0.5)
            elif s.category == "corridor":
                x0, y0, x1, y1 = s.bbox
                if rng.random() < self.config.corridor_standing_p * (x1 - x0) / 10.0:
                    # by a wall, out of the walkers' lanes
                    side = 1.0 if rng.random() < 0.5 else -1.0
                    yc = 0.5 * (y0 + y1)
                    y = yc + side * (0.5 * (y1 - y0) - BOUND_R - 0.02)
                    self._stand_in(rng, (x0, y - 0.01, x1, y + 0.01), s.storey, s.floor_z, 0.3)
        self._walkers(rng)

    # ------------------------------------------------------------------ placement
    def _room_walkways(self) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """Segments (storey, p, q) the route takes inside rooms: door -> in -> centre."""
        nodes = self.building._graph["nodes"]
        out = []
        for sid in self.building._graph["rooms"]:
            storey = self.building.spaces[sid].storey
            names = [f"r{sid}_door", f"r{sid}_in", f"r{sid}_mid"]
            pts = [nodes[n][0][:2] for n in names if n in nodes]
            for p, q in zip(pts[:-1], pts[1:], strict=True):
                out.append((storey, p, q))
        return out

    def _floor_clear(self, x: float, y: float, z: float, r: float) -> bool:
        """The floor within ``r`` of (x, y) is open floor at height ``z`` (no wall, jamb, step
        or opening): the disc's centre and 16 points of its circle."""
        g = self.building.grid
        ang = np.linspace(0.0, 2.0 * math.pi, 16, endpoint=False)
        xs = np.concatenate([[x], x + r * np.cos(ang)])
        ys = np.concatenate([[y], y + r * np.sin(ang)])
        col = np.floor((xs - g.origin[0]) / CELL).astype(np.int64)
        row = np.floor((ys - g.origin[1]) / CELL).astype(np.int64)
        nb, ny, nx = g.floor.shape
        if col.min() < 0 or row.min() < 0 or col.max() >= nx or row.max() >= ny:
            return False
        band = self.building.band_of_z(z + 1.0)
        return bool(np.all(np.abs(g.floor[band, row, col] - z) < 0.02))

    def _free(self, x: float, y: float, storey: int, r: float, z: float | None = None) -> bool:
        if z is not None and not self._floor_clear(x, y, z, BOUND_R):
            return False
        c = self._clutter
        on = c[:, 0] == storey
        if on.any():
            d = np.hypot(c[on, 1] - x, c[on, 2] - y) - c[on, 3]
            if d.min() < r + CLEAR_FURNITURE:
                return False
        for s, p, q in self._walkways:
            if s != storey:
                continue
            v = q - p
            u = np.clip(np.dot((x, y) - p, v) / max(np.dot(v, v), 1e-9), 0.0, 1.0)
            if np.hypot(*((x, y) - (p + u * v))) < 0.8:
                return False
        for o in self.persons:
            if o.storey == storey and math.hypot(o.a[0] - x, o.a[1] - y) < 0.7:
                return False
        return True

    def _body(self, rng: np.random.Generator) -> dict:
        return {
            "height": float(rng.uniform(1.55, 1.92)),
            "width": float(rng.uniform(0.17, 0.22)),
            "shirt": float(rng.random()),
            "trousers": float(rng.random()) * 0.6,
            "skin": float(rng.random()),
        }

    def _stand_in(self, rng, rect, storey: int, z: float, margin: float) -> None:
        x0, y0, x1, y1 = rect
        body = self._body(rng)
        yaw = float(rng.uniform(-math.pi, math.pi))
        for _ in range(20):
            x = float(rng.uniform(x0 + margin, max(x1 - margin, x0 + margin + 1e-3)))
            y = float(rng.uniform(min(y0 + margin, y1), max(y1 - margin, y0 + margin)))
            if y1 - y0 < 2 * margin:
                y = 0.5 * (y0 + y1)
            if self._free(x, y, storey, 0.3, z):
                self.persons.append(Person((x, y), (x, y), z, storey, 0.0, 0.0, yaw, **body))
                return

    def _walkers(self, rng: np.random.Generator) -> None:
        lo, hi = self.config.walkers_per_corridor
        for storey in range(self.building.n_storeys):
            segs = [
                s for s in self.building.spaces if s.category == "corridor" and s.storey == storey
            ]
            if not segs:
                continue
            x0 = min(s.bbox[0] for s in segs) + 1.5
            x1 = max(s.bbox[2] for s in segs) - 1.5
            yc = 0.5 * (segs[0].bbox[1] + segs[0].bbox[3])
            z = segs[0].floor_z
            for _ in range(int(rng.integers(lo, hi + 1))):
                body = self._body(rng)
                y = yc + (WALK_LANE if rng.random() < 0.5 else -WALK_LANE)
                free = self._lane_free(storey, z, y, x0, x1)
                lengths = np.array([f1 - f0 for f0, f1 in free])
                pick, u, v = rng.random(3)
                if lengths.size == 0:
                    continue
                f0, f1 = free[int(np.searchsorted(np.cumsum(lengths) / lengths.sum(), pick))]
                a = f0 + u * 0.5 * (f1 - f0)
                b = a + 0.3 * (f1 - f0) + v * (f1 - a - 0.3 * (f1 - f0))
                self.persons.append(
                    Person(
                        (a, y),
                        (b, y),
                        z,
                        storey,
                        float(rng.uniform(*self.config.speed)),
                        float(rng.random()),
                        0.0,
                        **body,
                    )
                )

    def _lane_free(
        self, storey: int, z: float, y: float, x0: float, x1: float
    ) -> list[tuple[float, float]]:
        """Stretches ``[xa, xb]`` of the lane at ``y`` between ``x0`` and ``x1`` at least
        ``MIN_STRETCH`` long where a walker (a disc of ``BOUND_R``) meets no furniture, nobody
        standing and no wall."""
        blocked = []
        bx = self._boxes
        on = (bx[:, 0] == storey) & (bx[:, 5] < z + 2.0)
        on &= (bx[:, 2] < y + BOUND_R) & (bx[:, 4] > y - BOUND_R)
        blocked += [(b[1] - BOUND_R, b[3] + BOUND_R) for b in bx[on]]
        for o in self.persons:
            if o.storey == storey and abs(o.a[1] - y) < 2.0 * BOUND_R:
                blocked.append((o.a[0] - 2.0 * BOUND_R, o.a[0] + 2.0 * BOUND_R))
        xs = np.arange(x0, x1 + 1e-9, 2.0 * CELL)
        for x in xs:
            if not self._floor_clear(float(x), y, z, BOUND_R):
                blocked.append((x - 2.0 * CELL, x + 2.0 * CELL))
        out = []
        start = x0
        for b0, b1 in sorted(blocked):
            if b0 > start and b0 - start >= MIN_STRETCH:
                out.append((start, min(b0, x1)))
            start = max(start, b1)
        if x1 - start >= MIN_STRETCH:
            out.append((start, x1))
        return [(a, b) for a, b in out if b - a >= MIN_STRETCH]

    # ------------------------------------------------------------------ at a time
    def pose(self, p: Person, t: float) -> tuple[float, float, float, float]:
        """``(x, y, heading, gait)`` of person ``p`` at time ``t`` (s); ``gait`` in [-1, 1] is
        the swing of the legs (0 standing)."""
        if not p.walking:
            return p.a[0], p.a[1], p.yaw, 0.0
        ax, ay = p.a
        bx, by = p.b
        length = math.hypot(bx - ax, by - ay)
        s = (p.speed * t + p.phase * 2.0 * length) % (2.0 * length)
        back = s > length
        f = (2.0 * length - s) / length if back else s / length
        heading = math.atan2(by - ay, bx - ax) + (math.pi if back else 0.0)
        # a stride of about 0.7 m: the legs swing once per 1.4 m walked
        gait = math.sin(2.0 * math.pi * (p.speed * t + p.phase * 2.0 * length) / 1.4)
        return ax + f * (bx - ax), ay + f * (by - ay), heading, gait

    def objects(
        self, t: float, camera: np.ndarray | None = None, storey: int | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The people at time ``t`` (s) as renderer primitives.

        Parameters
        ----------
        t
            Time, s.
        camera : (3,) float64, optional
            The camera centre: people within ``CAMERA_CLEAR`` of it are left out.
        storey
            Only the people of this storey (None: all).

        Returns
        -------
        rows : (P * PARTS, 10) float64
            Clutter rows ``[shape, cx, cy, hx, hy, cos, sin, z0, z1, material]``.
        bounds : (P, 7) float64
            Per person ``[cx, cy, radius, z0, z1, first row, end row]`` (rows relative to
            ``rows``): the bounding cylinder the kernel tests first.
        """
        rows: list[list[float]] = []
        bounds: list[list[float]] = []
        for p in self.persons:
            if storey is not None and p.storey != storey:
                continue
            x, y, hd, gait = self.pose(p, t)
            if camera is not None and math.hypot(camera[0] - x, camera[1] - y) < (
                BOUND_R + CAMERA_CLEAR
            ):
                continue
            first = len(rows)
            rows.extend(_parts(p, x, y, hd, gait))
            bounds.append([x, y, BOUND_R, p.z, p.z + p.height, first, len(rows)])
        if not rows:
            return np.zeros((0, 10)), np.zeros((0, 7))
        return np.asarray(rows, dtype=np.float64), np.asarray(bounds, dtype=np.float64)


def _parts(p: Person, x: float, y: float, heading: float, gait: float) -> list[list[float]]:
    """The primitives of one person at (x, y) facing ``heading`` with leg swing ``gait``."""
    h = p.height
    c, s = math.cos(heading), math.sin(heading)
    # body axes: forward (c, s), left (-s, c)
    hip = 0.52 * h
    shoulder = 0.82 * h
    w = p.width
    swing = 0.16 * gait
    shirt = CL_CLOTH + 0.999 * p.shirt
    trousers = CL_CLOTH + 0.999 * p.trousers
    skin = CL_SKIN + 0.999 * p.skin
    z = p.z
    out = []
    for side in (-1.0, 1.0):
        # legs: forward and back by the gait, a hip's width apart
        lx = x + c * swing * side - s * 0.09 * side
        ly = y + s * swing * side + c * 0.09 * side
        out.append([SHAPE_CYLINDER, lx, ly, 0.075, 0.075, 1.0, 0.0, z, z + hip, trousers])
    # torso: a box turned with the heading (front-back depth 0.22 m)
    out.append([SHAPE_BOX, x, y, 0.11, w, c, s, z + hip, z + shoulder, shirt])
    for side in (-1.0, 1.0):
        # arms beside the torso, swinging against the legs
        ax = x - c * swing * side * 0.6 - s * (w + 0.05) * side
        ay = y - s * swing * side * 0.6 + c * (w + 0.05) * side
        out.append([SHAPE_BOX, ax, ay, 0.05, 0.045, c, s, z + 0.48 * h, z + shoulder, shirt])
    # neck and head
    out.append([SHAPE_CYLINDER, x, y, 0.05, 0.05, 1.0, 0.0, z + shoulder, z + 0.88 * h, skin])
    out.append([SHAPE_CYLINDER, x, y, 0.095, 0.095, 1.0, 0.0, z + 0.88 * h, z + h, skin])
    return out


def storey_of(building: Building, z: float) -> int:
    """Storey of a camera at height ``z`` (its band)."""
    return min(max(int(math.floor(z / STOREY_H)), 0), building.n_storeys - 1)
