"""The good-correspondence score and the ground-truth landing of the matching experiment."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from hal.calibration import Calibration
from pipeline.eval import matching as ev


def test_score_counts_good_none_and_wrong():
    landing = np.array([[10, 10], [50, 50], [np.nan, np.nan], [80, 80], [30, 30]], dtype=float)
    scored = np.array([True, True, True, True, False])
    points2 = np.array([[11.0, 10.0], [50.0, 53.0], [81.0, 81.0], [30.0, 30.0]])
    # 0 -> right; 1 no match, none within 2 px -> right; 2 matched though it has no 3D landing
    # -> wrong; 3 no match but 2 is within 2 px -> wrong; 4 not scored
    assign = np.array([0, -1, 1, -1, 3])
    s = ev.Score()
    s.add(assign, landing, scored, points2, 0.01)
    out = s.summary()
    assert out["points"] == 4 and s.good == 2
    assert out["good_rate"] == 0.5
    assert out["precision"] == 0.5 and out["matches_per_pair"] == 2.0
    assert out["ms_per_pair"] == 10.0
    # no truth: points 1 and 2; of those matched: 2; refused: 3 (a truth within 2 px, no match)
    assert (s.no_truth, s.false_match, s.refused) == (2, 1, 1)


def test_range_landing_on_a_plane_with_an_occluder():
    calib = Calibration("pinhole", (64, 48), (31.5, 23.5), focal=(50.0, 50.0), xi=0.0)
    model = calib.camera_model()
    grid = model.lift_grid()
    depth_z = 2.0
    range1 = (depth_z / grid[..., 2]).astype(np.float32)  # a fronto-parallel wall 2 m away
    t_21 = np.array([-0.1, 0.0, 0.0])  # camera 2 is 0.1 m to the right: points move left
    range2 = range1.copy()
    range2[:, :12] = 1.0  # something close covers the left of frame 2
    landing = ev._range_landing(range1, range2, model, np.eye(3), t_21, depth_is_z=False)
    pts = np.array([[40.0, 20.0], [12.0, 20.0], [1.0, 20.0]])
    land, scored = landing(pts)
    np.testing.assert_allclose(land[0], [40.0 - 50.0 * 0.1 / 2.0, 20.0], atol=1e-6)
    assert np.isnan(land[1]).all()  # lands at u = 9.5: behind the occluder
    assert np.isnan(land[2]).all()  # leaves the image
    assert scored.all()


def test_visible_between_pixels_at_an_edge_and_on_a_grazing_wall():
    r2 = np.full((10, 10), 5.0, dtype=np.float32)
    r2[:, 5:] = 2.0  # an occluder covers u >= 5
    r2[8:, :] = np.linspace(9.0, 18.0, 10)[None, :]  # rows 8-9: a wall seen at a grazing angle
    px = np.array(
        [
            [4.4, 2.0],  # between u = 4 (wall, 5 m) and u = 5 (occluder): the wall is seen
            [5.6, 2.0],  # between two occluder pixels: the 5 m point is hidden
            [3.5, 8.2],  # on the ramp: 12.5 m lies between pixels of 12 and 13 m
            [3.5, 8.2],  # 15 m is behind the ramp there
        ]
    )
    expect = np.array([5.0, 5.0, 12.5, 15.0])
    vis, known = ev._visible(r2, px, expect)
    assert vis.tolist() == [True, False, True, False]
    assert known.all()
    vis, known = ev._visible(np.full((4, 4), np.nan, np.float32), px[:1] * 0 + 1.5, expect[:1])
    assert not vis[0] and not known[0]


def test_real_catadioptric_turn_truth_lands_on_the_same_content(shared_data):
    # the landing of a turned real image's corners: the turned image shows there what the
    # original shows at the corner (9x9 windows correlate), and the configs are the experiment's
    from pipeline.features import HarrisConfig, detect

    angle, pair = next(ev.real_omni_pairs(shared_data / "catadioptric"))
    assert angle == ev.REAL_TURNS[0]
    pts = detect(pair.image1, pair.mask, HarrisConfig(max_points=50, integration="gaussian"))
    land, scored = pair.landing(pts)
    assert scored.all() and len(pts) == 50
    cc = []
    for (u, v), (x, y) in zip(pts.astype(int), np.round(land).astype(int), strict=True):
        a = pair.image1[v - 4 : v + 5, u - 4 : u + 5].astype(float).ravel()
        b = pair.image2[y - 4 : y + 5, x - 4 : x + 5].astype(float).ravel()
        cc.append(np.corrcoef(a, b)[0, 1])
    assert np.median(cc) > 0.8
    assert ev.paper_harris("omni").integration == "gaussian"
    assert ev.match_config("cc").similarity_threshold == 0.5


def test_the_peers_match_a_frame_shifted_3_px():
    # a frame against itself shifted 3 px right: every peer's matches are valid indices, and
    # most of them land 3 px to the right (cross-check and ratio test alike)
    from pipeline.features import HarrisConfig

    pair = next(ev.sim_pairs("omni", 0.0, 1))
    shifted = np.zeros_like(pair.image1)
    shifted[:, 3:] = pair.image1[:, :-3]
    moved = replace(pair, image2=shifted, mask=pair.mask & np.roll(pair.mask, 3, 1))
    for name, method in ev.peers().items():
        p1, p2, assign = method(moved, HarrisConfig())
        assert assign.shape == (len(p1),), name
        ok = assign >= 0
        assert ok.sum() > 20, name
        assert assign[ok].max() < len(p2), name
        d = p2[assign[ok]] - p1[ok]
        assert np.mean(np.all(np.abs(d - [3.0, 0.0]) < 1.5, axis=1)) > 0.8, name
