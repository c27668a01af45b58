"""Vanishing points and the LIS descriptor on constructed line sets."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pipeline.geometry import angle_between
from pipeline.lines import LineSet
from pipeline.lis import LisConfig, describe, descriptor_size, l1
from pipeline.vanishing import VanishingConfig, classify_lines


def rot(axis, deg):
    a = np.asarray(axis, float)
    a /= np.linalg.norm(a)
    t = math.radians(deg)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(t) * K + (1 - math.cos(t)) * K @ K


#: the band of elevations the LIS tests bin, degrees (image radii r0..r1 map onto it)
BAND = (-40.0, 25.0)


def sphere(r, a, r0, r1):
    """(P, 3) bearings of a level catadioptric camera (z down) at azimuth ``a`` and the
    elevation that maps the image radius ``r`` linearly from ``r0..r1`` onto :data:`BAND`."""
    lo, hi = np.radians(BAND)
    el = lo + (np.asarray(r) - r0) * ((hi - lo) / (r1 - r0))
    return np.stack([np.cos(el) * np.cos(a), np.cos(el) * np.sin(a), -np.sin(el)], axis=1)


def line_set(normals, lengths, pixels=None, size=(640, 480), upright=(0, 0, 1), bearings=None):
    normals = np.asarray(normals, float)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    lengths = np.asarray(lengths, np.int64)
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    P = int(offsets[-1])
    if pixels is None:
        pixels = np.zeros((P, 2))
    return LineSet(
        normals=normals,
        offsets=offsets,
        pixels=np.asarray(pixels, float),
        bearings=np.zeros((P, 3)) if bearings is None else np.asarray(bearings, float),
        lengths=lengths,
        arcs=np.zeros(len(lengths)),
        image_size=size,
        upright=np.asarray(upright, float),
    )


def manhattan_normals(R, rng, counts=(12, 10, 8), clutter=6):
    """Normals of lines along the columns of R (camera frame), plus random clutter."""
    normals, truth = [], []
    for k, c in enumerate(counts):
        d = R[:, k]
        for _ in range(c):
            p = rng.normal(size=3)  # a point the line passes through
            normals.append(np.cross(p, d))
            truth.append(k + 1)
    while len(truth) < sum(counts) + clutter:  # clutter: more than 5 degrees off every VP
        m = rng.normal(size=3)
        if np.min(np.abs(R.T @ (m / np.linalg.norm(m)))) > math.sin(math.radians(5)):
            normals.append(m)
            truth.append(0)
    return np.array(normals), np.array(truth)


def angle(u, v):
    """Degrees between two axes (atan2: exact near 0, where acos of a dot product is not)."""
    return math.degrees(float(angle_between(u, v, axial=True)))


@pytest.mark.parametrize("tilt", [0.0, 8.0, 18.0])
def test_vps_and_labels_of_a_manhattan_scene(tilt):
    rng = np.random.default_rng(1)
    # camera z along the vertical when upright, tilted by the head
    R = rot([1, 0.3, 0], tilt) @ np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, 1]]).T
    R = R[:, [2, 0, 1]]  # columns: vertical, horizontal 1, horizontal 2
    normals, truth = manhattan_normals(R, rng)
    ls = line_set(normals, rng.integers(30, 120, len(normals)))
    vps, labels = classify_lines(ls)
    assert angle(vps.vertical, R[:, 0]) < 1e-6 and vps.vertical @ ls.upright > 0
    assert not vps.vertical_from_prior
    found = {round(angle(h, R[:, 1])) for h in vps.horizontal} | {
        round(angle(h, R[:, 2])) for h in vps.horizontal
    }
    assert 0 in found and all(np.isfinite(vps.horizontal).ravel())
    assert np.array_equal(labels == 1, truth == 1)
    assert np.array_equal(labels >= 2, truth >= 2)
    # the two horizontal groups are the two directions
    for k in (2, 3):
        assert len(set(truth[labels == k])) == 1


def test_gravity_prior_finds_a_strongly_tilted_vertical():
    rng = np.random.default_rng(2)
    R = rot([1, 0, 0], 40.0)  # beyond the upright prior's 25 degrees
    normals, truth = manhattan_normals(R[:, [2, 0, 1]], rng, counts=(14, 6, 4))
    ls = line_set(normals, np.full(len(normals), 60))
    vps_up, _ = classify_lines(ls)
    assert angle(vps_up.vertical, R[:, 2]) > 20  # the upright prior cannot reach it
    vps_g, labels = classify_lines(ls, gravity_cam=-R[:, 2] + 0.05)  # either sign, a bit off
    assert angle(vps_g.vertical, R[:, 2]) < 1e-6
    assert np.array_equal(labels == 1, truth == 1)


def test_no_lines_and_bad_gravity():
    ls = line_set(np.zeros((0, 3)).reshape(0, 3) + 1, [])
    vps, labels = classify_lines(ls)
    assert vps.vertical_from_prior and labels.shape == (0,)
    assert np.isnan(vps.horizontal).all()
    assert vps.to_dict()["horizontal"] == [None, None]
    with pytest.raises(ValueError, match="gravity_cam"):
        classify_lines(ls, gravity_cam=[0, 0, 0])
    with pytest.raises(ValueError, match="inlier_deg"):
        VanishingConfig(inlier_deg=0)


# ------------------------------------------------------------------ LIS
def naive_lis(pixels, kinds, n, cx, cy, r0, r1, theta=0.0, binning="hard"):
    """Bin by bin with plain loops: (3, 4n, n) counts, sectors from the angle ``theta``.
    ``"soft"``: each point inside the band gives every bin ``max(0, 1 - distance)`` of its
    weight in each axis, the distance from the bin's centre in bin widths (circular in
    azimuth; the ring coordinate clipped to the centres of the band's edge rings)."""
    S = 4 * n
    h = np.zeros((3, S, n))
    for (u, v), k in zip(pixels, kinds, strict=True):
        r = math.hypot(u - cx, v - cy)
        a = (math.atan2(v - cy, u - cx) - theta) % (2 * math.pi)
        ring = int((r - r0) // ((r1 - r0) / n))
        sector = int(a // (2 * math.pi / S)) % S
        if not 0 <= ring < n:
            continue
        if binning == "hard":
            h[k, sector, ring] += 1
            continue
        x = a / (2 * math.pi / S)
        y = min(max((r - r0) / ((r1 - r0) / n) - 0.5, 0.0), n - 1.0)
        for s in range(S):
            dx = abs(x - (s + 0.5)) % S
            wx = max(0.0, 1.0 - min(dx, S - dx))
            for j in range(n):
                h[k, s, j] += wx * max(0.0, 1.0 - abs(y - j))
    return h


@pytest.mark.parametrize("binning", ["hard", "soft"])
@pytest.mark.parametrize("n", [1, 2, 4, 8, 16])
def test_lis_matches_the_naive_histogram(n, binning):
    rng = np.random.default_rng(n)
    cx, cy, r0, r1 = 320.3, 240.7, 50.0, 220.0
    lengths = rng.integers(5, 40, 30)
    P = int(lengths.sum())
    r = rng.uniform(r0 - 10, r1 + 5, P)
    a = rng.uniform(0, 2 * math.pi, P)
    pixels = np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], axis=1)
    labels = rng.integers(0, 4, 30).astype(np.int8)
    ls = line_set(rng.normal(size=(30, 3)), lengths, pixels, bearings=sphere(r, a, r0, r1))
    cfg = LisConfig(n=n, elevation_deg=BAND, reference_deg=0.0, binning=binning)
    d = describe(ls, labels, cfg)
    assert d.values.shape == (descriptor_size(n),) == (3 * 4 * n * n,)
    kinds = np.repeat(np.array([2, 0, 1, 1])[labels], lengths)
    h = naive_lis(pixels, kinds, n, cx, cy, r0, r1, binning=binning)
    ref = int(np.argmax(h[0].sum(axis=1)))
    # 100 x the bin's edges / the edges inside the band
    expect = np.roll(h, -ref, axis=1).reshape(-1) * 100.0 / h.sum()
    assert h.sum() < P  # some edges lie outside the band: they do not count
    assert np.allclose(d.values, expect)
    assert d.orientation_deg == pytest.approx(ref * 360.0 / (4 * n))
    assert d.values.sum() == pytest.approx(100.0)


