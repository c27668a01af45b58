"""Layout recovery (pipeline.layout, omnihelm layout; the front end gates it on place changes)."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from device.cli import main
from hal.calibration import MirrorRing, load_calibration, save_calibration
from pipeline.kernels.layout import (
    _boundary_lines,
    _quadrant_scores,
    _support,
    polygon_consistency,
    step_gains,
    stepped_polygon,
    wall_coverage,
)
from pipeline.layout import LayoutConfig, floor_frame, polygon_iou, recover_layout
from pipeline.layout_shapes import ShapeConfig
from pipeline.lines import LineSet
from pipeline.vanishing import HORIZONTAL_1, HORIZONTAL_2, VERTICAL, VanishingPoints

#: the synthetic camera frame: z down (a catadioptric camera's nominal down), x, y horizontal
UP = np.array([0.0, 0.0, -1.0])
VPS = VanishingPoints(
    vertical=np.array([0.0, 0.0, 1.0]),
    horizontal=np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
)


def _segment(p0, p1, px_per_deg=3.0, max_up_deg=25.0, min_up_deg=-45.0):
    """Bearings of a 3D segment (camera frame, z down) that a catadioptric camera sees, as many
    as the pixels of its image (``px_per_deg`` along its arc)."""
    a, b = np.asarray(p0, float), np.asarray(p1, float)
    arc = math.degrees(math.acos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1)))
    t = np.linspace(0.0, 1.0, max(2, int(arc * px_per_deg)))[:, None]
    X = np.asarray(p0, float) * (1 - t) + np.asarray(p1, float) * t
    s = X / np.linalg.norm(X, axis=1, keepdims=True)
    elev = np.degrees(np.arcsin(s @ UP))
    return s[(elev < max_up_deg) & (elev > min_up_deg)]


def _line_set(segs, labels, visible=None):
    """A LineSet and labels of 3D segments (camera frame, z down) as the camera sees them; with
    ``visible(p) -> bool`` (p: a 3D point) a segment keeps only its visible runs."""
    bear, offs, keep = [], [0], []
    for (p0, p1), lab in zip(segs, labels, strict=True):
        p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
        runs = [(0.0, 1.0)]
        if visible is not None:
            t = np.linspace(0.0, 1.0, 401)
            ok = np.array([visible(p0 + s * (p1 - p0)) for s in t])
            runs, start = [], None
            for s, v in zip(t, ok, strict=True):
                if v and start is None:
                    start = s
                if not v and start is not None:
                    runs.append((start, s))
                    start = None
            if start is not None:
                runs.append((start, 1.0))
        for s0, s1 in runs:
            b = _segment(p0 + s0 * (p1 - p0), p0 + s1 * (p1 - p0))
            if len(b) < 14:
                continue
            bear.append(b)
            offs.append(offs[-1] + len(b))
            keep.append(lab)
    normals = [np.cross(b[0], b[-1]) / np.linalg.norm(np.cross(b[0], b[-1])) for b in bear]
    B = np.concatenate(bear)
    lines = LineSet(
        normals=np.array(normals),
        offsets=np.array(offs, np.int64),
        pixels=np.zeros((len(B), 2)),
        bearings=B,
        lengths=np.diff(offs).astype(np.int64),
        arcs=np.ones(len(bear)),
        image_size=(640, 480),
        upright=np.array([0.0, 0.0, 1.0]),
    )
    return lines, np.array(keep, np.int8)


def _room_lines(x0, x1, y0, y1, h, c, clutter=0, seed=0):
    """A LineSet and labels of a box room: the floor and ceiling boundaries of its four walls,
    its vertical corners, and ``clutter`` random short lines of random classes."""
    segs, labels = [], []
    for z in (h, -c):  # floor (z down: +h), ceiling
        segs += [((x0, y0, z), (x1, y0, z)), ((x0, y1, z), (x1, y1, z))]
        labels += [HORIZONTAL_1, HORIZONTAL_1]
        segs += [((x0, y0, z), (x0, y1, z)), ((x1, y0, z), (x1, y1, z))]
        labels += [HORIZONTAL_2, HORIZONTAL_2]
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


def _truth(x0, x1, y0, y1, axes):
    """The room's polygon in the layout's floor frame (camera x projected, y = up x x)."""
    P = np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])
    up = axes[2]
    x = np.array([1.0, 0.0, 0.0]) - up[0] * up
    x /= np.linalg.norm(x)
    return np.c_[P @ x, P @ np.cross(up, x)]


@pytest.mark.parametrize(
    "room",
    [(-1.5, 2.0, -2.2, 1.8), (-4.0, 1.0, -1.2, 3.5), (-0.9, 0.9, -6.0, 6.0)],
)
def test_a_box_room_is_recovered_with_its_ceiling(room):
    h, c = 1.7, 1.0
    lines, labels = _room_lines(*room, h, c)
    layout = recover_layout(lines, labels, VPS, h)
    assert layout.floor_polygon is not None, layout.reason
    assert polygon_iou(layout.floor_polygon, _truth(*room, layout.axes)) > 0.93
    assert layout.ceiling_m == pytest.approx(c, rel=0.06)
    assert not layout.open_sides and len(layout.walls) == 4


def test_clutter_does_not_move_the_walls():
    room, h, c = (-2.0, 2.5, -1.6, 2.4), 1.75, 1.05
    lines, labels = _room_lines(*room, h, c, clutter=25, seed=3)
    layout = recover_layout(lines, labels, VPS, h)
    assert layout.floor_polygon is not None, layout.reason
    assert polygon_iou(layout.floor_polygon, _truth(*room, layout.axes)) > 0.85


def test_a_known_ceiling_height_sets_the_scale():
    room, h, c = (-1.5, 2.0, -2.2, 1.8), 1.7, 1.0
    lines, labels = _room_lines(*room, h, c)
    keep = [i for i in range(len(lines)) if labels[i] != VERTICAL]  # ceiling lines only:
    ceiling = [i for i in keep if np.all(lines.line_bearings(i) @ UP > 0)]  # drop the floor's
    sub = _subset(lines, ceiling)
    sub_labels = labels[ceiling]
    assert recover_layout(sub, sub_labels, VPS, h).floor_polygon is None  # no scale
    layout = recover_layout(sub, sub_labels, VPS, h, config=LayoutConfig(ceiling_height_m=h + c))
    assert layout.floor_polygon is not None, layout.reason
    assert polygon_iou(layout.floor_polygon, _truth(*room, layout.axes)) > 0.9


def _subset(lines: LineSet, idx) -> LineSet:
    parts = [lines.line_bearings(i) for i in idx]
    offs = np.cumsum([0] + [len(p) for p in parts])
    return LineSet(
        normals=lines.normals[idx],
        offsets=offs.astype(np.int64),
        pixels=np.zeros((offs[-1], 2)),
        bearings=np.concatenate(parts),
        lengths=np.diff(offs).astype(np.int64),
        arcs=lines.arcs[idx],
        image_size=lines.image_size,
        upright=lines.upright,
    )


def test_no_layout_has_a_reason():
    lines, labels = _room_lines(-1.5, 2.0, -2.2, 1.8, 1.7, 1.0)
    no_h = VanishingPoints(VPS.vertical, np.full((2, 3), np.nan))
    layout = recover_layout(lines, labels, no_h, 1.7)
    assert layout.floor_polygon is None and "horizontal vanishing point" in layout.reason
    verticals = [i for i in range(len(lines)) if labels[i] == VERTICAL]
    only_v = recover_layout(_subset(lines, verticals), labels[verticals], VPS, 1.7)
    assert only_v.floor_polygon is None and only_v.reason
    assert only_v.to_dict() == {"floor_polygon": None, "reason": only_v.reason}
    with pytest.raises(ValueError, match="camera_height"):
        recover_layout(lines, labels, VPS, -1.0)
    with pytest.raises(ValueError, match="labels"):
        recover_layout(lines, labels[:-1], VPS, 1.7)


def test_floor_frame_takes_the_sign_of_up_from_gravity():
    axes = floor_frame(VPS, (0.0, 0.0, 1.0))
    assert axes[2] @ UP == pytest.approx(1.0)
    assert np.allclose(axes @ axes.T, np.eye(3))
    flipped = VanishingPoints(-VPS.vertical, VPS.horizontal)
    assert np.allclose(floor_frame(flipped, (0.0, 0.0, 1.0))[2], axes[2])


def _naive_scores(B, cls, w, sa, sb, oa, ob, ceilings, h):
    K, NA = oa.shape
    out = np.zeros((K, NA, ob.shape[1]))
    for p in range(len(B)):
        x, y, z = B[p, 0] * sa, B[p, 1] * sb, B[p, 2]
        if cls[p] not in (1, 2, 3) or x <= 0 or y <= 0:
            continue
        for k in range(K):
            for i in range(NA):
                for j in range(ob.shape[1]):
                    ta, tb = oa[k, i] / x, ob[k, j] / y
                    t = min(ta, tb)
                    zz = t * z
                    if zz < -h or zz > ceilings[k]:
                        ok = cls[p] != 1
                    elif ta < tb:
                        ok = cls[p] != 2
                    else:
                        ok = cls[p] != 3
                    out[k, i, j] += w[p] * ok
    return out


@pytest.mark.parametrize("jit", [True, False])
def test_quadrant_kernel_matches_a_naive_reference(jit):
    rng = np.random.default_rng(7)
    B = rng.normal(size=(300, 3))
    B /= np.linalg.norm(B, axis=1, keepdims=True)
    cls = rng.integers(0, 4, 300).astype(np.int8)
    w = rng.uniform(0.5, 2.0, 300)
    oa = rng.uniform(0.3, 5.0, (3, 4))
    ob = rng.uniform(0.3, 5.0, (3, 5))
    oa[0, 3] = np.inf  # an open side
    ceilings = np.array([0.5, 1.0, 2.0])
    for sa, sb in ((1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)):
        out = np.zeros((3, 4, 5))
        kernel = _quadrant_scores if jit else _quadrant_scores.py_func
        kernel(B, cls, w, sa, sb, oa, ob, ceilings, 1.7, out)
        assert np.allclose(out, _naive_scores(B, cls, w, sa, sb, oa, ob, ceilings, 1.7))


def test_polygon_iou():
    sq = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    assert polygon_iou(sq, sq) == pytest.approx(1.0, abs=0.01)
    assert polygon_iou(sq, sq + [1.0, 0.0]) == pytest.approx(1 / 3, abs=0.02)
    assert polygon_iou(sq, sq + [5.0, 0.0]) == 0.0


@pytest.fixture(scope="module")
def sim_room(tmp_path_factory):
    """A simulated frame in a room, its calibration, camera height and truth polygon."""
    from pipeline.eval.layout import floor_frame_polygon
    from sim.session import SimOptions, get_session

    s = get_session(SimOptions(building=1, walk="route", frames=80, size=(1024, 768)))
    view = s.view()
    tmp = tmp_path_factory.mktemp("layout")
    truth = view.truth(0)
    space = s.building.space_at(np.asarray(truth["position"]))
    assert space.category == "room"
    cv2.imwrite(str(tmp / "room.png"), view.render(0, lines=False).image)
    save_calibration(view.calibration, tmp / "calibration.toml")
    R_wc, t_wc = view.camera_pose(0)
    return {
        "image": str(tmp / "room.png"),
        "calib": str(tmp / "calibration.toml"),
        "height": truth["camera_height"],
        "ceiling": space.ceiling_z - space.floor_z,
        "truth": lambda axes: floor_frame_polygon(space.polygon, space.floor_z, R_wc, t_wc, axes),
        "dir": tmp,
    }


def test_layout_of_a_simulated_room(sim_room):
    from pipeline.lines import BearingTable, extract_lines
    from pipeline.vanishing import classify_lines

    table = BearingTable.from_calibration(load_calibration(sim_room["calib"]))
    image = cv2.imread(sim_room["image"], cv2.IMREAD_GRAYSCALE)
    lines = extract_lines(image, table)
    vps, labels = classify_lines(lines)
    known = LayoutConfig(ceiling_height_m=sim_room["ceiling"])
    layout = recover_layout(lines, labels, vps, sim_room["height"], config=known)
    assert layout.floor_polygon is not None, layout.reason
    # measured 0.99 (omnihelm eval layout); the margin allows for renderer changes
    assert polygon_iou(layout.floor_polygon, sim_room["truth"](layout.axes)) > 0.8


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_layout_command(sim_room, capsys):
    overlay = sim_room["dir"] / "overlay.png"
    args = ("layout", sim_room["image"], "--calib", sim_room["calib"])
    code, out, err = run(
        capsys,
        *args,
        "--camera-height",
        str(sim_room["height"]),
        "--overlay",
        str(overlay),
        "--json",
    )
    assert code == 0, err
    doc = json.loads(out)
    if doc["floor_polygon"] is None:
        assert doc["reason"]
    else:
        assert len(doc["floor_polygon"]) in (4, 6) and doc["walls"] and "boundary_px" in doc
    assert cv2.imread(str(overlay)).shape[1] > 1024  # the image and the plan beside it
    code, out, err = run(capsys, *args, "--camera-height", "-2")
    assert code == 2 and "--camera-height" in err and len(err.strip().splitlines()) == 1
    small = sim_room["dir"] / "small.png"
    cv2.imwrite(str(small), np.zeros((100, 100), np.uint8))
    code, out, err = run(
        capsys, "layout", str(small), "--calib", sim_room["calib"], "--camera-height", "1.7"
    )
    assert code == 2 and len(err.strip().splitlines()) == 1


def test_layout_command_says_when_the_ceiling_height_was_measured_on_no_wall():
    from device.commands.layout import summary
    from pipeline.layout import Layout

    box = np.array([[-1.7, -0.9], [1.7, -0.9], [1.7, 0.9], [-1.7, 0.9]])
    unmeasured = Layout(box, consistency=1.04, evidence={"height_measured": 0.0})
    line = summary(unmeasured)
    assert line.startswith("floor 3.40 x 1.80 m") and "confidence 0.00" in line
    assert "measured on none of its walls: --ceiling-height M" in line
    measured = Layout(box, consistency=1.0, confidence=0.9, evidence={"height_measured": 1.0})
    assert "--ceiling-height" not in summary(measured) and "confidence 0.90" in summary(measured)
    assert summary(Layout(None, reason="no two opposite walls seen")) == (
        "no layout: no two opposite walls seen"
    )


@pytest.mark.parametrize("name", ["outdoor", "indoor"])
def test_real_images_give_a_layout_or_a_reason(shared_data, tmp_path, name, capsys):
    d = shared_data / "catadioptric"
    if name == "outdoor":  # outdoor_mei.yaml is for the crop img[80:, 310:1540]
        calib = load_calibration(d / "outdoor_mei.yaml", size=(1230, 1000))
        crop = (slice(80, None), slice(310, 1540))
        ring = MirrorRing((609.6, 510.8), (219.9, 477.4))
        calib = calib.with_mirror(ring)
    else:  # the OCamCalib file is for the crop img[:, 300:1600]
        calib = load_calibration(d / "indoor_lab_calib_results_ocamcalib.txt", size=(1300, 1080))
        crop = (slice(None), slice(300, 1600))
        calib = calib.with_mirror(MirrorRing((650.0, 540.0), (235.0, 540.0)))
    img = cv2.imread(
        str(d / f"{name}_{'lab_' if name == 'indoor' else ''}catadioptric_1920x1080.jpg"),
        cv2.IMREAD_GRAYSCALE,
    )[crop]
    cv2.imwrite(str(tmp_path / "img.png"), np.ascontiguousarray(img))
    save_calibration(calib, tmp_path / "c.toml")
    code, out, err = run(
        capsys,
        "layout",
        str(tmp_path / "img.png"),
        "--calib",
        str(tmp_path / "c.toml"),
        "--camera-height",
        "1.6",
        "--json",
    )
    assert code == 0, err
    doc = json.loads(out)
    assert doc["floor_polygon"] is not None or doc["reason"]
    if doc["floor_polygon"] is not None:
        assert all(math.isfinite(v) for p in doc["floor_polygon"] for v in p)


def test_corridor_width_is_measured_between_the_walls_along_the_corridor():
    from pipeline.eval.layout import _corridor_axis, corridor_width
    from pipeline.layout import Wall

    # a corridor 2 m wide along x, closed by a false end wall 0.8 m ahead: the width is the
    # span across the corridor, not the shorter span of the box
    walls = [
        Wall((-0.8, -1.0), (-0.8, 1.0), 1, 50),
        Wall((-0.8, 1.0), (6.0, 1.0), 0, 50),
        Wall((-0.8, -1.0), (6.0, -1.0), 0, 50),
    ]
    layout = SimpleNamespace(walls=walls)
    truth = np.array([[-3.0, -1.1], [7.0, -1.1], [7.0, 1.1], [-3.0, 1.1]])
    width, along = _corridor_axis(truth)
    assert width == pytest.approx(2.2) and abs(along @ [1.0, 0.0]) == pytest.approx(1.0)
    assert corridor_width(layout, along) == pytest.approx(2.0)
    assert corridor_width(SimpleNamespace(walls=walls[:2]), along) is None  # one wall: no width


def test_the_layout_eval_blurs_its_frames_by_the_exposure_and_says_how_far_they_turned(capsys):
    from pipeline.eval.layout import LayoutEvalConfig, frame_case, frame_keys

    sharp = LayoutEvalConfig(buildings=(1,), frames=6, size=(320, 240))
    blurred = replace(sharp, exposure=0.033)
    keys = frame_keys(sharp)
    assert keys == frame_keys(blurred)  # the same frames
    cases = [(frame_case(sharp, *key), frame_case(blurred, *key)) for key in keys]
    assert all(a["turn_deg"] == 0.0 for a, _ in cases)
    turns = [b["turn_deg"] for _, b in cases]
    assert max(turns) > 0.1  # the wearer's head moves somewhere on the route
    differ = [np.abs(a["image"].astype(int) - b["image"]).mean() for a, b in cases]
    assert max(differ) > 0.2
    assert main(["eval", "layout", "--exposure", "0.5"]) == 2
    err = capsys.readouterr().err
    assert "exposure: expected seconds within 0..0.1, got 0.5" in err
    assert err.strip().count("\n") == 0
    with pytest.raises(ValueError, match="exposure: expected seconds"):
        replace(sharp, exposure=-0.01)  # the config itself refuses it


def test_a_known_ceiling_above_the_view_does_not_push_the_walls_out():
    # a 2.2 m corridor whose ceiling boundary (0.75 m above the camera, 34 deg up) is out of
    # view: the highest lines seen on its walls are a cable trunking 0.32 m lower
    corridor, h, trunking, ceiling = (-6.0, 6.0, -1.1, 1.1), 1.75, 0.43, 2.5
    lines, labels = _room_lines(*corridor, h, trunking)
    known = LayoutConfig(ceiling_height_m=ceiling)
    layout = recover_layout(lines, labels, VPS, h, config=known)
    assert layout.floor_polygon is not None, layout.reason
    assert polygon_iou(layout.floor_polygon, _truth(*corridor, layout.axes)) > 0.85
    assert layout.ceiling_m == pytest.approx(trunking, rel=0.06)  # the upper lines' level


def test_warm_up_compiles_the_signature_a_layout_uses():
    from pipeline.layout import warm_up

    warm_up()
    kernels = (
        _quadrant_scores,
        _boundary_lines,
        polygon_consistency,
        step_gains,
        stepped_polygon,
        wall_coverage,
    )
    compiled = [list(k.signatures) for k in kernels]
    assert all(compiled)
    lines, labels = _room_lines(-1.5, 2.0, -2.2, 1.8, 1.7, 1.0)
    recover_layout(lines, labels, VPS, 1.7)
    # and a room that takes a step (the polygon kernels called from Python too)
    lines, labels = _polygon_room(MANY_CORNERS[0], 1.7, 1.0)
    assert len(recover_layout(lines, labels, VPS, 1.7).floor_polygon) == 8
    assert [list(k.signatures) for k in kernels] == compiled  # nothing left to compile mid-run


def test_an_open_corridor_ends_at_its_walls_metric_extent():
    # a corridor's two long walls only (no end walls): the floor stops where the walls' lines
    # do, the ceiling lines' extents in metres (c = 0.6 m, known), not per unit of c
    h, c = 1.7, 0.6
    segs = []
    for x in (-0.9, 0.9):
        segs += [((x, -5.0, h), (x, 5.0, h)), ((x, -5.0, -c), (x, 5.0, -c))]
    bear = [_segment(p0, p1) for p0, p1 in segs]
    offs = np.cumsum([0] + [len(b) for b in bear])
    normals = [np.cross(b[0], b[-1]) / np.linalg.norm(np.cross(b[0], b[-1])) for b in bear]
    lines = LineSet(
        normals=np.array(normals),
        offsets=offs.astype(np.int64),
        pixels=np.zeros((offs[-1], 2)),
        bearings=np.concatenate(bear),
        lengths=np.diff(offs).astype(np.int64),
        arcs=np.ones(len(bear)),
        image_size=(640, 480),
        upright=np.array([0.0, 0.0, 1.0]),
    )
    labels = np.full(len(bear), HORIZONTAL_2, np.int8)  # along y = VP3's direction
    layout = recover_layout(lines, labels, VPS, h, config=LayoutConfig(ceiling_height_m=h + c))
    assert layout.floor_polygon is not None, layout.reason
    assert len(layout.open_sides) == 2
    along = np.abs(layout.floor_polygon @ np.array([0.0, 1.0]))
    assert along.max() <= 5.0 + 0.05


def test_an_estimated_ceiling_is_the_one_the_floor_lines_walls_confirm():
    # building 2, frame 14 of the eval's route: the ceiling hypotheses of the floor/ceiling line
    # pairs include 0.27 m above the camera, where the upper lines put all four walls within a
    # metre (the mirror's -45..+25 deg then see only walls, and every line finds one it may lie
    # on); the box search used to choose it (IoU 0.08). The ceiling step takes the height whose
    # upper lines fall on the walls the floor lines place: measured IoU 0.97, ceiling 0.95 m.
    from pipeline.eval.layout import floor_frame_polygon
    from pipeline.lines import BearingTable, extract_lines
    from pipeline.vanishing import classify_lines
    from sim.session import SimOptions, get_session

    s = get_session(SimOptions(building=2, walk="route", frames=80, size=(1024, 768)))
    view = s.view()
    truth = view.truth(14)
    space = s.building.space_at(np.asarray(truth["position"]))
    assert space.category == "room"
    table = BearingTable.from_calibration(view.calibration)
    lines = extract_lines(view.render(14, lines=False).image, table)
    vps, labels = classify_lines(lines)
    h = truth["camera_height"]
    layout = recover_layout(lines, labels, vps, h, model=table.model)
    assert layout.floor_polygon is not None, layout.reason
    R_wc, t_wc = view.camera_pose(14)
    poly = floor_frame_polygon(space.polygon, space.floor_z, R_wc, t_wc, layout.axes)
    assert polygon_iou(layout.floor_polygon, poly) > 0.8
    assert layout.ceiling_m == pytest.approx(space.ceiling_z - space.floor_z - h, rel=0.1)


def test_the_ceiling_prior_prefers_typical_heights():
    from pipeline.layout import _ceiling_prior

    config = LayoutConfig()
    h = 1.7
    c = np.array([0.3, 0.6, 0.9, 1.5, 3.0])
    p = _ceiling_prior(c, h, config)
    assert p[np.argmax(p)] == pytest.approx(0.0, abs=0.01)  # 2.6 m is the most likely
    assert np.argmax(p) == 2 and p[0] < p[1] and p[3] > p[4]
    # symmetric in log about the median, one sigma costs half the weight
    sd, med = config.ceiling_prior_log_sd, config.ceiling_prior_m
    up, down = np.exp(np.log(med) + sd) - h, np.exp(np.log(med) - sd) - h
    assert _ceiling_prior(np.array([up, down]), h, config) == pytest.approx(
        [-config.ceiling_prior_weight / 2] * 2
    )
    assert np.all(_ceiling_prior(c, h, LayoutConfig(ceiling_prior_weight=0.0)) == 0.0)
    for bad in ({"ceiling_prior_m": 0.0}, {"ceiling_prior_log_sd": -1.0}):
        with pytest.raises(ValueError):
            LayoutConfig(**bad)
    with pytest.raises(ValueError, match="ceiling_prior_weight"):
        LayoutConfig(ceiling_prior_weight=-0.1)


def test_the_ceiling_is_measured_from_the_upper_lines_on_the_walls():
    from pipeline.layout import _Candidate, _refine_ceiling

    # walls at +a 2.0 and -b 1.5 (placed by floor lines); upper lines on them at 0.95 m, one
    # far off the walls at the hypothesis 1.0 (a ceiling lamp) that must not count
    cands = [
        _Candidate(1, 2.0 / 0.95, -1.0, 1.0, 100, True, 0),
        _Candidate(0, -1.5 / 0.95, -1.0, 1.0, 60, True, 1),
        _Candidate(0, -0.5, -1.0, 1.0, 500, True, 2),
        _Candidate(1, 2.0, -1.0, 1.0, 80, False, 3),
    ]
    box = (2.0, math.inf, math.inf, 1.5)
    assert _refine_ceiling(cands, box, 1.0, LayoutConfig()) == pytest.approx(0.95)
    assert _refine_ceiling(cands[2:], box, 1.0, LayoutConfig()) == 1.0  # nothing on the walls


def _candidates_reference(lines, labels, axes, h, config):
    """The per-line loop that ``_candidates`` vectorises."""
    sin_min = math.sin(math.radians(config.min_elevation_deg))
    out = []
    for i in np.flatnonzero((labels == HORIZONTAL_1) | (labels == HORIZONTAL_2)):
        B = lines.line_bearings(int(i)) @ axes.T
        if len(B) < config.min_line_pixels:
            continue
        up = B[:, 2]
        if np.all(up < -sin_min):
            scale, ceiling = h / -up, False
        elif np.all(up > sin_min):
            scale, ceiling = 1.0 / up, True
        else:
            continue
        P = B[:, :2] * scale[:, None]
        axis = 0 if labels[i] == HORIZONTAL_1 else 1
        along, across = P[:, axis], P[:, 1 - axis]
        out.append((axis, np.median(across), along.min(), along.max(), len(B), ceiling, int(i)))
    return out


@pytest.mark.parametrize("seed", [0, 1])
def test_candidates_match_the_per_line_reference(seed):
    from pipeline.layout import _candidates

    lines, labels = _room_lines(-2.0, 2.5, -1.6, 2.4, 1.75, 1.05, clutter=30, seed=seed)
    axes = floor_frame(VPS, (0.0, 0.0, 1.0))
    config = LayoutConfig(min_line_pixels=14)
    got = _candidates(lines, labels, axes, 1.75, config)
    ref = _candidates_reference(lines, labels, axes, 1.75, config)
    assert len(got) == len(ref) > 8
    assert any(c.ceiling for c in got) and any(not c.ceiling for c in got)
    for c, r in zip(got, ref, strict=True):
        assert (c.axis, c.weight, c.ceiling, c.line) == (r[0], r[4], r[5], r[6])
        assert [c.offset, c.lo, c.hi] == pytest.approx(list(r[1:4]), abs=1e-12)


def _polygon_room(poly, h, c):
    """The lines of a Manhattan room of outline ``poly`` (K, 2) (camera x, y) seen from the
    origin: each wall's floor and ceiling boundaries and the vertical corners, where no wall
    hides them."""
    poly = np.asarray(poly, float)
    edges = list(zip(poly, np.roll(poly, -1, axis=0), strict=True))

    def visible(p):
        # no wall crosses the sight line from the camera to p (its own wall aside)
        q = p[:2] * (1 - 1e-3)
        for a, b in edges:
            d1, d2 = q, b - a
            den = d1[0] * d2[1] - d1[1] * d2[0]
            if abs(den) < 1e-12:
                continue
            s = (a[0] * d2[1] - a[1] * d2[0]) / den  # along the sight line
            u = (a[0] * d1[1] - a[1] * d1[0]) / den  # along the wall
            if 0 < s < 1 and 0 <= u <= 1:
                return False
        return True

    segs, labels = [], []
    for a, b in edges:
        lab = HORIZONTAL_1 if abs(b[1] - a[1]) < 1e-9 else HORIZONTAL_2
        for z in (h, -c):
            segs.append(((a[0], a[1], z), (b[0], b[1], z)))
            labels.append(lab)
        segs.append(((a[0], a[1], h), (a[0], a[1], -c)))
        labels.append(VERTICAL)
    return _line_set(segs, labels, visible)


def _plan(poly, axes):
    """A camera-frame outline (K, 2) in the layout's floor frame (as :func:`_truth`)."""
    P = np.c_[np.asarray(poly, float), np.zeros(len(poly))]
    up = axes[2]
    x = np.array([1.0, 0.0, 0.0]) - up[0] * up
    x /= np.linalg.norm(x)
    return np.c_[P @ x, P @ np.cross(up, x)]


