"""People in the simulated building: deterministic, walking in their lanes, traced into the
image, the range map and the GT lines' visibility."""

from __future__ import annotations

import numpy as np
import pytest

from sim.generate import generate_building
from sim.geometry import CELL, EYE_HEIGHT
from sim.kernels import SHAPE_BOX
from sim.people import BOUND_R, CAMERA_CLEAR, PARTS, WALK_LANE, People, _parts
from sim.render import Renderer, _clutter_array
from sim.session import default_calibration

R_DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


@pytest.fixture(scope="module")
def building():
    return generate_building(2)


def test_people_are_deterministic_and_change_with_the_visit(building):
    a, b, c = People(building, 0), People(building, 0), People(building, 1)
    assert a.persons == b.persons
    assert a.persons != c.persons
    assert any(p.walking for p in a.persons) and any(not p.walking for p in a.persons)
    rows, bounds = a.objects(4.2)
    assert rows.shape == (PARTS * len(a.persons), 10) and bounds.shape == (len(a.persons), 7)
    np.testing.assert_array_equal(rows, b.objects(4.2)[0])


def test_walkers_move_in_their_lane_and_standing_people_do_not(building):
    people = People(building, 0)
    corridors = [s for s in building.spaces if s.category == "corridor"]
    for p in people.persons:
        x0, y0, h0, _ = people.pose(p, 0.0)
        x1, y1, h1, _ = people.pose(p, 1.0)
        if not p.walking:
            assert (x0, y0) == (x1, y1)
            continue
        # the path walked in 1 s (turning at the stretch's ends) is the speed
        xs = np.array([people.pose(p, t)[0] for t in np.linspace(0.0, 1.0, 201)])
        assert np.sum(np.abs(np.diff(xs))) == pytest.approx(p.speed, rel=0.01)
        assert np.hypot(x1 - x0, y1 - y0) <= p.speed + 1e-9
        cor = next(s for s in corridors if s.storey == p.storey)
        yc = 0.5 * (cor.bbox[1] + cor.bbox[3])
        for t in np.linspace(0.0, 120.0, 97):
            x, y, _, gait = people.pose(p, t)
            assert abs(abs(y - yc) - WALK_LANE) < 1e-9 and -1.0 <= gait <= 1.0
            assert min(p.a[0], p.b[0]) - 1e-9 <= x <= max(p.a[0], p.b[0]) + 1e-9


def test_standing_people_keep_off_furniture_and_walkways(building):
    people = People(building, 0)
    for p in people.persons:
        if p.walking:
            continue
        for c in building.clutter:
            if c.storey == p.storey:
                d = np.hypot(*(np.asarray(p.a) - c.center)) - np.hypot(*c.half)
                assert d > 0.3, (p, c)


def test_nobody_stands_inside_the_camera(building):
    people = People(building, 0)
    p = next(q for q in people.persons if not q.walking)
    cam = np.array([p.a[0] + 0.1, p.a[1], p.z + EYE_HEIGHT])
    rows, bounds = people.objects(0.0, camera=cam)
    assert np.all(np.hypot(bounds[:, 0] - cam[0], bounds[:, 1] - cam[1]) >= BOUND_R + CAMERA_CLEAR)
    assert rows.shape[0] == PARTS * bounds.shape[0]


def test_a_person_in_view_occludes_image_range_and_lines(building):
    cal = default_calibration("omni")
    with_people = Renderer(building, cal)
    empty = Renderer(building, cal, people=False)
    p = next(q for q in with_people.people.persons if q.walking)
    x, y, _, _ = with_people.people.pose(p, 2.0)
    t = np.array([x - 2.0, y - WALK_LANE, EYE_HEIGHT + p.z])
    a = with_people.render(R_DOWN, t, time_s=2.0, sensor_noise=False)
    b = empty.render(R_DOWN, t, sensor_noise=False)
    nearer = np.nan_to_num(b.range - a.range) > 0.05
    # a person 2 m away covers a few thousand pixels, all nearer than the scene behind them
    assert nearer.sum() > 500
    assert not np.any(np.nan_to_num(a.range - b.range) > 1e-4)  # nothing gets farther
    assert np.mean(a.image[nearer] != b.image[nearer]) > 0.9
    # the lines behind the person lose pixels (visibility reads the range map)
    assert sum(len(ln.pixels) for ln in a.lines) < sum(len(ln.pixels) for ln in b.lines)
    # and the walker has moved a second later
    c = with_people.render(R_DOWN, t, time_s=3.0, sensor_noise=False)
    assert np.mean(np.isclose(a.range, c.range, equal_nan=True)) < 0.999


