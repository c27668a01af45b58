"""The layout over a place's frames (pipeline/layout_fusion.py, issue 17 item 2: "stable")."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.geometry import floor_size
from pipeline.layout import LayoutConfig, LayoutEvidence, _Candidate, polygon_iou, stretches
from pipeline.layout_fusion import FusionConfig, LayoutFusion, RoomLayout, merge, move
from pipeline.lines import LineConfig


def _rot_z(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _pose(R: np.ndarray, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _evidence(axes, cands) -> LayoutEvidence:
    B = np.array([[0.6, 0.0, -0.8], [0.0, 0.6, 0.8]])
    return LayoutEvidence(axes, cands, B, np.array([2, 3], np.int8), 1.5)


def test_a_candidate_is_moved_by_the_pose_into_the_current_frame():
    # the current camera's layout axes are the camera's; the past camera stood 0.3 m along
    # +a and was turned by 90 degrees about the vertical, so its a is the current b
    cfg = FusionConfig()
    current = _evidence(np.eye(3), [])
    past_axes = np.eye(3)
    wall = _Candidate(axis=0, offset=2.0, lo=-1.0, hi=0.5, weight=40, ceiling=False, line=3)
    past = _evidence(past_axes, [wall])
    frames = LayoutFusion(cfg)
    frames.add(past, _pose(_rot_z(90.0), (0.3, 0.0, 0.0)))
    frames.add(current, np.eye(4))
    moved, (rays, classes) = move(frames._frames[0], frames._frames[1], cfg, LayoutConfig())
    (x,) = moved
    # along its a (the current b), at its b = 2 (the current a = -2, from 0.3 m along a)
    assert x.axis == 1 and x.offset == pytest.approx(-2.0 + 0.3)
    assert (x.lo, x.hi) == pytest.approx((-1.0, 0.5)) and x.line == -1
    # its pixels turn with it, and their classes swap (a line along its a runs along b)
    assert rays[0] == pytest.approx([0.0, 0.6, -0.8]) and classes.tolist() == [3, 2]
    # too far (beyond max_shift_m) or turned off the Manhattan directions: not fused
    frames.add(past, _pose(_rot_z(90.0), (0.9, 0.0, 0.0)))
    frames.add(current, np.eye(4))
    assert move(frames._frames[2], frames._frames[3], cfg, LayoutConfig()) is None
    frames.add(past, _pose(_rot_z(30.0), (0.0, 0.0, 0.0)))
    frames.add(current, np.eye(4))
    assert move(frames._frames[2], frames._frames[3], cfg, LayoutConfig()) is None


def test_one_candidate_per_boundary_line_over_the_frames():
    def c(offset, weight, frame_line, ceiling=False):
        return _Candidate(0, offset, -1.0, 1.0, weight, ceiling, frame_line)

    # a wall at 2 m seen in three frames (fragmented in the second: its lighter piece stays
    # a candidate of its own, at most one piece per frame joins), a line at 2.4 m in one frame
    frames = [
        [c(2.0, 60, 5), c(2.4, 30, 6)],
        [c(2.02, 35, -1), c(1.98, 25, -1)],
        [c(1.99, 60, -1)],
    ]
    out = merge(frames, LayoutConfig(), current=0, c_ref=1.0)
    wall = max(out, key=lambda x: x.weight)
    assert wall.offset == pytest.approx((2.0 * 60 + 2.02 * 35 + 1.99 * 60) / 155, abs=1e-9)
    assert wall.weight == round(155 / 3) and wall.line == 5
    # the second frame's other piece and the first frame's 2.4 m line are candidates of their
    # own, at a third of their weight (seen in one frame of three)
    assert sorted(round(x.offset, 2) for x in out) == [1.98, 2.0, 2.4]
    assert sorted(x.weight for x in out) == [8, 10, 52]
    # an upper line's tolerance is the merge tolerance over the ceiling's height: at 2 m above
    # the camera, 0.15 m is 0.075 per unit of it
    ups = [[c(1.0, 40, 1, ceiling=True)], [c(1.1, 40, -1, ceiling=True)]]
    assert len(merge(ups, LayoutConfig(), current=0, c_ref=2.0)) == 2
    assert len(merge(ups, LayoutConfig(), current=0, c_ref=1.0)) == 1


def test_a_fused_line_covers_the_stretches_its_frames_saw_not_the_gap_between():
    """One offset seen at two places along a wall in two frames (-3..-2 m and 1..2 m): one line,
    its extent the hull (the box search's), but its stretches are the 2 m seen, not the 3 m
    between (pano_27's static window claimed 9.7 m of wall so and became an L at confidence
    0.81; whether the gap counts is the orientation map's, the next test); overlapping pieces
    are one stretch."""
    from pipeline.layout import _covered
    from pipeline.layout_shapes import _metric_seen

    def piece(lo, hi, line):
        return _Candidate(0, 2.0, lo, hi, 40, False, line)

    (apart,) = merge([[piece(-3.0, -2.0, 1)], [piece(1.0, 2.0, -1)]], LayoutConfig(), 0, 1.0)
    assert (apart.lo, apart.hi) == (-3.0, 2.0) and apart.spans() == ((-3.0, -2.0), (1.0, 2.0))
    assert _covered(list(apart.spans()), -4.0, 4.0) == pytest.approx(2.0)
    np.testing.assert_array_equal(_metric_seen([apart], 1.0)[:, 2:4], [[-3, -2], [1, 2]])
    (one,) = merge([[piece(-3.0, -0.5, 1)], [piece(-1.0, 2.0, -1)]], LayoutConfig(), 0, 1.0)
    assert one.seen == () and one.spans() == ((-3.0, 2.0),)


def test_a_fused_line_is_one_wall_across_its_gap_unless_a_wall_stands_in_it():
    """The gap of a fused line (pieces -3..-2 m and 1..2 m along a wall at b = 2 m) counts as
    seen when the orientation map shows that wall's orientation there or nothing (a stretch
    hidden behind furniture), and stays a gap when it shows another wall in front of it at some
    direction along the gap (the next wall of a corner: pano_27's static window); without a map
    the gap stays a gap. The confidence's coverage of a box's wall counts what is seen: the
    whole wall with the gap hidden, the two pieces alone with a wall across it."""
    from pipeline.layout import _confidence, _hidden_stretches
    from pipeline.layout_shapes import Shape

    cfg = LayoutConfig()
    (line,) = merge(
        [
            [_Candidate(0, 2.0, -3.0, -2.0, 40, False, 1)],
            [_Candidate(0, 2.0, 1.0, 2.0, 40, False, -1)],
        ],
        cfg,
        0,
        1.0,
    )
    az = np.radians(np.arange(0.0, 360.0, cfg.orientation_sample_deg))
    ring = np.stack([np.cos(az), np.sin(az), np.zeros_like(az)], axis=1)  # the horizon, a x b
    toward = np.degrees(az)
    # a box a in [-3, 2], b in [-1, 2]: the line is its +b wall, 5 of the outline's 16 m
    box = Shape(np.array([[-3.0, -1.0], [2.0, -1.0], [2.0, 2.0], [-3.0, 2.0]]), np.ones(4, bool))
    for labels, seen, covered in (
        (np.full(len(az), 3, np.int8), (), 5.0),  # the wall b = const all along: one wall
        (np.zeros(len(az), np.int8), (), 5.0),  # unlabelled: no say, the hull stands
        (
            np.where(np.abs(toward - 90) < 4, 2, 3).astype(np.int8),
            ((-3.0, -2.0), (1.0, 2.0)),
            2.0,
        ),
    ):
        (out,) = _hidden_stretches([line], (ring, labels), cfg)
        assert out.seen == seen and (out.lo, out.hi) == (-3.0, 2.0)
        _, parts = _confidence(box, [out], 1.0, 1.0, cfg)
        assert parts["coverage"] == pytest.approx(covered / 16.0)
    assert _hidden_stretches([line], None, cfg)[0].seen == line.seen
    single = _Candidate(0, 2.0, -3.0, 2.0, 40, False, 1)  # one frame's line: nothing to fill
    assert _hidden_stretches([single], (ring, np.full(len(az), 2, np.int8)), cfg) == [single]


@pytest.fixture(scope="module")
def moving_walk():
    """Frames 0-14 of building 1's route at 10 fps, in a 3.0 x 4.45 m room: the wearer stands
    at the route's start, the head turning by 5 degrees (the camera moves 3 mm, the odometry's
    translation is 0); the camera's bearing table, and each frame's image, the odometry's pose,
    the camera's height, its down direction and the truth (a function of the layout's axes)."""
    from pipeline.eval.frames import imu_per_frame
    from pipeline.eval.layout import floor_frame_polygon
    from pipeline.frontend import FrontEnd
    from sim.session import SimOptions, get_session

    s = get_session(SimOptions(building=1, walk="route", frames=600, fps=10))
    view = s.view()
    fe = FrontEnd(view.calibration)
    imu = imu_per_frame(s.imu, s.walk.frame_t_ns)
    frames = []
    for k in range(15):
        truth = view.truth(k)
        fi = fe.prepare(view.render(k, lines=False).image, truth["t_ns"], imu[k], k)
        pose = fe.odometry(fi).pose
        space = s.building.space_at(np.asarray(truth["position"]))
        R_wc, t_wc = view.camera_pose(k)

        def truth_in(axes, space=space, R_wc=R_wc, t_wc=t_wc):
            return floor_frame_polygon(space.polygon, space.floor_z, R_wc, t_wc, axes)

        frames.append((fi.image, pose, truth["camera_height"], fe.down(fi), truth_in))
    return fe.camera.table, frames


def _room_frames(walk, lines_config: LineConfig) -> list:
    """Each frame of ``walk``: its layout evidence, its lines, the odometry's pose, the truth."""
    from pipeline.layout import layout_evidence
    from pipeline.lines import extract_lines
    from pipeline.vanishing import classify_lines

    table, frames = walk
    out = []
    for image, pose, h, down, truth_in in frames:
        lines = extract_lines(image, table, lines_config)
        vps, labels = classify_lines(lines)
        ev = layout_evidence(lines, labels, vps, h, down_cam=down, model="omni")
        out.append((ev, lines, pose, truth_in))
    return out