#: two L-shaped rooms around the camera: the other leg's side wall hidden behind the corner, and
#: seen through the leg's opening
L_ROOMS = [
    [(-1.5, -2.2), (4.5, -2.2), (4.5, -0.2), (2.0, -0.2), (2.0, 1.8), (-1.5, 1.8)],
    [(-2.0, -1.6), (1.8, -1.6), (1.8, 1.9), (-0.2, 1.9), (-0.2, 4.8), (-2.0, 4.8)],
]


@pytest.mark.parametrize("room", L_ROOMS)
def test_an_l_shaped_room_is_recovered_as_an_l(room):
    h, c = 1.7, 1.0
    lines, labels = _polygon_room(room, h, c)
    layout = recover_layout(lines, labels, VPS, h)
    assert layout.floor_polygon is not None, layout.reason
    assert len(layout.floor_polygon) == 6 and len(layout.walls) == 6
    assert polygon_iou(layout.floor_polygon, _plan(room, layout.axes)) > 0.9
    # the box alone (L-shapes off) covers one leg only
    box_only = LayoutConfig(shapes=ShapeConfig(polygons=False))
    box = recover_layout(lines, labels, VPS, h, config=box_only)
    assert len(box.floor_polygon) == 4
    assert polygon_iou(box.floor_polygon, _plan(room, box.axes)) < 0.85