def test_session_frames_place_the_walkers_at_the_frame_time(monkeypatch):
    from sim.session import SimOptions, get_session

    view = get_session(SimOptions(building=1, walk="route", frames=5, size=(64, 48))).view()
    seen = []
    monkeypatch.setattr(view.renderer, "render", lambda *a, **kw: seen.append(kw["time_s"]))
    for k in (0, 3):
        view.render(k, lines=False)
    assert seen == [float(view.session.walk.frame_t[0]), float(view.session.walk.frame_t[3])]
    assert seen[1] > seen[0]


def _footprint(row: np.ndarray) -> np.ndarray:
    """(K, 2) world xy points covering a primitive's footprint (its outline and inside)."""
    if row[0] == SHAPE_BOX:
        g = np.linspace(-1.0, 1.0, 5)
        loc = np.array([(a * row[3], b * row[4]) for a in g for b in g])
        c, s = row[5], row[6]
        rot = np.array([[c, -s], [s, c]])
        return row[1:3] + loc @ rot.T
    ang = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
    ring = row[3] * np.stack([np.cos(ang), np.sin(ang)], 1)
    return row[1:3] + np.concatenate([[[0.0, 0.0]], ring])


def _inside_xy(row: np.ndarray, pts: np.ndarray) -> np.ndarray:
    q = pts - row[1:3]
    if row[0] == SHAPE_BOX:
        lx = row[5] * q[:, 0] + row[6] * q[:, 1]
        ly = -row[6] * q[:, 0] + row[5] * q[:, 1]
        return (np.abs(lx) < row[3]) & (np.abs(ly) < row[4])
    return np.hypot(q[:, 0], q[:, 1]) < row[3]


@pytest.mark.parametrize("seed", [1, 2])
def test_nobody_is_inside_a_wall_furniture_or_someone_standing(seed):
    b = generate_building(seed)
    people = People(b, 0)
    furniture = _clutter_array(b)
    f_storey = np.array([c.storey for c in b.clutter])
    g = b.grid
    standing = [p for p in people.persons if not p.walking]
    for t in np.arange(0.0, 90.0, 3.0):
        for p in people.persons:
            x, y, heading, gait = people.pose(p, t)
            near = np.flatnonzero(
                (f_storey == p.storey)
                & (np.hypot(furniture[:, 1] - x, furniture[:, 2] - y) < 3.0)
                & (furniture[:, 7] < p.z + p.height)
            )
            for row in _parts(p, x, y, heading, gait):
                pts = _footprint(np.asarray(row))
                col = np.floor((pts[:, 0] - g.origin[0]) / CELL).astype(int)
                rr = np.floor((pts[:, 1] - g.origin[1]) / CELL).astype(int)
                floor = g.floor[b.band_of_z(p.z + 1.0), rr, col]
                assert np.all(np.abs(floor - p.z) < 0.02), ("wall or step", seed, t, p)
                for j in near:
                    assert not _inside_xy(furniture[j], pts).any(), ("furniture", seed, t, p)
            if p.walking:
                for o in standing:
                    if o.storey == p.storey:
                        assert np.hypot(o.a[0] - x, o.a[1] - y) > 2 * BOUND_R, (seed, t, p, o)
    assert sum(p.walking for p in people.persons) >= 2 and len(standing) >= 5
