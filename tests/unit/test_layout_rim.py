"""Walls nearer than the rim with no corner line (pipeline.layout._rim_walls), the "walls
too near" reason, and a space smaller than the mirror's field seen from inside (an elevator
cab open onto its lobby: what the wearer hears)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from device.speech import SpeechConfig, layout_summary
from pipeline.layout import (
    LayoutConfig,
    _confidence,
    _rim_distance,
    _rim_walls,
    polygon_iou,
    recover_layout,
)
from pipeline.layout_shapes import box_shape
from pipeline.vanishing import HORIZONTAL_1, HORIZONTAL_2, VERTICAL
from tests.unit.test_layout import VPS, _line_set, _truth

H, C = 1.7, 1.0  # camera height, ceiling above the camera (m); the rim: 1.7 m at -45 deg


def _door_room(x0, x1, y0, y1, door, far):
    """A box room whose +x wall (at ``x1``, nearer than the rim) has no corner line (the corners
    hidden: furniture, no contrast) and a doorway over ``door`` (y0, y1) whose jambs are its only
    vertical lines, and through which the next room's floor boundary at ``x = far`` is seen."""
    segs, labels = [], []
    for z in (H, -C):
        segs += [((x0, y0, z), (x1, y0, z)), ((x0, y1, z), (x1, y1, z))]
        labels += [HORIZONTAL_1, HORIZONTAL_1]
        segs.append(((x0, y0, z), (x0, y1, z)))
        labels.append(HORIZONTAL_2)
    for y in (y0, y1):  # the far corners only
        segs.append(((x0, y, H), (x0, y, -C)))
        labels.append(VERTICAL)
    for y in door:  # the jambs, nearer than the rim: their feet out of view
        segs.append(((x1, y, H), (x1, y, -C)))
        labels.append(VERTICAL)
    # the next room's floor boundary, seen between the jambs' azimuths
    seen = [far * y / x1 for y in door]
    segs.append(((far, seen[0], H), (far, seen[1], H)))
    labels.append(HORIZONTAL_2)
    return _line_set(segs, labels)


@pytest.mark.parametrize("ceiling", [None, 2.7])
def test_a_near_wall_without_corner_lines_is_bounded_by_the_rim(ceiling):
    room, door, far = (-2.6, 0.6, -1.1, 1.0), (-0.35, 0.35), 3.5
    lines, labels = _door_room(*room, door, far)
    config = LayoutConfig(ceiling_height_m=ceiling)
    off = recover_layout(
        lines, labels, VPS, H, config=LayoutConfig(ceiling_height_m=ceiling, rim_walls=0)
    )
    assert off.floor_polygon[:, 0].max() == pytest.approx(far, abs=0.2)  # through the door
    on = recover_layout(lines, labels, VPS, H, config=config)
    assert on.floor_polygon is not None, on.reason
    plus = on.floor_polygon[:, 0].max()
    # the wall is placed at the jambs' bound, nearer than the rim (1.7 m), not through the door
    jamb = 1.7 * 0.6 / math.hypot(0.6, 0.35)
    assert plus == pytest.approx(jamb, abs=0.12)
    assert plus < far - 1.0
    iou_on = polygon_iou(on.floor_polygon, _truth(*room, on.axes))
    iou_off = (
        0.0
        if off.floor_polygon is None
        else polygon_iou(off.floor_polygon, _truth(*room, off.axes))
    )
    assert iou_on > iou_off + 0.1 and iou_on > 0.7
    # a bound, not a measurement: no boundary line covers that wall
    assert on.evidence["coverage"] < off.evidence["coverage"]


def test_the_rim_bound_is_where_the_wall_meets_the_lowest_ray():
    h = 1.6
    # layout frame bearings: a vertical line down to the rim (-45 deg) at azimuth 30 deg, one
    # whose foot is in view (-30 deg) at azimuth -60 deg, and a floor pixel at -45 deg
    az, el = math.radians(30), math.radians(-45)
    at_rim = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    az2, el2 = math.radians(-60), math.radians(-30)
    foot = np.array([math.cos(el2) * math.cos(az2), math.cos(el2) * math.sin(az2), math.sin(el2)])
    up = np.array([math.cos(az), math.sin(az), 0.5])
    up /= np.linalg.norm(up)
    B = np.array([at_rim, up, foot, [math.sqrt(0.5), 0.0, -math.sqrt(0.5)]])
    cls = np.array([VERTICAL, VERTICAL, VERTICAL, HORIZONTAL_1], np.int8)
    assert _rim_distance(B, h) == pytest.approx(1.6)
    dist = np.full((1, 4, 3), np.inf)
    dist[0, :, 0] = (3.0, 2.0, 2.5, 2.5)
    out = _rim_walls(dist, B, cls, h, LayoutConfig())
    got = [sorted(d for d in out[0, s] if math.isfinite(d)) for s in range(4)]
    # +a at 1.6 cos 30, +b at 1.6 sin 30; the line whose foot is seen bounds nothing; -a and
    # -b face away from the line
    assert got[0] == pytest.approx([1.6 * math.cos(az), 3.0])
    assert got[2] == pytest.approx([1.6 * math.sin(az), 2.5])
    assert got[1] == [2.0] and got[3] == [2.5]