#: rooms of 8 corners around the camera: a U (a notch cut from one wall: a pillar, a chimney
#: breast), a T seen from its bar (its stem a notch out of one wall), a box stepped on two sides
MANY_CORNERS = [
    [
        (-4.0, -3.0),
        (4.5, -3.0),
        (4.5, 4.0),
        (1.5, 4.0),
        (1.5, 2.2),
        (-1.2, 2.2),
        (-1.2, 4.0),
        (-4.0, 4.0),
    ],
    [
        (-4.0, -2.2),
        (4.5, -2.2),
        (4.5, 2.5),
        (1.5, 2.5),
        (1.5, 5.5),
        (-1.2, 5.5),
        (-1.2, 2.5),
        (-4.0, 2.5),
    ],
    [
        (-2.5, -2.6),
        (2.3, -2.6),
        (2.3, -1.0),
        (4.5, -1.0),
        (4.5, 2.4),
        (-0.5, 2.4),
        (-0.5, 4.5),
        (-2.5, 4.5),
    ],
]


@pytest.mark.parametrize("room", MANY_CORNERS)
def test_a_room_of_eight_corners_is_recovered_with_its_corners(room):
    h, c = 1.7, 1.0
    lines, labels = _polygon_room(room, h, c)
    layout = recover_layout(lines, labels, VPS, h)
    assert layout.floor_polygon is not None, layout.reason
    assert len(layout.floor_polygon) == 8 and len(layout.walls) == 8
    assert polygon_iou(layout.floor_polygon, _plan(room, layout.axes)) > 0.9
    # the confidence covers the new walls: every wall's boundary is seen in these rooms
    assert layout.evidence["walls"] == 8 and layout.confidence > 0.6


