"""The layout's orientation term (pipeline.layout._orientation_evidence, Lee et al. 2009's
orientation map on the sphere, and its agreement with the box hypotheses)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import layout as lay
from pipeline.geometry import nominal_down
from pipeline.kernels.layout import _orientation_quadrant_scores
from pipeline.layout import LayoutConfig, polygon_iou, recover_layout
from pipeline.vanishing import HORIZONTAL_1, HORIZONTAL_2, VERTICAL
from tests.unit.test_layout import VPS, _line_set, _room_lines, _truth

H, C = 1.7, 1.0
ROOM = (-1.5, 2.0, -2.2, 1.8)


def _true_orientation(samples, axes, room, h, c):
    """(N,) the orientation (1 floor/ceiling, 2 wall a = const, 3 wall b = const) of the box
    room's surface each layout-frame sample meets."""
    x0, x1, y0, y1 = room
    cam = samples @ axes  # the synthetic camera frame, z down
    out = np.zeros(len(samples), np.int8)
    for i, (x, y, z) in enumerate(cam):
        tx = x1 / x if x > 0 else (x0 / x if x < 0 else np.inf)
        ty = y1 / y if y > 0 else (y0 / y if y < 0 else np.inf)
        t = min(tx, ty)
        height = -t * z  # up
        # the camera's x is the layout's a (test frame): a wall x = const is a wall a = const
        wall_a = 2 if abs(axes[0] @ np.array([1.0, 0.0, 0.0])) > 0.5 else 3
        out[i] = 1 if (height < -h or height > c) else (wall_a if tx < ty else 5 - wall_a)
    return out


def _map(lines, labels, config=None):
    config = config or LayoutConfig()
    axes = lay.floor_frame(VPS, nominal_down("omni"))
    B, cls = lay._evidence(lines, labels, axes, config)
    samples, orient = lay._orientation_evidence(lines, labels, axes, B, cls, config)
    return axes, samples, orient


@pytest.mark.parametrize("clutter", [0, 30])
def test_the_orientation_map_of_a_box_room_labels_its_surfaces(clutter):
    lines, labels = _room_lines(*ROOM, H, C, clutter=clutter)
    axes, samples, orient = _map(lines, labels)
    labelled = orient > 0
    assert labelled.mean() > 0.15  # the floor and the walls between the room's lines
    truth = _true_orientation(samples, axes, ROOM, H, C)
    assert np.mean(orient[labelled] == truth[labelled]) > 0.95
    assert set(np.unique(orient[labelled])) == {1, 2, 3}


def test_the_map_samples_the_band_the_lines_see():
    lines, labels = _room_lines(*ROOM, H, C)
    axes, samples, _ = _map(lines, labels)
    cam = samples @ axes
    elevation = np.degrees(np.arcsin(-cam[:, 2]))  # z down
    assert elevation.min() > -46 and elevation.max() < 26  # the lines' -45..+25 deg
    n = len(_map(lines, labels, LayoutConfig(orientation_sample_deg=6.0))[1])
    assert len(samples) == pytest.approx(4 * n, rel=0.15)  # half the spacing, four times as many


def _naive_agreement(samples, labels, sa, sb, oa, ob, ceilings, h):
    out = np.zeros((len(ceilings), oa.shape[1], ob.shape[1]))
    for s, lab in zip(samples, labels, strict=True):
        x, y, z = s[0] * sa, s[1] * sb, s[2]
        if lab == 0 or x <= 0 or y <= 0:
            continue
        for k, c in enumerate(ceilings):
            for i, da in enumerate(oa[k]):
                for j, db in enumerate(ob[k]):
                    t = min(da / x, db / y)
                    horizontal = t * z < -h or t * z > c
                    out[k, i, j] += horizontal == (lab == 1)
    return out


@pytest.mark.parametrize("jit", [True, False])
def test_orientation_kernel_matches_a_naive_reference(jit):
    rng = np.random.default_rng(3)
    S = rng.normal(size=(300, 3))
    S /= np.linalg.norm(S, axis=1, keepdims=True)
    labels = rng.integers(0, 4, 300).astype(np.int8)
    oa = np.array([[1.0, 2.5, np.inf], [0.7, 3.0, 4.0]])
    ob = np.array([[1.5, np.inf], [2.0, 0.9]])
    ceilings = np.array([0.8, 1.4])
    kernel = _orientation_quadrant_scores if jit else _orientation_quadrant_scores.py_func
    for sa, sb in ((1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)):
        out = np.zeros((2, 3, 2))
        kernel(S, labels, sa, sb, oa, ob, ceilings, 1.6, out)
        np.testing.assert_allclose(out, _naive_agreement(S, labels, sa, sb, oa, ob, ceilings, 1.6))