@pytest.fixture(scope="module")
def moving_room(moving_walk):
    """The walk's frames with the lines of the default configuration."""
    return _room_frames(moving_walk, LineConfig())


#: the RANSAC seeds of the lines the fusion test runs over (the same 15 frames each time)
SEEDS = range(1, 9)


def test_a_moving_camera_fused_over_its_window_keeps_the_room_size(moving_walk):
    """The fused layout of each frame's window (the frames within max_shift_m, moved by the
    odometry's pose) against the frame's own: the room's IoU and size hold better. (The camera
    does not translate on these frames, so identity poses fuse as well: that the poses matter
    is :func:`test_a_walk_fused_with_its_poses_gives_the_room_identity_poses_do_not`'s.)

    Over the lines of 8 RANSAC seeds: the lines, and so each frame's layout, change with the
    seed, and one seed's 15 frames can be a near tie (a mean IoU gain of 0.046 at seed 2, a
    4.1 x 6.0 m fused room at seed 5). The 120 frames' mean IoU gains at least 0.05, no seed's
    fused layouts are worse on average than its frames' own, the fused layouts are given on at
    least as many frames, and their sizes are nearer the truth: per side, the median of each
    layout's size error. (Not the median room against the truth: with the ceiling step's floor
    lines the lowest of their walls, 120 fused layouts of 2.8 / 5.4 % median error have the
    median room 2.94 x 4.21 m, where before 111 of 3.5 / 6.1 % had 2.99 x 4.31 m, too-high and
    too-low ceilings cancelling: the median room hid the errors it was meant to bound.)"""
    from pipeline.layout import layout_from_evidence

    config = LayoutConfig()
    single, fused = {}, {}
    sizes = {"single": [], "fused": []}
    for seed in SEEDS:
        fusion = LayoutFusion()
        single[seed], fused[seed] = [], []
        for ev, lines, pose, truth_in in _room_frames(moving_walk, LineConfig(seed=seed)):
            fusion.add(ev, pose)
            for key, out, evidence in (
                ("single", single[seed], ev),
                ("fused", fused[seed], fusion.evidence(config)),
            ):
                layout = layout_from_evidence(evidence, lines, config=config)
                if layout.floor_polygon is None:
                    out.append(0.0)
                    continue
                out.append(polygon_iou(layout.floor_polygon, truth_in(layout.axes)))
                sizes[key].append(np.array(floor_size(layout.floor_polygon)))
        assert fusion.frames_fused >= 3  # the walk's last frames, within 0.5 m
    means = {s: (float(np.mean(single[s])), float(np.mean(fused[s]))) for s in SEEDS}
    # seeds 1-8: per frame 0.613, fused 0.792 (measured; the seeds' own means 0.49-0.79 ->
    # 0.67-0.90, their gains 0.046-0.35)
    pooled = [np.mean([x for s in SEEDS for x in d[s]]) for d in (single, fused)]
    assert pooled[1] >= pooled[0] + 0.05, (pooled, means)
    assert all(f >= s for s, f in means.values()), means
    # measured: 93 single layouts of 120, median error 0.10 x 0.28 m; fused 120, 0.08 x 0.24 m
    truth = np.array([3.0, 4.45])
    assert len(sizes["fused"]) >= len(sizes["single"])
    error = {k: np.median(np.abs(np.array(v) - truth), axis=0) for k, v in sizes.items()}
    assert np.all(error["fused"] < error["single"]), error