@pytest.mark.parametrize(
    "room", [(-1.5, 2.0, -2.2, 1.8), (-4.0, 1.0, -1.2, 3.5), (-0.9, 0.9, -6.0, 6.0)]
)
@pytest.mark.parametrize("clutter", [0, 25])
def test_a_box_room_stays_a_box(room, clutter):
    x0, x1, y0, y1 = room
    lines, labels = _room_lines(*room, 1.75, 1.05, clutter=clutter, seed=5)
    layout = recover_layout(lines, labels, VPS, 1.75)
    assert layout.floor_polygon is not None, layout.reason
    assert len(layout.floor_polygon) == 4


def _door_room(lintel: bool):
    """A box room whose wall y = 2.6 has a 0.9 m gap in its floor boundary at x 0.5..1.4: a
    doorway with its lintel 2.1 m above the floor, or (``lintel=False``) something standing in
    front of the wall."""
    x0, x1, y0, y1, h, c = -2.5, 3.0, -2.2, 2.6, 1.7, 1.0
    lines, labels = _room_lines(x0, x1, y0, y1, h, c)
    keep = [
        i
        for i in range(len(lines))
        if not (labels[i] == HORIZONTAL_1 and np.all(lines.line_bearings(i)[:, 1] > 0))
        or np.all(lines.line_bearings(i) @ UP > 0)
    ]  # all but the floor boundary of the wall y = y1
    segs = [((x0, y1, h), (0.5, y1, h)), ((1.4, y1, h), (x1, y1, h))]
    seg_labels = [HORIZONTAL_1, HORIZONTAL_1]
    if lintel:
        segs.append(((0.5, y1, h - 2.1), (1.4, y1, h - 2.1)))
        seg_labels.append(HORIZONTAL_1)
    extra, extra_labels = _line_set(segs, seg_labels)
    parts = [lines.line_bearings(i) for i in keep] + [
        extra.line_bearings(i) for i in range(len(extra))
    ]
    return _line_set_from_bearings(parts), np.r_[labels[keep], extra_labels].astype(np.int8)


