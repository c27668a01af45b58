"""Route planning in the simulated building: the survey walk of :func:`plan_route`
over the route graph the generator built."""

from __future__ import annotations

import heapq
import math

import numpy as np

from sim.geometry import EYE_HEIGHT, Building, Waypoint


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


def plan_route(building: Building, seed: int) -> list[Waypoint]:
    """A survey walk through the building that visits every place category present.

    On every storey it visits, the wearer walks the corridor from end to end and back
    (turning on the spot at the far end), entering one room per end-to-end traversal (a
    few rooms, not every room) with a short stop in it. The tour starts in a ground-floor
    room or on the street, covers the ground storey, goes up by the elevator or the stairs
    (by ``seed``), covers the upper storey, comes down the other way, covers the ground
    storey again and ends in a room or out on the street. So the stairs are taken once and
    the elevator once, and a building with a street always has its street on the route.
    See :data:`ROUTE_ROOM_STOP`, :data:`ROUTE_TURN_STOP` for the stop durations and
    :mod:`sim.walk` for the speeds; together they give corridor-dominated place
    proportions like the LIS paper's sequences (corridor 61-70 %, elevator 2-4 %).

    Parameters
    ----------
    building
        The building to walk through.
    seed
        Chooses the rooms, the way up, the start and end and the stop durations
        (deterministic).

    Returns
    -------
    list of Waypoint
    """
    rng = np.random.default_rng([building.seed, seed, 7])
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
