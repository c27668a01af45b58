"""The simulated building: determinism, places, floor heights, stairs, elevator, routes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.accel import march_grid
from sim.furnish import CORRIDOR_DEPTH_MAX
from sim.generate import generate_building
from sim.geometry import EYE_HEIGHT, PLACES, STOREY_H, Building, Clutter
from sim.routes import plan_route


@pytest.fixture(scope="module")
def building() -> Building:
    return generate_building(1)


def _interior_points(space, rng, n: int, margin: float = 0.15) -> np.ndarray:
    x0, y0, x1, y1 = space.bbox
    pts = []
    for _ in range(50 * n):
        x = rng.uniform(x0 + margin, x1 - margin)
        y = rng.uniform(y0 + margin, y1 - margin)
        # inside the polygon and at least `margin` from its border (L-shapes)
        if all(
            space.contains(x + dx, y + dy) for dx in (-margin, margin) for dy in (-margin, margin)
        ):
            pts.append((x, y))
        if len(pts) == n:
            break
    return np.array(pts)


def test_same_seed_gives_identical_building():
    a, b = generate_building(7), generate_building(7)
    for name in ("floor", "ceil", "space", "kind", "mat"):
        np.testing.assert_array_equal(getattr(a.grid, name), getattr(b.grid, name))
    np.testing.assert_array_equal(march_grid(a).rect_id, march_grid(b).rect_id)
    assert [s.category for s in a.spaces] == [s.category for s in b.spaces]
    for sa, sb in zip(a.spaces, b.spaces, strict=True):
        np.testing.assert_array_equal(sa.polygon, sb.polygon)
    assert len(a.clutter) == len(b.clutter)
    for ca, cb in zip(a.clutter, b.clutter, strict=True):
        assert (ca.shape, ca.yaw, ca.z0, ca.z1) == (cb.shape, cb.yaw, cb.z0, cb.z1)
    ra, rb = plan_route(a, 3), plan_route(b, 3)
    assert len(ra) == len(rb)
    for wa, wb in zip(ra, rb, strict=True):
        np.testing.assert_array_equal(wa.position, wb.position)
        assert (wa.place, wa.action, wa.duration) == (wb.place, wb.action, wb.duration)


def test_different_seeds_differ_in_layout():
    a, b = generate_building(1), generate_building(2)
    same_shape = a.grid.floor.shape == b.grid.floor.shape
    assert not same_shape or not np.array_equal(a.grid.floor, b.grid.floor)
    polys_a = sorted(
        tuple(np.round(s.polygon, 2).ravel()) for s in a.spaces if s.category == "room"
    )
    polys_b = sorted(
        tuple(np.round(s.polygon, 2).ravel()) for s in b.spaces if s.category == "room"
    )
    assert polys_a != polys_b


def test_every_category_exists(building):
    cats = {s.category for s in building.spaces}
    assert {"corridor", "room", "door", "stairs", "elevator"} <= cats
    assert cats <= set(PLACES)
    assert building.has_outdoor and "outdoor" in cats
    # rooms come rectangular and L-shaped, of several kinds
    assert {len(s.polygon) for s in building.spaces if s.category == "room"} == {4, 6}
    assert {s.name for s in building.spaces if s.category == "room"} >= {"office", "lab"}
    # clutter that is not axis-aligned exists
    assert any(abs(math.sin(2 * c.yaw)) > 0.1 for c in building.clutter)
    # at least two storeys
    assert building.n_storeys >= 2


def test_place_and_floor_agree_with_polygons(building):
    rng = np.random.default_rng(0)
    checked = 0
    for s in building.spaces:
        if s.category in ("stairs", "door") or s.name == "cabin":
            continue
        for x, y in _interior_points(s, rng, 5):
            p = np.array([x, y, s.floor_z + EYE_HEIGHT])
            got = building.space_at(p)
            assert got is not None, (s.id, x, y)
            if got.id != s.id:
                # only a door zone may overlap another space
                assert got.category == "door" and got.contains(x, y), (s.id, got.id, x, y)
            else:
                assert building.place_at(p) == s.category
            assert building.floor_z_at(p) == pytest.approx(s.floor_z, abs=1e-6), (s.id, x, y)
            checked += 1
    assert checked > 100


def test_door_zones_win(building):
    for s in building.spaces:
        if s.category != "door":
            continue
        x0, y0, x1, y1 = s.bbox
        p = np.array([(x0 + x1) / 2, (y0 + y1) / 2, s.floor_z + EYE_HEIGHT])
        assert building.place_at(p) == "door"
        assert building.floor_z_at(p) == pytest.approx(s.floor_z)


def test_stairs_have_real_steps(building):
    sx0, sy0, sx1, sy1 = building.stairwell.rect
    rise = building.stairwell.rise
    x = sx0 + 0.3  # flight A, rising northwards
    heights = []
    z = 0.0
    for y in np.arange(sy0 + 0.05, sy1 - 0.05, 0.05):
        # a wearer walking up: the helmet rides EYE_HEIGHT above the last step (+ a bob)
        z = building.floor_z_at(np.array([x, y, z + EYE_HEIGHT + 0.1]))
        heights.append(z)
    h = np.array(heights)
    steps = np.unique(np.round(h, 6))
    # bottom landing, 8 treads, mid landing: 10 distinct levels, rise apart
    assert len(steps) == 10
    np.testing.assert_allclose(np.diff(steps), rise, atol=1e-5)
    assert steps[0] == pytest.approx(0.0) and steps[-1] == pytest.approx(STOREY_H / 2)
    assert np.all(np.diff(h) >= -1e-9)  # monotonic going north
    # flight B lands on the upper storey's landing above the lower one
    xb = sx1 - 0.3
    top = building.floor_z_at(np.array([xb, sy0 + 0.5, STOREY_H + EYE_HEIGHT]))
    low = building.floor_z_at(np.array([xb, sy0 + 0.5, EYE_HEIGHT]))
    assert top == pytest.approx(STOREY_H) and low == pytest.approx(0.0)
    mid_b = building.floor_z_at(np.array([xb, sy0 + 1.6, STOREY_H + 1.5]))
    assert STOREY_H / 2 < mid_b < STOREY_H
    assert building.place_at(np.array([xb, sy0 + 1.6, mid_b + EYE_HEIGHT])) == "stairs"


def test_elevator_cabin_carries_the_wearer(building):
    x0, y0, x1, y1 = building.elevator.cabin
    xy = [(x0 + x1) / 2, (y0 + y1) / 2]
    for z in (0.0, 0.7, 1.9, STOREY_H):
        p = np.array([*xy, z + EYE_HEIGHT])
        assert building.floor_z_at(p) == pytest.approx(z)
        assert building.place_at(p) == "elevator"
    dx0, dy0, dx1, dy1 = building.elevator.door  # the sliding-door opening
    p = np.array([(dx0 + dx1) / 2, (dy0 + dy1) / 2, EYE_HEIGHT])
    assert building.place_at(p) == "elevator" and building.floor_z_at(p) == pytest.approx(0.0)
    assert building.cabin_at_storey(np.array([*xy, EYE_HEIGHT])) == 0
    assert building.cabin_at_storey(np.array([*xy, 1.2 + EYE_HEIGHT])) == -1
    assert building.cabin_at_storey(np.array([*xy, STOREY_H + EYE_HEIGHT + 0.05])) == 1


@pytest.mark.parametrize("seed", [0, 1, 4])
def test_elevator_door_opening_is_elevator_on_every_storey(seed):
    # the sliding-door opening between lobby and cabin belongs to the elevator, not to "outdoor"
    b = generate_building(seed)
    dx0, dy0, dx1, dy1 = b.elevator.door
    for k in range(b.n_storeys):
        z = k * STOREY_H
        for x in np.linspace(dx0 + 1e-3, dx1 - 1e-3, 9):
            for y in np.linspace(dy0 + 1e-3, dy1 - 1e-3, 4):
                p = np.array([x, y, z + EYE_HEIGHT])
                assert b.place_at(p) == "elevator", (k, x, y)
                assert b.floor_z_at(p) == pytest.approx(z)


def _footprint(c: Clutter) -> np.ndarray:
    """Corners of a box, or the four extreme points of a cylinder, world xy."""
    if c.shape == "box":
        return c.corners()
    r = c.half[0]
    return c.center + np.array([[r, 0.0], [-r, 0.0], [0.0, r], [0.0, -r]])


def _in_category(b: Building, storey: int, category: str, x: float, y: float) -> bool:
    return any(s.storey == storey and s.category == category and s.contains(x, y) for s in b.spaces)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rooms_and_corridors_are_furnished_within_bands(seed):
    b = generate_building(seed)
    for s in (s for s in b.spaces if s.category == "room"):
        inside = [c for c in b.clutter if c.storey == s.storey and s.contains(*c.center)]
        # tables with legs, chairs, desks with monitors, cabinets, boxes, a bin: 10-80 objects
        assert 10 <= len(inside) <= 80, (s.id, s.name, len(inside))
        turned = [c for c in inside if c.shape == "box" and abs(math.sin(2 * c.yaw)) > 0.1]
        assert len(turned) >= 2, (s.id, s.name)  # non-aligned lines in every room
        for c in inside:  # nothing pokes through a wall
            assert all(s.contains(*p) for p in _footprint(c)), (s.id, c)
    rooms = [s for s in b.spaces if s.category == "room"]
    per_room = [
        sum(s.contains(*c.center) and c.storey == s.storey for c in b.clutter) for s in rooms
    ]
    assert np.median(per_room) >= 18
    for k in range(b.n_storeys):
        cors = [s for s in b.spaces if s.category == "corridor" and s.storey == k]
        y0, y1 = cors[0].bbox[1], cors[0].bbox[3]
        pieces = [
            c for c in b.clutter if c.storey == k and _in_category(b, k, "corridor", *c.center)
        ]
        assert len(pieces) >= 3, k  # bins, benches, plants, cabinets along the walls
        for c in pieces:
            fp = _footprint(c)
            assert all(_in_category(b, k, "corridor", *p) for p in fp), c
            # against a wall: no deeper than CORRIDOR_DEPTH_MAX into the corridor
            depth = min(fp[:, 1].max() - y0, y1 - fp[:, 1].min())
            assert depth <= CORRIDOR_DEPTH_MAX + 0.02, (c, depth)


def _distance_to_footprint(c: Clutter, xy: np.ndarray) -> np.ndarray:
    """Distance (m) from points (N, 2) to the footprint of ``c`` (negative inside)."""
    if c.shape == "cylinder":
        return np.linalg.norm(xy - c.center, axis=1) - c.half[0]
    cs, sn = math.cos(c.yaw), math.sin(c.yaw)
    d = xy - c.center
    lx = np.abs(d[:, 0] * cs + d[:, 1] * sn) - c.half[0]
    ly = np.abs(-d[:, 0] * sn + d[:, 1] * cs) - c.half[1]
    outside = np.hypot(np.maximum(lx, 0.0), np.maximum(ly, 0.0))
    return np.where((lx < 0) & (ly < 0), np.maximum(lx, ly), outside)


@pytest.mark.parametrize("seed", [0, 1])
def test_the_walk_never_brushes_furniture(seed):
    # the wearer's body (0.2 m, half a shoulder width, round the helmet) passes every piece
    from sim.walk import make_walk

    b = generate_building(seed)
    walk = make_walk(b, "route", 100, seed=seed)
    t = np.arange(0.0, walk.trajectory.duration, 0.1)
    _, p = walk.trajectory.pose(t)
    floor = np.array([b.floor_z_at(q) for q in p])
    band = np.array([b.band_of_z(f + 0.01) for f in floor])
    for c in b.clutter:
        body = (band == c.storey) & (floor < c.z1) & (floor + 1.9 > c.z0)
        if body.any():
            gap = _distance_to_footprint(c, p[body, :2]).min()
            assert gap > 0.2, (c, gap)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_route_visits_all_places_through_free_space(seed):
    b = generate_building(seed)
    route = plan_route(b, seed + 10)
    places = {w.place for w in route}
    assert {"corridor", "room", "door", "stairs", "elevator"} <= places
    assert {w.action for w in route} == {"walk", "stop", "ride"}
    assert any(w.position[2] >= STOREY_H for w in route)
    for w in route:
        p = w.position + [0.0, 0.0, EYE_HEIGHT]
        assert b.floor_z_at(p) == pytest.approx(w.position[2], abs=1e-6)
        assert b.place_at(p) == w.place
        if w.action == "stop":
            assert w.duration > 0
    # every walked leg stays on walkable floor (no wall, no drop of more than a step)
    for a, c in zip(route[:-1], route[1:], strict=True):
        if c.action != "walk":
            continue
        n = max(2, int(np.linalg.norm(c.position - a.position) / 0.05))
        prev = a.position[2]
        for s in np.linspace(0.0, 1.0, n):
            q = a.position + s * (c.position - a.position)
            z = b.floor_z_at(q + [0.0, 0.0, EYE_HEIGHT])
            assert np.isfinite(z), (a.position, c.position, s)
            assert abs(z - prev) < 0.25, (a.position, c.position, s, z, prev)
            prev = z
