"""Integer codes shared by the simulator's geometry, material tables and numba kernels.

Defined once here; the building's modules (:mod:`sim.geometry`, :mod:`sim.generate`,
:mod:`sim.furnish`), :mod:`sim.textures` and :mod:`sim.kernels` import them. Plain
module-level ``int`` s (not an ``IntEnum``): numba freezes module globals into the compiled
kernels as constants, so ``kind == KIND_SHAFT`` costs what ``kind == 1`` did.
"""

from __future__ import annotations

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
