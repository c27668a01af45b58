"""Walls out of view placed by their corners (pipeline.layout._corner_walls)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.layout import LayoutConfig, _corner_walls, polygon_iou, recover_layout
from pipeline.vanishing import HORIZONTAL_1, VERTICAL
from tests.unit.test_layout import VPS, _room_lines, _truth


@pytest.mark.parametrize(
    "room", [(-2.5, 0.6, -1.0, 1.0), (-0.6, 2.8, -1.1, 0.9), (-3.0, 0.5, -1.2, 0.8)]
)
@pytest.mark.parametrize("ceiling", [None, 2.7])
def test_a_wall_nearer_than_the_lowest_ray_is_placed_by_its_corners(room, ceiling):
    # one wall 0.5-0.6 m away with both corners nearer than the rim (1.7 m at -45 deg, h 1.7):
    # neither its floor nor its ceiling boundary is in view, only its two vertical corners
    h, c = 1.7, 1.0
    lines, labels = _room_lines(*room, h, c)
    closed = recover_layout(lines, labels, VPS, h, config=LayoutConfig(ceiling_height_m=ceiling))
    assert closed.floor_polygon is not None, closed.reason
    assert not closed.open_sides and len(closed.walls) == 4
    assert polygon_iou(closed.floor_polygon, _truth(*room, closed.axes)) > 0.97
    # the wall is not measured by a boundary line: the confidence says so
    assert closed.evidence["coverage"] < 0.75
    off = recover_layout(
        lines,
        labels,
        VPS,
        h,
        config=LayoutConfig(ceiling_height_m=ceiling, corner_walls=0, rim_walls=0),
    )
    assert len(off.open_sides) == 1  # without the corners (and their rim bound) it stays open
    # the corners' lines reach the rim: alone they bound the wall (pipeline.layout._rim_walls),
    # farther than it is and nearer than the rim, a worse layout than the corners give
    bound = recover_layout(
        lines, labels, VPS, h, config=LayoutConfig(ceiling_height_m=ceiling, corner_walls=0)
    )
    assert not bound.open_sides
    iou = polygon_iou(bound.floor_polygon, _truth(*room, bound.axes))
    assert 0.6 < iou < polygon_iou(closed.floor_polygon, _truth(*room, closed.axes))


def test_a_corner_places_the_wall_through_its_azimuth_and_only_inside_the_rim():
    h = 1.6
    # the layout frame's bearings: one vertical line at the corner (0.5, 1.2) of walls +a, +b,
    # one at (0.5, -2.5), and floor pixels down to -45 deg (the rim at 1.6 m)
    corner, far = np.array([0.5, 1.2, -0.3]), np.array([0.5, -2.5, -0.3])
    B = np.array([corner / np.linalg.norm(corner), far / np.linalg.norm(far)] * 3)
    B = np.r_[B, [[math.sqrt(0.5), 0.0, -math.sqrt(0.5)]]]
    cls = np.array([VERTICAL] * 6 + [HORIZONTAL_1], np.int8)
    dist = np.full((1, 4, 3), np.inf)
    dist[0, :, 0] = (3.0, 2.0, 1.2, 2.5)  # +a, -a, +b, -b: the boundary lines' walls
    out, placed_by = _corner_walls(dist, B, cls, h, LayoutConfig())
    plus_a = out[0, 0][np.isfinite(out[0, 0])]
    # the +a wall at 1.2 * 0.5 / 1.2 = 0.5 m, placed by +b at 1.2 m (corner 1.3 m away: in the
    # blind zone); the corner with -b at 2.5 m is beyond the rim: its floor boundary would show
    assert plus_a.tolist() == pytest.approx([3.0, 0.5])
    assert list(placed_by) == [(0, 0, 1)]  # nothing else: every other corner is out of the rim
    assert placed_by[0, 0, 1] == [(2, pytest.approx(1.2))]
