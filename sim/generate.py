"""Generation of the simulated building from its seed (the layout: :mod:`sim.geometry`).

:func:`generate_building` draws the plan's dimensions, then builds every storey part by part:
the corridor, the stairwell, the elevator, the rooms on both sides, the entrance and street;
then furnishes the corridor, links the route graph and puts the windows in the facades.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from sim.builder import _Builder
from sim.furnish import _door_leaf, _furnish_corridor, _furnish_room, _street_clutter
from sim.geometry import (
    BAND0_BOTTOM,
    BIG,
    CABIN,
    CABIN_H,
    DOOR_H,
    DOOR_ZONE,
    FLIGHT_W,
    LANDING,
    MEDIAN_W,
    RISERS_HALF,
    SLAB,
    TREAD,
    WALL,
    WALL_EXT,
    Building,
    Elevator,
    Space,
    Stairwell,
    _rect_poly,
    _snap,
)
from sim.kernels import (
    KIND_ELEV_DOOR,
    KIND_SHAFT,
    MAT_BRICK,
    MAT_CONCRETE,
    MAT_FRAME,
    MAT_STEEL,
    MAT_WINDOW,
    STOREY_H,
)

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class _Plan:
    """The dimensions of a building's plan (world m), drawn first from its seed.

    South rooms span y ``[ys0, ds]``, the corridor ``[yc0, yc1]`` (centre line ``yc``), the
    north rooms ``[yn0, yn1]``; the rooms run from x 0 to ``Lx``, the street (if any) east of
    it. The stairwell ``(sx0, sy0, sx1, sy1)`` and the elevator lobby, cabin and sliding-door
    opening sit at the west end, north of the corridor.
    """

    seed: int
    n_storeys: int
    wc: float
    Lx: float
    ds: float
    dn: float
    has_outdoor: bool
    street_w: float

    H = STOREY_H
    ys0 = 0.0

    @property
    def yc0(self) -> float:
        return self.ds + WALL

    @property
    def yc1(self) -> float:
        return self.yc0 + self.wc

    @property
    def yn0(self) -> float:
        return self.yc1 + WALL

    @property
    def yn1(self) -> float:
        return self.yn0 + self.dn

    @property
    def yc(self) -> float:
        return (self.yc0 + self.yc1) / 2

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """World rectangle of the grid (1 m margin, 6 m more north and south for a street)."""
        margin = 1.0
        extra = 6.0 if self.has_outdoor else 0.0
        gx0, gy0 = -WALL_EXT - margin, self.ys0 - WALL_EXT - margin - extra
        gx1 = self.Lx + WALL_EXT + margin + self.street_w
        gy1 = self.yn1 + WALL_EXT + margin + extra
        return gx0, gy0, gx1, gy1

    # the stairwell at the west end north of the corridor
    @property
    def stair(self) -> tuple[float, float, float, float]:
        st_w = 2 * FLIGHT_W + MEDIAN_W
        st_len = 2 * LANDING + (RISERS_HALF - 1) * TREAD
        return 0.0, self.yn0, st_w, self.yn0 + st_len

    @property
    def rise(self) -> float:
        return self.H / 2 / RISERS_HALF

    @property
    def stair_door(self) -> tuple[float, float]:
        return (0.3, 0.3 + 1.0)

    # the elevator lobby beside it, the cabin behind the lobby
    @property
    def lobby(self) -> tuple[float, float, float, float]:
        x0 = self.stair[2] + WALL
        return x0, self.yc1, x0 + 2.0, self.yn0 + 1.6

    @property
    def cabin(self) -> tuple[float, float, float, float]:
        lx0, _, _, ly1 = self.lobby
        x0 = lx0 + 0.1
        y0 = ly1 + WALL
        return x0, y0, x0 + CABIN, y0 + CABIN

    @property
    def elevator_door(self) -> tuple[float, float, float, float]:
        cx0, cy0, cx1, _ = self.cabin
        return (cx0 + 0.4, self.lobby[3], cx1 - 0.4, cy0)

    @property
    def rooms_x0_north(self) -> float:
        return self.lobby[2] + WALL


def _plan(seed: int, rng: np.random.Generator) -> _Plan:
    """Draw the plan's dimensions (the first draws of the building's generator)."""
    wc = float(rng.choice([1.8, 2.0, 2.2, 2.4]))
    Lx = _snap(rng.uniform(28.0, 42.0))
    ds = _snap(rng.uniform(4.0, 6.0))
    dn = _snap(rng.uniform(5.6, 7.0))
    has_outdoor = bool(rng.random() < 0.6)
    street_w = _snap(rng.uniform(12.0, 16.0)) if has_outdoor else 0.0
    return _Plan(int(seed), 2, wc, Lx, ds, dn, has_outdoor, street_w)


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
    p = _plan(seed, rng)
    b = _Builder(p.n_storeys, *(_snap(v) for v in p.bounds))
    for k in range(p.n_storeys):
        # corridor route nodes at every x of interest, linked in order at the end
        cor_x = _corridor(b, p, k)
        cor_x.append(_stairwell(b, p, k))
        cor_x.append(_elevator(b, p, k))
        xs, door_spans = _rooms(b, p, k, rng)
        cor_x += xs
        if p.has_outdoor and k == 0:
            cor_x.append(_street(b, p))
        # corridor furniture against the walls, clear of every door, the lobby and the ends
        lob_x0, _, lob_x1, _ = p.lobby
        busy = door_spans + [(*p.stair_door, "north"), (lob_x0, lob_x1, "north")]
        _furnish_corridor(
            b,
            np.random.default_rng([int(seed), 0xC0, k]),
            (1.5, p.yc0, p.Lx - 1.5, p.yc1),
            k * p.H,
            k,
            busy,
        )
        _corridor_chain(b, p, k, cor_x)
    _stairs_graph(b, p)
    _windows(b, p)
    g = b.grid
    g.band_z = np.array(
        [-BAND0_BOTTOM] + [k * p.H for k in range(1, p.n_storeys + 1)], dtype=np.float64
    )
    building = Building(
        seed=int(seed),
        spaces=b.spaces,
        n_storeys=p.n_storeys,
        grid=g,
        clutter=b.clutter,
        stairwell=Stairwell(p.stair, p.stair_door, p.rise),
        elevator=Elevator(p.cabin, p.lobby, p.elevator_door),
        has_outdoor=p.has_outdoor,
        route_graph={"nodes": b.nodes, "edges": b.edges, "rooms": b.room_nodes},
    )
    log.debug("generated %r", building)
    return building


def _corridor(b: _Builder, p: _Plan, k: int) -> list[float]:
    """The corridor of storey ``k``: ~10 m segments (one space each). Returns the x of its two
    end nodes."""
    z = k * p.H
    nseg = max(1, round(p.Lx / 10.0))
    seg_x = [_snap(p.Lx * i / nseg) for i in range(nseg + 1)]
    for i in range(nseg):
        r = (seg_x[i], p.yc0, seg_x[i + 1], p.yc1)
        s = b.add_space("corridor", _rect_poly(*r), z, z + 2.5, k, "corridor")
        b.paint(k, r, z, z + 2.5, s.id)
    return [0.6, p.Lx - 0.6]


def _stairwell(b: _Builder, p: _Plan, k: int) -> float:
    """Band ``k`` of the switchback stairwell (the flights from storey k to k + 1, and above
    them the open well of the flights below) and its door from the corridor. Returns the x of
    the door's corridor node."""
    H, n_storeys, g = p.H, p.n_storeys, b.grid
    z = k * H
    sx0, sy0, sx1, sy1 = p.stair
    rise = p.rise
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
                b.paint(k + 1, (fa_x[1], ty0, fb_x[0], ty0 + TREAD), par, (k + 1) * H + 2.8, st.id)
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
    d0, d1 = p.stair_door
    _add_door(b, k, (d0, p.yc1, d1, p.yn0), z, "y+")
    xd = (d0 + d1) / 2
    dname = f"s{k}"
    b.node(f"{dname}_land", xd, sy0 + 0.9, z, "stairs")
    b.node(f"{dname}_door", xd, (p.yc1 + p.yn0) / 2, z, "door")
    b.link(f"{dname}_door", f"{dname}_land")
    b.node(f"c{k}_{xd:.2f}", xd, p.yc, z, "corridor")
    b.link(f"c{k}_{xd:.2f}", f"{dname}_door")
    return xd


