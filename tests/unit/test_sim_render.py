"""The renderer: range truth against the camera model, GT lines on image edges, the mirror ring,
pinhole and omni, determinism, visits, noise, motion blur."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from sim.generate import generate_building
from sim.geometry import EYE_HEIGHT, WALL
from sim.render import LookConfig, Renderer
from sim.routes import plan_route
from sim.session import default_calibration

# camera z axis world-down, image up = world north
R_DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


def _yaw(R: np.ndarray, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ R


@pytest.fixture(scope="module")
def building():
    return generate_building(1)


#: the scene alone: no rig parts in view (the geometry tests compare pixels with the building)
SCENE_ONLY = LookConfig(rod_azimuth=None, helmet_width=0.0, helmet_extra=0.0)


@pytest.fixture(scope="module")
def omni(building):
    return Renderer(building, default_calibration("omni"))


@pytest.fixture(scope="module")
def scene_only(building):
    return Renderer(building, default_calibration("omni"), people=False, look=SCENE_ONLY)


@pytest.fixture(scope="module")
def corridor_pose(building):
    seg = next(s for s in building.spaces if s.category == "corridor" and s.storey == 0)
    x0, y0, x1, y1 = seg.bbox
    t = np.array([x0 + 0.6 * (x1 - x0), 0.5 * (y0 + y1), EYE_HEIGHT])
    return _yaw(R_DOWN, 0.3), t, seg


def _hidden_by_clutter(clutter, t: np.ndarray, p: np.ndarray) -> bool:
    """True if the sight line from ``t`` to ``p`` passes through a clutter object (1 cm steps)."""
    q = t + np.linspace(0.0, 0.995, int(np.linalg.norm(p - t) / 0.01) + 2)[:, None] * (p - t)
    for c in clutter:
        z_in = (q[:, 2] > c.z0) & (q[:, 2] < c.z1)
        if not z_in.any():
            continue
        d = q[z_in, :2] - c.center
        if c.shape == "cylinder":
            hit = np.hypot(d[:, 0], d[:, 1]) < c.half[0]
        else:
            cs, sn = np.cos(c.yaw), np.sin(c.yaw)
            hit = (np.abs(d[:, 0] * cs + d[:, 1] * sn) < c.half[0]) & (
                np.abs(-d[:, 0] * sn + d[:, 1] * cs) < c.half[1]
            )
        if hit.any():
            return True
    return False


def test_projected_points_land_on_pixels_with_their_range(building, scene_only, corridor_pose):
    R, t, seg = corridor_pose
    res = scene_only.render(R, t, lines=False)
    model = scene_only.model
    x0, y0, x1, y1 = seg.bbox
    rng = np.random.default_rng(1)
    # points on the corridor floor and on its south wall (where the wall is solid)
    pts = []
    for _ in range(400):
        x = rng.uniform(t[0] - 6.0, t[0] + 6.0)
        if rng.random() < 0.5:
            pts.append([x, rng.uniform(y0 + 0.05, y1 - 0.05), 0.0])
        else:
            r_, c_ = building.grid.cell_of(x, y0 - WALL / 2)
            if building.grid.floor[0, r_, c_] > 100:  # solid wall there, not a door
                pts.append([x, y0, rng.uniform(0.3, 2.2)])
    # a point behind clutter (a bin, a bench along the wall) is seen as the clutter: skip it
    near = [c for c in building.clutter if c.storey == 0 and abs(c.center[0] - t[0]) < 7.0]
    pts = np.array([p for p in pts if not _hidden_by_clutter(near, t, np.array(p))])
    pix, valid = model.project((pts - t) @ R)
    assert valid.sum() > 150
    u = np.rint(pix[valid, 0]).astype(int)
    v = np.rint(pix[valid, 1]).astype(int)
    d = np.linalg.norm(pts[valid] - t, axis=1)
    got = res.range[v, u]
    inside = np.isfinite(got)  # points that fall inside the reflection disc have no range
    assert inside.sum() > 100
    err = np.abs(got[inside] - d[inside])
    # pixel quantisation only (half a pixel of a grazing surface): a few per cent
    assert np.median(err / d[inside]) < 0.01
    assert np.mean(err < 0.03 * d[inside] + 0.02) > 0.95


def test_range_pixels_lift_to_the_geometry(building, omni, corridor_pose):
    """The 3D point of every floor pixel (range * bearing) lies on the floor plane."""
    R, t, seg = corridor_pose
    res = omni.render(R, t, lines=False)
    bear = omni._bearings
    p = t + (bear * res.range[..., None]) @ R.T
    x0, y0, x1, y1 = seg.bbox
    on_floor = (np.abs(p[..., 2]) < 0.02) & (p[..., 1] > y0 + 0.1) & (p[..., 1] < y1 - 0.1)
    assert on_floor.sum() > 2000
    np.testing.assert_allclose(p[on_floor][:, 2], 0.0, atol=0.02)


def test_gt_lines_lie_on_strong_edges(omni, corridor_pose, building):
    ratios = []
    for R, t in [
        corridor_pose[:2],
        (R_DOWN, plan_route(building, 0)[0].position + [0.0, 0.0, EYE_HEIGHT]),
    ]:
        res = omni.render(R, t)
        assert len(res.lines) > 20
        img = res.image.astype(np.float32)
        gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3)
        gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3)
        mag = cv2.dilate(np.hypot(gx, gy), np.ones((3, 3), np.uint8))  # edge within 1 px
        ring = omni._traced
        med = np.median(mag[ring])
        for ln in res.lines:
            assert ln.direction_class in ("vertical", "horizontal1", "horizontal2", "other")
            assert ln.pixels.ndim == 2 and ln.pixels.shape[1] == 2
            ratios.append(np.median(mag[ln.pixels[:, 1], ln.pixels[:, 0]]) / med)
        classes = {ln.direction_class for ln in res.lines}
        assert {"vertical", "horizontal1", "horizontal2"} <= classes
    ratios = np.array(ratios)
    assert np.median(ratios) > 3.0
    assert np.mean(ratios > 1.5) > 0.8


def test_gt_lines_direction_classes_match_3d(omni, corridor_pose):
    res = omni.render(*corridor_pose[:2])
    axis = {"vertical": 2, "horizontal1": 0, "horizontal2": 1}
    for ln in res.lines:
        d = ln.p1 - ln.p0
        n = np.linalg.norm(d)
        if n < 1e-6 or ln.direction_class == "other":
            continue
        assert abs(d[axis[ln.direction_class]]) / n > 0.999


def test_floor_polygon_contains_the_camera(omni, building):
    from sim.geometry import _point_in_polygon

    for w in plan_route(building, 2)[::7]:
        t = w.position + [0.0, 0.0, EYE_HEIGHT]
        res = omni.render(R_DOWN, t, lines=False)
        assert res.floor_polygon.shape[1] == 2 and len(res.floor_polygon) >= 4
        assert _point_in_polygon(res.floor_polygon, t[0], t[1])
        assert res.place == building.place_at(t)


def test_mirror_ring_and_reflection_disc(omni, corridor_pose):
    res = omni.render(
        *corridor_pose[:2], noise_sigma=25.0, rng=np.random.default_rng(0), lines=False
    )
    cx, cy, rmin, rmax = omni.ring
    h, w = res.image.shape
    vv, uu = np.mgrid[0:h, 0:w]
    rr = np.hypot(uu - cx, vv - cy)
    outside = rr > rmax
    # the camera housing: dark, uneven (not a flat black), no ray; the rim is soft: a few
    # pixels of transition, not a 1-px step
    housing = rr > rmax * 1.05
    assert outside.any() and 15 < res.image[housing].mean() < 70
    assert res.image[housing].std() > 3.0
    clean_img = omni.render(*corridor_pose[:2], lines=False, sensor_noise=False).image
    prof = [
        clean_img[(rr > rmax + d - 0.5) & (rr <= rmax + d + 0.5)].mean() for d in (-1, 0, 1, 2, 3)
    ]
    assert np.all(np.abs(np.diff(prof)) < 0.8 * abs(prof[0] - prof[-1]) + 1.0), prof
    assert np.all(np.isnan(res.range[outside]))
    disc = rr < rmin - 2
    assert np.all(np.isnan(res.range[disc]))
    clean = omni.render(*corridor_pose[:2], lines=False).image
    assert clean[disc].mean() < 70 and clean[disc].std() > 3  # dark, but textured
    ring = (rr > rmin + 2) & (rr < rmax - 2)
    assert np.isfinite(res.range[ring]).mean() > 0.99
    assert res.image.dtype == np.uint8 and res.image.flags.c_contiguous


def test_pinhole_renders(building, corridor_pose):
    r = Renderer(building, default_calibration("pinhole", (320, 240)))
    R, t, _ = corridor_pose
    # pinhole looking along the corridor: camera z = world x, camera y = world -z
    R_pin = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    res = r.render(R_pin, t)
    assert res.image.shape == (240, 320)
    assert np.isfinite(res.range).all()
    assert res.image.std() > 10
    assert len(res.lines) > 5


def test_render_is_deterministic_and_visits_differ(building, omni, corridor_pose):
    R, t, _ = corridor_pose
    a = omni.render(R, t, lines=False)
    b = omni.render(R, t, lines=False)
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.range, b.range)
    other = Renderer(building, default_calibration("omni"), visit=1).render(R, t, lines=False)
    # the same layout: without the people (others on another visit) the same range map
    empty = [
        Renderer(building, default_calibration("omni"), visit=v, people=False).render(
            R, t, lines=False
        )
        for v in (0, 1)
    ]
    np.testing.assert_array_equal(empty[0].range, empty[1].range)
    for res in (a, other):  # people only ever bring the range nearer
        assert not np.any(np.nan_to_num(res.range - empty[0].range) > 1e-4)
    assert np.mean(np.abs(a.image.astype(int) - other.image.astype(int))) > 3.0
    b2 = generate_building(2)
    r2 = Renderer(b2, default_calibration("omni"))
    seg = next(s for s in b2.spaces if s.category == "corridor")
    x0, y0, x1, y1 = seg.bbox
    img2 = r2.render(
        R, np.array([x0 + 0.6 * (x1 - x0), (y0 + y1) / 2, EYE_HEIGHT]), lines=False
    ).image
    assert np.mean(np.abs(a.image.astype(int) - img2.astype(int))) > 3.0


def test_noise_exposure_and_blur(omni, corridor_pose):
    R, t, _ = corridor_pose
    clean = omni.render(R, t, lines=False).image.astype(np.float64)
    noisy = omni.render(
        R, t, noise_sigma=25.0, rng=np.random.default_rng(3), lines=False
    ).image.astype(np.float64)
    ring = omni._traced & (clean > 60) & (clean < 190)  # away from clipping
    assert 22.0 < np.std(noisy[ring] - clean[ring]) < 27.0
    dark = omni.render(R, t, exposure=0.5, lines=False).image.astype(np.float64)
    assert dark[omni._traced].mean() < 0.85 * clean[omni._traced].mean()
    # the blur acts on the optics' image; the sensor's grain comes after it, so compare without
    sharp = omni.render(R, t, lines=False, sensor_noise=False).image.astype(np.float64)
    blurred = omni.render(R, t, blur=2.0, lines=False, sensor_noise=False).image.astype(np.float64)
    lap = lambda im: np.abs(cv2.Laplacian(im, cv2.CV_64F))[omni._traced].mean()  # noqa: E731
    assert lap(blurred) < 0.7 * lap(sharp)


@pytest.mark.parametrize(
    "path",
    [
        (0.0, np.radians(5.0)),  # a head turn: 150 deg/s over 33 ms
        (0.05, 0.0),  # a stride sideways: 1.5 m/s over 33 ms, the parallax of near walls
    ],
    ids=["turn", "walk"],
)
def test_motion_blur_is_the_light_integrated_along_the_path(scene_only, corridor_pose, path):
    """The one-trace blur against its definition, in linear light: the mean of 32 frames
    traced along the path. Where the motion changes the frame (the sharp frame is off that
    mean by more than 2 % of the median light), the blurred one is off by less than a third
    of what the sharp one is."""
    from sim.motion_blur import smear

    R, t, _ = corridor_pose
    shift, turn = path

    def pose(s):  # s in -0.5..0.5 over the exposure
        return _yaw(R, s * turn), t + np.array([s * shift, 0.0, 0.0])

    r = scene_only
    h, w = r.size[1], r.size[0]
    truth = np.mean([r._light(*pose(s))[0] for s in np.linspace(-0.5, 0.5, 32)], axis=0)
    sharp, ranges = r._light(R, t)
    blurred = smear(
        sharp.reshape(h, w), r._pix, r._bear, ranges[r._pix], (R, t), pose(-0.5), pose(0.5), r.model
    ).reshape(-1)
    ring = r._pix
    tol = 0.02 * float(np.median(truth[ring]))
    moved = ring[np.abs(sharp - truth)[ring] > tol]
    assert moved.size > 2000  # the motion is big enough to matter
    off_sharp = np.median(np.abs(sharp - truth)[moved])
    off_blur = np.median(np.abs(blurred - truth)[moved])
    assert off_blur < off_sharp / 3, (off_blur, off_sharp)
    untraced = np.setdiff1d(np.arange(h * w), ring)
    np.testing.assert_array_equal(blurred[untraced], sharp[untraced])  # no light added


def test_a_sim_camera_with_an_exposure_reports_it_and_blurs_only_a_moving_head():
    from hal.camera import open_camera

    uri = "sim:?building=1&walk=route&frames=30&fps=10&rate=0"
    differ = []
    with open_camera(uri) as sharp, open_camera(uri + "&exposure=0.033") as blurred:
        for _ in range(30):
            a, b = sharp.read(5.0), blurred.read(5.0)
            assert a.exposure_s == 0.0 and b.exposure_s == 0.033  # what the camera reports
            assert (a.seq, a.t_device_ns) == (b.seq, b.t_device_ns)
            differ.append(np.abs(a.image.astype(int) - b.image).mean())
    assert differ[0] == 0.0  # the walk starts at rest: under a pixel of motion, as sharp
    assert max(differ) > 0.5  # walking and turning: blurred


def test_from_bearings_without_a_model(building, omni, corridor_pose):
    R, t, _ = corridor_pose
    r = Renderer.from_bearings(building, omni._bearings, ring=omni.ring)
    a = r.render(R, t)
    b = omni.render(R, t, lines=False)
    np.testing.assert_array_equal(a.image, b.image)
    assert a.lines == []
    with pytest.raises(ValueError, match="R_wc"):
        omni.render(np.eye(2), t)


def test_camera_inside_a_wall_or_outside_sees_nothing_negative(scene_only):
    inside = scene_only.render(R_DOWN, np.array([-0.1, 3.0, EYE_HEIGHT]), lines=False)
    ring = scene_only._traced
    assert np.all(inside.range[ring] == 0.0)
    away = scene_only.render(R_DOWN, np.array([-500.0, 0.0, EYE_HEIGHT]), lines=False)
    assert np.all(np.isinf(away.range[ring]))  # outside the building's grid: sky only
    assert away.floor_polygon.shape == (0, 2)


def test_materials_follow_building_and_visit(building):
    from sim import kernels as kern
    from sim import textures

    a0 = textures.space_materials(building, 0)
    np.testing.assert_array_equal(a0, textures.space_materials(building, 0))
    a1 = textures.space_materials(building, 1)
    rooms = [s.id for s in building.spaces if s.category == "room"]
    # paint, lamps and posters change between visits; floor coverings stay
    assert not np.allclose(a0[rooms, kern.S_WALL_ALB], a1[rooms, kern.S_WALL_ALB])
    assert not np.allclose(a0[rooms, kern.S_LAMP_I], a1[rooms, kern.S_LAMP_I])
    np.testing.assert_array_equal(a0[:, kern.S_FLOOR_TYPE], a1[:, kern.S_FLOOR_TYPE])
    types = lambda b: {  # noqa: E731
        s.name: m[kern.S_FLOOR_TYPE]
        for s, m in zip(b.spaces, textures.space_materials(b, 0), strict=True)
    }
    pal = [types(generate_building(seed)) for seed in (1, 2, 3, 4, 5, 6)]
    assert len({tuple(sorted(p.items())) for p in pal}) > 1  # buildings differ in coverings


#: bands (sim / real) of the look statistics of :func:`tools.sim_bench.realism_stats`, median over
#: frames of three buildings against the real indoor catadioptric image at the same pixels per
#: degree. Measured (``python -m tools.sim_bench --realism``): the flat renderer of before gave
#: spread 0.54, gradient median 0.39 and 90th percentile 0.28, local std 0.19, flat share 2.8;
#: the current one about 0.8-1.0 for all but the local std (0.6-0.9: the real lab is more
#: cluttered than the generated rooms).
REALISM_BANDS = {
    "spread_5_95": (0.67, 1.5),
    "grad_median": (0.67, 1.5),
    "grad_p90": (0.67, 1.5),
    "local_std_median": (0.5, 2.0),
    "flat_fraction": (0.5, 2.0),
}


def realism_ratios(renderer_of, seeds=(1, 2, 3), frames=6, *, real_dir):
    """(sim / real ratios with the sensor noise, gradient median without it / real)."""
    from tools.sim_bench import REALISM_KEYS, parse_crop, real_reference, realism_stats, route_poses

    calib = default_calibration("omni")
    ring = calib.mirror
    noisy, quiet = [], []
    for seed in seeds:
        b = generate_building(seed)
        r = renderer_of(b, calib)
        for R, t in route_poses(b, frames, "omni"):
            noisy.append(realism_stats(r.render(R, t, lines=False).image, ring.center, ring.radius))
            q = r.render(R, t, lines=False, sensor_noise=False).image
            quiet.append(realism_stats(q, ring.center, ring.radius))
    real_img, rc, rr = real_reference(
        str(real_dir / "indoor_lab_catadioptric_1920x1080.jpg"),
        str(real_dir / "indoor_lab_calib_results_ocamcalib.txt"),
        ring.radius[1],
        crop=parse_crop(":,300:1600"),  # the crop its calibration applies to
    )
    real = realism_stats(real_img, rc, rr)
    ratios = {k: float(np.median([s[k] for s in noisy])) / real[k] for k in REALISM_KEYS}
    texture = float(np.median([s["grad_median"] for s in quiet])) / real["grad_median"]
    return ratios, texture


def test_frames_look_like_the_real_catadioptric_image(shared_data):
    """The yardstick of issue 3: contrast, gradients (texture and edges), local contrast and
    the share of flat areas of simulated frames stay within REALISM_BANDS of the real image's,
    and the texture is in the scene, not only in the sensor noise."""
    ratios, texture = realism_ratios(Renderer, real_dir=shared_data / "catadioptric")
    for key, (lo, hi) in REALISM_BANDS.items():
        assert lo <= ratios[key] <= hi, (key, ratios)
    assert texture > 0.5, texture  # gradient median without the sensor noise


def test_sensor_noise_follows_the_signal_and_the_tone_curve(omni, corridor_pose):
    """Shot + read noise of a few gray levels in the mid-tones, almost none where the tone
    curve saturates (lamps, windows); without it the frame does not depend on the generator."""
    R, t, _ = corridor_pose
    a = omni.render(R, t, lines=False, rng=np.random.default_rng(1)).image.astype(np.float64)
    b = omni.render(R, t, lines=False, rng=np.random.default_rng(2)).image.astype(np.float64)
    q = omni.render(R, t, lines=False, sensor_noise=False, rng=np.random.default_rng(1)).image
    q2 = omni.render(R, t, lines=False, sensor_noise=False, rng=np.random.default_rng(2)).image
    np.testing.assert_array_equal(q, q2)
    d = (a - b) / np.sqrt(2.0)  # one frame's noise
    ring = omni._traced
    mid = ring & (q > 80) & (q < 160)
    sat = ring & (q == 255)
    assert mid.sum() > 5000 and sat.sum() > 50
    assert 1.0 < d[mid].std() < 4.0
    assert d[sat].std() < 0.3 * d[mid].std()


def test_tone_curve_is_monotonic_saturating_and_invertible():
    from sim.render import inverse_tone, tone_curve

    s = np.linspace(0.0, 16.0, 2001)
    y = tone_curve(s)
    assert y[0] == 0.0 and np.all(np.diff(y) >= 0.0)
    assert np.all(np.diff(y[y < 254.0]) > 0.0)  # strictly rising until it saturates
    assert y[-1] > 254.0 and tone_curve(np.array([0.3]))[0] < 160.0  # mid-tones stay mid
    g = np.array([5.0, 40.0, 128.0, 200.0, 250.0])
    np.testing.assert_allclose(tone_curve(inverse_tone(g)), g, atol=0.2)


def test_rig_parts_are_in_the_image_and_the_range_map(omni, scene_only, corridor_pose):
    """The mirror's support rod and the helmet's visor occlude the scene at fixed pixels, with
    their own (short) range; the rest of the frame is the scene's."""
    R, t, _ = corridor_pose
    a = omni.render(R, t, lines=False, sensor_noise=False)
    b = scene_only.render(R, t, lines=False, sensor_noise=False)
    look = omni.look
    rod = np.isclose(a.range, look.rod_range)
    visor = np.isclose(a.range, look.helmet_range)
    cx, cy, rmin, rmax = omni.ring
    assert rod.sum() > 0.02 * rmax * (rmax - rmin) * 0.8 and visor.sum() > 100
    vv, uu = np.nonzero(rod)
    ang = np.arctan2(vv - cy, uu - cx)
    assert np.all(np.abs(np.angle(np.exp(1j * (ang - look.rod_azimuth)))) < 0.1)
    # elsewhere people only: nothing is farther than the scene, the rig pixels are nearer
    assert not np.any(np.nan_to_num(a.range - b.range) > 1e-4)
    assert np.all(a.range[rod | visor] < b.range[rod | visor])
    # the same for any pose: the rig moves with the camera
    c = omni.render(_yaw(R, 1.0), t, lines=False, sensor_noise=False)
    np.testing.assert_array_equal(np.isclose(c.range, look.rod_range), rod)