def _naive_orientation_map(points, offsets, classes, blockers, bcls, samples, min_w, touch):
    """:func:`pipeline.kernels.layout._orientation_map` as plain loops: every line against
    every blocker and every sample."""
    N = len(samples)
    swept = np.zeros((3, 2, 2, N), bool)
    axis_class = (2, 3, 1)
    for o, (n, j, k) in enumerate(((2, 0, 1), (0, 1, 2), (1, 0, 2))):
        for sgn in (1.0, -1.0):
            for i, cl in enumerate(classes):
                if cl == axis_class[j]:
                    slot, const_ax, var_ax = 0, k, j
                elif cl == axis_class[k]:
                    slot, const_ax, var_ax = 1, j, k
                else:
                    continue
                P = points[offsets[i] : offsets[i + 1]]
                w = sgn * P[:, n]
                if not len(P) or (w < min_w).any():
                    continue
                c0 = 0.0
                for t in range(len(P)):  # the kernel's order of the sum
                    c0 += P[t, const_ax] / w[t]
                c0 /= len(P)
                v = P[:, var_ax] / w
                lo, hi = v.min(), v.max()
                up, down = np.inf, -np.inf
                if o > 0 and slot == 0:  # a wall's horizontal line: up to the next of its class
                    own = []
                    for X, cb in zip(blockers, bcls, strict=True):
                        wb = sgn * X[n]
                        if cb != cl or wb < min_w or not lo <= X[var_ax] / wb <= hi:
                            continue
                        vb, c = X[var_ax] / wb, X[const_ax] / wb
                        if abs(c - c0) >= touch * (1.0 + vb * vb + c0 * c0) / np.sqrt(
                            1.0 + vb * vb
                        ):
                            own.append(c)
                    if c0 < 0.0:
                        down = max([c for c in own if c < c0], default=c0)
                    elif c0 > 0.0:
                        up = min([c for c in own if c > c0], default=c0)
                for X, cb in zip(blockers, bcls, strict=True):
                    wb = sgn * X[n]
                    if cb != axis_class[n] or wb < min_w:
                        continue
                    vb, c = X[var_ax] / wb, X[const_ax] / wb
                    if vb < lo or vb > hi:
                        continue
                    if abs(c - c0) < touch * (1.0 + vb * vb + c0 * c0) / np.sqrt(1.0 + vb * vb):
                        continue
                    up, down = (min(up, c), down) if c > c0 else (up, max(down, c))
                for s, X in enumerate(samples):
                    ws = sgn * X[n]
                    if ws < min_w or not lo <= X[var_ax] / ws <= hi:
                        continue
                    c = X[const_ax] / ws
                    if c0 <= c < up:
                        swept[o, slot, 0, s] = True
                    elif down < c < c0:
                        swept[o, slot, 1, s] = True
    out = np.zeros(N, np.int8)
    for s in range(N):
        qualify = [
            (sw[0].all() and sw[1].any()) or (sw[1].all() and sw[0].any())
            for sw in swept[:, :, :, s]
        ]
        out[s] = 1 + qualify.index(True) if sum(qualify) == 1 else 0
    return out


def test_orientation_map_kernel_matches_a_naive_reference():
    from pipeline.kernels.layout import _orientation_map

    rng = np.random.default_rng(5)
    for trial in range(6):
        L = 120
        counts = rng.integers(1, 16, L)
        offsets = np.r_[0, np.cumsum(counts)].astype(np.int64)
        classes = rng.integers(0, 4, L).astype(np.int8)
        # each line's pixels about a point, along its class's axis: real segments
        pts = []
        for cl, m in zip(classes, counts, strict=True):
            p = rng.normal(size=3)
            axis = np.eye(3)[{1: 2, 2: 0, 3: 1}.get(int(cl), 0)]
            pts.append(p + np.outer(np.linspace(-1.0, 1.0, m), axis))
        points = np.concatenate(pts)
        points /= np.linalg.norm(points, axis=1, keepdims=True)
        blockers = rng.normal(size=(40, 3))
        blockers /= np.linalg.norm(blockers, axis=1, keepdims=True)
        bcls = rng.integers(0, 4, 40).astype(np.int8)
        samples = rng.normal(size=(300, 3))
        samples /= np.linalg.norm(samples, axis=1, keepdims=True)
        if trial % 2:  # samples on a grid of the blockers' coordinates: ties at the bounds
            samples = np.round(samples, 1) + 1e-3
            samples /= np.linalg.norm(samples, axis=1, keepdims=True)
        out = np.zeros(300, np.int8)
        args = (points, offsets, classes, blockers, bcls, samples, 0.05, 0.02)
        _orientation_map(*args, out)
        expected = _naive_orientation_map(*args)
        assert (out > 0).sum() > 10, (out > 0).sum()  # the case is not empty
        np.testing.assert_array_equal(out, expected)


