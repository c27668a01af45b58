"""Material tables of the simulated building: what every surface looks like on a given visit.

The procedural textures themselves are numba functions in :mod:`sim.kernels`; this module
chooses their parameters. Two sources of randomness are kept apart:

- the **building** (``seed``): which floor covering, ceiling type and wall finish each space has
  (tiles in the corridor, carpet in offices, wood in halls, concrete in the stairwell, brick
  outside), the base palette;
- the **visit** (``seed``, ``visit``): paint shades, tile contrast, which posters hang, the
  lighting level, lamps that are off, the sun direction and the exposure gain. The layout never
  changes between visits.

Albedos are linear reflectances in [0, 1]; lamp intensities are relative (1 = a typical office).
The camera (exposure gain, tone curve, sensor noise) is :mod:`sim.render`'s; the gain of a
visit is here (``G_GAIN``: 1 puts a lit white wall near the tone curve's shoulder).
"""

from __future__ import annotations

import math

import numpy as np

from sim import kernels as kern
from sim.geometry import Building
from sim.kernels import (
    CL_CAR,
    CL_CARDBOARD,
    CL_CLOTH,
    CL_DOOR,
    CL_FABRIC,
    CL_METAL,
    CL_PLANT,
    CL_SKIN,
    CL_WOOD,
    FLOOR_ASPHALT,
    FLOOR_CARPET,
    FLOOR_CONCRETE,
    FLOOR_PAVEMENT,
    FLOOR_TILES,
    FLOOR_WOOD,
    N_CLUTTER_MATERIALS,
    NG,
    NP,
    STOREY_H,
    TEX_CAR,
    TEX_CARDBOARD,
    TEX_CLOTH,
    TEX_FABRIC,
    TEX_FOLIAGE,
    TEX_METAL,
    TEX_SKIN,
    TEX_WOOD,
    WALL_BRICK,
    WALL_CONCRETE,
    WALL_PAINT,
    WALL_STEEL,
)


def _lamp_grid(x0: float, y0: float, x1: float, y1: float, spacing: float) -> tuple:
    """Centred lamp grid: (first x, first y, count x, count y) for a rectangle."""
    nx = max(1, int(math.floor((x1 - x0) / spacing)))
    ny = max(1, int(math.floor((y1 - y0) / spacing)))
    fx = 0.5 * (x0 + x1) - 0.5 * (nx - 1) * spacing
    fy = 0.5 * (y0 + y1) - 0.5 * (ny - 1) * spacing
    return fx, fy, nx, ny