@pytest.fixture(scope="module")
def walking_room():
    """Frames 18-30 (every third) of building 1's route at 10 fps: the wearer walks 1.2 m along
    the 3.0 x 4.45 m room (0.17-0.38 m between the frames); the bearing table, and each frame's
    image, true pose (the simulator's ``T_world_cam``), camera height, true down and truth."""
    from pipeline.eval.layout import floor_frame_polygon
    from pipeline.lines import BearingTable
    from sim.session import SimOptions, get_session

    s = get_session(SimOptions(building=1, walk="route", frames=600, fps=10))
    view = s.view()
    frames = []
    for k in range(18, 31, 3):
        truth = view.truth(k)
        R_wc, t_wc = view.camera_pose(k)
        space = s.building.space_at(np.asarray(truth["position"]))

        def truth_in(axes, space=space, R_wc=R_wc, t_wc=t_wc):
            return floor_frame_polygon(space.polygon, space.floor_z, R_wc, t_wc, axes)

        down = R_wc.T @ np.array([0.0, 0.0, -1.0])
        image = view.render(k, lines=False).image
        frames.append((image, _pose(R_wc, t_wc), truth["camera_height"], down, truth_in))
    return BearingTable.from_calibration(view.calibration), frames


def test_a_walk_fused_with_its_poses_gives_the_room_identity_poses_do_not(walking_room):
    """The window of a walk whose frames translate by 1.2 m, fused into its last frame with the
    true poses (the frames within max_shift_m, moved) and with identity poses (every frame, as
    if it stood where the last one does: what fusion without the poses gives): the poses give
    the better room. Over the lines of 8 RANSAC seeds (measured: mean IoU 0.84 with the poses,
    0.67 with identity; median room 3.00 x 4.47 m with the poses, 3.00 x 4.30 m with identity:
    the room's size alone no longer tells them apart, the far frames' walls pulling the long
    side in by less than the layout's resolution; before the ceiling step's floor lines were
    the lowest of their walls, 0.80 / 0.63 and 2.93 x 4.42 / 2.98 x 3.64 m)."""
    from pipeline.layout import layout_from_evidence

    table, frames = walking_room
    starts, ends = frames[0][1][:3, 3], frames[-1][1][:3, 3]
    assert np.linalg.norm(ends - starts) >= 1.0  # the walk's premise
    config = LayoutConfig()
    iou = {"true": [], "identity": []}
    sizes = {"true": [], "identity": []}
    for seed in SEEDS:
        room = _room_frames((table, frames), LineConfig(seed=seed))
        _, lines, _, truth_in = room[-1]
        for poses in iou:
            fusion = LayoutFusion()
            for ev, _, pose, _ in room:
                fusion.add(ev, pose if poses == "true" else np.eye(4))
            layout = layout_from_evidence(fusion.evidence(config), lines, config=config)
            # with the poses only the frames within max_shift_m (0.5 m) join; without, all 5
            assert fusion.frames_fused == (2 if poses == "true" else 5)
            if layout.floor_polygon is None:
                iou[poses].append(0.0)
                continue
            iou[poses].append(polygon_iou(layout.floor_polygon, truth_in(layout.axes)))
            sizes[poses].append(np.array(floor_size(layout.floor_polygon)))
    means = {p: float(np.mean(v)) for p, v in iou.items()}
    assert means["true"] >= means["identity"] + 0.1, iou
    truth = np.array([3.0, 4.45])
    tol = np.maximum(config.merge_m, config.merge_rel * truth)
    median = {p: np.median(v, axis=0) for p, v in sizes.items()}
    assert np.all(np.abs(median["true"] - truth) <= tol), median


