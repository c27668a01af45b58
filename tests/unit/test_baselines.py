"""Gist and OmniGist baselines: against naive references built the slow way, sizes, invariances,
the real catadioptric image, bad input."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from hal.calibration import MirrorRing
from pipeline.baselines import gist, omnigist
from pipeline.baselines.gist import GistConfig
from pipeline.baselines.omnigist import OmniGistConfig


# ---------------------------------------------------------------- naive references
def _sym(i: int, n: int) -> int:
    """Index of a symmetric (edge-repeating) padding, as MATLAB padarray 'symmetric'."""
    period = 2 * n
    i %= period
    return i if i < n else period - 1 - i


def _dft_matrix(n: int, inverse: bool = False) -> np.ndarray:
    sign = 1.0 if inverse else -1.0
    k = np.arange(n)
    w = np.exp(sign * 2j * math.pi * np.outer(k, k) / n)
    return w / n if inverse else w


def _dft2(x, inverse=False):
    return _dft_matrix(x.shape[0], inverse) @ x @ _dft_matrix(x.shape[1], inverse).T


def _signed(k: int, n: int) -> int:
    return k if k < n / 2 else k - n


def naive_gabor(n: int, orientations) -> np.ndarray:
    """createGabor.m, one frequency at a time."""
    out = []
    for i, n_or in enumerate(orientations):
        b = 0.3 / 1.85**i
        c = 16.0 * n_or**2 / 32.0**2
        for j in range(n_or):
            g = np.empty((n, n))
            for r in range(n):
                for col in range(n):
                    fx, fy = _signed(col, n), _signed(r, n)
                    t = math.atan2(fy, fx) + math.pi * j / n_or
                    if t < -math.pi:
                        t += 2 * math.pi
                    if t > math.pi:
                        t -= 2 * math.pi
                    f = math.hypot(fx, fy)
                    radial = -10 * 0.35 * (f / n / b - 1) ** 2
                    g[r, col] = math.exp(radial - 2 * math.pi * c * t * t)
            out.append(g)
    return np.stack(out)


def naive_prefilter(img: np.ndarray, fc: float, pad: int) -> np.ndarray:
    h, w = img.shape
    x = np.log(img + 1.0)
    rows, cols = range(h + 2 * pad), range(w + 2 * pad)
    xp = np.array([[x[_sym(r - pad, h), _sym(c - pad, w)] for c in cols] for r in rows])
    hp, wp = xp.shape
    s1 = fc / math.sqrt(math.log(2))
    g = np.array(
        [
            [math.exp(-(_signed(c, wp) ** 2 + _signed(r, hp) ** 2) / s1**2) for c in range(wp)]
            for r in range(hp)
        ]
    )
    out = xp - _dft2(_dft2(xp) * g, inverse=True).real
    std = np.sqrt(np.abs(_dft2(_dft2(out**2) * g, inverse=True)))
    out = out / (0.2 + std)
    return out[pad : hp - pad, pad : wp - pad]


def naive_gist(img: np.ndarray, cfg: GistConfig) -> np.ndarray:
    """Prefilter, then each Gabor filter as a circular convolution in space with its impulse
    response, then block means by loops, stored filter-major, blocks column-major."""
    n = cfg.image_size
    x = naive_prefilter(img, cfg.prefilter_fc, cfg.prefilter_pad)
    values = []
    for g in naive_gabor(n, cfg.orientations):
        h = _dft2(g, inverse=True)  # impulse response, complex
        y = np.zeros((n, n), dtype=complex)
        for dr in range(n):
            for dc in range(n):
                y += h[dr, dc] * np.roll(np.roll(x, dr, axis=0), dc, axis=1)
        e = np.abs(y)
        edges = [int(v) for v in np.fix(np.linspace(0, n, cfg.blocks + 1))]
        for bc in range(cfg.blocks):
            for br in range(cfg.blocks):
                block = e[edges[br] : edges[br + 1], edges[bc] : edges[bc + 1]]
                values.append(block.sum() / block.size)
    return np.array(values)


# ---------------------------------------------------------------- Gist against the references
def test_gabor_bank_matches_the_formula_frequency_by_frequency():
    fast = gist.gabor_bank(16, (4, 2))
    np.testing.assert_allclose(fast, naive_gabor(16, (4, 2)), rtol=1e-12, atol=1e-15)


def test_prefilter_matches_the_slow_dft():
    img = np.random.default_rng(1).uniform(0, 255, (12, 12))
    slow = naive_prefilter(img, 4.0, 5)
    np.testing.assert_allclose(gist.prefilter(img, 4.0, 5), slow, atol=1e-10)


def test_gist_matches_the_spatial_convolution_reference():
    cfg = GistConfig(image_size=16, orientations=(4, 4, 2), blocks=4, prefilter_pad=3)
    img = np.random.default_rng(2).uniform(0, 255, (16, 16))
    fast = gist.gist_of_square(img, cfg)
    slow = naive_gist(img, cfg)
    assert fast.shape == (cfg.size,) == (10 * 16,)
    assert fast.dtype == np.float32
    np.testing.assert_allclose(fast, slow, rtol=2e-5, atol=1e-6)


def test_block_means_with_uneven_blocks():
    e = np.arange(7 * 10, dtype=float).reshape(7, 10)
    m = gist.block_means(e, 3)
    er, ec = [0, 2, 4, 7], [0, 3, 6, 10]
    for i in range(3):
        for j in range(3):
            assert m[i, j] == pytest.approx(e[er[i] : er[i + 1], ec[j] : ec[j + 1]].mean())


# ---------------------------------------------------------------- sizes
@pytest.mark.parametrize(
    ("cfg", "size"),
    [
        (GistConfig(), 512),  # 4 scales x 8 orientations x 4x4 (the paper's 920: lear colour 960)
        (GistConfig(orientations=(8, 8, 4)), 320),  # lear's default bank, gray
        (GistConfig(blocks=2), 128),
    ],
    ids=["default", "lear-884", "2x2"],
)
def test_gist_sizes(cfg, size):
    img = np.random.default_rng(3).integers(0, 256, (100, 140), dtype=np.uint8)
    d = gist.describe(img, cfg)
    assert cfg.size == size and d.shape == (size,) and d.dtype == np.float32
    assert np.isfinite(d).all() and (d >= 0).all()


def test_omnigist_size_and_layout():
    cfg = OmniGistConfig()
    assert cfg.size == 2048  # 4 sectors x 512 (the paper's 3480: 4 x 960 colour = 3840)
    img, ring = _square_scene(160)
    d = omnigist.describe(img, ring, cfg)
    assert d.shape == (2048,) and d.dtype == np.float32
    sectors = omnigist.sector_images(img, ring, cfg)
    np.testing.assert_allclose(d[512:1024], gist.gist_of_square(sectors[1], cfg.gist), rtol=1e-6)


# ---------------------------------------------------------------- what the filters respond to
@pytest.mark.parametrize("j", [0, 2, 5])
def test_a_grating_excites_its_scale_and_orientation(j):
    """A grating of 0.3 cycles/px (the finest scale's peak) whose frequency vector points at
    -pi j / 8 excites filter (scale 0, orientation j) most."""
    n = 128
    phi = -math.pi * j / 8
    rows, cols = np.mgrid[0:n, 0:n]
    img = 128 + 100 * np.cos(2 * math.pi * 0.3 * (math.cos(phi) * cols + math.sin(phi) * rows))
    d = gist.gist_of_square(img, GistConfig()).reshape(32, 16).mean(axis=1)
    assert int(np.argmax(d)) == j


def test_gist_ignores_a_global_gain_mostly():
    """log + whitening: halving the light changes Gist far less than another scene does."""
    rng = np.random.default_rng(4)
    a = cv2.GaussianBlur(rng.uniform(20, 235, (128, 128)), (0, 0), 2.0)
    b = cv2.GaussianBlur(rng.uniform(20, 235, (128, 128)), (0, 0), 2.0)
    ga, gb, gh = (gist.gist_of_square(x, GistConfig()) for x in (a, b, 0.5 * a))
    assert gist.distance(ga, gh) < 0.2 * gist.distance(ga, gb)


# ---------------------------------------------------------------- rotation about the mirror axis
def _square_scene(n: int, seed: int = 5):
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.uniform(0, 255, (n, n)), (0, 0), 1.5)
    for _ in range(12):  # some straight structure
        x0, y0, x1, y1 = (int(v) for v in rng.integers(0, n, 4))
        cv2.line(img, (x0, y0), (x1, y1), float(rng.integers(0, 256)), 2)
    img = np.clip(img, 0, 255).astype(np.uint8)
    ring = MirrorRing(center=((n - 1) / 2, (n - 1) / 2), radius=(0.15 * n, 0.48 * n))
    return img, ring


def test_omnigist_is_invariant_to_quarter_turns_and_gist_is_not():
    img, ring = _square_scene(160)
    turned = np.ascontiguousarray(np.rot90(img))  # 90 degrees about the exact centre
    a, b = (omnigist.describe(x, ring) for x in (img, turned))
    d, shift = omnigist.distances(a, b[None], return_shift=True)
    other = omnigist.describe(_square_scene(160, seed=6)[0], ring)
    assert d[0] < 1e-3 * omnigist.distance(a, other)
    assert shift[0] in (1, 3)
    ga, gb = (gist.describe(x, None, ring) for x in (img, turned))
    assert gist.distance(ga, gb) > 0.3 * gist.distance(ga, gist.describe(_square_scene(160, 6)[0]))


def test_omnigist_distances_match_a_loop():
    rng = np.random.default_rng(7)
    q = rng.random(4 * 6).astype(np.float32)
    train = rng.random((5, 24)).astype(np.float32)
    d, k = omnigist.distances(q, train, 4, return_shift=True)
    for n in range(5):
        seg = train[n].reshape(4, 6)
        per = [
            sum(np.linalg.norm(q[6 * i : 6 * i + 6] - seg[(i + s) % 4]) for i in range(4))
            for s in range(4)
        ]
        assert d[n] == pytest.approx(min(per), rel=1e-5)
        assert k[n] == int(np.argmin(per))


def test_gist_distances_match_numpy():
    rng = np.random.default_rng(8)
    q, t = rng.random(10), rng.random((4, 10))
    np.testing.assert_allclose(gist.distances(q, t), np.linalg.norm(t - q, axis=1), rtol=1e-5)


# ---------------------------------------------------------------- real catadioptric image
def test_real_catadioptric_image(shared_data):
    from hal.mirror_ring import estimate_mirror_ring, read_gray

    path = shared_data / "catadioptric" / "outdoor_catadioptric_1920x1080.jpg"
    img = read_gray(path)[80:, 310:1540]
    ring = estimate_mirror_ring(img)
    g = gist.describe(img, None, ring)
    o = omnigist.describe(img, ring)
    assert g.shape == (512,) and o.shape == (2048,)
    assert np.isfinite(g).all() and np.isfinite(o).all() and g.max() > 0 and o.max() > 0
    # the real image turned by 90 degrees about the mirror centre: OmniGist matches it shifted
    # by one sector, far closer than Gist does (relative to each descriptor's own scale)
    m = cv2.getRotationMatrix2D(tuple(float(c) for c in ring.center), 90.0, 1.0)
    turned = cv2.warpAffine(img, m, (img.shape[1], img.shape[0]), flags=cv2.INTER_LINEAR)
    d, k = omnigist.distances(o, omnigist.describe(turned, ring)[None], return_shift=True)
    assert k[0] in (1, 3)
    rel_omni = d[0] / np.linalg.norm(o.reshape(4, -1), axis=1).sum()
    rel_gist = gist.distance(g, gist.describe(turned, None, ring)) / np.linalg.norm(g)
    assert rel_omni < 0.5 * rel_gist


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("image", "message"),
    [
        (np.zeros((10, 10, 4), np.uint8), "gray or"),
        (np.zeros((0, 10), np.uint8), "gray or"),
        (np.full((10, 10), np.nan), "NaN"),
        (np.zeros((10, 10), bool), "uint8"),
    ],
    ids=["rgba", "empty", "nan", "bool"],
)
def test_bad_images_are_clear_errors(image, message):
    with pytest.raises(ValueError, match=message):
        gist.describe(image)


def test_omnigist_needs_a_mirror_ring():
    from sim.session import default_calibration

    calib = default_calibration("pinhole")
    with pytest.raises(ValueError, match="mirror ring"):
        omnigist.describe(np.zeros((480, 640), np.uint8), calib)
    d = omnigist.describe(np.zeros((480, 640), np.uint8), default_calibration("omni"))
    assert d.shape == (2048,)


@pytest.mark.parametrize(
    "kwargs", [{"image_size": 4}, {"orientations": ()}, {"orientations": (8, 0)}, {"blocks": 0}]
)
def test_bad_configs(kwargs):
    with pytest.raises(ValueError, match="gist"):
        GistConfig(**kwargs)
    with pytest.raises(ValueError, match="sectors"):
        OmniGistConfig(sectors=0)


# ---------------------------------------------------------------- describers for the registry
def test_describers_follow_the_registry_contract():
    from pipeline.lines import BearingTable
    from sim.session import default_calibration

    calib = default_calibration("omni", (160, 120))
    table = BearingTable.from_calibration(calib)
    img = np.random.default_rng(9).integers(0, 256, (120, 160), dtype=np.uint8)
    for cls, name, metric, size in (
        (gist.GistDescriber, "gist", "l2", 512),
        (omnigist.OmniGistDescriber, "omnigist", "sector-l2", 2048),
    ):
        d = cls(table, 8)
        assert (d.name, d.metric, d.size, d.n) == (name, metric, size, 8)
        out = d.describe(img, gravity_cam=np.array([0.0, 0.0, -1.0]))
        assert out.values.shape == (size,) and out.values.dtype == np.float64
        assert out.orientation_deg is None
    np.testing.assert_allclose(
        gist.GistDescriber(table).describe(img).values, gist.describe(img, None, calib.mirror)
    )
    pinhole = BearingTable.from_calibration(default_calibration("pinhole", (160, 120)))
    with pytest.raises(ValueError, match="mirror ring"):
        omnigist.OmniGistDescriber(pinhole)
    assert gist.GistDescriber(pinhole).describe(img).values.shape == (512,)


def test_omnigist_nearest_has_the_kernel_signature():
    rng = np.random.default_rng(10)
    train = rng.random((6, 8)).astype(np.float32)
    q = train[3][[2, 3, 4, 5, 6, 7, 0, 1]]  # train row 3 turned by one sector
    i, d = omnigist.nearest(train, q)
    assert i == 3 and d == pytest.approx(0.0, abs=1e-6)
