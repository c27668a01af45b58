"""The front end: its tables, the one gravity estimate, the nominal down, the place-layout gate."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hal.calibration import Calibration, ImuExtrinsics
from hal.types import ImuSample
from pipeline.frontend import (
    G0,
    IMU_MISSING,
    FrontEnd,
    GravityEstimator,
)
from pipeline.geometry import exp_so3, nominal_down
from pipeline.layout import recover_layout
from pipeline.lines import BearingTable
from pipeline.lis import LisConfig
from pipeline.place import PlaceConfig
from pipeline.settings import StageSettings

#: the IMU's x forward, y left, z up in a camera frame whose z points down
R_CI = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def _still(
    t0_ns: int, n: int, up_imu=(0.0, 0.0, 1.0), extra=(0.0, 0.0, 0.0), rate_hz=200,
    gyro=(0.01, 0.0, 0.0),
):  # fmt: skip
    """``n`` IMU samples at rest (specific force g along ``up_imu``) plus ``extra`` m/s^2, the
    gyro reading ``gyro`` rad/s."""
    f = G0 * np.asarray(up_imu, float) / np.linalg.norm(up_imu) + np.asarray(extra, float)
    dt = int(1e9 / rate_hz)
    return [ImuSample(tuple(gyro), tuple(f), t0_ns + i * dt) for i in range(n)]


def omni(w=160, h=120, xi=0.9, imu=True) -> Calibration:
    from hal.calibration import MirrorRing

    return Calibration(
        "omni",
        (w, h),
        (w / 2, h / 2),
        focal=(w / 2, w / 2),
        xi=xi,
        mirror=MirrorRing((w / 2, h / 2), (h * 0.1, h * 0.48)),
        imu=ImuExtrinsics(R_CI.tolist(), (0.0, 0.0, 0.0)) if imu else None,
    )


def test_gravity_at_rest_is_the_imu_up_turned_into_the_camera():
    tilt = exp_so3(np.radians([10.0, -5.0, 0.0]))
    est = GravityEstimator(R_CI)
    up = tilt @ [0.0, 0.0, 1.0]
    est.feed_imu(_still(0, 100, up))
    g = est.feed_camera(int(0.5e9))
    assert g is not None and g.samples == 49  # (0.25, 0.5] s at 200 Hz: 0.255 ... 0.495 s
    assert g.norm == pytest.approx(G0)
    assert np.allclose(g.down, -(R_CI @ up), atol=1e-12)
    # untilted: the camera's +z (it looks down at its mirror)
    est.feed_imu(_still(int(0.5e9) + 5_000_000, 100))
    assert np.allclose(est.feed_camera(int(1.0e9)).down, [0.0, 0.0, 1.0], atol=1e-12)


def test_gravity_refuses_an_accelerating_head_and_forgets_old_samples():
    est = GravityEstimator(R_CI)
    assert est.feed_camera(0) is None  # no sample yet
    est.feed_imu(_still(0, 50, extra=(0.0, 0.0, 1.5)))  # 15 % over g: not at rest
    assert est.feed_camera(int(0.25e9)) is None
    # samples of an earlier window are forgotten: a frame a second later has none
    assert est.feed_camera(int(1.3e9)) is None
    # samples after the frame do not count for it
    est.feed_imu(_still(int(1.4e9), 10))
    assert est.feed_camera(int(1.35e9)) is None
    assert est.feed_camera(int(1.5e9)) is not None
    with pytest.raises(ValueError, match="rotation"):
        GravityEstimator(np.eye(3) * 2)


def test_nominal_down_is_one_definition_for_omni_with_xi_zero():
    """An ``omni`` calibration with xi = 0 is a camera under its mirror: +z for every stage
    (the odometry's first down used to be +y there, from the projection's xi)."""
    for xi in (0.0, 0.9):
        c = omni(xi=xi, imu=False)
        fe = FrontEnd(c)
        assert np.array_equal(fe.camera.down, [0.0, 0.0, 1.0])
        assert np.array_equal(fe.camera.table.upright, fe.camera.down)  # place's prior
        image = np.zeros((120, 160), np.uint8)
        fe.odometry(fe.prepare(image, 1_000_000_000))
        assert np.array_equal(fe.tracker.down_world, fe.camera.down)
    pinhole = Calibration("pinhole", (160, 120), (80, 60), focal=(100.0, 100.0))
    fe = FrontEnd(pinhole)
    assert np.array_equal(fe.camera.down, [0.0, 1.0, 0.0]) and fe.camera.mask is None
    assert np.array_equal(BearingTable.from_calibration(pinhole).upright, [0.0, 1.0, 0.0])
    with pytest.raises(ValueError, match="expected one of"):
        nominal_down("fisheye")


def test_without_imu_extrinsics_the_imu_is_not_used_and_it_is_said():
    fe = FrontEnd(omni(imu=False))
    assert fe.imu_missing == IMU_MISSING and fe.gravity is None
    fi = fe.prepare(np.zeros((120, 160), np.uint8), 1_000_000_000, _still(0, 40))
    assert fi.gyro is None and fi.gravity is None
    # with extrinsics: the gyro rows of the frame's samples, its gravity
    fe = FrontEnd(omni())
    assert fe.imu_missing is None
    samples = _still(800_000_000, 40)
    fi = fe.prepare(np.zeros((120, 160), np.uint8), 1_000_000_000, samples, seq=3)
    assert fi.gyro.shape == (40, 4) and fi.gyro[0, 0] == 800_000_000 and fi.seq == 3
    assert np.allclose(fi.gravity.down, [0.0, 0.0, 1.0])
    # vision only on request, though the calibration has them
    fe = FrontEnd(omni(), use_imu=False)
    assert fe.imu_missing is None and fe.gravity is None and fe.R_cam_imu is None


#: the place settings of :func:`_place_model`'s models (the front end is given them)
SETTINGS = StageSettings(place=PlaceConfig(lis=LisConfig(n=2, elevation_deg=None)))


def _place_model(c, images, names):
    """A LIS model of ``c``'s frames binned over its own field of view (this camera looks down:
    it does not see the default horizon band), as ``elevation_deg = ""`` makes one
    (:data:`SETTINGS`)."""
    from pipeline.place import PlaceModel

    d = SETTINGS.place.describer(BearingTable.from_calibration(c))
    return PlaceModel.from_describer(d, np.stack([d.describe(i).values for i in images]), names, c)


def _boxes(seed: int, grey: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = np.full((120, 160), 30, np.uint8)
    for _ in range(8):
        x0, y0 = rng.integers(20, 120), rng.integers(15, 90)
        img[y0 : y0 + rng.integers(8, 30), x0 : x0 + rng.integers(8, 30)] = grey
    return img


def test_layout_runs_only_when_the_announced_place_changes():
    c = omni(imu=False)
    a, b = _boxes(1, 200), _boxes(2, 120)
    ticks = iter(range(10_000))
    fe = FrontEnd(c, SETTINGS, _place_model(c, [a, b], ["room", "corridor"]))
    fe._clock = lambda: next(ticks) * 0.01
    out = []
    # 1 s of "room", then 3 s of "corridor" (the filter's dwell needs a few frames), 10 fps
    for k, img in enumerate([a] * 10 + [b] * 30):
        out.append(fe.step(img, 1_000_000_000 + k * 100_000_000, seq=k))
    changed = [k for k, o in enumerate(out) if o.place.changed]
    assert changed and changed[0] == 0 and out[0].place.previous is None
    assert [o.layout is not None for o in out] == [o.place.changed for o in out]
    assert fe.layout_stats.runs == len(changed) and fe.layout_stats.frames == len(out)
    assert fe.layout_stats.median_ms > 0
    # the announced places alternate: no change to the place already announced
    cats = [out[k].place.category for k in changed]
    assert all(x != y for x, y in zip(cats, cats[1:], strict=False))
    # the layout is the one of that frame's lines with the nominal down and the settings' height
    k = changed[-1]
    r = out[k].place.result
    again = recover_layout(r.lines, r.labels, r.vps, 1.75, down_cam=[0, 0, 1], model="omni")
    assert again.to_dict()["reason"] == out[k].layout.to_dict()["reason"]


def test_a_place_change_blurred_by_a_turning_head_is_laid_out_on_its_first_sharp_frame():
    """The gyro's speed times the exposure is the blur: a change's frame turned at 2 rad/s
    (3.8 deg in 33 ms) is not laid out, the first frame under 1.26 deg is, as the change's;
    with no exposure nothing waits. The camera's own exposure, when it gives one, is the one
    used (5 ms: 0.57 deg, sharp), else the one assumed."""
    from pipeline.layout_fusion import FusionConfig

    c = omni()
    a, b = _boxes(1, 200), _boxes(2, 120)
    model = _place_model(c, [a, b], ["room", "corridor"])
    images = [a] * 10 + [b] * 30
    times = [1_000_000_000 + k * 100_000_000 for k in range(len(images))]
    rates = [0.0] * 40
    first = FrontEnd(c, SETTINGS, model)
    changes = [
        k
        for k, t in enumerate(times)
        if first.step(images[k], t, _still(t - 95_000_000, 20, gyro=(0, 0, 0)), k).place.changed
    ]
    assert changes[0] == 0 and len(changes) >= 2
    k = changes[1]  # the corridor's change: the head turns on it and the two frames after
    rates[k : k + 3] = [2.0, 2.0, 0.6]  # 0.6 rad/s: 1.13 deg, sharp enough
    # (assumed, the camera's, frames waited)
    for assumed, reported, wait in (
        (0.033, None, 2),
        (0.0, None, 0),
        (0.033, 0.005, 0),
        (0.0, 0.033, 2),
    ):
        settings = replace(SETTINGS, layout_fusion=FusionConfig(exposure_s=assumed))
        exposure = assumed if reported is None else reported
        fe = FrontEnd(c, settings, model)
        out = []
        for j, (img, t) in enumerate(zip(images, times, strict=True)):
            imu = _still(t - 95_000_000, 20, gyro=(0, 0, rates[j]))
            o = fe.step(img, t, imu, j, exposure_s=reported)
            out.append((o, fe.layout_refined))
        assert out[k][0].place.changed
        laid = [j for j, (o, _) in enumerate(out) if o.layout is not None]
        assert k + wait in laid and not set(range(k, k + wait)) & set(laid)
        assert out[k + wait][1] is False  # the change's layout, not a refinement
        assert fe.blur_deg(out[k][0].input) == pytest.approx(np.degrees(2.0) * exposure)
        assert fe.layout_stats.blurred == wait
        assert fe.layout_stats.runs == len(changes)


def test_a_place_model_of_another_calibration_is_refused_unless_they_share_enough_band():
    from pipeline.place import ModelError

    c = omni(imu=False)
    other = replace(c, size=(200, 150), center=(100.0, 75.0))
    model = _place_model(c, [_boxes(1, 200)], ["room"])
    # the other camera sees -73.7..-52.1 deg: of the model's two rings of -68.2..-25.6 it sees
    # the lower one (21 deg): classified on it
    fe = FrontEnd(other, SETTINGS, model)
    assert fe.recognizer.rings == (0, 1)
    frame = np.zeros((150, 200), np.uint8)
    frame[:, ::20] = 200  # bars: lines to classify
    assert fe.step(frame, 1_000_000_000, seq=0).place.result.label == "room"
    # a band of which it sees nothing
    high = replace(model, elevation_deg=(-45.0, -26.0))
    with pytest.raises(ModelError, match="this camera sees .* none of the band"):
        FrontEnd(other, SETTINGS, high)


def test_the_steps_give_the_same_results_when_a_scheduler_overlaps_them():
    """Frame k's place and layout after frame k+1's odometry (as the device's scheduler runs
    them on two threads): each step's state is its own, so the results are those of step()."""
    c = omni()
    a, b = _boxes(1, 200), _boxes(2, 120)
    model = _place_model(c, [a, b], ["room", "corridor"])
    images = [a] * 4 + [b] * 12 + [np.roll(b, 3, axis=1)] * 4
    times = [1_000_000_000 + k * 100_000_000 for k in range(len(images))]
    imus = [_still(t - 100_000_000 + 5_000_000, 20) for t in times]
    ordered = FrontEnd(c, SETTINGS, model)
    want = [ordered.step(images[k], times[k], imus[k], k) for k in range(len(images))]
    fe = FrontEnd(c, SETTINGS, model)
    inputs, poses, places, layouts = [], [], [], []
    for k in range(len(images) + 1):
        if k < len(images):
            inputs.append(fe.prepare(images[k], times[k], imus[k], k))
            poses.append(fe.odometry(inputs[k]))
        if k:  # the previous frame's place and layout, after this frame's odometry
            places.append(fe.place(inputs[k - 1]))
            layouts.append(fe.layout(inputs[k - 1], places[-1]))
    for w, fi, pose, place, layout in zip(want, inputs, poses, places, layouts, strict=True):
        assert np.array_equal(w.input.gravity.down, fi.gravity.down)
        assert np.array_equal(w.pose.pose, pose.pose)
        assert (w.place.category, w.place.changed) == (place.category, place.changed)
        assert (w.layout is None) == (layout is None)
    assert fe.layout_stats.runs == ordered.layout_stats.runs >= 2


