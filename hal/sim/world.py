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

The code is split by job; this module gathers their names (every name it ever had still
imports from here): :mod:`hal.sim.geometry` (the types and :class:`Building`'s queries),
:mod:`hal.sim.generate` (:func:`generate_building`, one function per part),
:mod:`hal.sim.furnish` (furniture, clutter, door leaves), :mod:`hal.sim.routes` (the survey
walk), :mod:`hal.sim.constants` (cell kinds, materials). The renderer's acceleration grid is
:mod:`hal.sim.accel`.
"""

from __future__ import annotations

from hal.sim.builder import (  # noqa: F401
    _Builder,
)
from hal.sim.constants import (  # noqa: F401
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
from hal.sim.furnish import (  # noqa: F401
    CORRIDOR_DEPTH_MAX,
    CORRIDOR_DOOR_CLEAR,
    CORRIDOR_PIECE_GAP,
    FURNITURE,
    _door_leaf,
    _furnish_corridor,
    _furnish_room,
    _Furnisher,
    _street_clutter,
)
from hal.sim.generate import (  # noqa: F401
    _add_door,
    _big_part,
    _l_poly,
    generate_building,
)
from hal.sim.geometry import (  # noqa: F401
    BAND0_BOTTOM,
    BIG,
    CABIN,
    CABIN_H,
    CELL,
    DOOR_H,
    DOOR_ZONE,
    EYE_HEIGHT,
    FLIGHT_W,
    LANDING,
    MEDIAN_W,
    PLACES,
    RISERS_HALF,
    SLAB,
    TREAD,
    WALL,
    WALL_EXT,
    Building,
    Clutter,
    Elevator,
    Grid,
    Space,
    Stairwell,
    Waypoint,
    _point_in_polygon,
    _rect_poly,
    _snap,
)
from hal.sim.routes import (  # noqa: F401
    ROUTE_ROOM_STOP,
    ROUTE_TURN_STOP,
    _plan_route,
    _shortest,
    plan_route,
)