def test_the_refined_layout_is_given_only_when_it_differs(moving_room):
    """The front end's policy (RoomLayout): the place change's layout at once, then a fused one
    every window, given when it differs from the one given by more than the layout's
    resolution and rests on more frames, or a second window agrees; reset forgets."""
    config = LayoutConfig()
    room = RoomLayout(FusionConfig(window=5))
    ev, lines, pose, _ = moving_room[0]
    first = room.change(ev, lines, pose, config, clock=lambda: 0.0)
    assert room.given is first and room.runs == 1
    given = []
    for ev, lines, pose, _ in moving_room[1:10]:
        out = room.frame(ev, lines, pose, config, clock=lambda: 0.0)
        if out is not None:
            given.append(out)
    assert room.runs == 3  # the change and the two windows (frames 5 and 10)
    assert all(g is room.fused or g is room.given for g in given)
    room.reset()
    assert room.given is None and room.frame(ev, lines, pose, config, lambda: 0.0) is None


def test_a_refined_layout_less_confident_than_the_one_given_is_not_given(moving_room):
    """The same window of a camera that turns but does not move after a given layout held at
    confidence 0 and at 1: at 0 the fused layouts that differ are given (the rule before the
    confidence), at 1 none is (each is less likely right than the one held)."""
    from dataclasses import replace

    config = LayoutConfig()
    given = {}
    for held in (0.0, 1.0):
        room = RoomLayout(FusionConfig(window=5))
        ev, lines, pose, _ = moving_room[0]
        room.given = replace(room.change(ev, lines, pose, config, lambda: 0.0), confidence=held)
        outs = [room.frame(e, ln, p, config, lambda: 0.0) for e, ln, p, _ in moving_room[1:10]]
        given[held] = [out for out in outs if out is not None]
        assert room.runs == 3  # the windows were fused either way
        assert room.fusion.baseline_m < config.merge_m  # it turned, it did not move
    assert given[0.0] and all(g.confidence < 1.0 for g in given[0.0])
    assert given[1.0] == []