def _line_set_from_bearings(parts):
    offs = np.cumsum([0] + [len(p) for p in parts])
    normals = [np.cross(b[0], b[-1]) / np.linalg.norm(np.cross(b[0], b[-1])) for b in parts]
    return LineSet(
        normals=np.array(normals),
        offsets=offs.astype(np.int64),
        pixels=np.zeros((offs[-1], 2)),
        bearings=np.concatenate(parts),
        lengths=np.diff(offs).astype(np.int64),
        arcs=np.ones(len(parts)),
        image_size=(640, 480),
        upright=np.array([0.0, 0.0, 1.0]),
    )


def test_a_doorway_is_a_lintel_over_a_gap_in_the_floor_boundary():
    lines, labels = _door_room(lintel=True)
    layout = recover_layout(lines, labels, VPS, 1.7)
    assert layout.floor_polygon is not None, layout.reason
    assert len(layout.openings) == 1
    door = _plan([(0.5, 2.6), (1.4, 2.6)], layout.axes)
    (p, q) = np.asarray(layout.openings[0])
    assert np.linalg.norm((p + q) / 2 - door.mean(0)) < 0.15
    assert np.linalg.norm(q - p) == pytest.approx(0.9, abs=0.15)
    # the same gap with no lintel over it (furniture hiding the boundary) is no doorway
    lines, labels = _door_room(lintel=False)
    assert recover_layout(lines, labels, VPS, 1.7).openings == []


