"""Layout confidence, open sides and a static camera's stability (issue 17 item 2)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pipeline.geometry import floor_size
from pipeline.layout import (
    ORIENTATION_AGREEMENT,
    LayoutConfig,
    _Candidate,
    _confidence,
    _orientation_agreement,
    _plan_rotation,
    layout_evidence,
    recover_layout,
)
from pipeline.layout_shapes import Shape
from pipeline.vanishing import HORIZONTAL_1, HORIZONTAL_2, VERTICAL
from tests.unit.test_layout import VPS, _line_set, _room_lines


def _room_with_boundaries(x0, x1, y0, y1, h, c, walls, seed=0, clutter=20):
    """A box room whose floor and ceiling boundaries are seen on ``walls`` (of "-x", "+x",
    "-y", "+y") only, with its vertical corners and ``clutter`` short random lines."""
    segs, labels = [], []
    for z in (h, -c):
        if "-y" in walls:
            segs.append(((x0, y0, z), (x1, y0, z)))
            labels.append(HORIZONTAL_1)
        if "+y" in walls:
            segs.append(((x0, y1, z), (x1, y1, z)))
            labels.append(HORIZONTAL_1)
        if "-x" in walls:
            segs.append(((x0, y0, z), (x0, y1, z)))
            labels.append(HORIZONTAL_2)
        if "+x" in walls:
            segs.append(((x1, y0, z), (x1, y1, z)))
            labels.append(HORIZONTAL_2)
    for x in (x0, x1):
        for y in (y0, y1):
            segs.append(((x, y, h), (x, y, -c)))
            labels.append(VERTICAL)
    rng = np.random.default_rng(seed)
    for _ in range(clutter):
        p = rng.uniform((x0, y0, -c), (x1, y1, h))
        d = np.eye(3)[rng.integers(3)] * rng.uniform(0.2, 0.6)
        segs.append((p, p + d))
        labels.append(int(rng.integers(1, 4)))
    return _line_set(segs, labels)


def test_confidence_is_the_share_of_the_walls_their_boundaries_measure():
    room, h, c = (-1.5, 2.0, -2.2, 1.8), 1.7, 1.0
    full = recover_layout(*_room_lines(*room, h, c), VPS, h)
    assert full.floor_polygon is not None, full.reason
    assert 0.9 <= full.confidence <= 1.0
    assert full.evidence["walls"] == 4 and full.evidence["both"] > 0.9
    # two walls' boundaries hidden (furniture along them): the box may still be found, but
    # half of its outline is no longer measured, and the confidence says so
    half = recover_layout(*_room_with_boundaries(*room, h, c, ("-x", "-y")), VPS, h)
    if half.floor_polygon is not None:
        assert 0.0 <= half.confidence < 0.75 * full.confidence
    else:
        assert half.reason
    # the JSON carries it
    assert full.to_dict()["confidence"] == pytest.approx(full.confidence, abs=1e-3)


def test_below_the_confidence_threshold_there_is_no_layout_with_its_reason():
    room, h, c = (-1.5, 2.0, -2.2, 1.8), 1.7, 1.0
    lines, labels = _room_with_boundaries(*room, h, c, ("-x", "-y"))
    given = recover_layout(lines, labels, VPS, h, config=LayoutConfig(min_confidence=0.0))
    assert given.floor_polygon is not None, given.reason
    # refused on the coverage (the walls' boundaries unmeasured), not the orientation's discount
    strict = LayoutConfig(min_confidence=min(1.0, given.evidence["coverage"] + 0.05))
    refused = recover_layout(lines, labels, VPS, h, config=strict)
    assert refused.floor_polygon is None and "confidence" in refused.reason
    assert refused.confidence == pytest.approx(given.confidence)


def test_a_corridor_running_out_of_view_is_open_not_closed_by_clutter():
    # a 2.2 m corridor 20 m long, its doors' frames on both walls, and short lines across it
    # at its far ends (a mat's edge on the floor, a poster's edge, a sign under the ceiling):
    # they are no end walls; the corridor's ends are open sides
    h, c = 1.6, 0.9
    segs, labels = [], []
    for x in (-1.1, 1.1):
        for z in (h, -c):
            segs.append(((x, -8.0, z), (x, 12.0, z)))
            labels.append(HORIZONTAL_2)
        for y in np.arange(-6.0, 10.0, 2.0):
            segs.append(((x, y, h), (x, y, -c)))
            labels.append(VERTICAL)
    for y, z, length in ((9.0, h, 0.5), (-6.5, h, 0.4), (7.5, -c, 0.6)):
        segs.append(((-length / 2, y, z), (length / 2, y, z)))
        labels.append(HORIZONTAL_1)
    lines, lab = _line_set(segs, labels)
    for config in (LayoutConfig(), LayoutConfig(ceiling_height_m=h + c)):
        layout = recover_layout(lines, lab, VPS, h, config=config)
        assert layout.floor_polygon is not None, layout.reason
        assert sorted(layout.open_sides) == ["+b", "-b"]
        width = min(floor_size(layout.floor_polygon))
        assert width == pytest.approx(2.2, rel=0.05)
        assert layout.confidence > 0.9  # both walls it gives are measured end to end


def test_a_static_camera_in_a_real_room_gives_the_same_size_on_ten_frames(shared_data):
    """Ten frames of a camera that does not move (a real room, pano_24 of the shared ZInD
    panoramas, through the helmet's calibration; each frame with its own sensor noise, 2 grey
    levels), through the front end as the daemon runs it (the place stage's lines, the IMU's
    gravity, the layout on the place change and the fused layouts of its window): the floor's
    width and length of the layout given at every frame and of every fused one each within 5 %
    of their median. One frame's layout alone is not (one frame in ten put a wall on another
    boundary line 0.5 m nearer, a side 11 % short: see pipeline/layout_fusion.py)."""
    from pipeline.eval import real
    from pipeline.frontend import FrontEnd
    from pipeline.lines import BearingTable
    from pipeline.settings import StageSettings

    room = {r.name: r for r in real.load_rooms(shared_data)}["pano_24"]
    view = real.calibrations(shared_data, ("helmet-640",))[0]
    table = BearingTable.from_calibration(view.calibration)
    R_wc = view.rotation()
    base = real.render(room.image(), table.bearings, R_wc)
    settings = StageSettings(camera_height=room.camera_height_m)
    describer = settings.place.describer(table)
    model = real._place_model(describer.describe(base).values[None], [room], view, describer)
    fe = FrontEnd(view.calibration, settings, model)
    rng = np.random.default_rng(7)
    sizes, fused, base = [], [], base.astype(np.float64)
    for k in range(10):
        frame = np.clip(base + rng.normal(0.0, 2.0, base.shape), 0, 255).astype(np.uint8)
        t_ns = (k + 1) * 100_000_000
        fi = fe.prepare(frame, t_ns, real.imu_at_rest(view.calibration, R_wc, t_ns), seq=k)
        place = fe.place(fi)
        assert place.changed == (k == 0)
        runs = fe.room.runs
        fe.layout(fi, place, np.eye(4))  # a camera that does not move
        given = fe.room.given
        assert given.floor_polygon is not None, given.reason
        sizes.append(floor_size(given.floor_polygon))
        if fe.room.runs > runs and k:
            assert fe.room.fused.floor_polygon is not None, fe.room.fused.reason
            fused.append(floor_size(fe.room.fused.floor_polygon))
    assert len(fused) == 2 == fe.layout_stats.refinements  # frames 5 and 10: two windows
    sizes = np.array(sizes + fused)
    rel = np.abs(sizes / np.median(sizes, axis=0) - 1.0)
    assert rel.max() <= 0.05, np.round(sizes, 2)
    # another room (eval real's reset_place) or session (reset): the window is forgotten
    fe.reset_place()
    assert fe.room.given is None and len(fe.room.fusion) == 0
    assert fe.layout(fi, replace(place, changed=False), np.eye(4)) is None
    fe.layout(fi, replace(place, changed=True), np.eye(4))
    assert fe.room.given is not None and len(fe.room.fusion) == 1
    fe.reset()
    assert fe.room.given is None and fe.layout_stats.refinements == 0


def _box(a0, a1, b0, b1, closed=(True, True, True, True)) -> Shape:
    V = np.array([[a0, b0], [a1, b0], [a1, b1], [a0, b1]], np.float64)
    return Shape(V, np.array(closed))


# directions (a, b, up) and the surface each meets in the box a in [-2, 2], b in [-1.5, 1.5]
# with the floor 1.5 m below and the ceiling 1 m above: 1 floor/ceiling, 2 wall a = const,
# 3 wall b = const (worked by hand: towards +a at 0.2 down the floor is 7.5 m away, the wall 2)
_SAMPLES = [
    ((0.0, 0.0, -1.0), 1),
    ((0.0, 0.0, 1.0), 1),
    ((1.0, 0.0, 0.0), 2),
    ((0.0, 1.0, 0.0), 3),
    ((1.0, 0.0, -0.2), 2),
    ((1.0, 0.0, -1.0), 1),
    ((0.0, -1.0, 0.5), 3),
    ((0.3, 0.3, 0.0), 0),  # unlabelled: not counted
]


def _orient():
    S = np.array([d for d, _ in _SAMPLES], np.float64)
    S /= np.linalg.norm(S, axis=1, keepdims=True)
    return S, np.array([o for _, o in _SAMPLES], np.int8)


def test_the_orientation_agreement_is_the_share_of_the_map_the_layout_explains():
    orient = _orient()
    assert _orientation_agreement(_box(-2, 2, -1.5, 1.5), orient, 1.5, 1.0) == 1.0
    # the +a wall 10 m away (a room beyond a door): towards +a at 0.2 down is floor now
    assert _orientation_agreement(_box(-2, 10, -1.5, 1.5), orient, 1.5, 1.0) == pytest.approx(6 / 7)
    # the +a side open: the rays that met the +a wall (horizontal, and 0.2 down: the side is
    # 2 m out, the floor 7.5) leave the layout by it and explain nothing
    opened = _box(-2, 2, -1.5, 1.5, closed=(True, False, True, True))
    assert _orientation_agreement(opened, orient, 1.5, 1.0) == pytest.approx(5 / 7)
    S, labels = orient
    assert _orientation_agreement(_box(-2, 2, -1.5, 1.5), (S, 0 * labels), 1.5, 1.0) is None


def test_the_confidence_is_the_coverage_lowered_by_the_orientation_shortfall():
    room, h, c = (-1.5, 2.0, -2.2, 1.8), 1.7, 1.0
    lines, labels = _room_lines(*room, h, c)
    full = recover_layout(lines, labels, VPS, h)
    assert full.floor_polygon is not None, full.reason
    parts = full.evidence
    # the room's own lines: its surfaces are the orientation map's, nothing is lowered
    assert parts["orientation"] >= ORIENTATION_AGREEMENT
    assert full.confidence == pytest.approx(parts["coverage"])
    # a map the layout explains less of than a right layout's lowers the coverage in proportion
    V = full.floor_polygon @ _plan_rotation(full.axes)
    shape = Shape(V, np.ones(len(V), bool))
    S, lab = _orient()
    wrong = np.where(lab == 1, 2, lab).astype(np.int8)  # floor and ceiling called walls
    share = _orientation_agreement(shape, (S, wrong), h, c)
    assert share < ORIENTATION_AGREEMENT
    ev = layout_evidence(lines, labels, VPS, h)
    got, p = _confidence(shape, ev.candidates, c, 1.0, LayoutConfig(), (S, wrong), h)
    assert p["orientation"] == pytest.approx(share) and p["coverage"] > 0.9
    assert got == pytest.approx(p["coverage"] * share / ORIENTATION_AGREEMENT)
    # without an orientation map it is the coverage
    alone, q = _confidence(shape, ev.candidates, c, 1.0, LayoutConfig())
    assert alone == pytest.approx(q["coverage"]) and "orientation" not in q


def test_upper_lines_measure_their_walls_only_at_a_height_measured_on_one_of_them():
    """An upper line places its wall at its ratio times the ceiling's height. Estimated, that
    height is measured only where a stretch of a wall of the layout shows its floor boundary
    under the upper one. Without one (building 3's start on the simulator: the height from a
    floor line beyond the walls, the room read at half its size at confidence 0.72), the upper
    lines' walls are not measured in metres and count for nothing; given, they are."""
    box = _box(-2.0, 2.0, -1.5, 1.5)  # 14 m of outline
    c = 1.0
    uppers = [  # every wall under an upper line, offsets per unit of the height
        _Candidate(0, -1.5, -2.0, 2.0, 50, True, 0),
        _Candidate(0, 1.5, -2.0, 2.0, 50, True, 1),
        _Candidate(1, -2.0, -1.5, 1.5, 50, True, 2),
        _Candidate(1, 2.0, -1.5, 1.5, 50, True, 3),
    ]
    beyond = _Candidate(0, -1.5, 2.5, 3.5, 30, False, 4)  # on the -b line, past the corner
    under = _Candidate(0, -1.5, 0.0, 1.0, 30, False, 5)  # under the -b wall's upper line
    estimated, known = LayoutConfig(), LayoutConfig(ceiling_height_m=2.7)
    got, p = _confidence(box, uppers + [beyond], c, 1.0, estimated)
    assert p["coverage"] == pytest.approx(1.0) and p["floor"] == 0.0 and p["both"] == 0.0
    assert p["height_measured"] == 0.0 and got == 0.0
    got, p = _confidence(box, uppers + [beyond], c, 1.0, known)
    assert p["height_measured"] == 1.0 and got == pytest.approx(1.0)
    got, p = _confidence(box, uppers + [under], c, 1.0, estimated)
    assert p["both"] == pytest.approx(1.0 / 14.0)
    assert p["height_measured"] == 1.0 and got == pytest.approx(1.0)