def test_the_imu_time_offset_moves_the_imu_stamps_onto_the_camera_time():
    """``[imu] time_offset_s`` (Kalibr's timeshift_cam_imu: IMU time = camera time + offset):
    a sample stamped t on the IMU's clock is at camera time t - offset, for the gyro rows the
    odometry integrates and for the gravity's window."""
    offset_s = 0.004
    calib = omni()
    shifted = replace(calib, imu=ImuExtrinsics(R_CI, (0.0, 0.0, 0.0), time_offset_s=offset_s))
    image = np.zeros((120, 160), np.uint8)
    # 10 samples stamped (IMU clock) 1.000 .. 1.045 s; the frame at camera time 1.043 s
    samples = _still(int(1.0e9), 10)
    fi0 = FrontEnd(calib).prepare(image, int(1.043e9), samples)
    fi = FrontEnd(shifted).prepare(image, int(1.043e9), samples)
    stamps = np.array([s.t_host_ns for s in samples], dtype=np.float64)
    assert np.array_equal(fi0.gyro[:, 0], stamps)
    assert np.array_equal(fi.gyro[:, 0], stamps - 4_000_000)
    # the sample stamped 1.045 s (IMU) was taken at 1.041 s (camera): before the frame
    assert fi0.gravity.samples == 9 and fi.gravity.samples == 10
    # a negative offset (the IMU's clock behind) moves them the other way
    late = replace(calib, imu=ImuExtrinsics(R_CI, (0.0, 0.0, 0.0), time_offset_s=-0.004))
    assert FrontEnd(late).prepare(image, int(1.043e9), samples).gravity.samples == 8
    # a reset (a new session on the same front end) keeps the offset
    fe = FrontEnd(shifted)
    fe.reset()
    assert fe.prepare(image, int(1.043e9), samples).gravity.samples == 10