def _naive_polygon(B, cls, V, closed, h, c):
    """Per ray, its consistency with the floor polygon, by brute force: the first edge crossed
    (open: no wall), then the class test of :mod:`pipeline.kernels.layout`."""
    out = np.zeros(len(B))
    for p, (x, y, z) in enumerate(B):
        if cls[p] not in (1, 2, 3):
            continue
        best, along_a, ok_wall = np.inf, False, False
        for k in range(len(V)):
            p0, p1 = V[k], V[(k + 1) % len(V)]
            horizontal = p0[1] == p1[1]  # the edge runs along a
            comp = y if horizontal else x
            if comp == 0:
                continue
            t = (p0[1] if horizontal else p0[0]) / comp
            at = t * (x if horizontal else y)
            lo, hi = sorted((p0[0], p1[0]) if horizontal else (p0[1], p1[1]))
            if 0 < t < best and lo <= at <= hi:
                best, along_a, ok_wall = t, horizontal, closed[k]
        if not ok_wall:
            best = np.inf
        zz = best * z
        if zz < -h or zz > c:
            out[p] = cls[p] != 1
        else:
            out[p] = cls[p] != (3 if along_a else 2)
    return out


#: an L, a U-shaped (notched) and a T-shaped floor, the camera at the origin, and their walls
POLYGONS = [
    ([(-1.5, -2.2), (4.5, -2.2), (4.5, -0.2), (2.0, -0.2), (2.0, 1.8), (-1.5, 1.8)], None),
    (
        [(-3, -2), (3, -2), (3, 2), (1, 2), (1, 1), (-1, 1), (-1, 2), (-3, 2)],
        [True, True, False, True, True, True, True, True],
    ),
]


@pytest.mark.parametrize("jit", [True, False])
@pytest.mark.parametrize("poly, flags", POLYGONS)
def test_polygon_kernel_matches_a_naive_reference(jit, poly, flags):
    rng = np.random.default_rng(11)
    B = rng.normal(size=(400, 3))
    B /= np.linalg.norm(B, axis=1, keepdims=True)
    cls = rng.integers(0, 4, 400).astype(np.int8)
    V = np.array(poly, np.float64)
    closed = np.ones(len(V), np.bool_) if flags is None else np.array(flags)
    out = np.zeros(400)
    kernel = polygon_consistency if jit else polygon_consistency.py_func
    kernel(B, cls, np.ones(400), V, closed, 1.7, 1.0, out, np.zeros(400))
    assert np.array_equal(out, _naive_polygon(B, cls, V, closed, 1.7, 1.0))


def test_polygon_kernel_scores_a_box_as_the_box_kernel():
    rng = np.random.default_rng(3)
    B = rng.normal(size=(500, 3))
    B /= np.linalg.norm(B, axis=1, keepdims=True)
    cls = rng.integers(0, 4, 500).astype(np.int8)
    box = (2.0, 1.5, 3.0, 1.0)  # +a, -a, +b, -b
    V = np.array([[-1.5, -1.0], [2.0, -1.0], [2.0, 3.0], [-1.5, 3.0]])
    out = np.zeros(500)
    polygon_consistency(B, cls, np.ones(500), V, np.ones(4, np.bool_), 1.7, 1.0, out, np.zeros(500))
    total = 0.0
    for sa, ia in ((1.0, 0), (-1.0, 1)):
        for sb, ib in ((1.0, 2), (-1.0, 3)):
            q = np.zeros((1, 1, 1))
            oa, ob = np.array([[box[ia]]]), np.array([[box[ib]]])
            _quadrant_scores(B, cls, np.ones(500), sa, sb, oa, ob, np.array([1.0]), 1.7, q)
            total += q[0, 0, 0]
    # the box kernel skips the rays on the axes; none here
    assert out.sum() == pytest.approx(total)


def test_step_gains_are_the_consistency_and_support_the_step_adds():
    rng = np.random.default_rng(5)
    B = rng.normal(size=(600, 3))
    B /= np.linalg.norm(B, axis=1, keepdims=True)
    cls = rng.integers(1, 4, 600).astype(np.int8)
    V = np.array([[-1.5, -2.2], [2.0, -2.2], [2.0, 1.8], [-1.5, 1.8]])
    closed = np.array([True, True, True, False])
    M = np.array([[1.0, 4.5, -2.2, -0.2, 40.0], [0.0, -2.2, -1.0, 1.0, 30.0]])
    steps = np.array(
        [[1, 4.5, -2.2, -0.2], [1, 1.0, -1.0, 0.5], [0, -3.0, -1.0, 2.0], [1, -1.0, -2.2, 0.0]]
    )
    az = np.arctan2(B[:, 1], B[:, 0])
    o = np.argsort(az)
    rays, k2 = np.r_[B[o], B[o]], np.r_[cls[o], cls[o]]
    now = np.zeros(1200)
    reach = np.zeros(1200)
    polygon_consistency(rays, k2, np.ones(1200), V, closed, 1.7, 1.0, now, reach)
    gains = np.zeros(len(steps))
    params = np.array([0.3, 0.15, 0.05, 0.5])
    step_gains(
        V,
        closed,
        steps,
        rays,
        k2,
        np.ones(1200),
        now,
        reach,
        np.r_[az[o], az[o] + 2 * np.pi],
        M,
        1.7,
        1.0,
        params,
        gains,
    )
    assert gains[3] == -np.inf  # the wall would cross the camera
    W, C = np.zeros((8, 2)), np.zeros(8, np.bool_)
    for s in range(3):
        m = stepped_polygon(V, closed, int(steps[s, 0]), *steps[s, 1:], 0.3, W, C)
        assert m in (6, 8)
        before = _naive_polygon(B, cls, V, closed, 1.7, 1.0).sum()
        after = _naive_polygon(B, cls, W[:m], C[:m], 1.7, 1.0).sum()
        sup = _support(W[:m], C[:m], m, M, 0.15, 0.05) - _support(V, closed, 4, M, 0.15, 0.05)
        assert gains[s] == pytest.approx(after - before + 0.5 * sup)


def _railed_corridor(h=1.75, c=0.75, half=1.1, rail=0.95):
    """A corridor along x, ``2 half`` wide, ``c`` m of ceiling above the camera, whose walls carry
    a rail ``rail`` m above the floor (two edges 6 cm apart), a cable trunking 0.32 m under the
    ceiling, vertical pipes every metre (lines from the floor to 2 m) that break the rail's
    lines, and between them a low cabinet 0.3 m wide (its sides from the floor to 0.8 m) that
    hides the wall-floor boundary behind it. That is seen only obliquely (58 deg down across the
    corridor, beyond the mirror's -45 deg), the rail across."""
    segs = []
    for y in (-half, half):
        for z in (-c, 0.32 - c):  # the ceiling boundary, the trunking
            segs.append((((-6.0, y, z), (6.0, y, z)), HORIZONTAL_1))
        for x in np.arange(-6.0, 6.0, 1.0):
            segs.append((((x, y, h), (x, y, h - 2.0)), VERTICAL))  # a pipe
            for z in (h - rail, h - rail - 0.06):  # the rail between the pipes
                segs.append((((x + 0.05, y, z), (x + 0.95, y, z)), HORIZONTAL_1))
            for u in (0.35, 0.65):  # the cabinet's sides, the floor boundary beside it
                segs.append((((x + u, y, h), (x + u, y, h - 0.8)), VERTICAL))
                segs.append((((x + u - 0.3, y, h), (x + u, y, h)), HORIZONTAL_1))
    return _line_set([seg for seg, _ in segs], [lab for _, lab in segs])