def naive_reference(angles, width_deg):
    """Brute force: the start (0.01-degree steps) of the arc holding most angles."""
    best, best_count = 0.0, -1
    deg = np.degrees(angles) % 360
    for start in np.arange(0, 360, 0.01):
        count = int(np.sum((deg - start) % 360 < width_deg))
        if count > best_count:
            best, best_count = start, count
    return best, best_count


@pytest.mark.parametrize("binning", ["hard", "soft"])
@pytest.mark.parametrize("n", [2, 8])
def test_lis_with_the_arc_reference_matches_the_naive_histogram(n, binning):
    rng = np.random.default_rng(10 + n)
    cx, cy, r0, r1 = 320.3, 240.7, 50.0, 220.0
    lengths = rng.integers(5, 40, 30)
    P = int(lengths.sum())
    r = rng.uniform(r0 + 1, r1 - 1, P)
    a = rng.uniform(0, 2 * math.pi, P)
    labels = rng.integers(0, 4, 30).astype(np.int8)
    labels[3] = 1
    kinds = np.repeat(np.array([2, 0, 1, 1])[labels], lengths)
    a[kinds == 0] = rng.normal(2.0, 0.15, int((kinds == 0).sum()))  # verticals around 115 deg
    pixels = np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], axis=1)
    ls = line_set(rng.normal(size=(30, 3)), lengths, pixels, bearings=sphere(r, a, r0, r1))
    d = describe(ls, labels, LisConfig(n=n, elevation_deg=BAND, binning=binning))
    start, count = naive_reference(a[kinds == 0], 22.5)
    # the arc found holds as many vertical pixels as the best, to the histogram's 0.5 deg
    found = int(np.sum((np.degrees(a[kinds == 0]) - d.orientation_deg) % 360 < 22.5))
    assert found >= count - int(np.sum(np.abs(np.degrees(a[kinds == 0]) % 360 - start) < 1.0))
    assert abs(d.orientation_deg - start) < 2.0
    theta = math.radians(d.orientation_deg)
    expect = naive_lis(pixels, kinds, n, cx, cy, r0, r1, theta, binning)
    assert np.allclose(d.values, expect.reshape(-1) * 100.0 / P)