@pytest.mark.parametrize("model", ["ds", "eucm", "kb"])
def test_the_wide_angle_models_run_through_the_front_end(model):
    """A ds, eucm or kb calibration builds the camera's tables (bearings, mask, nominal down)
    and runs the stages like an omni one."""
    from hal.calibration import MirrorRing

    params = {
        "ds": {"xi": -0.2, "alpha": 0.6},
        "eucm": {"alpha": 0.6, "beta": 1.1},
        "kb": {"distortion": (0.02, -0.01, 0.001, 0.0)},
    }[model]
    w, h = 160, 120
    calib = Calibration(
        model,
        (w, h),
        (w / 2, h / 2),
        focal=(w / 4, w / 4),
        mirror=MirrorRing((w / 2, h / 2), (h * 0.1, h * 0.48)),
        imu=ImuExtrinsics(R_CI, (0.0, 0.0, 0.0)),
        **params,
    )
    fe = FrontEnd(calib)
    assert fe.camera.kind == model
    assert np.array_equal(fe.camera.down, [0.0, 0.0, 1.0])
    assert fe.camera.mask is not None and fe.camera.mask.any()
    # every pixel of the ring has a ray (the table's ring margin aside)
    assert fe.camera.table.valid.sum() > 0.8 * fe.camera.mask.sum()
    rng = np.random.default_rng(1)
    image = (rng.random((h, w)) * 255).astype(np.uint8)
    out = fe.step(image, int(1e9), _still(int(0.8e9), 40))
    assert out.pose is not None and out.input.gravity is not None
