"""Matching kernels against naive numpy references; reverse check and second chance cases."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from hal.calibration import Calibration
from pipeline.kernels import matching as kern
from pipeline.matching import MatchConfig, Matcher, predict_points
from tests.nojit import run_without_jit


# ------------------------------------------------------------------ naive references
def naive_window(image, u, v, half=4):
    return image[v - half : v + half + 1, u - half : u + half + 1].astype(np.int64).ravel()


def naive_labels(win, bins):
    mn, mx = win.min(), win.max()
    return (win - mn) * bins // (mx - mn + 1)


def naive_entropy(labels):
    _, counts = np.unique(labels, return_counts=True)
    p = counts / counts.sum()
    return float(-(p * np.log(p)).sum())


def naive_mi(w1, w2, bins):
    a, b = naive_labels(w1, bins), naive_labels(w2, bins)
    joint = np.histogram2d(a, b, bins=bins, range=[[0, bins], [0, bins]])[0].ravel()
    p = joint[joint > 0] / joint.sum()
    return naive_entropy(a) + naive_entropy(b) + float((p * np.log(p)).sum())


def naive_cc(w1, w2):
    if w1.std() == 0 or w2.std() == 0:
        return 0.0
    return float(np.corrcoef(w1.astype(float), w2.astype(float))[0, 1])


@pytest.fixture
def frames():
    rng = np.random.default_rng(1)
    img1 = rng.integers(0, 256, (40, 50), dtype=np.uint8)
    img2 = rng.integers(0, 256, (40, 50), dtype=np.uint8)
    img2[20:35, 5:20] = 77  # a flat patch: H = 0, CC = 0
    img1[5:14, 5:14] = 200  # flat window in frame 1 too
    p1 = np.array([[9, 9], [20, 20], [30, 10], [12, 30], [40, 30]], dtype=np.float64)
    p2 = np.array([[10, 27], [21, 20], [35, 12], [13, 30], [6, 6], [44, 33]], dtype=np.float64)
    return img1, img2, p1, p2


@pytest.mark.parametrize("bins", [2, 8, 16])
def test_mi_matrix_matches_naive(frames, bins):
    img1, img2, p1, p2 = frames
    m = Matcher(MatchConfig(measure="mi", bins=bins))
    sim = m.similarity(m.describe(img1, p1), m.describe(img2, p2))
    for i, (u1, v1) in enumerate(p1.astype(int)):
        for j, (u2, v2) in enumerate(p2.astype(int)):
            ref = naive_mi(naive_window(img1, u1, v1), naive_window(img2, u2, v2), bins)
            assert sim[i, j] == pytest.approx(ref, abs=1e-9)


def test_entropy_and_labels_match_naive(frames):
    img1, _, p1, _ = frames
    w = Matcher(MatchConfig(measure="mi", bins=8)).describe(img1, p1)
    for i, (u, v) in enumerate(p1.astype(int)):
        labels = naive_labels(naive_window(img1, u, v), 8)
        np.testing.assert_array_equal(w.labels[i], labels)
        assert w.entropy[i] == pytest.approx(naive_entropy(labels), abs=1e-12)
    assert w.entropy[0] == 0.0  # the flat window


def test_cc_matrix_matches_naive(frames):
    img1, img2, p1, p2 = frames
    m = Matcher(MatchConfig(measure="cc"))
    sim = m.similarity(m.describe(img1, p1), m.describe(img2, p2))
    for i, (u1, v1) in enumerate(p1.astype(int)):
        for j, (u2, v2) in enumerate(p2.astype(int)):
            ref = naive_cc(naive_window(img1, u1, v1), naive_window(img2, u2, v2))
            assert sim[i, j] == pytest.approx(ref, abs=1e-9)


def test_radius_gate_excludes_far_pairs(frames):
    img1, img2, p1, p2 = frames
    m = Matcher(MatchConfig(measure="mi", radius=5.0))
    sim = m.similarity(m.describe(img1, p1), m.describe(img2, p2))
    d = np.linalg.norm(p1[:, None] - p2[None], axis=2)
    assert np.all(np.isneginf(sim[d > 5.0]))
    assert np.all(np.isfinite(sim[d <= 5.0]))


def test_criterion_divides_by_sqrt_distance_with_guard():
    sim = np.array([[2.0, 2.0, 2.0]])
    ref = np.array([[10.0, 10.0]])
    p2 = np.array([[10.0, 10.0], [10.5, 10.0], [14.0, 10.0]])
    crit = np.empty_like(sim)
    kern._criterion(sim, ref, p2, True, 1.0, crit)
    np.testing.assert_allclose(crit[0], [2.0, 2.0, 1.0])  # d = 0 and 0.5 count as d_min = 1
    kern._criterion(sim, ref, p2, False, 1.0, crit)
    np.testing.assert_allclose(crit[0], [2.0, 2.0, 2.0])


def _run_match(crit, sim=None, threshold=0.0, second=True, gate=0.1, h=None):
    crit = np.asarray(crit, dtype=np.float64)
    sim = crit.copy() if sim is None else np.asarray(sim, dtype=np.float64)
    n1, n2 = crit.shape
    h1, h2 = (np.zeros(n1), np.zeros(n2)) if h is None else h
    pairs = np.empty((n1, 2), np.int64)
    scores, crits, flags = np.empty(n1), np.empty(n1), np.empty(n1, np.bool_)
    args = (h1, h2, h is not None, threshold, second, gate, pairs, scores, crits, flags)
    m = kern._match(sim, crit, *args)
    return pairs[:m].tolist(), flags[:m].tolist()


def test_reverse_check_keeps_mutual_best_only():
    # P0 and P1 both prefer Q0; Q0 prefers P1 -> (1, 0); P0's runner-up Q1 is far behind
    crit = [[0.9, 0.1], [0.95, 0.2]]
    pairs, flags = _run_match(crit, second=False)
    assert pairs == [[1, 0]] and flags == [False]


def test_second_chance_takes_runner_up_on_a_near_tie():
    # P0: Q0 0.90, Q1 0.88 (confidence 0.022 < 0.1); Q0 belongs to P1, Q1's best is P0
    crit = [[0.90, 0.88], [0.95, 0.10]]
    pairs, flags = _run_match(crit)
    assert sorted(pairs) == [[0, 1], [1, 0]]
    assert flags[pairs.index([0, 1])] is True
    assert flags[pairs.index([1, 0])] is False
    # no second chance when disabled
    assert _run_match(crit, second=False)[0] == [[1, 0]]


def test_second_chance_refused_when_confident_or_runner_up_taken():
    # confident: 0.90 vs 0.50 (confidence 0.44 >= 0.1) -> P0 gets nothing
    assert _run_match([[0.90, 0.50], [0.95, 0.10]])[0] == [[1, 0]]
    # near tie but Q1's best is P2, not P0 -> P0 gets nothing
    crit = [[0.90, 0.88], [0.95, 0.10], [0.0, 0.99]]
    assert sorted(_run_match(crit)[0]) == [[1, 0], [2, 1]]


def test_threshold_on_similarity_not_on_criterion():
    crit = [[0.5]]
    assert _run_match(crit, sim=[[0.8]], threshold=0.7)[0] == [[0, 0]]
    assert _run_match(crit, sim=[[0.6]], threshold=0.7)[0] == []


def test_mi_threshold_is_on_the_normalised_mi():
    # MI 0.5 nats between two low-entropy windows (H = 0.69): NMI 0.72 passes 0.5
    low = (np.array([0.69]), np.array([0.69]))
    assert _run_match([[0.5]], threshold=0.5, h=low)[0] == [[0, 0]]
    # the same MI between rich windows (H = 2.0): NMI 0.25 fails
    rich = (np.array([2.0]), np.array([2.0]))
    assert _run_match([[0.5]], threshold=0.5, h=rich)[0] == []
    # a flat window (H = 0) never passes
    assert _run_match([[0.5]], threshold=0.1, h=(np.array([0.0]), np.array([2.0])))[0] == []


def test_exact_copy_matches_every_point_with_and_without_proximity():
    rng = np.random.default_rng(4)
    img = rng.integers(0, 256, (60, 80), dtype=np.uint8)
    pts = np.stack(np.meshgrid(np.arange(6, 75, 7), np.arange(6, 55, 7)), -1).reshape(-1, 2)
    pts = pts.astype(np.float64)
    shift = np.array([2.0, 1.0])
    img2 = np.roll(img, (1, 2), axis=(0, 1))
    inside = (pts + shift <= [75, 55]).all(axis=1)
    p1, p2 = pts[inside], pts[inside] + shift
    for measure in ("mi", "cc"):
        for proximity in (False, True):
            r = Matcher(MatchConfig(measure=measure, proximity=proximity)).match(img, p1, img2, p2)
            assert r.assignment().tolist() == list(range(len(p1)))


def test_prediction_moves_the_proximity_reference():
    # frame 2 holds the true copy of P far away and a decoy right at P's pixel
    rng = np.random.default_rng(5)
    img1 = rng.integers(0, 256, (60, 80), dtype=np.uint8)
    img2 = rng.integers(0, 256, (60, 80), dtype=np.uint8)
    img2[6:15, 56:65] = img1[6:15, 6:15]  # P = (10, 10) appears at (60, 10)
    decoy = img1[6:15, 6:15].copy()
    decoy[0, :] = 255 - decoy[0, :]  # similar but not identical
    img2[6:15, 6:15] = decoy
    p1 = np.array([[10.0, 10.0]])
    p2 = np.array([[10.0, 10.0], [60.0, 10.0]])
    m = Matcher(MatchConfig(measure="cc", threshold=0.3))
    assert m.match(img1, p1, img2, p2).assignment().tolist() == [0]
    pred = np.array([[59.0, 10.0]])
    assert m.match(img1, p1, img2, p2, predicted=pred).assignment().tolist() == [1]
    nan = np.full((1, 2), np.nan)  # NaN row: the same pixel again
    assert m.match(img1, p1, img2, p2, predicted=nan).assignment().tolist() == [0]


def test_bad_input_is_refused():
    img = np.zeros((20, 20), np.uint8)
    m = Matcher()
    with pytest.raises(ValueError, match="window"):
        m.match(img, np.array([[2.0, 10.0]]), img, np.array([[10.0, 10.0]]))
    with pytest.raises(ValueError, match="same size"):
        m.match(img, np.array([[10.0, 10.0]]), np.zeros((21, 20), np.uint8), np.zeros((0, 2)))
    with pytest.raises(ValueError, match="uint8"):
        m.match(img.astype(float), np.zeros((0, 2)), img, np.zeros((0, 2)))
    with pytest.raises(ValueError):
        MatchConfig(measure="ssd")
    r = m.match(img, np.zeros((0, 2)), img, np.array([[10.0, 10.0]]))
    assert r.pairs.shape == (0, 2) and r.assignment().shape == (0,)


def test_predict_points_pure_rotation_round_trip():
    calib = Calibration("omni", (640, 480), (320.0, 240.0), focal=(140.0, 140.0), xi=1.0)
    model = calib.camera_model()
    pts = np.array([[400.0, 240.0], [320.0, 120.0], [200.0, 300.0], [320.0, 240.0]])
    a = math.radians(4.0)
    Rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    pred = predict_points(pts, Rz, model)
    # about the optical axis of a centred, undistorted model: a rotation of the image about c
    rel = pts[:3] - [320.0, 240.0]
    expect = rel @ np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]])
    np.testing.assert_allclose(pred[:3], expect + [320.0, 240.0], atol=1e-6)
    back = predict_points(pred[:3], Rz.T, model)
    np.testing.assert_allclose(back, pts[:3], atol=1e-6)
    # a rotation that turns a ray out of the image gives NaN
    Rx = np.array([[1, 0, 0], [0, -1, 0], [0, 0, -1.0]])
    pin = Calibration("pinhole", (640, 480), (320.0, 240.0), focal=(500.0, 500.0), xi=0.0)
    assert np.isnan(predict_points(pts[:1], Rx, pin.camera_model())).all()


@pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT") == "1", reason="already without JIT")
def test_kernels_run_without_jit():
    """The same tests pass with NUMBA_DISABLE_JIT=1 (the kernels are plain Python there)."""
    run_without_jit(
        __file__,
        (
            "test_mi_matrix_matches_naive",
            "test_cc_matrix_matches_naive",
            "test_entropy_and_labels_match_naive",
            "test_second_chance_takes_runner_up_on_a_near_tie",
            "test_reverse_check_keeps_mutual_best_only",
            "test_mi_threshold_is_on_the_normalised_mi",
            "test_radius_gate_excludes_far_pairs",
        ),
    )


@pytest.mark.parametrize("measure", ["mi", "cc"])
def test_serial_and_parallel_kernels_agree(frames, measure):
    img1, img2, p1, p2 = frames
    a = Matcher(MatchConfig(measure=measure, parallel=True))
    b = Matcher(MatchConfig(measure=measure, parallel=False))
    sa = a.similarity(a.describe(img1, p1), a.describe(img2, p2))
    sb = b.similarity(b.describe(img1, p1), b.describe(img2, p2))
    np.testing.assert_allclose(sa, sb, rtol=0, atol=1e-12)
