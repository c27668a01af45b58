"""People in the simulated building: deterministic, walking in their lanes, traced into the
image, the range map and the GT lines' visibility."""

from __future__ import annotations

import numpy as np
import pytest

from hal.sim.people import BOUND_R, CAMERA_CLEAR, PARTS, WALK_LANE, People
from hal.sim.render import Renderer
from hal.sim.session import default_calibration
from hal.sim.world import EYE_HEIGHT, generate_building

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
        assert 0.8 * p.speed < np.hypot(x1 - x0, y1 - y0) <= p.speed + 1e-9  # or turned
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
    from hal.sim.session import SimOptions, get_session

    view = get_session(SimOptions(building=1, walk="route", frames=5, size=(64, 48))).view()
    seen = []
    monkeypatch.setattr(view.renderer, "render", lambda *a, **kw: seen.append(kw["time_s"]))
    for k in (0, 3):
        view.render(k, lines=False)
    assert seen == [float(view.session.walk.frame_t[0]), float(view.session.walk.frame_t[3])]
    assert seen[1] > seen[0]