def test_a_rim_bound_frees_the_corner_wall_it_merges_with():
    # the geometry of the test above: the rim's bound of +a at 1.6 cos 30 = 1.39 m. A corner
    # wall at 1.45 m on +a (within the merge tolerance) that stands only with a +b wall at
    # 0.5 m, and one at 0.9 m on -a (no bound there)
    h = 1.6
    az, el = math.radians(30), math.radians(-45)
    at_rim = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    B = np.array([at_rim, [math.sqrt(0.5), 0.0, -math.sqrt(0.5)]])
    cls = np.array([VERTICAL, HORIZONTAL_1], np.int8)
    dist = np.full((1, 4, 3), np.inf)
    dist[0, :, 0] = (3.0, 2.0, 2.5, 2.5)
    dist[0, 0, 1], dist[0, 1, 1] = 1.45, 0.9
    placed_by = {(0, 0, 1): [(2, 0.5)], (0, 1, 1): [(2, 0.5)]}
    out = _rim_walls(dist, B, cls, h, LayoutConfig(), placed_by)
    # not tried twice: the +a distances are the line's and the corner wall's
    assert sorted(d for d in out[0, 0] if math.isfinite(d)) == pytest.approx([1.45, 3.0])
    # the bound places that wall by itself: it stands with any +b wall now; the -a corner
    # wall, which no bound meets, still stands only with the wall that placed it
    assert (0, 0, 1) not in placed_by
    assert placed_by[0, 1, 1] == [(2, 0.5)]


@pytest.mark.parametrize("ceiling", [None, 2.7])
def test_walls_out_of_view_give_no_layout_with_that_reason(ceiling):
    # a closet, the camera at its door: its four corners nearer than the rim (1.7 m), no
    # boundary of its walls in view, only the bedroom's floor boundary behind the camera ->
    # "walls too near", not the box that line would make
    x0, x1, y0, y1 = -0.5, 0.6, -0.7, 0.8
    segs = [((x, y, H), (x, y, -C)) for x in (x0, x1) for y in (y0, y1)]
    segs.append(((-3.0, -1.5, H), (-3.0, 1.5, H)))
    lines, labels = _line_set(segs, [VERTICAL] * 4 + [HORIZONTAL_2])
    layout = recover_layout(lines, labels, VPS, H, config=LayoutConfig(ceiling_height_m=ceiling))
    assert layout.floor_polygon is None
    assert layout.reason.startswith("walls too near") and "1.7 m" in layout.reason
    assert layout.evidence["near"] >= 0.5 and layout.evidence["coverage"] < 0.3


def test_the_near_share_is_the_outline_inside_the_rim():
    shape = box_shape((0.5, 0.6, 0.7, 3.0), [(-0.6, 0.5), (-3.0, 0.7)])
    _, parts = _confidence(shape, [], 1.0, 1.0, LayoutConfig(), rim=1.7)
    # the outline: 2 x 1.1 + 2 x 3.7 = 9.6 m; inside the rim: the +b wall (0.7 m) whole, the
    # +a and -a walls from -sqrt(1.7^2 - d^2) to 0.7, nothing of -b at 3.0 m
    inside = 1.1 + sum(0.7 + math.sqrt(1.7**2 - d**2) for d in (0.5, 0.6))
    assert parts["near"] == pytest.approx(inside / 9.6)
    assert "near" not in _confidence(shape, [], 1.0, 1.0, LayoutConfig())[1]


def _cab(half=0.9, door=0.45, lintel=2.1, far=3.0, side=1.0):
    """An elevator cab (a square of ``2 half`` m, the camera at its centre: every wall and
    corner nearer than the rim, none of their boundaries in view) whose door (``|y| < door`` in
    its +x wall, head ``lintel`` m above the floor) is open onto a lobby (``x`` up to ``far``,
    ``|y| < side``) whose floor and ceiling boundaries are seen through it, as the wearer
    stands after walking in. Occluded: what the door's wall hides."""
    head = H - lintel  # z down

    def visible(p):
        if p[0] <= half + 1e-6:
            return True
        y, z = p[1] * half / p[0], p[2] * half / p[0]  # where its ray crosses the door's wall
        return abs(y) < door and head < z

    segs, labels = [], []
    for x in (-half, half):
        for y in (-half, half):  # the cab's corners, their feet out of view
            segs.append(((x, y, H), (x, y, -C)))
            labels.append(VERTICAL)
    for y in (-door, door):  # the jambs
        segs.append(((half, y, H), (half, y, head)))
        labels.append(VERTICAL)
    segs.append(((half, -door, head), (half, door, head)))  # the lintel
    labels.append(HORIZONTAL_2)
    for z in (H, -C):  # the lobby's boundaries
        segs.append(((far, -side, z), (far, side, z)))
        labels.append(HORIZONTAL_2)
        for y in (-side, side):
            segs.append(((half, y, z), (far, y, z)))
            labels.append(HORIZONTAL_1)
    for y in (-side, side):
        segs.append(((far, y, H), (far, y, -C)))
        labels.append(VERTICAL)
    return _line_set(segs, labels, visible)


@pytest.mark.parametrize("ceiling", [None, H + C])
def test_an_elevator_cab_open_onto_its_lobby_is_not_said_as_a_room_size(ceiling):
    # what the wearer gets on walking into a cab (or a closet, seen from its door): the cab's
    # walls are all nearer than the rim and give no boundary line; the lobby's lines, seen
    # through the door, place a box of the cab and the lobby together (docs/layout.md, "Rooms
    # smaller than the mirror's field"). Its walls are measured only through the door, so its
    # confidence stays below what the voice says a size at, and no size is said
    lines, labels = _cab()
    layout = recover_layout(lines, labels, VPS, H, config=LayoutConfig(ceiling_height_m=ceiling))
    assert layout.confidence < SpeechConfig().layout_confidence
    assert layout.evidence["near"] >= 0.5  # most of its outline where no floor is in view
    event = layout.to_dict()
    if layout.axes is not None:
        event["up_cam"] = layout.axes[2].tolist()
    min_confidence = SpeechConfig().layout_confidence
    assert layout_summary(event, None, None, [1.0, 0.0, 0.0], min_confidence=min_confidence) is None