def space_materials(building: Building, visit: int) -> np.ndarray:
    """Material table of every space for one visit.

    Parameters
    ----------
    building
        The generated building.
    visit
        Visit number (0, 1, ...): changes paint, posters, light; not the layout.

    Returns
    -------
    (n_spaces, NP) float64
        One row per space, columns as the ``S_*`` constants of :mod:`sim.kernels`.
    """
    rb = np.random.default_rng([building.seed, 4101])  # fixed per building
    rv = np.random.default_rng([building.seed, int(visit), 4102])  # per visit
    # building palette: floor covering per kind of space
    floor_of = {
        "office": int(rb.choice([FLOOR_CARPET, FLOOR_CARPET, FLOOR_WOOD, FLOOR_TILES])),
        "lab": int(rb.choice([FLOOR_TILES, FLOOR_CONCRETE, FLOOR_TILES])),
        "hall": int(rb.choice([FLOOR_WOOD, FLOOR_TILES, FLOOR_CARPET])),
        "corridor": int(rb.choice([FLOOR_TILES, FLOOR_TILES, FLOOR_CONCRETE, FLOOR_CARPET])),
        "doorway": FLOOR_CONCRETE,
        "stairwell": FLOOR_CONCRETE,
        "lobby": int(rb.choice([FLOOR_TILES, FLOOR_CONCRETE])),
        "cabin": FLOOR_TILES,
        "entrance": FLOOR_PAVEMENT,
        "street": FLOOR_ASPHALT,
    }
    tile_of = {k: float(rb.choice([0.3, 0.4, 0.5, 0.6])) for k in floor_of}
    carpet_tile = float(rb.choice([0.5, 0.5, 0.6, 1.0]))
    # furnishing of the walls per kind of space (shares of 1.7 m wall panels): shelving and
    # whiteboards; cable trunking under the ceiling of labs and corridors in some buildings
    shelf_of = {"office": 0.3, "lab": 0.35, "hall": 0.1, "corridor": 0.04, "lobby": 0.0}
    board_of = {"office": 0.15, "lab": 0.2, "hall": 0.25, "corridor": 0.05, "lobby": 0.05}
    low_of = {"office": 0.45, "lab": 0.45, "hall": 0.2, "corridor": 0.08, "lobby": 0.1}
    locker_of = {"corridor": 0.2 * float(rb.random() < 0.7), "lab": 0.08, "lobby": 0.1}
    tray_of = {k: float(rb.random() < 0.6) for k in ("lab", "corridor", "hall")}
    ceil_type = {k: int(rb.random() < 0.6) for k in floor_of}
    base_paint = float(rb.uniform(0.55, 0.8))
    frame_dark = rb.random() < 0.6
    light_level = float(rv.uniform(0.7, 1.3))
    daylight = float(rv.uniform(0.1, 0.5))  # time of day and weather of the visit
    m = np.zeros((len(building.spaces), NP), dtype=np.float64)
    for s in building.spaces:
        row = m[s.id]
        name = s.name
        x0, y0, x1, y1 = s.bbox
        storey_z = s.storey * STOREY_H
        row[kern.S_WALL_ALB] = np.clip(base_paint + rv.normal(0.0, 0.08), 0.35, 0.9)
        row[kern.S_WALL_NOISE] = rv.uniform(0.12, 0.3)
        ftype = floor_of.get(name, FLOOR_TILES)
        row[kern.S_FLOOR_TYPE] = ftype
        row[kern.S_FLOOR_ALB] = {
            FLOOR_TILES: rv.uniform(0.3, 0.7),
            FLOOR_WOOD: rv.uniform(0.25, 0.45),
            FLOOR_CARPET: rv.uniform(0.15, 0.4),
            FLOOR_CONCRETE: rv.uniform(0.3, 0.5),
            FLOOR_ASPHALT: rv.uniform(0.12, 0.22),
            FLOOR_PAVEMENT: rv.uniform(0.35, 0.55),
        }[ftype]
        row[kern.S_FLOOR_CONTRAST] = rv.uniform(0.1, 0.5)
        row[kern.S_TILE] = tile_of.get(name, 0.4)
        row[kern.S_CEIL_ALB] = rv.uniform(0.7, 0.9)
        row[kern.S_CEIL_TYPE] = ceil_type.get(name, 0)
        row[kern.S_POSTER] = (
            rv.uniform(0.15, 0.45)
            if name in ("office", "lab", "hall", "corridor", "lobby")
            else 0.0
        )
        row[kern.S_SEED] = s.id
        row[kern.S_CEIL_H] = s.ceiling_z - storey_z
        row[kern.S_SHELF] = shelf_of.get(name, 0.0) * rv.uniform(0.6, 1.4)
        row[kern.S_BOARD] = board_of.get(name, 0.0) * rv.uniform(0.5, 1.5)
        row[kern.S_TRAY] = tray_of.get(name, 0.0)
        row[kern.S_CARPET_TILE] = carpet_tile
        row[kern.S_GRIME] = rv.uniform(0.15, 0.45)
        row[kern.S_LOW] = low_of.get(name, 0.0) * rv.uniform(0.7, 1.3)
        row[kern.S_LOCKER] = locker_of.get(name, 0.0)
        row[kern.S_SKIRT_ALB] = 0.12 if frame_dark else 0.55
        row[kern.S_FRAME_ALB] = rv.uniform(0.08, 0.2) if frame_dark else rv.uniform(0.6, 0.85)
        row[kern.S_WALL_TYPE] = {
            "stairwell": WALL_CONCRETE,
            "entrance": WALL_BRICK,
            "street": WALL_BRICK,
            "cabin": WALL_STEEL,
        }.get(name, WALL_PAINT)
        row[kern.S_BX0], row[kern.S_BY0], row[kern.S_BX1], row[kern.S_BY1] = x0, y0, x1, y1
        row[kern.S_STOREY_Z] = storey_z
        if s.category == "room":
            # rooms have windows in the exterior wall opposite their door (see world.py)
            north = y0 > building.elevator.lobby[1]  # north of the corridor
            row[kern.S_WIN_Y] = 1.0 if north else -1.0
            row[kern.S_DAYLIGHT] = daylight
        outdoor = s.category == "outdoor"
        row[kern.S_OUTDOOR] = 1.0 if outdoor else 0.0
        if outdoor:
            row[kern.S_AMBIENT] = rv.uniform(0.5, 0.8)
            continue
        row[kern.S_AMBIENT] = {"doorway": 0.35, "cabin": 0.5}.get(name, 0.22) * light_level
        if name == "doorway":
            continue
        spacing = {"corridor": 2.2, "stairwell": 1.8, "lobby": 1.6, "cabin": 2.0}.get(name, 2.4)
        if name == "stairwell":
            # one lamp row under the landings, at the landing ceilings of each storey
            fx, fy, nx, ny = _lamp_grid(x0, y0, x1, y0 + 1.5, 1.2)
            lamp_z = storey_z + 2.8
        elif name == "cabin":
            # the cabin moves between storeys: evenly lit (no lamp position to follow it)
            row[kern.S_AMBIENT] = 0.75 * light_level
            continue
        else:
            fx, fy, nx, ny = _lamp_grid(x0, y0, x1, y1, spacing)
            lamp_z = s.ceiling_z
        row[kern.S_LAMP_SP] = spacing if name != "stairwell" else 1.2
        row[kern.S_LAMP_X0], row[kern.S_LAMP_Y0] = fx, fy
        row[kern.S_LAMP_NX], row[kern.S_LAMP_NY] = nx, ny
        row[kern.S_LAMP_Z] = lamp_z
        # some rooms have their lights off on some visits (daylight only)
        on = rv.random() > 0.12
        row[kern.S_LAMP_I] = (rv.uniform(1.1, 1.7) * light_level) if on else 0.0
        if not on:
            row[kern.S_AMBIENT] *= 1.4
    # one cabin, seen from every storey's band: the same material everywhere
    cabins = [s.id for s in building.spaces if s.name == "cabin"]
    for sid in cabins[1:]:
        z = m[sid, kern.S_STOREY_Z]
        m[sid] = m[cabins[0]]
        m[sid, kern.S_STOREY_Z] = z
    return m