def test_gt_lines_do_not_run_over_the_rig(omni, scene_only, corridor_pose):
    """The rig's pixels are not scene: a GT line behind the rod or the visor loses the pixels
    they cover (the visibility test allows one pixel of slack, at the parts' borders only)."""
    R, t, _ = corridor_pose
    a = omni.render(R, t, sensor_noise=False)
    b = scene_only.render(R, t, sensor_noise=False)
    look = omni.look
    rig = np.isclose(a.range, look.rod_range) | np.isclose(a.range, look.helmet_range)
    # rig pixels whose 3 x 3 neighbourhood is all rig: no line may have a pixel there
    core = cv2.erode(rig.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert core.sum() > 200
    on_core = [core[ln.pixels[:, 1], ln.pixels[:, 0]].sum() for ln in a.lines]
    assert sum(on_core) == 0
    crossed = sum(core[ln.pixels[:, 1], ln.pixels[:, 0]].sum() for ln in b.lines)
    assert crossed > 10  # without the rig, lines do run there
    assert sum(len(ln.pixels) for ln in a.lines) < sum(len(ln.pixels) for ln in b.lines)


def test_edges_are_antialiased(building, corridor_pose):
    """Edge pixels get the mean of several sub-pixel rays: intermediate gray levels on
    silhouettes, the rest of the frame unchanged."""
    R, t, _ = corridor_pose
    cal = default_calibration("omni")
    plain = {"rod_azimuth": None, "helmet_extra": 0.0, "glare": 0.0}
    aa = Renderer(building, cal, people=False, look=LookConfig(**plain))
    one = Renderer(building, cal, people=False, look=LookConfig(aa_samples=1, **plain))
    a = aa.render(R, t, lines=False, sensor_noise=False)
    b = one.render(R, t, lines=False, sensor_noise=False)
    np.testing.assert_array_equal(a.range, b.range)  # the range keeps the centre ray
    changed = a.image != b.image
    ring = aa._traced
    assert 0.005 < changed[ring].mean() < 0.3
    # a staircase edge has only the two sides' levels; antialiased, the total variation along
    # rows and columns drops (steps are split into smaller ones)
    tv = lambda im: np.abs(np.diff(im.astype(float), axis=1)).sum()  # noqa: E731
    assert tv(a.image) < tv(b.image)


def test_saturated_highlights_glare(building, corridor_pose):
    R, t, _ = corridor_pose
    cal = default_calibration("omni")
    glare = Renderer(building, cal, people=False)
    clear = Renderer(building, cal, people=False, look=LookConfig(glare=0.0))
    a = glare.render(R, t, lines=False, sensor_noise=False).image.astype(int)
    b = clear.render(R, t, lines=False, sensor_noise=False).image.astype(int)
    assert (b == 255).sum() > 50  # lamps and windows saturate
    # the halo brightens the surroundings of the highlights (the camera's sharpening may take
    # a level or two off right beside a brighter halo)
    assert (a > b).mean() > 0.01 and (a < b - 2).mean() < 0.001 and a.mean() > b.mean()