def test_a_moving_window_is_given_whatever_the_confidence_held(walking_room):
    """The walk's frames (0.17-0.38 m apart) after a layout held at confidence 1: fused with
    their poses, the window saw the room from other places, and its layouts that differ are
    given; fused as if the camera stood still (identity poses), none is."""
    from dataclasses import replace

    config = LayoutConfig()
    frames = _room_frames(walking_room, LineConfig())
    given = {}
    for poses in ("true", "still"):
        room = RoomLayout(FusionConfig(window=2))
        pose_of = (lambda p: p) if poses == "true" else (lambda p: np.eye(4))
        ev, lines, pose, _ = frames[0]
        first = room.change(ev, lines, pose_of(pose), config, lambda: 0.0)
        room.given = replace(first, confidence=1.0)
        outs = [room.frame(e, ln, pose_of(p), config, lambda: 0.0) for e, ln, p, _ in frames[1:]]
        given[poses] = [out for out in outs if out is not None]
        assert room.runs == 3  # the change and the windows at frames 2 and 4
        assert (room.fusion.baseline_m >= config.merge_m) == (poses == "true")
    assert given["true"] and given["still"] == []


def test_the_fused_evidence_has_the_layout_kernels_array_layout(moving_room):
    """The fused pixels are thinned (every k-th) and must stay C-contiguous: a strided array is
    another numba signature, compiled on the wearer's first refinement instead of at warm-up."""
    config = LayoutConfig(max_evidence=100)  # thinning at any frame count
    fusion = LayoutFusion()
    for ev, _, pose, _ in moving_room[:3]:
        fusion.add(ev, pose)
    fused = fusion.evidence(config)
    assert fusion.frames_fused >= 2
    for a in (fused.bearings, fused.classes):
        assert a.flags.c_contiguous, a.strides