def clutter_materials(building: Building, visit: int) -> np.ndarray:
    """(n_materials, 4) float64 rows ``[albedo, texture type, variation, 0]`` for clutter."""
    rv = np.random.default_rng([building.seed, int(visit), 4103])
    m = np.zeros((N_CLUTTER_MATERIALS, 4), dtype=np.float64)
    # real furniture spans black chairs and steel to light table tops
    m[CL_WOOD] = (rv.uniform(0.3, 0.6), TEX_WOOD, 0.4, 0)
    m[CL_CARDBOARD] = (rv.uniform(0.35, 0.5), TEX_CARDBOARD, 0.4, 0)
    m[CL_METAL] = (rv.uniform(0.06, 0.3), TEX_METAL, 0.5, 0)
    m[CL_PLANT] = (rv.uniform(0.1, 0.18), TEX_FOLIAGE, 0.3, 0)
    m[CL_FABRIC] = (rv.uniform(0.05, 0.35), TEX_FABRIC, 0.8, 0)
    m[CL_DOOR] = (rv.uniform(0.35, 0.75), TEX_WOOD, 0.2, 0)
    m[CL_CAR] = (rv.uniform(0.2, 0.7), TEX_CAR, 0.8, 0)
    # people (drawn after the rows above, so the furniture's random draws are unchanged)
    m[CL_SKIN] = (rv.uniform(0.2, 0.45), TEX_SKIN, 0.6, 0)
    m[CL_CLOTH] = (rv.uniform(0.06, 0.3), TEX_CLOTH, 1.2, 0)
    return m


def global_params(building: Building, visit: int, exposure: float) -> np.ndarray:
    """Global render parameters (``G_*`` of :mod:`sim.kernels`): sun, sky, tone, gain."""
    rv = np.random.default_rng([building.seed, int(visit), 4104])
    az = rv.uniform(0.0, 2.0 * math.pi)
    el = rv.uniform(math.radians(25.0), math.radians(60.0))
    g = np.zeros(NG, dtype=np.float64)
    g[kern.G_SUN_X] = math.cos(el) * math.cos(az)
    g[kern.G_SUN_Y] = math.cos(el) * math.sin(az)
    g[kern.G_SUN_Z] = math.sin(el)
    g[kern.G_SUN_I] = rv.uniform(0.4, 0.9)
    g[kern.G_SKY] = rv.uniform(1.2, 1.8)
    g[kern.G_GAIN] = exposure * rv.uniform(1.15, 1.45)
    g[kern.G_STEEL_ALB] = rv.uniform(0.45, 0.65)
    g[kern.G_BRICK_ALB] = rv.uniform(0.25, 0.45)
    g[kern.G_CONCRETE_ALB] = rv.uniform(0.35, 0.55)
    g[kern.G_SEED] = (building.seed * 7919 + 13) % 100003
    return g