def test_a_rail_on_the_walls_is_not_their_floor_boundary():
    # building 2, frame 4 of the eval: a dado rail 0.92-0.98 m up both corridor walls reads,
    # below the horizon, as floor boundaries at twice the walls' distance, heavier than the real
    # ones (seen only obliquely); with the trunking it made a box twice as wide. The vertical
    # lines on the wall below the rail are the evidence against it (before: 2.76 m of 2.2).
    from pipeline.layout import _candidates, _discount_contradicted

    h, half = 1.75, 1.1
    lines, labels = _railed_corridor(h=h, half=half)
    axes = floor_frame(VPS, (0.0, 0.0, 1.0))
    config = LayoutConfig()
    cands = [c for c in _candidates(lines, labels, axes, h, config) if not c.ceiling]
    rail = [c for c in cands if abs(c.offset) > 1.5 * half]
    real = [c for c in cands if abs(abs(c.offset) - half) < 0.05]
    assert real and len(rail) > 6
    for side in (-1, 1):  # on each wall, more rail lines heavier than the real ones than are tried
        heavier = [
            c for c in rail if c.offset * side > 0 and c.weight > max(x.weight for x in real)
        ]
        assert len(heavier) > config.per_side
    kept = {c.line: c.weight for c in _discount_contradicted(cands, lines, labels, axes, h, config)}
    assert all(kept[c.line] == c.weight for c in real)  # nothing vertical before the real ones
    assert sum(kept.get(c.line, 0) for c in rail) < 0.5 * sum(c.weight for c in rail)
    for ceiling in (None, h + 0.75):
        layout = recover_layout(
            lines, labels, VPS, h, config=LayoutConfig(ceiling_height_m=ceiling)
        )
        assert layout.floor_polygon is not None, layout.reason
        assert np.ptp(layout.floor_polygon[:, 1]) == pytest.approx(2 * half, rel=0.1)  # across


def _trayed_corridor(h=1.75, c=0.75, half=1.1, tray=(0.25, 0.27, 0.53, 0.55)):
    """A corridor along x, ``2 half`` wide, ``c`` m of ceiling above the camera: its walls'
    floor and ceiling boundaries (both seen only obliquely, along the corridor), a vertical
    line every 1.7 m on each wall, and a ladder cable tray on the ceiling to one side of the
    camera (the simulator's: two rails 2 cm thick, their four edges ``tray`` m off the
    centre)."""
    segs = []
    for y in (-half, half):
        segs.append((((-8.0, y, h), (8.0, y, h)), HORIZONTAL_1))  # the floor boundary
        segs.append((((-8.0, y, -c), (8.0, y, -c)), HORIZONTAL_1))  # the ceiling boundary
        for x in np.arange(-8.0, 8.0, 1.7):
            segs.append((((x, y, h), (x, y, h - 2.0)), VERTICAL))
    for w in tray:
        segs.append((((-8.0, -w, -c), (8.0, -w, -c)), HORIZONTAL_1))
    return _line_set([seg for seg, _ in segs], [lab for _, lab in segs])


def test_an_estimated_ceiling_places_no_wall_by_upper_lines_alone():
    # the eval's corridors (e.g. building 2 frame 67: 0.30 m for 1.09): a cable tray's rails
    # on the ceiling, to one side, read as wall-ceiling boundaries put that wall within 0.6 m
    # of the camera; their four edges outweigh the wall's own two boundaries. With the ceiling
    # estimated an upper line measures a wall with a floor line on it (before: 1.63 m of 2.2)
    h, half = 1.75, 1.1
    lines, labels = _trayed_corridor(h=h, half=half)
    layout = recover_layout(lines, labels, VPS, h)
    assert layout.floor_polygon is not None, layout.reason
    assert layout.ceiling_m == pytest.approx(0.75, rel=0.05)
    assert np.ptp(layout.floor_polygon[:, 1]) == pytest.approx(2 * half, rel=0.05)  # across


def test_the_ceiling_steps_floor_lines_are_the_lowest_of_their_wall():
    # building 1's 1.8 m corridors: a rail 0.9 m up the wall, read as a floor line at twice the
    # wall's distance, outweighs the wall's own foot (seen only obliquely); where the two lie
    # at the same azimuths with wall between them on the orientation map, the rail is not that
    # wall's foot. With floor between them (a wall seen over a low object) it may be: kept.
    from pipeline.layout import _Candidate, _lowest_on_wall

    config, h = LayoutConfig(), 1.6
    rad = np.radians

    def along(d, deg0, deg1):  # the extent along the wall b = d of the azimuths deg0..deg1
        return d * math.tan(rad(deg0)), d * math.tan(rad(deg1))

    foot = _Candidate(0, 1.0, *along(1.0, 40.0, 70.0), 30, False, 0)
    rail = _Candidate(0, 2.0, *along(2.0, -60.0, 60.0), 120, False, 1)
    other = _Candidate(0, -2.0, *along(2.0, -60.0, 60.0), 50, False, 2)  # the other wall
    upper = _Candidate(0, 2.5, *along(2.5, -60.0, 60.0), 80, True, 3)
    cands = [foot, rail, other, upper]
    # the orientation map's directions whose floor point lies between the two lines (b from
    # 1.2 to 1.8 m) at 42-58 deg, and others before the foot and beyond the rail
    az, b = np.meshgrid(rad(np.arange(42.0, 59.0, 2.0)), np.arange(1.2, 1.81, 0.1))
    between = np.stack([b * np.tan(az), b, np.full(b.shape, -h)], axis=-1).reshape(-1, 3)
    elsewhere = np.array([[0.3, 0.6, -h], [1.0, 3.0, -h], [-0.5, 0.8, -h]])
    samples = np.concatenate([between, elsewhere])
    samples /= np.linalg.norm(samples, axis=1, keepdims=True)

    def weights(wall_between: bool):
        labels = np.full(len(samples), 1, np.int8)  # floor
        labels[: len(between)] = 3 if wall_between else 1  # the wall b = const, or floor
        out = _lowest_on_wall(cands, h, (samples, labels), config)
        return {x.line: x.weight for x in out}

    walled = weights(True)
    # the rail loses the foot's pixels at their common azimuths (40-60 deg: 20 of the foot's
    # 30 deg, 20 of its own 120): min(120 * 20 / 120, 30 * 20 / 30) = 20
    assert walled == {0: 30, 1: 100, 2: 50, 3: 80}
    assert weights(False) == {0: 30, 1: 120, 2: 50, 3: 80}  # floor between: a wall beyond
    assert _lowest_on_wall(cands, h, None, config) is cands  # no map: nothing taken
    # the rail wholly under a heavier foot at its azimuths: nothing of it left, dropped
    wide = _Candidate(0, 1.0, *along(1.0, -65.0, 65.0), 400, False, 0)
    az, b = np.meshgrid(rad(np.arange(-58.0, 59.0, 4.0)), np.arange(1.2, 1.81, 0.1))
    samples = np.stack([b * np.tan(az), b, np.full(b.shape, -h)], axis=-1).reshape(-1, 3)
    samples /= np.linalg.norm(samples, axis=1, keepdims=True)
    labels = np.full(len(samples), 3, np.int8)
    out = _lowest_on_wall([wide, rail, upper], h, (samples, labels), config)
    assert [x.line for x in out] == [0, 3]