@pytest.mark.parametrize("n", [2, 8])
def test_soft_bins_move_by_the_fraction_a_line_moves_across_a_bin_edge(n):
    """Edge points on the edges between sectors and between rings, moved by 0.001 of a bin
    across them: hard bins move every count to the next bin (L1 up to 200, less where one
    point's move fills the bin another's leaves), soft bins by about that fraction (each
    point's weight shared between the bins both sides)."""
    rng = np.random.default_rng(20 + n)
    S = 4 * n
    cx, cy, r0, r1 = 320.0, 240.0, 50.0, 220.0
    lengths = np.full(12, 10)
    P = int(lengths.sum())
    sector = rng.integers(0, S, P)
    ring = rng.integers(1, n, P) if n > 1 else np.zeros(P, int)
    labels = np.zeros(12, np.int8)  # non-aligned: no rotation reference moves with them
    cfg = {
        b: LisConfig(n=n, elevation_deg=BAND, reference_deg=0.0, binning=b)
        for b in ("hard", "soft")
    }
    out = {b: [] for b in cfg}
    for eps in (-1e-3, 1e-3):
        a = (sector + eps) * (2 * math.pi / S)
        r = r0 + (ring + eps) * ((r1 - r0) / n) if n > 1 else np.full(P, (r0 + r1) / 2)
        pixels = np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], axis=1)
        ls = line_set(rng.normal(size=(12, 3)), lengths, pixels, bearings=sphere(r, a, r0, r1))
        for b, c in cfg.items():
            out[b].append(describe(ls, labels, c).values)
    assert l1(*out["hard"]) > 100.0
    assert l1(*out["soft"]) < 1.0
    assert out["soft"][0].sum() == pytest.approx(100.0)


