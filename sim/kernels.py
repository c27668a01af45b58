"""numba kernels of the simulator's renderer: ray marching through the 2.5D band grids of
:mod:`sim.geometry`, analytic clutter intersection, procedural textures and shading.

Only ``@njit`` functions live here; :mod:`sim.render` checks the inputs and calls them.

The marcher (``_trace``) is an Amanatides-Woo grid walk over *rectangles* instead of cells: each
band is split once (``_decompose``) into axis-aligned rectangles of identical cells (same floor,
ceiling, kind and clutter set). Inside one nothing changes, so the ray crosses a whole room or
corridor piece in one step, testing only the floor and ceiling planes, the band border and the
clutter listed for that rectangle; at its border the next cell decides whether a vertical face
(wall, riser, lintel) is hit. All ray parameters are computed from the ray's origin (no
accumulated error), so hit distances are exact for the grid.

Shading (``_shade``): albedo from procedural textures evaluated at the hit's world coordinates,
filtered by the pixel's footprint on the surface (octaves of value noise and cell speckle finer
than a pixel fade to their mean instead of aliasing): tiles, planks, carpet tiles, concrete,
asphalt, pavement with wear; painted walls with scuffs, skirting boards, dado rails, sockets,
and per 1.7 m wall panel shelving with books, whiteboards, pinboards, posters with pictures and
text, low cabinets, lockers, pipes; cable trunking and ceiling cable trays; door frames; brushed
steel; exposed concrete with formwork joints and tie holes; brick facades with windows; interior
windows with venetian blinds and radiators; suspended ceiling tiles with grilles or plaster with
detectors; louvred lamp panels; papers and keyboards on tables. Times the light: ambient + the
2 x 2 nearest lamps of the space's lamp grid (inverse-square law, cosine lobes) + daylight from
the room's window side, times ambient occlusion near floor, wall and ceiling edges and under
clutter; glossy floors add a blurred reflection of the lamps; outdoors, sky ambient plus a sun.
The result is a *linear* exposure (lamps and windows far above a lit wall); the camera's
response (``_tone``, ``_finish``: tone curve, sharpening, sensor noise) is applied by
:mod:`sim.render` after the optics' blur.

Moving objects (people, :mod:`sim.people`) are not in the cell lists: every ray tests
their bounding cylinders after the march (``_hit_dynamic``). Edge pixels get extra sub-pixel
rays (``_edge_mask``, ``_subpixel_rays``; :mod:`sim.render` averages them).

Every integer code (hit types, cell kinds, materials, floor and wall types, the ``S_*`` /
``G_*`` table columns) is defined once, here (the geometry and the material tables import it);
the integer hashes mask their products explicitly, so the kernels give the same results compiled
and under ``NUMBA_DISABLE_JIT=1`` (tests/unit/test_sim_kernels.py).

Array conventions (all C-contiguous):

- grid: ``floor`` float32 (nb, ny, nx), ``space`` int16, ``kind``/``mat`` uint8,
  ``band_z`` float64 (nb + 1,), ``gorg`` float64 (2,) (world xy of cell (0, 0)).
- rectangles: ``rect_id`` int32 (nb, ny, nx), ``rects`` int32 (n, 5) ``[c0, r0, c1, r1, band]``,
  ``rect_fc`` float64 (n, 2) floor and ceiling, ``rect_kind`` uint8 (n,), ``rect_obj`` int32
  (n, 2) ``[start, end)`` into ``obj_list``.
- clutter: ``objs`` float64 (M, 10) rows ``[shape, cx, cy, hx, hy, cos, sin, z0, z1, material]``
  (``SHAPE_BOX``, ``SHAPE_CYLINDER``; for people the material's fractional part is the
  person's shade), ``obj_list`` int32 object indices (static clutter only); ``dyn`` float64
  (P, 7) ``[cx, cy, radius, z0, z1, first, end]`` the moving objects' bounds and rows.
- ``cab`` float64 (4,) ``[cabin floor z, cabin ceiling z, storey whose elevator door is open (-1:
  none), unused]``.
- ``smat`` float64 (n_spaces, NP) material of every space, ``cmat`` float64 (n_materials, 4)
  clutter materials, ``gp`` float64 global parameters; columns are named in
  :mod:`sim.textures`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Every integer code shared by the simulator's geometry, material tables and these kernels,
# defined here, in the kernels' own file: numba freezes a module global into a compiled kernel
# as a constant, and its cache tracks only the file the kernel is in (a code defined in another
# file and changed there would stay its old value in the cached kernels). Plain ``int`` s (not
# an ``IntEnum``): ``kind == KIND_SHAFT`` costs what ``kind == 1`` did.

#: storey height (floor to floor), m
STOREY_H = 3.0

# ----------------------------------------------------------------------- cell kinds (Grid.kind)
KIND_NORMAL = 0
KIND_SHAFT = 1  # elevator shaft: floor and ceiling come from the cabin position
KIND_ELEV_DOOR = 2  # sliding-door opening: open only at the storey where the cabin stands

# ------------------------------------------- materials of solid cells (Grid.mat, wall faces)
MAT_PAINT = 0  # the paint of the space the face looks into
MAT_FRAME = 1  # a door frame
MAT_BRICK = 2
MAT_STEEL = 3
MAT_CONCRETE = 4
MAT_WINDOW = 5  # exterior wall with a row of windows (bright panes)

# ---------------------------------------- clutter materials (rows of textures.clutter_materials)
CL_WOOD = 0
CL_CARDBOARD = 1
CL_METAL = 2
CL_PLANT = 3
CL_FABRIC = 4
CL_DOOR = 5
CL_CAR = 6
CL_SKIN = 7  # people: faces and hands
CL_CLOTH = 8  # people: clothes (dark to mid, per person)
#: number of clutter materials
N_CLUTTER_MATERIALS = 9

# ----------------------------------------- clutter shapes (column 0 of the renderer's objects)
SHAPE_BOX = 0
SHAPE_CYLINDER = 1

# -------------------------------------- texture types of clutter (column 1 of a material row)
TEX_WOOD = 0
TEX_CARDBOARD = 1
TEX_METAL = 2
TEX_FOLIAGE = 3
TEX_FABRIC = 4
TEX_CAR = 5
TEX_SKIN = 6
TEX_CLOTH = 7

# ---------------------------------------------------- floor coverings (S_FLOOR_TYPE of a space)
FLOOR_TILES = 0
FLOOR_WOOD = 1
FLOOR_CARPET = 2
FLOOR_CONCRETE = 3
FLOOR_ASPHALT = 4
FLOOR_PAVEMENT = 5

# ------------------------------------------------------ wall finishes (S_WALL_TYPE of a space)
WALL_PAINT = 0
WALL_BRICK = 1
WALL_STEEL = 2
WALL_CONCRETE = 3

# ---------------------------------------------------- ceiling types (S_CEIL_TYPE of a space)
CEIL_PLASTER = 0
CEIL_TILES = 1

# --------------------------------------------------------------------- hit types of the marcher
HIT_SKY = 0
HIT_FLOOR = 1
HIT_CEIL = 2
HIT_FACE = 3
HIT_OBJ = 4

# ------------------------------------------------------------ columns of the space table (smat)
S_WALL_ALB = 0
S_WALL_NOISE = 1
S_FLOOR_TYPE = 2
S_FLOOR_ALB = 3
S_FLOOR_CONTRAST = 4
S_TILE = 5
S_CEIL_ALB = 6
S_CEIL_TYPE = 7
S_LAMP_SP = 8
S_LAMP_I = 9
S_LAMP_X0 = 10
S_LAMP_Y0 = 11
S_LAMP_NX = 12
S_LAMP_NY = 13
S_LAMP_Z = 14
S_POSTER = 15
S_SEED = 16
S_SKIRT_ALB = 17
S_WALL_TYPE = 18
S_FRAME_ALB = 19
S_AMBIENT = 20
S_OUTDOOR = 21
S_BX0 = 22
S_BY0 = 23
S_BX1 = 24
S_BY1 = 25
S_STOREY_Z = 26
S_WIN_X = 27  # unit xy direction towards the room's windows (0, 0: none)
S_WIN_Y = 28
S_DAYLIGHT = 29  # strength of the daylight coming through them
S_CEIL_H = 30  # ceiling height above the storey's floor, m
S_SHELF = 31  # share of wall panels carrying shelving (books, binders)
S_BOARD = 32  # share of wall panels carrying a whiteboard
S_TRAY = 33  # 1: a cable trunking runs along the walls under the ceiling
S_CARPET_TILE = 34  # carpet tile size, m
S_GRIME = 35  # strength of the low-frequency dirt and wear on floors
S_LOW = 36  # share of wall panels with a low cabinet or chest of drawers in front
S_LOCKER = 37  # share of wall panels with a row of steel lockers
#: number of columns of the space table
NP = 38

# ------------------------------------------------------------ entries of the global table (gp)
G_SUN_X = 0
G_SUN_Y = 1
G_SUN_Z = 2
G_SUN_I = 3
G_SKY = 4
G_GAMMA = 5
G_GAIN = 6
G_STEEL_ALB = 7
G_BRICK_ALB = 8
G_CONCRETE_ALB = 9
G_SEED = 10
G_PIX = 11  # angular size of a pixel, rad (footprint of a ray, for texture filtering)
#: length of the global table
NG = 16

#: fastmath flags of the render kernels (one named setting; the marcher never relies on NaN/inf
#: arithmetic, it tests them explicitly)
FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}

#: marker for "solid" (floor) / "open" (floor below the band): larger than any coordinate
BIG = 1.0e6
INF = np.inf


def _probe_no_nrt() -> dict:
    """numba options of the per-ray helpers: no reference counting if this numba allows it.

    The helpers take many arrays and are called once per ray; with NRT on, every call increfs
    and decrefs each array argument (atomic operations), which cost four times the ray march
    itself (measured: 29 ms -> 7 ms for a 640x480 omni frame). They never allocate, so NRT is not
    needed there. ``_nrt`` is a numba compiler flag; if a numba version drops it, fall back.
    """
    try:
        njit(_nrt=False)(lambda: 0)()
        return {"_nrt": False}
    except Exception:  # noqa: BLE001 - any failure means "not supported here"
        return {}


_NO_NRT = _probe_no_nrt()
#: decorator of the per-ray helpers (no allocation inside)
hot = njit(cache=True, nogil=True, fastmath=FASTMATH, **_NO_NRT)

# ---------------------------------------------------------------------------------------- noise
#: low-bit masks of the integer hashes (see :func:`_hash3`)
_M53 = (1 << 53) - 1
_M40 = (1 << 40) - 1
_M62 = (1 << 62) - 1


@njit(cache=True, nogil=True, inline="always")
def _hash3(i, j, k):
    """Integer hash of three ints to a float in [0, 1).

    The result is the low 24 bits of ``h2 ^ (h2 >> 16)``; they depend only on the low 40 bits of
    ``h2`` and those only on the low 53 bits of ``h1``. Each stage is masked to the bits the next
    one uses, so the products' overflow is harmless and explicit: compiled, int64 wraps around
    modulo 2**64; under ``NUMBA_DISABLE_JIT`` Python's ints do not overflow at all; both keep the
    same low bits, so both give the same hash (and the same as before the masks). ``int()``
    turns numpy scalars (int32 grid indices) into int64 / Python ints first: a numpy int32
    product would wrap at 32 bits, or raise.
    """
    h = ((int(i) * 73856093) ^ (int(j) * 19349663) ^ (int(k) * 83492791)) & _M53
    h = ((h ^ (h >> 13)) * 1274126177) & _M40
    h = h ^ (h >> 16)
    return (h & 0xFFFFFF) / 16777216.0


@hot
def _vnoise(x, y, seed):
    """Smooth value noise in [0, 1] on the plane."""
    fx = math.floor(x)
    fy = math.floor(y)
    ix = int(fx)
    iy = int(fy)
    tx = x - fx
    ty = y - fy
    tx = tx * tx * (3.0 - 2.0 * tx)
    ty = ty * ty * (3.0 - 2.0 * ty)
    a = _hash3(ix, iy, seed)
    b = _hash3(ix + 1, iy, seed)
    c = _hash3(ix, iy + 1, seed)
    d = _hash3(ix + 1, iy + 1, seed)
    return (a + (b - a) * tx) * (1.0 - ty) + (c + (d - c) * tx) * ty


@njit(cache=True, nogil=True, inline="always")
def _frac(x):
    return x - math.floor(x)


@hot
def _octaves(x, y, seed, n, fp):
    """``n`` octaves of value noise (frequency x 2.03 and amplitude x 0.5 per octave) in [0, 1].

    Octaves whose wavelength is below two footprints ``fp`` (same unit as x, y) would only alias
    into pixel noise: they are replaced by their mean (a box-filtered texture, cheaper too).
    """
    acc = 0.0
    amp = 0.5
    norm = 0.0
    f = 1.0
    for k in range(n):
        if f * fp > 0.5:
            rest = 2.0 * amp * (1.0 - 0.5 ** (n - k))  # amplitudes of the octaves left out
            acc += 0.5 * rest
            norm += rest
            break
        acc += amp * _vnoise(x * f + 13.7 * k, y * f - 7.3 * k, seed + 31 * k)
        norm += amp
        amp *= 0.5
        f *= 2.03
    return acc / norm


@hot
def _speckle(x, y, freq, seed, fp):
    """Cell noise of ``freq`` cells per unit in [-0.5, 0.5], attenuated when the cells are
    smaller than the footprint ``fp`` (the average of many cells over a pixel is flatter)."""
    h = _hash3(int(math.floor(x * freq)), int(math.floor(y * freq)), seed) - 0.5
    cells = freq * fp
    if cells > 1.0:
        h /= cells
    return h


# ---------------------------------------------------------------------------------- intersection
@hot
def _hit_obj(objs, i, ox, oy, oz, dx, dy, dz):
    """Distance along the ray to clutter object ``i``, or -1 (also when the origin is inside)."""
    cx = objs[i, 1]
    cy = objs[i, 2]
    z0 = objs[i, 7]
    z1 = objs[i, 8]
    px = ox - cx
    py = oy - cy
    if objs[i, 0] == SHAPE_BOX:
        c = objs[i, 5]
        s = objs[i, 6]
        hx = objs[i, 3]
        hy = objs[i, 4]
        lx = c * px + s * py
        ly = -s * px + c * py
        ldx = c * dx + s * dy
        ldy = -s * dx + c * dy
        tn = -INF
        tf = INF
        if ldx != 0.0:
            t1 = (-hx - lx) / ldx
            t2 = (hx - lx) / ldx
            if t1 > t2:
                t1, t2 = t2, t1
            tn = max(tn, t1)
            tf = min(tf, t2)
        elif abs(lx) > hx:
            return -1.0
        if ldy != 0.0:
            t1 = (-hy - ly) / ldy
            t2 = (hy - ly) / ldy
            if t1 > t2:
                t1, t2 = t2, t1
            tn = max(tn, t1)
            tf = min(tf, t2)
        elif abs(ly) > hy:
            return -1.0
        if dz != 0.0:
            t1 = (z0 - oz) / dz
            t2 = (z1 - oz) / dz
            if t1 > t2:
                t1, t2 = t2, t1
            tn = max(tn, t1)
            tf = min(tf, t2)
        elif oz < z0 or oz > z1:
            return -1.0
        if tn <= tf and tn > 1e-6:
            return tn
        return -1.0
    # vertical cylinder
    r = objs[i, 3]
    best = INF
    a = dx * dx + dy * dy
    if a > 1e-18:
        bq = px * dx + py * dy
        cq = px * px + py * py - r * r
        disc = bq * bq - a * cq
        if disc >= 0.0:
            t = (-bq - math.sqrt(disc)) / a
            if t > 1e-6:
                z = oz + t * dz
                if z0 <= z <= z1:
                    best = t
    if dz != 0.0:
        for zc in (z0, z1):
            t = (zc - oz) / dz
            if 1e-6 < t < best:
                qx = px + t * dx
                qy = py + t * dy
                if qx * qx + qy * qy <= r * r:
                    best = t
    if best < INF:
        return best
    return -1.0


@njit(cache=True, nogil=True)
def _object_keys(obj_start, obj_list, nb, ny, nx):
    """(nb, ny, nx) int64 key of every cell's clutter set (0: none; equal sets, equal keys)."""
    key = np.zeros(nb * ny * nx, np.int64)
    for i in range(nb * ny * nx):
        h = 0
        for j in range(obj_start[i], obj_start[i + 1]):
            # the low 62 bits of the polynomial: int64 wraparound (compiled) and Python's exact
            # ints (NUMBA_DISABLE_JIT) agree on them; int() keeps the int32 entry from
            # overflowing at 32 bits
            h = (h * 1000003 + int(obj_list[j]) + 1) & _M62
        key[i] = h
    return key.reshape(nb, ny, nx)