def _rug_room(room, rug, h, c):
    """A box room's lines (its walls' floor and ceiling boundaries, its corners) and a rug's
    edges on its floor."""
    x0, x1, y0, y1 = room
    segs, labels = [], []
    for z in (h, -c):
        segs += [((x0, y, z), (x1, y, z)) for y in (y0, y1)]
        segs += [((x, y0, z), (x, y1, z)) for x in (x0, x1)]
        labels += [HORIZONTAL_1] * 2 + [HORIZONTAL_2] * 2
    segs += [((x, y, h), (x, y, -c)) for x in (x0, x1) for y in (y0, y1)]
    labels += [VERTICAL] * 4
    r0, r1, s0, s1 = rug
    segs += [((r0, y, h), (r1, y, h)) for y in (s0, s1)]
    segs += [((x, s0, h), (x, s1, h)) for x in (r0, r1)]
    labels += [HORIZONTAL_1] * 2 + [HORIZONTAL_2] * 2
    return _line_set(segs, labels)


def test_the_orientation_term_prefers_the_room_to_the_rug():
    """The floor between a rug's edges and the walls is floor in the map (swept by both), so the
    box on the rug's edges, which makes it wall, explains less of the map than the room."""
    room, rug = (-2.5, 2.5, -2.5, 2.5), (-1.2, 1.2, -1.2, 1.2)
    lines, labels = _rug_room(room, rug, H, C)
    axes, samples, orient = _map(lines, labels)
    # per side (+a, -a, +b, -b) the two distances tried: the wall's and the rug edge's
    a_is_x = abs(axes[0][0]) > 0.5
    walls = np.array([2.5, 2.5, 2.5, 2.5])
    edges = np.array([1.2, 1.2, 1.2, 1.2])
    dist = np.stack([walls, edges], axis=1)[None]  # (1, 4, 2)
    assert a_is_x
    config = LayoutConfig()
    tables = lay._orientation_tables((samples, orient), dist, np.array([C]), H, 1000, config)

    def score(i):
        return sum(tables[ia, ib][0, i, i] for ia in (0, 1) for ib in (2, 3))

    full = config.orientation_weight * 1000  # times the edge pixels: every labelled one agreeing
    assert score(0) == pytest.approx(full)
    assert score(1) < 0.95 * full
    layout = recover_layout(lines, labels, VPS, H)
    assert polygon_iou(layout.floor_polygon, _truth(*room, layout.axes)) > 0.9


def test_without_weight_there_is_no_orientation_term():
    lines, labels = _room_lines(*ROOM, H, C, clutter=10)
    config = LayoutConfig(orientation_weight=0.0)
    axes = lay.floor_frame(VPS, nominal_down("omni"))
    B, cls = lay._evidence(lines, labels, axes, config)
    assert lay._orientation_evidence(lines, labels, axes, B, cls, config) is None
    off = recover_layout(lines, labels, VPS, H, config=config)
    on = recover_layout(lines, labels, VPS, H)
    truth = _truth(*ROOM, on.axes)
    assert polygon_iou(on.floor_polygon, truth) > 0.9
    assert polygon_iou(off.floor_polygon, truth) > 0.9


def test_warm_up_compiles_the_orientation_kernels_a_layout_uses():
    from pipeline.kernels.layout import _orientation_map
    from pipeline.layout import warm_up

    warm_up()
    compiled = [list(k.signatures) for k in (_orientation_map, _orientation_quadrant_scores)]
    assert all(compiled)
    lines, labels = _room_lines(*ROOM, H, C)
    recover_layout(lines, labels, VPS, H)
    now = [list(k.signatures) for k in (_orientation_map, _orientation_quadrant_scores)]
    assert now == compiled  # nothing left to compile mid-run


def test_a_wall_is_not_swept_past_its_lowest_line_onto_the_floor():
    """Two chair legs (short vertical lines standing on the floor) before a wall close the
    sweep of each other from both sides; the wall's floor boundary swept down past itself
    would make the floor between them a wall (Lee et al.'s sweep, unbounded): a wall's lowest
    line is where it may meet the floor, and the floor there stays no wall."""
    room = (-2.5, 2.5, -2.5, 2.5)
    segs, labels = [], []
    x0, x1, y0, y1 = room
    for z in (H, -C):
        segs += [((x0, y, z), (x1, y, z)) for y in (y0, y1)]
        segs += [((x, y0, z), (x, y1, z)) for x in (x0, x1)]
        labels += [HORIZONTAL_1] * 2 + [HORIZONTAL_2] * 2
    segs += [((x, y, H), (x, y, -C)) for x in (x0, x1) for y in (y0, y1)]
    labels += [VERTICAL] * 4
    segs += [((1.0, y, H), (1.0, y, H - 0.9)) for y in (-1.0, 1.0)]  # legs 0.9 m tall
    labels += [VERTICAL] * 2
    lines, labels = _line_set(segs, labels)
    axes, samples, orient = _map(lines, labels)
    truth = _true_orientation(samples, axes, room, H, C)
    floor = (truth == 1) & (samples[:, 2] < 0)
    assert np.mean(orient[floor] >= 2) < 0.02
    labelled = orient > 0
    assert np.mean(orient[labelled] == truth[labelled]) > 0.95