def test_lis_arc_reference_follows_any_turn():
    """A turn by a fraction of a sector moves the reference by as much: the descriptor barely
    changes (the paper's sector reference cannot follow it)."""
    rng = np.random.default_rng(5)
    n = 8
    cx, cy, r0, r1 = 300.0, 200.0, 40.0, 180.0
    lengths = np.full(40, 25)
    P = int(lengths.sum())
    r = rng.uniform(r0, r1, P)
    a = rng.uniform(0, 2 * math.pi, P)
    labels = rng.integers(0, 4, 40).astype(np.int8)
    labels[:3] = 1
    a[:75] = rng.normal(1.0, 0.03, 75)  # three vertical lines near 57 deg
    cfg = LisConfig(n=n, elevation_deg=BAND)
    paper = LisConfig(n=n, elevation_deg=BAND, reference_deg=0.0)

    def lis(shift, c):
        b = a + shift
        px = np.stack([cx + r * np.cos(b), cy + r * np.sin(b)], axis=1)
        return describe(
            line_set(np.ones((40, 3)), lengths, px, bearings=sphere(r, b, r0, r1)), labels, c
        )

    for turn_deg in (3.7, 5.6, 97.0):
        d0, d1 = lis(0.0, cfg), lis(math.radians(turn_deg), cfg)
        assert (d1.orientation_deg - d0.orientation_deg) % 360 == pytest.approx(turn_deg, abs=0.3)
        assert l1(d0, d1) < 0.25 * l1(lis(0.0, paper), lis(math.radians(turn_deg), paper)) + 2.0
    assert l1(lis(0.0, cfg), lis(math.radians(5.6), cfg)) < 3.0  # of 200: a few boundary pixels


def test_lis_rotation_reference_undoes_a_sector_rotation():
    rng = np.random.default_rng(7)
    n = 4
    cx, cy, r0, r1 = 300.0, 200.0, 40.0, 180.0
    lengths = np.full(20, 25)
    P = int(lengths.sum())
    r = rng.uniform(r0, r1, P)
    a = rng.uniform(0, 2 * math.pi, P)
    labels = rng.integers(0, 4, 20).astype(np.int8)
    labels[0] = 1
    a[:25] = 0.3  # one strong vertical line: a clear reference sector
    cfg = LisConfig(n=n, elevation_deg=BAND, reference_deg=0.0)

    def lis(shift):
        b = a + shift
        px = np.stack([cx + r * np.cos(b), cy + r * np.sin(b)], axis=1)
        return describe(
            line_set(np.ones((20, 3)), lengths, px, bearings=sphere(r, b, r0, r1)), labels, cfg
        )

    d0 = lis(0.0)
    sector = 2 * math.pi / (4 * n)
    d3 = lis(3 * sector)
    assert l1(d0, d3) == pytest.approx(0.0, abs=1e-9)
    assert (d3.orientation_deg - d0.orientation_deg) % 360 == pytest.approx(3 * 360 / (4 * n))
    assert l1(d0, lis(0.5 * sector)) > 0  # a half-sector turn is not exactly undone