def _elevator(b: _Builder, p: _Plan, k: int) -> float:
    """The elevator lobby of storey ``k`` (open to the corridor) and the cabin's shaft behind
    its sliding doors. Returns the x of the lobby's corridor node."""
    z = k * p.H
    lob_x0, _, lob_x1, lob_y1 = p.lobby
    cab_x0, cab_y0, cab_x1, cab_y1 = p.cabin
    edoor = p.elevator_door
    # the lobby's outline takes in the sliding-door opening up to the cabin
    lob_poly = np.array(
        [
            [lob_x0, p.yc1],
            [lob_x1, p.yc1],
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
    b.paint(k, (lob_x0, p.yc1, lob_x1, lob_y1), z, z + 2.5, lob.id)
    cab = b.add_space("elevator", _rect_poly(*p.cabin), z, z + CABIN_H, k, "cabin")
    b.paint(k, p.cabin, -BIG, BIG, cab.id, KIND_SHAFT)
    b.paint(k, edoor, z, z + DOOR_H, cab.id, KIND_ELEV_DOOR)
    b.set_mat(k, (edoor[0] - 0.1, edoor[1], edoor[2] + 0.1, edoor[3]), MAT_STEEL)
    ex = (lob_x0 + lob_x1) / 2
    b.node(f"e{k}_lobby", ex, (p.yc1 + lob_y1) / 2, z, "elevator")
    b.node(f"e{k}_cabin", (cab_x0 + cab_x1) / 2, (cab_y0 + cab_y1) / 2, z, "elevator")
    b.link(f"e{k}_lobby", f"e{k}_cabin")
    b.node(f"c{k}_{ex:.2f}", ex, p.yc, z, "corridor")
    b.link(f"c{k}_{ex:.2f}", f"e{k}_lobby")
    return ex


def _rooms(
    b: _Builder, p: _Plan, k: int, rng: np.random.Generator
) -> tuple[list[float], list[tuple[float, float, str]]]:
    """The rooms of storey ``k`` on both sides of the corridor (offices, labs, halls, some
    L-shaped), each with its door, open door leaf, route nodes and furniture.

    Returns the x of their doors' corridor nodes and the door spans ``(x0, x1, side)`` (kept
    clear of the corridor's furniture).
    """
    z = k * p.H
    Lx = p.Lx
    xs: list[float] = []
    door_spans: list[tuple[float, float, str]] = []
    for side in ("north", "south"):
        xstart = p.rooms_x0_north if side == "north" else 0.0
        ry0, ry1 = (p.yn0, p.yn1) if side == "north" else (p.ys0, p.ds)
        xpos = xstart
        while Lx - xpos > 2.5:
            kind = str(rng.choice(["office", "office", "lab", "hall"], p=[0.35, 0.25, 0.25, 0.15]))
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
                _add_door(b, k, (dx0, p.yc1, dx1, p.yn0), z, "y+")
                wall_in = p.yn0
                into = 1.0
            else:
                _add_door(b, k, (dx0, p.ds, dx1, p.yc0), z, "y-")
                wall_in = p.ds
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
            xs.append(dcx)
            door_spans.append((dx0, dx1, side))
            rn = f"r{s.id}"
            b.node(f"{rn}_door", dcx, wall_in - into * WALL / 2, z, "door")
            b.node(f"{rn}_in", dcx, wall_in + into * 1.0, z, "room")
            b.node(f"{rn}_mid", mid_x, (big[1] + big[3]) / 2, z, "room")
            b.node(f"c{k}_{dcx:.2f}", dcx, p.yc, z, "corridor")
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
            f_rng = np.random.default_rng([p.seed, 0xF0, s.id])
            _furnish_room(b, f_rng, big, z, k, kind, clear, side)
    return xs, door_spans


def _street(b: _Builder, p: _Plan) -> float:
    """The entrance door at the east end of the corridor, the entrance area and the street
    (ground floor; open to the sky above), brick facades, street clutter and route nodes.
    Returns the x of the corridor node inside the entrance."""
    Lx, yc = p.Lx, p.yc
    gx0, gy0, gx1, gy1 = p.bounds
    ent_w = min(1.8, p.wc)
    e0 = _snap(yc - ent_w / 2)
    _add_door(b, 0, (Lx, e0, Lx + WALL_EXT, e0 + ent_w), 0.0, "x+")
    ox0, ox1 = Lx + WALL_EXT, Lx + WALL_EXT + p.street_w
    oy0, oy1 = p.ys0 - WALL_EXT - 6.0, p.yn1 + WALL_EXT + 6.0
    ent = b.add_space("outdoor", _rect_poly(ox0, oy0, ox0 + 3.0, oy1), 0.0, BIG, 0, "entrance")
    street = b.add_space("outdoor", _rect_poly(ox0 + 3.0, oy0, ox1, oy1), -0.12, BIG, 0, "street")
    b.paint(0, (ox0, oy0, ox0 + 3.0, oy1), 0.0, BIG, ent.id)
    b.paint(0, (ox0 + 3.0, oy0, ox1, oy1), -0.12, BIG, street.id)
    for kk in range(1, p.n_storeys):
        b.paint(kk, (ox0, oy0, ox1, oy1), -BIG, BIG, ent.id)
        b.paint(kk, (ox0 + 3.0, oy0, ox1, oy1), -BIG, BIG, street.id)
    for kk in range(p.n_storeys):
        b.set_mat(kk, (Lx, gy0, Lx + WALL_EXT, gy1), MAT_BRICK)
        b.set_mat(kk, (ox1, gy0, gx1, gy1), MAT_BRICK)
        b.set_mat(kk, (Lx, gy0, ox1, oy0), MAT_BRICK)
        b.set_mat(kk, (Lx, oy1, ox1, gy1), MAT_BRICK)
    _street_clutter(b, np.random.default_rng([p.seed, 0x57]), (ox0, oy0, ox1, oy1), yc)
    b.node("o_in", Lx - 0.6, yc, 0.0, "corridor")
    b.node("o_door", Lx + WALL_EXT / 2, yc, 0.0, "door")
    b.node("o_front", ox0 + 1.5, yc, 0.0, "outdoor")
    b.node("o_n", ox0 + 1.5, oy1 - 2.0, 0.0, "outdoor")
    b.node("o_s", ox0 + 1.5, oy0 + 2.0, 0.0, "outdoor")
    b.link("o_door", "o_front")
    b.link("o_front", "o_n")
    b.link("o_front", "o_s")
    b.link("o_in", "o_door")
    return Lx - 0.6


def _corridor_chain(b: _Builder, p: _Plan, k: int, cor_x: list[float]) -> None:
    """Route nodes along the corridor's centre line at every x of interest, linked in order."""
    z = k * p.H
    names = []
    for x in sorted({round(v, 2) for v in cor_x}):
        n = f"c{k}_{x:.2f}"
        if n not in b.nodes:
            b.node(n, x, p.yc, z, "corridor")
        names.append(n)
    if p.has_outdoor and k == 0:
        b.edges.setdefault("o_in", [])
        # o_in sits at the same place as the corridor node at Lx - 0.6
        b.link("o_in", f"c0_{round(p.Lx - 0.6, 2):.2f}")
    for a, c in zip(names[:-1], names[1:], strict=True):
        b.link(a, c)


def _stairs_graph(b: _Builder, p: _Plan) -> None:
    """Route graph between storeys: landing k -> flight A -> mid landing -> flight B -> landing
    k + 1, and the elevator cabin from storey to storey."""
    sx0, sy0, sx1, sy1 = p.stair
    cx_a = sx0 + FLIGHT_W / 2
    cx_b = sx1 - FLIGHT_W / 2
    ya0 = sy0 + LANDING
    ya1 = sy1 - LANDING
    for k in range(p.n_storeys - 1):
        z = k * p.H
        b.node(f"s{k}_a0", cx_a, ya0 - 0.15, z, "stairs")
        b.node(f"s{k}_a1", cx_a, ya1 + 0.3, z + p.H / 2, "stairs")
        b.node(f"s{k}_b0", cx_b, ya1 + 0.3, z + p.H / 2, "stairs")
        b.node(f"s{k}_b1", cx_b, ya0 - 0.3, z + p.H, "stairs")
        b.link(f"s{k}_land", f"s{k}_a0")
        b.link(f"s{k}_a0", f"s{k}_a1")
        b.link(f"s{k}_a1", f"s{k}_b0")
        b.link(f"s{k}_b0", f"s{k}_b1")
        b.link(f"s{k}_b1", f"s{k + 1}_land")
        b.link(f"e{k}_cabin", f"e{k + 1}_cabin")


def _windows(b: _Builder, p: _Plan) -> None:
    """The exterior walls of the rooms carry windows (not the stairwell, elevator, entrance)."""
    for k in range(p.n_storeys):
        b.set_mat(k, (p.rooms_x0_north, p.yn1, p.Lx, p.yn1 + WALL_EXT), MAT_WINDOW)
        b.set_mat(k, (0.0, p.ys0 - WALL_EXT, p.Lx, p.ys0), MAT_WINDOW)
        b.set_mat(k, (-WALL_EXT, p.ys0, 0.0, p.ds), MAT_WINDOW)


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