@njit(cache=True, nogil=True)
def _decompose(floor, ceil, kind, objkey):
    """Greedy split of every band into rectangles of identical cells (floor, ceiling, kind and
    clutter set): rows of equal cells are grown right, then down.

    Returns
    -------
    rect_id : (nb, ny, nx) int32
        Rectangle of every cell.
    rects : (n, 5) int32
        ``[c0, r0, c1, r1, band]`` inclusive cell bounds.
    """
    nb, ny, nx = floor.shape
    rid = np.full((nb, ny, nx), -1, np.int32)
    out = np.empty((nb * ny * nx // 4 + 16, 5), np.int32)
    n = 0
    for b in range(nb):
        for r in range(ny):
            for c in range(nx):
                if rid[b, r, c] >= 0:
                    continue
                f = floor[b, r, c]
                cl = ceil[b, r, c]
                k = kind[b, r, c]
                ok_ = objkey[b, r, c]
                c1 = c
                while (
                    c1 + 1 < nx
                    and rid[b, r, c1 + 1] < 0
                    and floor[b, r, c1 + 1] == f
                    and ceil[b, r, c1 + 1] == cl
                    and kind[b, r, c1 + 1] == k
                    and objkey[b, r, c1 + 1] == ok_
                ):
                    c1 += 1
                r1 = r
                while r1 + 1 < ny:
                    good = True
                    for cc in range(c, c1 + 1):
                        if (
                            rid[b, r1 + 1, cc] >= 0
                            or floor[b, r1 + 1, cc] != f
                            or ceil[b, r1 + 1, cc] != cl
                            or kind[b, r1 + 1, cc] != k
                            or objkey[b, r1 + 1, cc] != ok_
                        ):
                            good = False
                            break
                    if not good:
                        break
                    r1 += 1
                if n >= out.shape[0]:
                    bigger = np.empty((out.shape[0] * 2, 5), np.int32)
                    bigger[:n] = out[:n]
                    out = bigger
                rid[b, r : r1 + 1, c : c1 + 1] = n
                out[n, 0] = c
                out[n, 1] = r
                out[n, 2] = c1
                out[n, 3] = r1
                out[n, 4] = b
                n += 1
    return rid, out[:n].copy()


@njit(cache=True, nogil=True, inline="always")
def _rect_fc(rect_fc, rect_kind, cab, q, b):
    """Floor and ceiling of rectangle ``q`` (band ``b``), with the elevator cabin and doors."""
    k = rect_kind[q]
    if k == KIND_SHAFT:
        return cab[0], cab[1]
    if k == KIND_ELEV_DOOR and b != int(cab[2]):
        return BIG, -BIG
    return rect_fc[q, 0], rect_fc[q, 1]


# events of the marcher inside one rectangle (whichever comes first)
EV_NONE = 0
EV_FLOOR = 1
EV_CEIL = 2
EV_BAND_DOWN = 3
EV_BAND_UP = 4


@hot
def _trace(
    ox,
    oy,
    oz,
    dx,
    dy,
    dz,
    b,
    rect_id,
    rects,
    rect_fc,
    rect_kind,
    rect_obj,
    band_z,
    gx0,
    gy0,
    cell,
    obj_list,
    objs,
    cab,
):
    """March one ray through the band grids, one uniform rectangle per step.

    Returns
    -------
    (t, hit, band, row, col, axis, from_row, from_col, obj)
        ``t`` distance (inf for the sky), ``hit`` one of ``HIT_*``; for faces ``axis`` 0 means the
        face is normal to x, 1 normal to y, (row, col) is the cell behind the face and
        (from_row, from_col) the cell in front of it.
    """
    nb, ny, nx = rect_id.shape
    icell = 1.0 / cell
    # ray origin in cell units (the grid corner at 0)
    ux = (ox - gx0) * icell
    uy = (oy - gy0) * icell
    c = int(math.floor(ux))
    r = int(math.floor(uy))
    if c < 0 or c >= nx or r < 0 or r >= ny:
        return INF, HIT_SKY, b, r, c, 0, r, c, -1
    # per cell-unit of x / y travelled, the ray parameter grows by cell / d
    idx = cell / dx if dx != 0.0 else INF
    idy = cell / dy if dy != 0.0 else INF
    ddx = dx * icell
    ddy = dy * icell
    idz = 1.0 / dz if dz != 0.0 else INF
    if dz < 0.0:
        tb = (band_z[b] - oz) * idz
    elif dz > 0.0:
        tb = (band_z[b + 1] - oz) * idz
    else:
        tb = INF
    best_t = INF
    best_o = -1
    f0, c0_ = _rect_fc(rect_fc, rect_kind, cab, rect_id[b, r, c], b)
    if not (f0 <= oz <= c0_):
        # the camera is inside a wall, a slab or a step: nothing to see (range 0)
        return 0.0, HIT_FLOOR, b, r, c, 0, r, c, -1
    for _ in range(100000):
        q = rect_id[b, r, c]
        f, cl = _rect_fc(rect_fc, rect_kind, cab, q, b)
        for j in range(rect_obj[q, 0], rect_obj[q, 1]):
            oi = obj_list[j]
            to = _hit_obj(objs, oi, ox, oy, oz, dx, dy, dz)
            if to > 0.0 and to < best_t:
                best_t = to
                best_o = oi
        c0 = rects[q, 0]
        r0 = rects[q, 1]
        c1 = rects[q, 2]
        r1 = rects[q, 3]
        if dx > 0.0:
            tx = (c1 + 1 - ux) * idx
        elif dx < 0.0:
            tx = (c0 - ux) * idx
        else:
            tx = INF
        if dy > 0.0:
            ty = (r1 + 1 - uy) * idy
        elif dy < 0.0:
            ty = (r0 - uy) * idy
        else:
            ty = INF
        t_exit = min(tx, ty)
        # floor, ceiling or the band border, whichever comes first
        t_ev = INF
        ev = EV_NONE  # which of the events below comes first
        if dz < 0.0:
            t_ev = tb
            ev = EV_BAND_DOWN
            if f > -BIG * 0.5:
                tf = (f - oz) * idz
                if tf < tb:
                    t_ev = tf
                    ev = EV_FLOOR
        elif dz > 0.0:
            t_ev = tb
            ev = EV_BAND_UP
            if cl < BIG * 0.5:
                tc = (cl - oz) * idz
                if tc < tb:
                    t_ev = tc
                    ev = EV_CEIL
        if best_o >= 0 and best_t <= min(t_ev, t_exit):
            return best_t, HIT_OBJ, b, r, c, 0, r, c, best_o
        if t_ev <= t_exit:
            if ev == EV_FLOOR:
                return t_ev, HIT_FLOOR, b, r, c, 0, r, c, -1
            if ev == EV_CEIL:
                return t_ev, HIT_CEIL, b, r, c, 0, r, c, -1
            nbnd = b - 1 if ev == EV_BAND_DOWN else b + 1
            if nbnd < 0 or nbnd >= nb:
                break
            # the cell where the ray crosses the border (it may have moved inside the rectangle)
            c = min(max(int(math.floor(ux + t_ev * ddx)), c0), c1)
            r = min(max(int(math.floor(uy + t_ev * ddy)), r0), r1)
            zb = band_z[b] if ev == EV_BAND_DOWN else band_z[b + 1]
            b = nbnd
            tb = (band_z[b] - oz) * idz if ev == EV_BAND_DOWN else (band_z[b + 1] - oz) * idz
            q2 = rect_id[b, r, c]
            f2, c2 = _rect_fc(rect_fc, rect_kind, cab, q2, b)
            if not (f2 < zb < c2):
                # the slab of the next band starts right at the border
                return t_ev, HIT_FLOOR if ev == EV_BAND_DOWN else HIT_CEIL, b, r, c, 0, r, c, -1
            continue
        # leave the rectangle: the next cell on the far side
        t = t_exit
        if tx <= ty:
            fc = c1 if dx > 0.0 else c0
            c2i = fc + 1 if dx > 0.0 else fc - 1
            r2i = min(max(int(math.floor(uy + t * ddy)), r0), r1)
            fr = r2i
            axis = 0
        else:
            fr = r1 if dy > 0.0 else r0
            r2i = fr + 1 if dy > 0.0 else fr - 1
            c2i = min(max(int(math.floor(ux + t * ddx)), c0), c1)
            fc = c2i
            axis = 1
        if c2i < 0 or c2i >= nx or r2i < 0 or r2i >= ny:
            break
        z = oz + t * dz
        q2 = rect_id[b, r2i, c2i]
        f2, c2 = _rect_fc(rect_fc, rect_kind, cab, q2, b)
        if z < f2 or z > c2:
            if best_o >= 0 and best_t <= t:
                return best_t, HIT_OBJ, b, r, c, 0, r, c, best_o
            return t, HIT_FACE, b, r2i, c2i, axis, fr, fc, -1
        r = r2i
        c = c2i
    if best_o >= 0:
        return best_t, HIT_OBJ, b, r, c, 0, r, c, best_o
    return INF, HIT_SKY, b, r, c, 0, r, c, -1


# -------------------------------------------------------------------------------------- shading
#: softening of the lamps' inverse-square law, m^2 (a 0.6 m panel is not a point)
LAMP_SOFT = 0.25
#: radiance of a lamp panel's diffuser per unit of lamp intensity (saturates the sensor)
LAMP_RADIANCE = 6.0


@hot
def _lamps(sm, px, py, pz, nx_, ny_, nz_):
    """Light reaching a surface point from the lamp grid of its space (no shadows).

    Inverse-square law from the 2 x 2 nearest lamps (cosine at the surface, a downward lobe at
    the panel): strong under a lamp, dim in the corners between them, so the frame has the
    dynamic range of a lit interior. Ceilings get the light bounced off the floor plus a halo
    around each fitting.
    """
    amb = sm[S_AMBIENT]
    inten = sm[S_LAMP_I]
    nlx = int(sm[S_LAMP_NX])
    nly = int(sm[S_LAMP_NY])
    if inten <= 0.0 or nlx <= 0 or nly <= 0:
        return amb
    sp = sm[S_LAMP_SP]
    x0 = sm[S_LAMP_X0]
    y0 = sm[S_LAMP_Y0]
    lz = sm[S_LAMP_Z] - 0.05
    if nz_ < -0.5:
        # ceilings face away from the lamps: bounce light, and a halo around the nearest fitting
        i = min(max(int(math.floor((px - x0) / sp + 0.5)), 0), nlx - 1)
        j = min(max(int(math.floor((py - y0) / sp + 0.5)), 0), nly - 1)
        ex = px - (x0 + i * sp)
        ey = py - (y0 + j * sp)
        return amb + inten * (0.12 + 0.5 * math.exp(-(ex * ex + ey * ey) / 0.3))
    i0 = int(math.floor((px - x0) / sp))
    j0 = int(math.floor((py - y0) / sp))
    acc = 0.0
    for i in range(i0, i0 + 2):
        if i < 0 or i >= nlx:
            continue
        lx = x0 + i * sp
        for j in range(j0, j0 + 2):
            if j < 0 or j >= nly:
                continue
            ly = y0 + j * sp
            vx = lx - px
            vy = ly - py
            vz = lz - pz
            d2 = vx * vx + vy * vy + vz * vz + 1e-6
            d = math.sqrt(d2)
            cosn = (vx * nx_ + vy * ny_ + vz * nz_) / d
            # lamps shine downwards (cosine lobe of a ceiling panel)
            cosl = max(-vz / d, 0.0)
            acc += max(cosn, 0.0) * (0.2 + 0.8 * cosl) / (d2 + LAMP_SOFT)
    return amb + 2.2 * inten * acc


@hot
def _floor_albedo(sm, x, y, seed, fp):
    """Albedo of a floor at world (x, y); ``fp`` the pixel footprint there, m."""
    ftype = int(sm[S_FLOOR_TYPE])
    alb = sm[S_FLOOR_ALB]
    con = sm[S_FLOOR_CONTRAST]
    # wear and dirt: low-frequency blotches, several octaves
    grime = 1.0 + sm[S_GRIME] * (_octaves(x * 0.6, y * 0.6, seed + 40, 4, fp * 0.6) - 0.5)
    if ftype == FLOOR_TILES:  # tiles with grout, mottled (terrazzo-like) surface
        size = sm[S_TILE]
        u = x / size
        v = y / size
        g = 0.006 / size
        fu = _frac(u)
        fv = _frac(v)
        if fu < g or fv < g:
            return alb * 0.45 * grime
        h = _hash3(int(math.floor(u)), int(math.floor(v)), seed)
        mott = 0.8 + 0.4 * _octaves(x * 4.0, y * 4.0, seed + 3, 3, fp * 4.0)
        return alb * (1.0 + con * (h - 0.5)) * mott * (1.0 + 0.3 * _speckle(x, y, 90.0, seed, fp))
    if ftype == FLOOR_WOOD:  # wooden planks along x, grain and knots
        row = int(math.floor(y / 0.14))
        off = _hash3(row, 7, seed) * 1.3
        col = int(math.floor((x + off) / 1.3))
        fu = _frac((x + off) / 1.3)
        fv = _frac(y / 0.14)
        if fv < 0.03 or fu < 0.004:
            return alb * 0.45 * grime
        h = _hash3(row, col, seed)
        grain = math.sin(60.0 * y + 6.0 * _octaves(x * 1.5, y * 12.0, seed + row, 3, fp * 12.0))
        return alb * (1.0 + 1.5 * con * (h - 0.5)) * (0.88 + 0.12 * grain) * grime
    if (
        ftype == FLOOR_CARPET
    ):  # carpet tiles (pile direction turned a quarter per tile), loop grid, speckle
        ts = sm[S_CARPET_TILE]
        iu = int(math.floor(x / ts))
        iv = int(math.floor(y / ts))
        turn = 0.93 if (iu + iv) % 2 == 0 else 1.07
        if _frac(x / ts) < 0.012 or _frac(y / ts) < 0.012:
            turn *= 0.85  # the seams
        loops = 1.0 + 0.45 * _speckle(x, y, 40.0, seed + 1, fp)
        fine = 1.0 + 0.35 * _speckle(x + 0.37, y, 130.0, seed, fp)
        return alb * turn * loops * fine * grime
    if ftype == FLOOR_CONCRETE:  # concrete / stone
        sp = 1.0 + 0.3 * _speckle(x, y, 60.0, seed, fp)
        return alb * (0.7 + 0.55 * _octaves(x * 2.0, y * 2.0, seed + 9, 4, fp * 2.0)) * sp
    if ftype == FLOOR_ASPHALT:  # asphalt with a dashed centre line
        xc = 0.5 * (sm[S_BX0] + sm[S_BX1])
        if abs(x - xc) < 0.07 and _frac(y / 4.0) < 0.5:
            return 0.75
        sp = 1.0 + 0.5 * _speckle(x, y, 50.0, seed, fp)
        return alb * sp * (0.8 + 0.4 * _octaves(x * 0.7, y * 0.7, seed + 2, 4, fp * 0.7))
    # pavement slabs
    u = x / 0.4
    v = y / 0.4
    if _frac(u) < 0.03 or _frac(v) < 0.03:
        return alb * 0.55
    h = _hash3(int(math.floor(u)), int(math.floor(v)), seed)
    return alb * (0.8 + 0.4 * h) * (0.85 + 0.3 * _octaves(x * 2.0, y * 2.0, seed, 3, fp * 2.0))


@hot
def _shelving(a, zr, seed, fp):
    """Albedo of a shelf unit against a wall: ``a`` along it, ``zr`` height above the floor
    (both m, from the unit's corner; the unit is 1.4 m wide and 2 m high): a dark carcass, five
    boards, rows of books and binders of random width, colour and height."""
    if a < 0.03 or a > 1.37 or zr > 1.97:
        return 0.2  # carcass sides and top
    k = int(math.floor(zr / 0.4))
    zs = zr - k * 0.4
    if zs < 0.025:
        return 0.55  # the front edge of a board (caught by the light)
    if k == 0 and zs < 0.1:
        return 0.12  # plinth
    # books: cells of 2.5 cm, merged into books of 1..3 cells by a hash
    cell = int(math.floor(a / 0.025))
    hb = _hash3(cell // 2, k, seed + 50)
    if hb < 0.12:  # a gap on the shelf: the dark back
        return 0.05
    top = 0.2 + 0.15 * _hash3(cell // 2, k, seed + 51)
    if zs > top:
        return 0.06  # the shadowed space above the books
    if _frac(a / 0.025) < 0.1 and 0.025 / fp > 1.5:
        return 0.08  # the gap between two spines
    base = 0.06 + 0.8 * _hash3(cell // 2, k, seed + 52) ** 1.5
    if abs(zs - 0.7 * top) < 0.012:
        return base * 0.4 + 0.4  # a label on the spine
    return base


@hot
def _cabinet(a, zr, w, h, style, seed, fp):
    """A low cabinet against a wall, ``w`` wide and ``h`` high, local (a, zr) from its lower left
    corner, m: a dark plinth, doors or drawers with gaps and handles, a bright top edge."""
    body = 0.62 + 0.2 * style if style < 0.5 else 0.22 + 0.25 * style
    if zr > h - 0.025:
        return min(body + 0.25, 0.9)  # the top's front edge
    if zr < 0.08:
        return 0.08  # plinth, in the shadow of the doors
    if a < 0.01 or a > w - 0.01:
        return body * 0.45
    if style < 0.35:  # drawers: horizontal gaps, a handle in the middle of each
        k = int(math.floor((zr - 0.08) / 0.2))
        zd = zr - 0.08 - k * 0.2
        if zd < 0.008 and 0.008 / fp > 0.3:
            return 0.06
        if abs(zd - 0.15) < 0.012 and abs(a - 0.5 * w) < 0.08:
            return 0.12
    else:  # two doors per 0.8 m, a gap between them and handles at the top
        nd = max(int(w / 0.4), 1)
        dw = w / nd
        fd = (a / dw) - math.floor(a / dw)
        if fd * dw < 0.006 or (1.0 - fd) * dw < 0.006:
            return 0.06
        side = 0.03 if int(math.floor(a / dw)) % 2 == 1 else dw - 0.05
        if abs(zr - (h - 0.12)) < 0.05 and abs(fd * dw - side - 0.01) < 0.012:
            return 0.1
    return body * (1.0 + 0.12 * _speckle(a, zr, 90.0, seed, fp))


@hot
def _lockers(a, zr, alb, seed, fp):
    """A row of steel lockers (doors 0.3 m wide, 1.85 m high), local (a, zr), m: gaps, vent
    slots, a handle and a number plate on each door."""
    if zr > 1.85:
        return 0.25 if zr < 1.87 else -1.0  # the top edge; above it the wall
    if zr < 0.1:
        return 0.1
    k = int(math.floor(a / 0.3))
    fa = a - k * 0.3
    if fa < 0.008:
        return 0.05
    door = alb * (0.9 + 0.2 * _hash3(k, 5, seed))
    if 1.55 < zr < 1.75 and 0.06 < fa < 0.24 and _frac(zr / 0.04) < 0.45:
        return 0.08  # vent slots
    if abs(zr - 1.05) < 0.06 and abs(fa - 0.26) < 0.012:
        return 0.1  # handle
    if abs(zr - 1.4) < 0.025 and abs(fa - 0.15) < 0.04:
        return 0.85  # number plate
    return door * (1.0 + 0.2 * _speckle(fa, zr * 0.02, 300.0, seed + k, fp))


@hot
def _whiteboard(a, b, w, h, seed, fp):
    """A whiteboard ``w`` x ``h`` m, local (a, b) from its lower left corner: aluminium frame,
    a pen tray, handwriting and smears on a bright glossy board."""
    if a < 0.02 or a > w - 0.02 or b < 0.02 or b > h - 0.02:
        return 0.5
    if b < 0.05:
        return 0.3  # the pen tray's shadow
    alb = 0.85 * (1.0 - 0.06 * _octaves(a * 3.0, b * 3.0, seed + 60, 3, fp * 3.0))
    # text blocks: lines of handwriting 7 cm apart in a few rectangles
    blk = _hash3(int(math.floor(a / 0.5)), int(math.floor(b / 0.3)), seed + 61)
    if blk < 0.55:
        ln = _frac(b / 0.07)
        wob = 0.3 * math.sin(a * 47.0 + 9.0 * blk) + 0.25 * math.sin(a * 131.0)
        if (
            abs(ln - 0.5 - 0.15 * wob) < 0.09
            and _hash3(int(math.floor(a / 0.06)), int(b / 0.07), seed + 62) > 0.25
        ):
            return 0.12 if blk < 0.35 else 0.3
    return alb


@hot
def _poster(a, b, seed, idx, fp):
    """A printed poster, local (a, b) in [0, 1]: a margin, a picture (shapes and photo-like
    noise of high contrast), a title and lines of text."""
    if a < 0.04 or a > 0.96 or b < 0.03 or b > 0.97:
        return 0.85
    style = _hash3(idx, 3, seed + 70)
    if b > 0.42:  # the picture
        v = _octaves(a * 4.0 + idx, b * 5.0, seed + idx, 4, fp * 5.0)
        if style < 0.4:  # photo-like
            return 0.04 + 0.9 * min(max((v - 0.3) * 2.5, 0.0), 1.0)
        # a chart or diagram: blocks of flat colour
        cc = _hash3(int(a * 5.0), int(b * 6.0), seed + idx)
        return 0.08 + 0.8 * cc
    if b > 0.32:  # the title, large letters
        if _frac(a * 14.0) < 0.6 and _hash3(int(a * 14.0), idx, seed + 71) > 0.2:
            return 0.1
        return 0.85
    # body text: thin lines of words
    if _frac(b * 30.0) < 0.45 and _hash3(int(a * 12.0), int(b * 30.0), seed + idx) > 0.15:
        return 0.45 if 1.0 / 30.0 < 2.0 * fp else 0.15
    return 0.85


@hot
def _brick(u, z, alb, seed):
    row = int(math.floor(z / 0.075))
    off = 0.1125 if row % 2 == 1 else 0.0
    col = int(math.floor((u + off) / 0.225))
    if _frac(z / 0.075) < 0.13 or _frac((u + off) / 0.225) < 0.045:
        return alb * 1.35
    h = _hash3(row, col, seed)
    return alb * (0.7 + 0.6 * h) * (0.9 + 0.2 * _vnoise(u * 20.0, z * 20.0, seed))


@hot
def _concrete(u, z, alb, seed, fp):
    """Exposed concrete: blotches, the joints of its 2.4 x 1.2 m formwork panels and rows of
    tie holes, pores."""
    fu = _frac(u / 2.4)
    fz = _frac(z / 1.2)
    if (fu < 0.004 or fz < 0.008) and 0.01 / fp > 0.3:
        return alb * 0.7
    tu = _frac(u / 0.6) - 0.5
    tz = _frac(z / 0.6) - 0.5
    if tu * tu + tz * tz < 0.0025:
        return alb * 0.35  # a tie hole
    blot = 0.7 + 0.55 * _octaves(u * 2.0, z * 2.0, seed, 4, fp * 2.0)
    return alb * blot * (1.0 + 0.25 * _speckle(u, z, 80.0, seed + 1, fp))


@hot
def _wall_albedo(sm, gp, u, z, plane, floor_z, mat_to, kind_to, seed, fp):
    """Albedo of a vertical wall face at along-wall coordinate ``u`` and height ``z``; ``fp`` the
    pixel footprint there, m. Above 1.5: a window (emissive daylight)."""
    wtype = int(sm[S_WALL_TYPE])
    zr = z - sm[S_STOREY_Z]
    if kind_to == KIND_ELEV_DOOR or mat_to == MAT_STEEL or wtype == WALL_STEEL:  # elevator
        alb = gp[G_STEEL_ALB]
        if kind_to == KIND_ELEV_DOOR and abs(_frac(u / 0.5 + 0.5) - 0.5) < 0.01:
            return alb * 0.3  # the seam of the sliding doors
        return (
            alb
            * (1.0 + 0.35 * _speckle(u, z * 0.01, 400.0, seed, fp))
            * (0.85 + 0.3 * _vnoise(u * 2.0, z * 1.5, seed + 3))
        )
    if mat_to == MAT_BRICK or wtype == WALL_BRICK or sm[S_OUTDOOR] > 0.5:
        # facades: a row of windows on every storey (dark glass mirroring the sky, light frames)
        zs = z - STOREY * math.floor(z / STOREY)
        fu = _frac(u / 3.0 + 0.5 * _hash3(plane, 9, seed))
        if sm[S_OUTDOOR] > 0.5 and 0.85 < zs < 2.35 and 0.2 < fu < 0.75:
            if zs < 0.92 or zs > 2.28 or fu < 0.23 or fu > 0.72 or abs(fu - 0.475) < 0.012:
                return 0.65
            return 0.05 + 0.12 * (zs - 0.85) / 1.5 + 0.04 * _vnoise(u * 3.0, zs * 3.0, plane)
        return _brick(u, z, gp[G_BRICK_ALB], seed + plane)
    if mat_to == MAT_CONCRETE or wtype == WALL_CONCRETE:
        return _concrete(u, z, gp[G_CONCRETE_ALB], seed + plane, fp)
    if mat_to == MAT_WINDOW and 0.15 < zr < 0.7:
        fu = _frac(u / 1.5)
        if 0.15 < fu < 0.85:  # a radiator under each window
            if zr < 0.18 or zr > 0.67:
                return 0.45
            return 0.75 if _frac(u / 0.05) < 0.55 else 0.35
    if mat_to == MAT_WINDOW and 0.9 < zr < 2.3:
        # windows: 1.5 m wide panes with frames, the daylight outside is bright
        fu = _frac(u / 1.5)
        if fu < 0.06 or fu > 0.94 or zr < 0.96 or zr > 2.24 or abs(zr - 1.9) < 0.03:
            return sm[S_FRAME_ALB] * 0.8 + 0.05
        # venetian blinds let down to a height that differs per window: dark slats
        pane = int(math.floor(u / 1.5))
        blind = 2.24 - 1.3 * _hash3(pane, plane, seed + 90) ** 2
        if zr > blind:
            if zr > 2.2 or _frac(zr / 0.05) < 0.55:
                return sm[S_FRAME_ALB] * 0.5 + 0.25  # slats (lit from the room, no daylight)
            return 2.5
        if zr < 1.35 and _vnoise(u * 1.3, 3.0, seed) < 0.45:
            return 2.0 + 1.5 * _vnoise(u * 4.0, zr * 4.0, seed + 1)  # trees, facades outside
        return 4.0 + 2.0 * _vnoise(u * 0.7, zr * 2.0, seed)
    if mat_to == MAT_FRAME and zr < DOOR_FRAME_TOP:
        return sm[S_FRAME_ALB] * (0.9 + 0.2 * _vnoise(u * 8.0, z * 8.0, seed))
    hz = z - floor_z
    if hz < 0.1:  # skirting board, its top edge catching the light
        if hz > 0.088:
            return sm[S_SKIRT_ALB] * 0.6 + 0.15
        return sm[S_SKIRT_ALB] * (1.0 + 0.2 * _speckle(u, hz, 80.0, seed, fp))
    ch = sm[S_CEIL_H]
    if sm[S_TRAY] > 0.5 and ch - 0.34 < zr < ch - 0.2:
        # cable trunking under the ceiling: a metal channel, its lower lip in shadow
        if zr < ch - 0.32:
            return 0.08
        if zr > ch - 0.215:
            return 0.6
        return 0.42 * (1.0 + 0.25 * _speckle(u, zr, 200.0, seed + 2, fp))
    alb = sm[S_WALL_ALB] * (
        1.0 + sm[S_WALL_NOISE] * (_octaves(u * 0.8, z * 0.8, seed + plane, 4, fp * 0.8) - 0.5)
    )
    # scuffs low on the wall, the fine grain of the paint
    alb *= 1.0 - 0.25 * max(0.0, 0.6 - zr) * _vnoise(u * 6.0, zr * 6.0, seed + 5)
    alb *= 1.0 + 0.08 * _speckle(u, z, 150.0, plane, fp)
    alb *= 0.94 + 0.12 * _hash3(plane, 1, seed)  # each wall plane a slightly different shade
    # a dado rail in some spaces, the wall below it a shade darker
    if _hash3(int(sm[S_SEED]), 3, seed) < 0.4:
        if 0.92 < zr < 0.98:
            return sm[S_FRAME_ALB] * 0.9 + 0.05
        if zr < 0.92:
            alb *= 0.8
    pw = 1.7
    pk = int(math.floor(u / pw))
    pu = u - pk * pw
    # the lower part of the wall: steel lockers, or a cabinet or chest of drawers in front
    hl = _hash3(pk, plane, seed + 25)
    if hl < sm[S_LOCKER]:
        if 0.05 <= pu <= 1.55:
            v = _lockers(pu - 0.05, zr, gp[G_STEEL_ALB], seed + pk + plane, fp)
            if v >= 0.0:
                return v
    elif hl < sm[S_LOCKER] + sm[S_LOW]:
        w = 0.8 + 0.8 * _hash3(pk, plane, seed + 26)
        h = 0.72 + 0.2 * _hash3(pk, plane, seed + 27)
        a0 = 0.05 + (pw - 0.1 - w) * _hash3(pk, plane, seed + 28)
        if a0 <= pu <= a0 + w and zr <= h:
            style = _hash3(pk, plane, seed + 29)
            return _cabinet(pu - a0, zr, w, h, style, seed + pk + plane, fp)
    if _hash3(pk, plane, seed + 30) < 0.07 and 1.6 <= pu <= 1.66:
        # a vertical pipe in front of the wall: a cylinder's shading in its albedo
        return 0.15 + 0.55 * math.sin(math.pi * (pu - 1.6) / 0.06)
    # wall sockets and light switches
    hs = _hash3(pk, plane, seed + 21)
    if hs < 0.45:
        us = 0.2 + 1.2 * hs
        if us <= pu <= us + 0.085 and 0.28 <= zr <= 0.365:
            if abs(pu - us - 0.042) < 0.012 and abs(zr - 0.322) < 0.012:
                return 0.1
            return 0.8
        if us + 0.4 <= pu <= us + 0.48 and 1.05 <= zr <= 1.13 and hs < 0.2:
            return 0.85 if abs(zr - 1.09) > 0.015 else 0.3
    # one kind of furnishing per 1.7 m panel: shelving, a whiteboard, a pinboard or a poster
    hd = _hash3(pk, plane, seed + 23)
    p_shelf = sm[S_SHELF]
    p_board = p_shelf + sm[S_BOARD]
    p_pin = p_board + 0.4 * sm[S_POSTER]
    p_post = p_pin + sm[S_POSTER]
    if hd < p_shelf:
        if 0.15 <= pu <= 1.55 and zr < 2.0:
            return _shelving(pu - 0.15, zr, seed + pk * 7 + plane, fp)
    elif hd < p_board:
        w = 1.0 + 0.4 * _hash3(pk, plane, seed + 24)
        a0 = 0.5 * (pw - w)
        if a0 <= pu <= a0 + w and 0.9 <= zr <= 2.0:
            return _whiteboard(pu - a0, zr - 0.9, w, 1.1, seed + pk + plane, fp)
    elif hd < p_pin:
        if 0.25 <= pu <= 1.45 and 1.0 <= zr <= 1.9:
            if zr < 1.03 or zr > 1.87 or pu < 0.28 or pu > 1.42:
                return 0.5
            v = _hash3(int(math.floor(u * 9.0)), int(math.floor(zr * 7.0)), plane + seed)
            if v < 0.3:
                return 0.85 if _frac(zr * 40.0) > 0.3 else 0.4  # pinned sheets with text
            return 0.3 * (1.0 + 0.4 * _speckle(u, zr, 300.0, plane, fp))
    elif hd < p_post:
        w = 0.5 + 0.6 * _hash3(pk, plane, seed + 12)
        h = 0.6 + 0.4 * _hash3(pk, plane, seed + 13)
        u0 = 0.2 + (pw - 0.4 - w) * _hash3(pk, plane, seed + 14)
        z0 = 1.1 + 0.3 * _hash3(pk, plane, seed + 15)
        if u0 <= pu <= u0 + w and z0 <= zr <= z0 + h:
            return _poster((pu - u0) / w, (zr - z0) / h, seed, pk * 131 + plane, fp / h)
    return alb


DOOR_FRAME_TOP = 2.2
#: storey height of the building (``STOREY_H``; this name is kept for importers)
STOREY = STOREY_H


@hot
def _ceil_albedo(sm, x, y, seed, fp):
    """Albedo of a ceiling; > 1.5 marks the light panels (emissive radiance)."""
    alb = sm[S_CEIL_ALB]
    nlx = int(sm[S_LAMP_NX])
    nly = int(sm[S_LAMP_NY])
    if nlx > 0 and nly > 0:
        sp = sm[S_LAMP_SP]
        i = int(math.floor((x - sm[S_LAMP_X0]) / sp + 0.5))
        j = int(math.floor((y - sm[S_LAMP_Y0]) / sp + 0.5))
        if 0 <= i < nlx and 0 <= j < nly:
            ex = abs(x - (sm[S_LAMP_X0] + i * sp))
            ey = abs(y - (sm[S_LAMP_Y0] + j * sp))
            if ex < 0.3 and ey < 0.3:
                if ex > 0.28 or ey > 0.28:
                    return 0.3  # the fitting's metal rim
                if sm[S_LAMP_I] <= 0.0:
                    return 0.55 + 0.1 * _speckle(x, y, 60.0, seed, fp)  # switched off
                # a louvre grid (4 x 4 cells) in front of the tubes
                if _frac((ex + 0.28) / 0.14) < 0.1 or _frac((ey + 0.28) / 0.14) < 0.1:
                    return 0.45
                return LAMP_RADIANCE * sm[S_LAMP_I]
    if sm[S_TRAY] > 0.5:
        # a ladder cable tray under the ceiling along the space's longer axis, 0.4 m off centre
        along_x = sm[S_BX1] - sm[S_BX0] >= sm[S_BY1] - sm[S_BY0]
        w = y - 0.5 * (sm[S_BY0] + sm[S_BY1]) if along_x else x - 0.5 * (sm[S_BX0] + sm[S_BX1])
        a = x if along_x else y
        if 0.25 < w < 0.55:
            if w < 0.27 or w > 0.53:
                return 0.45  # side rails
            if _frac(a / 0.3) < 0.08:
                return 0.35  # rungs
            return 0.12 + 0.5 * _hash3(int(math.floor(w / 0.012)), 3, seed) ** 3  # cables
    if int(sm[S_CEIL_TYPE]) == CEIL_TILES:  # suspended ceiling tiles on a T-bar grid
        fx = _frac(x / 0.6)
        fy = _frac(y / 0.6)
        if fx < 0.025 or fy < 0.025:
            return alb * 0.9 + 0.05
        if fx < 0.04 or fy < 0.04:
            return alb * 0.6  # the shadow line next to the bar
        ti = int(math.floor(x / 0.6))
        tj = int(math.floor(y / 0.6))
        ht = _hash3(ti, tj, seed + 80)
        if ht < 0.04:  # a ventilation grille
            return 0.25 if _frac(x / 0.04) < 0.5 else 0.7
        # fissured mineral fibre: pits and a slight per-tile shade
        return alb * (0.9 + 0.15 * ht) * (1.0 + 0.35 * _speckle(x, y, 70.0, seed, fp))
    # plaster, with a smoke detector or sprinkler every so often
    cx = _frac(x / 2.4 + 0.25) - 0.5
    cy = _frac(y / 2.4 + 0.25) - 0.5
    if cx * cx + cy * cy < 0.0009:
        return 0.12 if cx * cx + cy * cy < 0.0002 else 0.9
    return alb * (0.88 + 0.2 * _octaves(x * 1.5, y * 1.5, seed + 21, 4, fp * 1.5))


@hot
def _obj_albedo(cm, objs, oi, lu, lv, z, top, seed, fp):
    """Albedo of clutter by material (cm row: [albedo, type, variation, unused]); ``top``: the
    hit is on an upward face (a table top carries papers, a keyboard, a mug)."""
    typ = int(cm[1])
    if typ == TEX_CLOTH or typ == TEX_SKIN:
        # people: the shade is the person's (fractional part of the material column), not the
        # primitive's index (which changes with the people in view)
        shade = objs[oi, 9] - math.floor(objs[oi, 9])
        if typ == TEX_CLOTH:  # dark to light clothes, with folds
            base = 0.03 + 0.55 * shade**1.5
            return base * (0.75 + 0.5 * _vnoise(lu * 9.0, z * 7.0, seed + 11))
        # skin, hair on the upper part of the head
        if z > objs[oi, 8] - 0.07 or (z > objs[oi, 8] - 0.16 and lu < -0.05):
            return 0.03 + 0.25 * _hash3(int(shade * 1000.0), 5, seed) ** 2
        return cm[0] * (0.55 + 0.9 * shade) * (0.9 + 0.2 * _vnoise(lu * 20.0, z * 20.0, seed))
    alb = cm[0] * (1.0 + cm[2] * (_hash3(oi, 3, seed) - 0.5))
    if typ == TEX_WOOD:  # wood grain
        if top:
            ci = int(math.floor(lu / 0.3))
            cj = int(math.floor(lv / 0.3))
            hi = _hash3(ci, cj, oi + seed)
            fu = _frac(lu / 0.3)
            fv = _frac(lv / 0.3)
            if hi < 0.15 and 0.1 < fu < 0.8 and 0.15 < fv < 0.95:
                return 0.85 if _frac(fv * 12.0) > 0.3 else 0.6  # a sheet of paper
            if 0.15 <= hi < 0.22 and 0.05 < fu < 0.95 and 0.3 < fv < 0.65:
                # a keyboard: dark keys in a grid
                return 0.05 if _frac(fu * 18.0) > 0.2 and _frac(fv * 6.0) > 0.2 else 0.2
            if 0.22 <= hi < 0.26 and (fu - 0.5) ** 2 + (fv - 0.5) ** 2 < 0.06:
                return 0.08  # a mug
        g = math.sin(30.0 * lu + 5.0 * _octaves(lu * 3.0, lv * 3.0, seed + oi, 3, fp * 3.0))
        return alb * (0.8 + 0.2 * g)
    if typ == TEX_CARDBOARD:  # cardboard with a tape stripe
        if abs(lu) < 0.03:
            return alb * 1.3
        return alb * (0.85 + 0.3 * _vnoise(lu * 10.0, z * 10.0, seed))
    if typ == TEX_METAL:  # metal
        return alb * (1.0 + 0.4 * _speckle(z, oi * 0.1, 200.0, seed, fp))
    if typ == TEX_FOLIAGE:  # foliage: dark gaps between lit leaves
        return alb * (0.3 + 1.6 * _hash3(int(math.floor(lu * 25.0)), int(math.floor(z * 25.0)), oi))
    if typ == TEX_CAR:  # car: dark windows on the upper part
        if z > 0.95:
            return 0.08
        return alb * (0.9 + 0.1 * _vnoise(lu * 2.0, z * 4.0, seed))
    return alb * (1.0 + 0.5 * _speckle(lu, z, 90.0, oi, fp))


@hot
def _floor_glint(sm, px, py, pz, dx, dy, dz):
    """Blurred mirror image of the ceiling lamps in a glossy floor (tiles, wood, concrete).

    The reflected ray meets the lamp plane; the highlight falls off with the distance from the
    nearest lamp there, and grows at grazing angles (Fresnel). No occlusion test.
    """
    ftype = int(sm[S_FLOOR_TYPE])
    if ftype == FLOOR_TILES:
        gloss = 0.22
    elif ftype == FLOOR_WOOD:
        gloss = 0.12
    elif ftype == FLOOR_CONCRETE:
        gloss = 0.05
    else:
        return 0.0
    inten = sm[S_LAMP_I]
    nlx = int(sm[S_LAMP_NX])
    nly = int(sm[S_LAMP_NY])
    if inten <= 0.0 or nlx <= 0 or nly <= 0 or dz >= 0.0:
        return 0.0
    lz = sm[S_LAMP_Z] - 0.02
    s = (lz - pz) / (-dz)
    qx = px + s * dx
    qy = py + s * dy
    sp = sm[S_LAMP_SP]
    i = min(max(int(math.floor((qx - sm[S_LAMP_X0]) / sp + 0.5)), 0), nlx - 1)
    j = min(max(int(math.floor((qy - sm[S_LAMP_Y0]) / sp + 0.5)), 0), nly - 1)
    ex = qx - (sm[S_LAMP_X0] + i * sp)
    ey = qy - (sm[S_LAMP_Y0] + j * sp)
    # the blur grows with the length of the reflected path (rough surface)
    w = 0.3 + 0.08 * s
    fres = 0.3 + 0.7 * (1.0 + dz) ** 3
    return gloss * fres * inten * math.exp(-(ex * ex + ey * ey) / (2.0 * w * w))


@hot
def _edge_ao(px, py, pz, b, r, c, rect_id, rects, rect_fc, gx0, gy0, cell, ceiling):
    """Ambient occlusion of a floor (or, ``ceiling``, a ceiling) point from the walls, steps or
    lintels bordering its rectangle: darker the closer the edge (a cheap stand-in for the
    light that a corner does not receive)."""
    nb, ny, nx = rect_id.shape
    q = rect_id[b, r, c]
    c0 = rects[q, 0]
    r0 = rects[q, 1]
    c1 = rects[q, 2]
    r1 = rects[q, 3]
    occ = 0.0
    for side in range(4):
        if side == 0:
            rr, cc, d = r, c0 - 1, px - (gx0 + c0 * cell)
        elif side == 1:
            rr, cc, d = r, c1 + 1, gx0 + (c1 + 1) * cell - px
        elif side == 2:
            rr, cc, d = r0 - 1, c, py - (gy0 + r0 * cell)
        else:
            rr, cc, d = r1 + 1, c, gy0 + (r1 + 1) * cell - py
        if rr < 0 or rr >= ny or cc < 0 or cc >= nx:
            continue
        q2 = rect_id[b, rr, cc]
        if ceiling:
            blocked = rect_fc[q2, 1] < pz - 0.05 or rect_fc[q2, 0] > pz - 0.3
        else:
            blocked = rect_fc[q2, 0] > pz + 0.05
        if blocked:
            occ += math.exp(-max(d, 0.0) * 4.0)
    return 1.0 - 0.45 * min(occ, 1.4)


@hot
def _wall_ao(u, pz, b, fr, fc, axis, rect_id, rects, rect_fc, gx0, gy0, cell):
    """Ambient occlusion of a wall point near the corners of the space in front of it: the
    perpendicular walls at both ends of the front rectangle, the floor and the ceiling."""
    nb, ny, nx = rect_id.shape
    q = rect_id[b, fr, fc]
    occ = math.exp(-max(pz - rect_fc[q, 0], 0.0) * 5.0)
    cz = rect_fc[q, 1]
    if cz < 1.0e5:
        occ += 0.7 * math.exp(-max(cz - pz, 0.0) * 5.0)
    for end in range(2):
        if axis == 0:  # the wall runs along y
            rr = rects[q, 1] - 1 if end == 0 else rects[q, 3] + 1
            cc = fc
            d = u - (gy0 + rects[q, 1] * cell) if end == 0 else gy0 + (rects[q, 3] + 1) * cell - u
        else:
            cc = rects[q, 0] - 1 if end == 0 else rects[q, 2] + 1
            rr = fr
            d = u - (gx0 + rects[q, 0] * cell) if end == 0 else gx0 + (rects[q, 2] + 1) * cell - u
        if rr < 0 or rr >= ny or cc < 0 or cc >= nx:
            continue
        if rect_fc[rect_id[b, rr, cc], 0] > pz:
            occ += math.exp(-max(d, 0.0) * 4.0)
    return 1.0 - 0.4 * min(occ, 1.5)


@hot
def _shadow_above(px, py, pz, q, rect_obj, obj_list, objs):
    """Shade of a floor point under clutter (a table, a chair): the clutter of its rectangle is
    tested along the vertical; the closer the occluder, the darker (it hides more of the
    ceiling's light)."""
    occ = 0.0
    for j in range(rect_obj[q, 0], rect_obj[q, 1]):
        t = _hit_obj(objs, obj_list[j], px, py, pz + 1e-3, 0.0, 0.0, 1.0)
        if t > 0.0:
            occ = max(occ, math.exp(-t * 0.9))
    return 1.0 - 0.75 * occ


@hot
def _shade(
    hit,
    t,
    b,
    r,
    c,
    axis,
    fr,
    fc,
    oi,
    ox,
    oy,
    oz,
    dx,
    dy,
    dz,
    floor,
    space,
    kind,
    mat,
    rect_id,
    rects,
    rect_fc,
    rect_obj,
    obj_list,
    objs,
    smat,
    cmat,
    gp,
    gx0,
    gy0,
    cell,
):
    """Linear radiance of a hit (about 0..1 for lit paint; lamps and windows well above 1)."""
    seed = int(gp[G_SEED])
    if hit == HIT_SKY:
        # bright overcast sky, brighter at the zenith
        return gp[G_SKY] * (0.8 + 0.2 * max(dz, 0.0))
    px = ox + t * dx
    py = oy + t * dy
    pz = oz + t * dz
    if hit == HIT_FACE:
        sid = int(space[b, fr, fc])
    else:
        sid = int(space[b, r, c])
    if sid < 0:
        return 0.05
    sm = smat[sid]
    outdoor = sm[S_OUTDOOR] > 0.5
    ao = 1.0
    glint = 0.0
    # footprint of the pixel on the surface, m (grows at grazing incidence)
    fp0 = t * gp[G_PIX]
    if hit == HIT_FLOOR:
        nx_, ny_, nz_ = 0.0, 0.0, 1.0
        fp = fp0 / max(abs(dz), 0.25)
        alb = _floor_albedo(sm, px, py, seed + sid * 7, fp)
        ao = _edge_ao(px, py, pz, b, r, c, rect_id, rects, rect_fc, gx0, gy0, cell, False)
        ao *= _shadow_above(px, py, pz, rect_id[b, r, c], rect_obj, obj_list, objs)
        if not outdoor:
            glint = _floor_glint(sm, px, py, pz, dx, dy, dz)
    elif hit == HIT_CEIL:
        nx_, ny_, nz_ = 0.0, 0.0, -1.0
        fp = fp0 / max(abs(dz), 0.25)
        alb = _ceil_albedo(sm, px, py, seed + sid * 7, fp)
        if alb > 1.5:
            return alb
        ao = _edge_ao(px, py, pz, b, r, c, rect_id, rects, rect_fc, gx0, gy0, cell, True)
    elif hit == HIT_FACE:
        if axis == 0:
            nx_ = -1.0 if dx > 0.0 else 1.0
            ny_ = 0.0
            u = py
            plane = c
            fp = fp0 / max(abs(dx), 0.25)
        else:
            ny_ = -1.0 if dy > 0.0 else 1.0
            nx_ = 0.0
            u = px
            plane = r + 100000
            fp = fp0 / max(abs(dy), 0.25)
        nz_ = 0.0
        f_to = float(floor[b, r, c])
        f_from = float(floor[b, fr, fc])
        if f_to < BIG * 0.5 and pz < f_to and kind[b, r, c] != KIND_ELEV_DOOR:
            # riser of a step, threshold or parapet side: the material of the floor above it
            sid2 = int(space[b, r, c])
            alb = 0.8 * _floor_albedo(
                smat[sid2] if sid2 >= 0 else sm,
                px + 0.37 * pz,
                py + 0.37 * pz,
                seed + sid2 * 7,
                fp,
            )
            if int(mat[b, r, c]) == MAT_CONCRETE or (
                kind[b, r, c] == KIND_NORMAL and smat[sid2, S_WALL_TYPE] == WALL_CONCRETE
            ):
                alb = _concrete(u, pz, gp[G_CONCRETE_ALB], seed + plane, fp)
        else:
            alb = _wall_albedo(
                sm,
                gp,
                u,
                pz,
                plane,
                f_from,
                int(mat[b, r, c]),
                int(kind[b, r, c]),
                seed + sid * 13,
                fp,
            )
            if alb > 1.5:
                return alb  # a window: daylight, not lit by the lamps
            # darker in the corners: where the wall meets the floor, the ceiling, another wall
            ao = _wall_ao(u, pz, b, fr, fc, axis, rect_id, rects, rect_fc, gx0, gy0, cell)
    else:
        # clutter: normal from the local coordinates of the hit point
        ocx = objs[oi, 1]
        ocy = objs[oi, 2]
        qx = px - ocx
        qy = py - ocy
        z0 = objs[oi, 7]
        z1 = objs[oi, 8]
        cm = cmat[int(objs[oi, 9])]
        if objs[oi, 0] == SHAPE_BOX:
            cs = objs[oi, 5]
            sn = objs[oi, 6]
            lx = cs * qx + sn * qy
            ly = -sn * qx + cs * qy
            ax = abs(lx) / max(objs[oi, 3], 1e-9)
            ay = abs(ly) / max(objs[oi, 4], 1e-9)
            az = abs(pz - 0.5 * (z0 + z1)) / max(0.5 * (z1 - z0), 1e-9)
            if az >= ax and az >= ay:
                nx_, ny_ = 0.0, 0.0
                nz_ = 1.0 if pz > 0.5 * (z0 + z1) else -1.0
                lu, lv = lx, ly
            elif ax >= ay:
                sg = 1.0 if lx > 0.0 else -1.0
                nx_, ny_, nz_ = sg * cs, sg * sn, 0.0
                lu, lv = ly, pz
            else:
                sg = 1.0 if ly > 0.0 else -1.0
                nx_, ny_, nz_ = -sg * sn, sg * cs, 0.0
                lu, lv = lx, pz
        else:
            rr = math.sqrt(qx * qx + qy * qy) + 1e-12
            if abs(pz - z1) < 1e-4:
                nx_, ny_, nz_ = 0.0, 0.0, 1.0
            elif abs(pz - z0) < 1e-4:
                nx_, ny_, nz_ = 0.0, 0.0, -1.0
            else:
                nx_, ny_, nz_ = qx / rr, qy / rr, 0.0
            lu = math.atan2(qy, qx) * objs[oi, 3]
            lv = pz
        alb = _obj_albedo(cm, objs, oi, lu, lv, pz, nz_ > 0.5, seed, fp0)
    if outdoor:
        sun = max(nx_ * gp[G_SUN_X] + ny_ * gp[G_SUN_Y] + nz_ * gp[G_SUN_Z], 0.0)
        light = sm[S_AMBIENT] * (0.75 + 0.25 * nz_) + gp[G_SUN_I] * sun
    else:
        light = _lamps(sm, px, py, pz, nx_, ny_, nz_)
        # daylight through the windows: surfaces that face them get more of it
        light += sm[S_DAYLIGHT] * (0.25 + max(nx_ * sm[S_WIN_X] + ny_ * sm[S_WIN_Y], 0.0))
        if nz_ < -0.5:
            light = light * 0.9
    return alb * light * ao + glint


@hot
def _hit_dynamic(
    dyn, objs, ox, oy, oz, dx, dy, dz, t, hit, b, r, c, oi, band_z, gx0, gy0, cell, ny, nx
):
    """The ray's nearest hit among the moving objects, if nearer than the march's ``t``.

    Returns ``(t, hit, band, row, col, obj)``: the march's result, or a ``HIT_OBJ`` with the
    band and cell of the hit point (their space lights it).
    """
    best_t = t
    best_o = -1
    a = dx * dx + dy * dy
    for p in range(dyn.shape[0]):
        # the bounding cylinder in xy: closest approach of the ray to its axis
        px = ox - dyn[p, 0]
        py = oy - dyn[p, 1]
        rad = dyn[p, 2]
        if a > 1e-18:
            bq = px * dx + py * dy
            disc = bq * bq - a * (px * px + py * py - rad * rad)
            if disc < 0.0:
                continue
            sq = math.sqrt(disc)
            t0 = (-bq - sq) / a
            t1 = (-bq + sq) / a
            if t1 <= 0.0 or t0 >= best_t:
                continue
            # and its height range over that stretch of the ray
            za = oz + max(t0, 0.0) * dz
            zb = oz + min(t1, best_t) * dz
            if max(za, zb) < dyn[p, 3] or min(za, zb) > dyn[p, 4]:
                continue
        elif px * px + py * py > rad * rad:
            continue
        for i in range(int(dyn[p, 5]), int(dyn[p, 6])):
            to = _hit_obj(objs, i, ox, oy, oz, dx, dy, dz)
            if to > 0.0 and to < best_t:
                best_t = to
                best_o = i
    if best_o < 0:
        return t, hit, b, r, c, oi
    pz = oz + best_t * dz
    nb = band_z.shape[0] - 1
    b2 = 0
    while b2 < nb - 1 and pz >= band_z[b2 + 1]:
        b2 += 1
    c2 = min(max(int(math.floor((ox + best_t * dx - gx0) / cell)), 0), nx - 1)
    r2 = min(max(int(math.floor((oy + best_t * dy - gy0) / cell)), 0), ny - 1)
    return best_t, HIT_OBJ, b2, r2, c2, best_o


@hot
def _render(
    bear,
    pix,
    R,
    org,
    band0,
    floor,
    space,
    kind,
    mat,
    rect_id,
    rects,
    rect_fc,
    rect_kind,
    rect_obj,
    band_z,
    gorg,
    cell,
    obj_list,
    objs,
    cab,
    smat,
    cmat,
    gp,
    dyn,
    out_range,
    out_img,
):
    """Trace and shade every ray ``bear[n]`` (camera frame) and write pixel ``pix[n]``.

    ``dyn`` float64 (P, 7) are the moving objects of the frame (people): rows
    ``[cx, cy, radius, z0, z1, first, end]``, a bounding vertical cylinder tested first and the
    range ``[first, end)`` of their primitives in ``objs`` (after the static clutter, which the
    grid's cell lists index). Every ray is tested against them after the march.

    ``out_range`` gets the distance along the bearing (inf: sky), ``out_img`` the linear
    exposure of the pixel (scene radiance times the gain ``gp[G_GAIN]``; 1 is about where the
    camera's tone curve starts to saturate), before blur, vignetting, noise and the tone curve.
    """
    ox = org[0]
    oy = org[1]
    oz = org[2]
    gx0 = gorg[0]
    gy0 = gorg[1]
    gain = gp[G_GAIN]
    for n in range(bear.shape[0]):
        bx = bear[n, 0]
        by = bear[n, 1]
        bz = bear[n, 2]
        dx = R[0, 0] * bx + R[0, 1] * by + R[0, 2] * bz
        dy = R[1, 0] * bx + R[1, 1] * by + R[1, 2] * bz
        dz = R[2, 0] * bx + R[2, 1] * by + R[2, 2] * bz
        t, hit, b, r, c, axis, fr, fc, oi = _trace(
            ox,
            oy,
            oz,
            dx,
            dy,
            dz,
            band0,
            rect_id,
            rects,
            rect_fc,
            rect_kind,
            rect_obj,
            band_z,
            gx0,
            gy0,
            cell,
            obj_list,
            objs,
            cab,
        )
        if dyn.shape[0] > 0:
            t, hit, b, r, c, oi = _hit_dynamic(
                dyn,
                objs,
                ox,
                oy,
                oz,
                dx,
                dy,
                dz,
                t,
                hit,
                b,
                r,
                c,
                oi,
                band_z,
                gx0,
                gy0,
                cell,
                floor.shape[1],
                floor.shape[2],
            )
        val = _shade(
            hit,
            t,
            b,
            r,
            c,
            axis,
            fr,
            fc,
            oi,
            ox,
            oy,
            oz,
            dx,
            dy,
            dz,
            floor,
            space,
            kind,
            mat,
            rect_id,
            rects,
            rect_fc,
            rect_obj,
            obj_list,
            objs,
            smat,
            cmat,
            gp,
            gx0,
            gy0,
            cell,
        )
        p = pix[n]
        out_range[p] = t
        out_img[p] = gain * val


# ------------------------------------------------------------------------------ camera response
@njit(cache=True, nogil=True, fastmath=FASTMATH)
def _tone(lin, vig, idx, lut, slope, lut_scale, e_per_unit, read_e, y_out, sd_out):
    """The sensor and the camera's tone curve, for the pixels ``idx`` of the flat images.

    Per pixel: exposure ``s = lin * vig`` (vignetting is optical, it comes first); gray level
    ``y = lut(sqrt(s) * lut_scale)`` (linear interpolation of the table); the sensor's noise in
    gray levels ``sd = y'(s) sigma_s`` with ``sigma_s^2 = (s e_per_unit + read_e^2) /
    e_per_unit^2`` (shot and read noise, electrons, carried through the slope ``y'`` of the tone
    curve to first order: a saturated pixel is not noisy).

    ``lin``, ``vig`` float32 (N,); ``idx`` int64 (M,); ``lut``, ``slope`` float64 (K,) gray
    levels and d y / d s at the nodes; ``y_out``, ``sd_out`` float32 (N,), written at ``idx``.
    """
    nk = lut.shape[0]
    inv_e = 1.0 / e_per_unit
    read2 = read_e * read_e
    for m in range(idx.shape[0]):
        p = idx[m]
        s = lin[p] * vig[p]
        if s < 0.0:
            s = 0.0
        q = math.sqrt(s) * lut_scale
        i = int(q)
        if i >= nk - 1:
            i = nk - 2
            f = 1.0
        else:
            f = q - i
        y_out[p] = lut[i] + f * (lut[i + 1] - lut[i])
        dy = slope[i] + f * (slope[i + 1] - slope[i])
        sd_out[p] = abs(dy) * math.sqrt(s * e_per_unit + read2) * inv_e


@njit(cache=True, nogil=True, fastmath=FASTMATH)
def _finish(y, y_blur, amount, sd, idx, z, extra_sigma, out):
    """The camera's sharpening and the noise, rounding to ``uint8``, for the pixels ``idx``.

    ``y + amount (y - y_blur)`` (an unsharp mask, as every camera's processing applies), plus
    ``sqrt(sd^2 + extra_sigma^2) z`` gray levels of noise (``z`` float32 (M,) standard normals;
    length 0: none). ``y``, ``y_blur``, ``sd`` float32 (N,); ``out`` uint8 (N,).
    """
    noisy = z.shape[0] == idx.shape[0]
    ex2 = extra_sigma * extra_sigma
    for m in range(idx.shape[0]):
        p = idx[m]
        v = y[p] + amount * (y[p] - y_blur[p])
        if noisy:
            v += math.sqrt(sd[p] * sd[p] + ex2) * z[m]
        if v < 0.0:
            v = 0.0
        elif v > 255.0:
            v = 255.0
        out[p] = np.uint8(v + 0.5)


# ------------------------------------------------------------------------------ antialiasing
@njit(cache=True, nogil=True)
def _step(rr, traced, p, q, back, fwd, ok_back, ok_fwd, jump):
    """Whether the range jumps between neighbours ``p`` and ``q`` (``q`` after ``p`` along a
    row or column; ``back`` before ``p``, ``fwd`` after ``q``, valid where ``ok_*``): the
    difference exceeds ``jump`` (relative to the nearer) *and* differs as much from the nearer
    of the outer pairs' differences. A smooth surface seen at a grazing angle (the far floor of
    a corridor: the range grows by several % per pixel) is not an edge; a silhouette is."""
    ra = rr[p]
    rb = rr[q]
    d = rb - ra
    lim = jump * min(ra, rb)
    if abs(d) <= lim:
        return False
    pred = 0.0
    best = abs(d)
    if ok_back and traced[back]:
        e = ra - rr[back]
        if abs(d - e) < best:
            best = abs(d - e)
            pred = e
    if ok_fwd and traced[fwd]:
        e = rr[fwd] - rb
        if abs(d - e) < best:
            pred = e
    return abs(d - pred) > lim


@njit(cache=True, nogil=True)
def _edge_mask(rng, img, traced, w, h, jump, contrast, sat, out):
    """Mark ``out[p] = True`` for traced pixels on an edge, both pixels of a pair of right or
    lower neighbours: the range steps (:func:`_step`, ``jump`` relative; sky counts as 1e4 m)
    or the log exposure, clipped at ``sat`` (above it the tone curve leaves less than 2 gray
    levels: the texture inside a lamp is not an edge), differs by more than ``contrast``.

    ``rng``, ``img`` float32 (h * w,); ``traced``, ``out`` bool (h * w,).
    """
    n = h * w
    ex = np.empty(n, np.float32)
    rr = np.empty(n, np.float32)
    k = math.exp(contrast)
    for p in range(n):
        if traced[p]:
            ex[p] = min(img[p], sat) + 0.02
            rr[p] = 1.0e4 if math.isinf(rng[p]) else rng[p]
    for v in range(h):
        for u in range(w):
            p = v * w + u
            if not traced[p]:
                continue
            xa = ex[p]
            ra = rr[p]
            # the cheap tests first; the step test only where the range changes fast
            if u + 1 < w and traced[p + 1]:
                xb = ex[p + 1]
                rb = rr[p + 1]
                if (
                    xa > k * xb
                    or xb > k * xa
                    or (
                        abs(rb - ra) > jump * min(ra, rb)
                        and _step(rr, traced, p, p + 1, p - 1, p + 2, u >= 1, u + 2 < w, jump)
                    )
                ):
                    out[p] = True
                    out[p + 1] = True
            if v + 1 < h and traced[p + w]:
                xb = ex[p + w]
                rb = rr[p + w]
                if (
                    xa > k * xb
                    or xb > k * xa
                    or (
                        abs(rb - ra) > jump * min(ra, rb)
                        and _step(rr, traced, p, p + w, p - w, p + 2 * w, v >= 1, v + 2 < h, jump)
                    )
                ):
                    out[p] = True
                    out[p + w] = True


@njit(cache=True, nogil=True)
def _subpixel_rays(bear, ju, jv, k, offs, out):
    """Unit bearings of the sub-pixel rays: ``out[j * len(k) + i] = normalize(bear[k[i]] +
    offs[j, 0] ju[k[i]] + offs[j, 1] jv[k[i]])`` (first-order change of the bearing per px)."""
    m = k.shape[0]
    for j in range(offs.shape[0]):
        du = offs[j, 0]
        dv = offs[j, 1]
        for i in range(m):
            n = k[i]
            x = bear[n, 0] + du * ju[n, 0] + dv * jv[n, 0]
            y = bear[n, 1] + du * ju[n, 1] + dv * jv[n, 1]
            z = bear[n, 2] + du * ju[n, 2] + dv * jv[n, 2]
            s = 1.0 / math.sqrt(x * x + y * y + z * z)
            out[j * m + i, 0] = x * s
            out[j * m + i, 1] = y * s
            out[j * m + i, 2] = z * s