def test_lis_config_and_l1_errors():
    with pytest.raises(ValueError, match="n must be"):
        LisConfig(n=0)
    with pytest.raises(ValueError, match="lo < hi"):
        LisConfig(elevation_deg=(10.0, 5.0))
    with pytest.raises(ValueError, match="expected \\(lo, hi\\)"):
        LisConfig(elevation_deg=(1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="reference_deg"):
        LisConfig(reference_deg=-1.0)
    with pytest.raises(ValueError, match="different sizes"):
        l1(np.zeros(48), np.zeros(192))
    assert l1(np.ones(4), np.zeros(4)) == 4.0
    empty = line_set(np.zeros((0, 3)) + 1, [])
    d = describe(empty, np.zeros(0, np.int8), LisConfig(n=2))
    assert d.values.shape == (48,) and not d.values.any()


# ---------------------------------------------------------------- the Manhattan reference
def _vps(azimuth_deg):
    """Vanishing points of a level camera (z down) whose room's walls run at ``azimuth_deg``."""
    from pipeline.vanishing import VanishingPoints

    a = math.radians(azimuth_deg)
    h = np.array([[math.cos(a), math.sin(a), 0.0], [-math.sin(a), math.cos(a), 0.0]])
    return VanishingPoints(np.array([0.0, 0.0, 1.0]), h)


@pytest.mark.parametrize("turn_deg", [0.0, 7.3, 44.9, 45.1, 90.0, 133.0, 271.4])
def test_manhattan_reference_follows_a_turn_and_the_quadrants_undo_it(turn_deg):
    """A turn of the room (its lines' pixels and its VPs) moves the reference by the turn modulo
    90 degrees, and the quadrant distance undoes it: the same histograms, whichever quadrant
    comes first (a stable quadrant cannot be chosen; none is)."""
    from pipeline.lis import distance, manhattan_angle, quadrant_shifts

    rng = np.random.default_rng(3)
    n = 4
    cx, cy, r0, r1 = 300.0, 200.0, 40.0, 180.0
    lengths = np.full(40, 25)
    P = int(lengths.sum())
    r = rng.uniform(r0 + 1, r1 - 1, P)
    a = rng.uniform(0, 2 * math.pi, P)
    labels = rng.integers(0, 4, 40).astype(np.int8)
    cfg = LisConfig(n=n, elevation_deg=BAND)
    # each horizontal line's plane holds its VP's direction (the room's walls at 20 degrees)
    h = _vps(20.0).horizontal
    w = rng.normal(size=(40, 3))
    normals0 = np.where((labels == 2)[:, None], np.cross(h[0], w), w)
    normals0 = np.where((labels == 3)[:, None], np.cross(h[1], w), normals0)

    def lis(turn):
        b = a + math.radians(turn)
        px = np.stack([cx + r * np.cos(b), cy + r * np.sin(b)], axis=1)
        c, s_ = math.cos(math.radians(turn)), math.sin(math.radians(turn))
        Rz = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
        ls = line_set(normals0 @ Rz.T, lengths, px, bearings=sphere(r, b, r0, r1))
        return ls, describe(ls, labels, cfg, _vps(20.0 + turn))

    ls0, d0 = lis(0.0)
    ls1, d1 = lis(turn_deg)
    assert d0.orientation_deg == pytest.approx(20.0, abs=1e-9)
    assert manhattan_angle(_vps(20.0 + turn_deg), ls1, labels) == pytest.approx(
        math.radians((20.0 + turn_deg) % 90.0), abs=1e-9
    )
    # only the lines inside the band count: a line outside it does not move the reference
    odd = np.flatnonzero(labels == 2)[0]
    tilted = ls1.normals.copy()
    tilted[odd] = np.cross(tilted[odd], [0.3, 0.1, 0.0]) + tilted[odd]
    ls2 = dataclasses.replace(ls1, normals=tilted / np.linalg.norm(tilted, axis=1, keepdims=True))
    inside = np.ones(len(ls2.bearings), bool)
    inside[ls2.offsets[odd] : ls2.offsets[odd + 1]] = False
    assert manhattan_angle(_vps(20.0 + turn_deg), ls2, labels, inside=inside) == pytest.approx(
        math.radians((20.0 + turn_deg) % 90.0), abs=1e-9
    )
    assert manhattan_angle(_vps(20.0 + turn_deg), ls2, labels) != pytest.approx(
        math.radians((20.0 + turn_deg) % 90.0), abs=1e-6
    )
    assert d1.orientation_deg == pytest.approx((20.0 + turn_deg) % 90.0, abs=1e-9)
    assert distance(d0, d1) == pytest.approx(0.0, abs=1e-9)
    # the plain L1 is 0 for d1 turned back by the k quadrants the turn moved its sectors by
    k = int(((turn_deg + 20.0) // 90) % 4)
    assert l1(d0, quadrant_shifts(d1.values, n)[k]) == pytest.approx(0.0, abs=1e-9)


def test_without_horizontal_vps_the_vertical_arc_is_the_reference():
    from pipeline.vanishing import VanishingPoints

    rng = np.random.default_rng(4)
    cx, cy, r0, r1 = 300.0, 200.0, 40.0, 180.0
    lengths = np.full(20, 25)
    P = int(lengths.sum())
    r = rng.uniform(r0 + 1, r1 - 1, P)
    a = rng.uniform(0, 2 * math.pi, P)
    labels = rng.integers(0, 4, 20).astype(np.int8)
    labels[0] = 1
    a[:25] = 1.0  # one strong vertical line at 57.3 deg
    px = np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], axis=1)
    ls = line_set(np.ones((20, 3)), lengths, px, bearings=sphere(r, a, r0, r1))
    cfg = LisConfig(n=4, elevation_deg=BAND)
    none = VanishingPoints(np.array([0.0, 0.0, 1.0]), np.full((2, 3), np.nan))
    with_none = describe(ls, labels, cfg, none)
    assert np.array_equal(with_none.values, describe(ls, labels, cfg).values)
    assert with_none.orientation_deg == pytest.approx(describe(ls, labels, cfg).orientation_deg)


def test_quadrant_distance_and_its_errors():
    from pipeline.lis import distance, distances, quadrant_shifts

    rng = np.random.default_rng(5)
    n = 2
    a, b = rng.random(descriptor_size(n)), rng.random(descriptor_size(n))
    turned = quadrant_shifts(b)
    assert turned.shape == (4, 48)
    # a quadrant turn rolls each histogram by n sectors of n rings
    grid = b.reshape(3, 4 * n, n)
    assert np.array_equal(turned[1].reshape(3, 4 * n, n), np.roll(grid, -n, axis=1))
    assert distance(a, turned[3]) == pytest.approx(distance(a, b))
    assert distance(b, turned[2]) == 0.0
    assert distance(a, b) == pytest.approx(min(l1(a, t) for t in turned))
    np.testing.assert_allclose(
        distances(a, np.stack([b, turned[1], a])), [distance(a, b)] * 2 + [0]
    )
    with pytest.raises(ValueError, match="12 n"):
        quadrant_shifts(np.zeros(50))
    with pytest.raises(ValueError, match="different sizes"):
        distance(np.zeros(48), np.zeros(192))


def test_manhattan_reference_is_about_the_vertical_vp_not_a_tilted_down():
    """Near-horizon lines (planes nearly horizontal) with a ``down`` 8 degrees off the room's
    vertical (the IMU's gravity of an accelerating head): about ``down`` each line's direction
    is off by about ``e / tan(elevation)``, about the frame's vertical VP exactly right, so the
    lines agree better about the VP and it gives the walls' azimuths about ``down`` exactly.
    With an exact ``down`` and a VP 8 degrees off, ``down`` is kept (docs/place.md)."""
    from pipeline.lis import VERTICAL_AGREE_DEG, manhattan_angle, sphere_axes
    from pipeline.vanishing import VanishingPoints

    rng = np.random.default_rng(5)
    vps = _vps(20.0)
    k = rng.integers(0, 2, 30)
    u = vps.horizontal[k]  # each line's direction
    w = np.cross([0.0, 0.0, 1.0], u)  # horizontal, across the line
    e = np.radians(rng.uniform(3.0, 15.0, 30) * rng.choice([-1.0, 1.0], 30))
    p = np.cos(e)[:, None] * w - np.sin(e)[:, None] * np.array([0.0, 0.0, 1.0])  # up is -z
    ls = line_set(np.cross(u, p), np.full(30, 20))
    labels = (2 + k).astype(np.int8)
    t = math.radians(8.0)
    down = np.array([0.0, math.sin(t), math.cos(t)])
    _, e1, e2 = sphere_axes(down)
    # the lines' own azimuths about ``down`` (the two families' differ from 90 by 0.3 degrees)
    z = np.sum(np.exp(4j * np.arctan2(u @ e2, u @ e1)))
    expect = (math.atan2(z.imag, z.real) / 4) % (math.pi / 2)
    assert manhattan_angle(vps, ls, labels, down) == pytest.approx(expect, abs=1e-9)
    # about ``down`` itself (a vertical VP that agrees with it) the reference is degrees off
    about_down = VanishingPoints(down, vps.horizontal)
    off = (manhattan_angle(about_down, ls, labels, down) - expect + math.pi / 4) % (math.pi / 2)
    assert abs(math.degrees(off - math.pi / 4)) > 3.0
    # an exact ``down`` and a vertical VP 8 degrees off: the lines agree better about down
    level = line_set(np.cross(u, p), np.full(30, 20))
    wrong = VanishingPoints(down, vps.horizontal)
    _, f1, f2 = sphere_axes([0.0, 0.0, 1.0])
    z = np.sum(np.exp(4j * np.arctan2(u @ f2, u @ f1)))
    assert manhattan_angle(wrong, level, labels, [0.0, 0.0, 1.0]) == pytest.approx(
        (math.atan2(z.imag, z.real) / 4) % (math.pi / 2), abs=1e-9
    )
    # a vertical VP within VERTICAL_AGREE_DEG of ``down`` does not replace it
    t2 = t - math.radians(0.5 * VERTICAL_AGREE_DEG)
    near = VanishingPoints(np.array([0.0, math.sin(t2), math.cos(t2)]), vps.horizontal)
    assert manhattan_angle(near, ls, labels, down) == manhattan_angle(about_down, ls, labels, down)