def test_paired_boundaries_count_an_upper_line_alone_only_where_no_floor_line_is_in_view():
    from pipeline.layout import _boundary_support, _Candidate

    config, c, rim = LayoutConfig(), 0.75, 2.0
    # the wall b = 1.5: the floor boundary under it is out of view for |a| < sqrt(4 - 2.25)
    upper = _Candidate(0, 1.5 / c, -1.0 / c, 1.0 / c, 100, True, 0)  # wholly there: counts
    half = _Candidate(0, 1.5 / c, 0.0, 2.64 / c, 60, True, 1)  # half of it there
    far = _Candidate(0, 3.0 / c, 1.0 / c, 3.0 / c, 80, True, 2)  # the wall b = 3: beyond the rim
    floor = _Candidate(0, 3.0, 2.5, 4.0, 30, False, 3)
    cands = [upper, half, far]
    d = np.array([[1.5, 3.0]])
    args = (cands, 2, d, np.array([c]), True, config)
    assert _boundary_support(*args)[0] == pytest.approx([160.0, 80.0])  # not paired: all
    assert _boundary_support(*args, rim=rim)[0] == pytest.approx([130.0, 0.0], abs=0.5)
    paired = _boundary_support(cands + [floor], 2, d, np.array([c]), True, config, rim=rim)
    assert paired[0] == pytest.approx([130.0, 110.0], abs=0.5)  # a floor line pairs the far one


def _coverage_reference(shape, old, M, h, ceiling, view, config):
    """``pipeline.layout_shapes._coverage`` in numpy over the sampled points (the kernel's
    reference)."""
    from pipeline.layout_shapes import _tol

    step = 0.05
    edges = list(shape.edges())
    olds = [e for e in old.edges() if e[4]] if old is not shape else []
    pts, covered = [], []
    for axis, offset, lo, hi, closed in edges:
        if not closed:
            continue
        t = lo + step * (np.arange(max(int((hi - lo) / step), 1)) + 0.5)
        fresh = np.ones(len(t), bool)
        for ax, off, a, b, _ in olds:
            if ax == axis and abs(off - offset) < 1e-9:
                fresh &= ~((t >= a - 1e-9) & (t <= b + 1e-9))
        t = t[fresh]
        mine = (M[:, 0] == axis) & (M[:, 1] * offset > 0)
        mine &= np.abs(M[:, 1] - offset) < _tol(offset, config)
        covered.append(((t[:, None] >= M[mine, 2]) & (t[:, None] <= M[mine, 3])).any(axis=1))
        P = np.zeros((len(t), 2))
        P[:, axis], P[:, 1 - axis] = t, offset
        pts.append(P)
    if not pts or not sum(len(p) for p in pts):
        return 0.0, 0.0
    P, cov = np.concatenate(pts), np.concatenate(covered)
    blocked = np.zeros(len(P), bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis, offset, lo, hi, _ in edges:
            s = offset / P[:, 1 - axis]
            at = s * P[:, axis]
            blocked |= (s > 0) & (s < 1 - 1e-6) & (at >= lo) & (at <= hi)
    r = np.linalg.norm(P, axis=1)
    seen = ~blocked & (
        (-h / np.hypot(r, h) >= view[0]) | (ceiling / np.hypot(r, ceiling) <= view[1])
    )
    if not seen.any():
        return 0.0, 0.0
    return float(cov[seen].mean()), float(seen.sum() * step)


def test_the_wall_coverage_kernel_gives_the_reference_figures_exactly():
    from pipeline.layout_shapes import _coverage, _stepped, box_shape

    rng = np.random.default_rng(11)
    config = LayoutConfig()
    checked = 0
    for _ in range(60):
        box = [float(rng.uniform(0.5, 4.0)) for _ in range(4)]
        if rng.random() < 0.3:
            box[int(rng.integers(0, 4))] = math.inf  # an open side
        extent = [
            (-box[1] if math.isfinite(box[1]) else -5.0, box[0] if math.isfinite(box[0]) else 5.0),
            (-box[3] if math.isfinite(box[3]) else -5.0, box[2] if math.isfinite(box[2]) else 5.0),
        ]
        shape = box_shape(box, extent)
        k = int(rng.integers(0, 4))
        axis, offset, lo, hi, closed = list(shape.edges())[k]
        t0, t1 = sorted(rng.uniform(lo, hi, 2))
        step = (k, offset * float(rng.uniform(0.4, 1.8)), float(t0), float(t1))
        try:
            new = _stepped(shape, step, config)
        except ValueError:
            new = shape
        M = np.c_[
            rng.integers(0, 2, 40),
            rng.choice([-1, 1], 40) * rng.uniform(0.4, 4.0, 40),
            rng.uniform(-5, 0, 40),
            rng.uniform(0, 5, 40),
            rng.integers(1, 50, 40),
        ].astype(np.float64)
        M[:20, 1] = [e[1] for e in list(new.edges()) * 20][:20]  # lines on the walls too
        view = (float(rng.uniform(-0.9, -0.3)), float(rng.uniform(0.1, 0.6)))
        for a, b in ((new, new), (new, shape), (shape, new)):
            got = _coverage(a, b, M, 1.6, 1.1, view, config)
            assert got == _coverage_reference(a, b, M, 1.6, 1.1, view, config)
            checked += got[1] > 0
    assert checked > 60


def test_layout_command_takes_the_daemons_settings(sim_room, capsys, tmp_path):
    """``--config``: the lines, vanishing points and layout of the configuration (the helmet's
    ``[lines]``, ``[layout]``), ``--ceiling-height`` over ``[layout] ceiling_height_m``; a bad
    file is one line and exit 2."""
    args = ("layout", sim_room["image"], "--calib", sim_room["calib"])
    height = ("--camera-height", str(sim_room["height"]), "--json")
    known = tmp_path / "known.toml"
    known.write_text(f"[layout]\nceiling_height_m = {sim_room['height'] + 1.25}\n")
    code, out, err = run(capsys, *args, *height, "--config", str(known))
    assert code == 0, err
    assert json.loads(out)["ceiling_above_camera_m"] == pytest.approx(1.25)
    code, out, err = run(
        capsys, *args, *height, "--config", str(known), "--ceiling-height",
        str(sim_room["height"] + 1.0),
    )  # fmt: skip
    assert code == 0, err
    assert json.loads(out)["ceiling_above_camera_m"] == pytest.approx(1.0)
    few = tmp_path / "few.toml"
    few.write_text("[lines]\nmax_lines = 2\n")
    code, out, err = run(capsys, *args, *height, "--config", str(few))
    assert code == 0, err
    doc = json.loads(out)
    assert doc["floor_polygon"] is None and doc["reason"]
    bad = tmp_path / "bad.toml"
    bad.write_text("[lines]\nmax_lines = 0\n")
    code, out, err = run(capsys, *args, *height, "--config", str(bad))
    assert code == 2 and len(err.strip().splitlines()) == 1 and "max_lines" in err