def _merge_reference(per_frame, layout, current, c_ref):
    """:func:`merge` as a plain loop over the pieces and the groups (the numba kernel's
    reference)."""
    n = max(len(per_frame), 1)
    pieces = sorted(
        ((x, k) for k, cands in enumerate(per_frame) for x in cands), key=lambda p: -p[0].weight
    )
    groups = []
    for x, k in pieces:
        tol = max(layout.merge_m / (c_ref if x.ceiling else 1.0), layout.merge_rel * abs(x.offset))
        best = None
        for g in groups:
            if (g["axis"], g["ceiling"]) != (x.axis, x.ceiling) or k in g["frames"]:
                continue
            gap = abs(g["offset"] - x.offset)
            if g["offset"] * x.offset > 0 and gap < tol:
                if best is None or gap < abs(best["offset"] - x.offset):
                    best = g
        if best is None:
            groups.append(
                {"axis": x.axis, "ceiling": x.ceiling, "frames": {k}, "w": float(x.weight),
                 "wo": x.weight * x.offset, "offset": x.offset, "lo": x.lo, "hi": x.hi,
                 "line": x.line if k == current else -1, "spans": [(x.lo, x.hi)]}
            )  # fmt: skip
            continue
        best["frames"].add(k)
        best["w"] += x.weight
        best["wo"] += x.weight * x.offset
        best["offset"] = best["wo"] / best["w"]
        best["lo"], best["hi"] = min(best["lo"], x.lo), max(best["hi"], x.hi)
        best["spans"].append((x.lo, x.hi))
        if k == current:
            best["line"] = x.line

    return [
        _Candidate(g["axis"], g["offset"], g["lo"], g["hi"], max(1, round(g["w"] / n)),
                   g["ceiling"], g["line"], stretches(g["spans"]))
        for g in groups
    ]  # fmt: skip


def test_the_merge_kernel_gives_the_reference_loops_candidates_exactly():
    rng = np.random.default_rng(3)
    layout = LayoutConfig()
    for trial in range(40):
        frames = []
        for k in range(int(rng.integers(1, 6))):
            cands = []
            for i in range(int(rng.integers(0, 30))):
                offset = float(rng.choice([-1, 1]) * rng.uniform(0.3, 4.0))
                if trial % 2:  # near duplicates and equal weights: the ties
                    offset = float(np.round(offset, 1))
                lo = float(rng.uniform(-3, 1))
                cands.append(
                    _Candidate(int(rng.integers(0, 2)), offset, lo, lo + float(rng.uniform(0, 2)),
                               int(rng.integers(1, 8 if trial % 2 else 80)),
                               bool(rng.random() < 0.4), i if k == 0 else -1)
                )  # fmt: skip
            frames.append(cands)
        c_ref = float(rng.uniform(0.5, 2.0))
        assert merge(frames, layout, 0, c_ref) == _merge_reference(frames, layout, 0, c_ref)


def test_the_front_ends_layout_warm_up_compiles_the_merge_kernel():
    from pipeline.kernels.layout_fusion import merge_pieces
    from pipeline.layout_fusion import warm_up

    warm_up()
    compiled = list(merge_pieces.signatures)
    assert compiled
    frames = [
        [_Candidate(0, 2.0, -1.0, 1.0, 30, False, 1)],
        [_Candidate(0, 2.05, 0, 2, 20, True, -1)],
    ]
    merge(frames, LayoutConfig(), current=0, c_ref=1.5)
    assert list(merge_pieces.signatures) == compiled  # nothing left to compile mid-run
