"""Place model file, 1-NN kernels against brute force, the temporal filter, the frame stage."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from hal.calibration import Calibration
from pipeline.kernels.place import _nearest_l1, _nearest_l2
from pipeline.lines import BearingTable, LineConfig
from pipeline.lis import LisConfig, descriptor_size
from pipeline.lis import distances as lis_distances
from pipeline.place import (
    FilterConfig,
    ModelError,
    PlaceConfig,
    PlaceModel,
    PlaceRecognizer,
    TemporalFilter,
    nearest,
    nearest_index,
)

ROOT = Path(__file__).resolve().parents[2]
CLASSES = ("corridor", "door", "elevator", "room", "stairs")


def calib(w=160, h=120) -> Calibration:
    return Calibration("pinhole", (w, h), ((w - 1) / 2, (h - 1) / 2), focal=(100.0, 100.0), xi=0.0)


def model(N=50, n=2, seed=0, c=None, settings=None) -> PlaceModel:
    rng = np.random.default_rng(seed)
    c = c or calib()
    return PlaceModel(
        descriptors=rng.uniform(0, 3, (N, descriptor_size(n))),
        labels=rng.integers(0, len(CLASSES), N),
        classes=CLASSES,
        descriptor="lis",
        n=n,
        metric="quadrant-l1",
        calibration=c.to_dict(),
        fingerprint=c.fingerprint(),
        settings={} if settings is None else settings,
    )


# ------------------------------------------------------------------ 1-NN kernels
@pytest.mark.parametrize("D", [1, 48, 64, 65, 768])
def test_nearest_kernels_match_brute_force(D):
    rng = np.random.default_rng(D)
    train = rng.uniform(0, 5, (300, D)).astype(np.float32)
    for _ in range(10):
        q = rng.uniform(0, 5, D).astype(np.float32)
        d1 = np.abs(train.astype(np.float64) - q).sum(axis=1)
        i, d = _nearest_l1(train, q)
        assert d == pytest.approx(d1.min(), rel=1e-5) and d1[i] == pytest.approx(d1.min(), 1e-5)
        d2 = np.sqrt(((train.astype(np.float64) - q) ** 2).sum(axis=1))
        i, d = _nearest_l2(train, q)
        assert d == pytest.approx(d2.min(), rel=1e-5) and d2[i] == pytest.approx(d2.min(), 1e-5)
    # an exact copy is found at distance 0; ties go to the first
    train[7] = train[3]
    assert _nearest_l1(train, train[3].copy()) == (3, 0.0)


def test_nearest_kernels_without_jit():
    script = (
        "import numpy as np; from pipeline.kernels.place import _nearest_l1, _nearest_l2;"
        "r = np.random.default_rng(1); t = r.uniform(0, 5, (40, 70)).astype(np.float32);"
        "q = t[11] + np.float32(0.01); print(_nearest_l1(t, q)[0], _nearest_l2(t, q)[0]);"
        "from pipeline.place import PlaceModel, nearest_index;"
        "m = PlaceModel(t, np.zeros(40), ('a',), 'x', 8, 'l1', {}, '');"
        "print(nearest_index(m, q)[0])"
    )
    env = dict(os.environ, NUMBA_DISABLE_JIT="1", PYTHONPATH=str(ROOT))
    out = subprocess.run(
        [sys.executable, "-c", script],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    )
    assert out.stdout.split() == ["11", "11", "11"]


def test_nearest_label_and_size_check():
    m = model()
    label, d = nearest(m, m.descriptors[17])
    assert label == CLASSES[m.labels[17]] and d == 0.0
    assert nearest_index(m, m.descriptors[17] + 0.001)[0] == 17
    with pytest.raises(ValueError, match="48"):
        nearest(m, np.zeros(192))


# ------------------------------------------------------------------ model file
def test_model_round_trip(tmp_path):
    m = model()
    m.save(tmp_path / "m.npz")
    back = PlaceModel.load(tmp_path / "m.npz")
    assert np.array_equal(back.descriptors, m.descriptors)
    assert np.array_equal(back.labels, m.labels)
    assert back.classes == CLASSES and back.n == 2 and back.metric == "quadrant-l1"
    assert back.calibration == m.calibration and back.fingerprint == m.fingerprint
    with np.load(tmp_path / "m.npz", allow_pickle=False) as z:  # no pickled object inside
        assert {z[k].dtype.kind for k in z.files} <= {"f", "i", "U"}


def test_bad_model_files_are_clear_errors(tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip at all")
    with pytest.raises(ModelError, match="not a readable place model"):
        PlaceModel.load(junk)
    with pytest.raises(ModelError, match="not a readable"):
        PlaceModel.load(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(ModelError, match="missing"):
        PlaceModel.load(tmp_path / "other.npz")
    m = model()
    m.save(tmp_path / "m.npz")
    # a pickled object array where the classes should be
    with np.load(tmp_path / "m.npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays["classes"] = np.array([object(), "x"], dtype=object)
    np.savez(tmp_path / "pickled.npz", **arrays)
    with pytest.raises(ModelError, match="pickled.npz"):
        PlaceModel.load(tmp_path / "pickled.npz")
    # descriptors of the wrong length for the n
    with np.load(tmp_path / "m.npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays["n"] = np.array(4)
    np.savez(tmp_path / "wrong_n.npz", **arrays)
    with pytest.raises(ModelError, match="n=4 has 192 values, got 48"):
        PlaceModel.load(tmp_path / "wrong_n.npz")
    # a truncated file
    data = (tmp_path / "m.npz").read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelError):
        PlaceModel.load(tmp_path / "cut.npz")
    assert zipfile.is_zipfile(tmp_path / "m.npz")


def test_model_for_another_calibration_is_refused():
    m = model()
    other = BearingTable.from_calibration(calib(200, 150))
    with pytest.raises(ModelError, match="another calibration"):
        PlaceRecognizer(m, other)
    with pytest.raises(ModelError, match="descriptor 'lis' n=2, not 'lis' n=8"):
        m.check_compatible(descriptor="lis", n=8, fingerprint=m.fingerprint)


def test_model_records_its_settings_and_reads_them_back(tmp_path):
    config = PlaceConfig(lines=LineConfig(canny_low=20.0), lis=LisConfig(n=2))
    m = model(settings=config.model_settings())
    m.save(tmp_path / "m.npz")
    back = PlaceModel.load(tmp_path / "m.npz")
    assert set(back.settings) == {"lines", "place.vanishing", "place.lis"}
    assert back.settings["lines"]["canny_low"] == 20.0
    back.check_settings(config)  # the settings it was made with: accepted
    # the LIS grid's tuple comes back as a JSON list and still compares equal
    grid = PlaceConfig(lis=LisConfig(n=2, elevation_deg=(-30.0, 20.0)))
    with_grid = model(settings=grid.model_settings())
    with_grid.save(tmp_path / "g.npz")
    PlaceModel.load(tmp_path / "g.npz").check_settings(grid)


def test_a_model_from_its_describer_records_the_describers_settings(tmp_path):
    """PlaceModel.from_describer: the name, n, metric, settings and band are the describer's,
    the calibration and fingerprint the calibration's, the classes the sorted names; the file
    reads back the same; the place stage takes it with the settings it was made with and
    refuses it with others; a camera's own field of view (elevation_deg None) stays None in the
    settings, resolved in the band. A baseline's records no settings and no band."""
    from pipeline.baselines.gist import GistDescriber
    from pipeline.lis import field_of_view

    c = calib()
    table = BearingTable.from_calibration(c)
    config = PlaceConfig(lines=LineConfig(canny_low=20.0), lis=LisConfig(n=2))
    d = config.describer(table)
    rng = np.random.default_rng(4)
    values = rng.uniform(0, 3, (6, d.size))
    names = ["room", "door", "room", "corridor", "door", "room"]
    m = PlaceModel.from_describer(d, values, names, c)
    assert (m.descriptor, m.n, m.metric) == ("lis", 2, "quadrant-l1")
    assert m.classes == ("corridor", "door", "room") and m.labels.tolist() == [2, 1, 2, 0, 1, 2]
    assert m.calibration == c.to_dict() and m.fingerprint == c.fingerprint()
    assert m.settings == config.model_settings()
    assert m.elevation_deg == config.lis.elevation_deg and m.field_of_view == field_of_view(table)
    m.save(tmp_path / "m.npz")
    back = PlaceModel.load(tmp_path / "m.npz")
    for name in ("classes", "descriptor", "n", "metric", "fingerprint", "elevation_deg"):
        assert getattr(back, name) == getattr(m, name), name
    assert np.array_equal(back.descriptors, m.descriptors)
    assert np.array_equal(back.labels, m.labels)
    PlaceRecognizer(back, table, config)
    with pytest.raises(ModelError, match=r"\[lines\] canny_low = 20.0, but it is 15.0 here"):
        PlaceRecognizer(back, table, PlaceConfig(lis=LisConfig(n=2)))
    own = PlaceConfig(lis=LisConfig(n=2, elevation_deg=None))
    m = PlaceModel.from_describer(own.describer(table), values, names, c)
    assert m.settings["place.lis"]["elevation_deg"] is None
    assert m.elevation_deg == m.field_of_view == field_of_view(table)
    PlaceRecognizer(m, table, own)
    g = GistDescriber(table, 8)
    m = PlaceModel.from_describer(g, rng.uniform(0, 1, (2, g.size)), ["a", "b"], c)
    assert (m.descriptor, m.n, m.metric, m.settings) == ("gist", 8, "l2", {})
    assert m.elevation_deg is None and m.field_of_view is None


def test_a_model_from_its_describer_refuses_what_does_not_fit():
    c = calib()
    d = PlaceConfig(lis=LisConfig(n=2)).describer(BearingTable.from_calibration(c))
    values = np.ones((2, d.size))
    with pytest.raises(ModelError, match="2 descriptors but 3 class names"):
        PlaceModel.from_describer(d, values, ["a", "b", "c"], c)
    with pytest.raises(ModelError, match=f"makes {d.size} values, the descriptors have 5"):
        PlaceModel.from_describer(d, np.ones((2, 5)), ["a", "b"], c)
    with pytest.raises(ModelError, match="N >= 1"):
        PlaceModel.from_describer(d, np.ones((0, d.size)), [], c)
    with pytest.raises(ModelError, match="the describer's camera .* is not the calibration's"):
        PlaceModel.from_describer(d, values, ["a", "b"], calib(200, 150))


@pytest.mark.parametrize(
    "config, expected",
    [
        (
            PlaceConfig(lis=LisConfig(n=2)),
            r"made with \[lines\] canny_low = 20.0, but it is 15.0 here",
        ),
        (
            PlaceConfig(lines=LineConfig(canny_low=20.0), lis=LisConfig(n=4)),
            r"made with \[place.lis\] n = 2, but it is 4 here",
        ),
    ],
)
def test_other_settings_are_refused_naming_the_setting(config, expected):
    made = PlaceConfig(lines=LineConfig(canny_low=20.0), lis=LisConfig(n=2))
    m = model(settings=made.model_settings())
    with pytest.raises(ModelError, match=expected) as exc:
        m.check_settings(config)
    assert "omnihelm train" in str(exc.value) and "\n" not in str(exc.value)
    table = BearingTable.from_calibration(calib())
    with pytest.raises(ModelError, match=expected):
        PlaceRecognizer(m, table, config)
    PlaceRecognizer(m, table, made)  # its own settings: accepted


def test_a_model_of_the_other_binning_is_refused_in_one_line(tmp_path):
    """[place.lis] binning is recorded; a model made with hard bins (the default) is refused
    by a stage with soft ones and back; a model saved before the setting existed (no
    ``binning`` in its settings) was made with hard bins and reads back as such."""
    hard = PlaceConfig(lis=LisConfig(n=2))
    soft = PlaceConfig(lis=LisConfig(n=2, binning="soft"))
    assert hard.lis.binning == "hard" and hard.model_settings()["place.lis"]["binning"] == "hard"
    for made, here in ((hard, soft), (soft, hard)):
        m = model(settings=made.model_settings())
        want = f'binning = "{made.lis.binning}", but it is "{here.lis.binning}" here'
        with pytest.raises(ModelError, match=want) as exc:
            m.check_settings(here)
        assert "\n" not in str(exc.value)
        m.check_settings(made)
    old = hard.model_settings()
    del old["place.lis"]["binning"]
    model(settings=old).save(tmp_path / "old.npz")
    back = PlaceModel.load(tmp_path / "old.npz")
    assert back.settings["place.lis"]["binning"] == "hard"
    back.check_settings(hard)
    with pytest.raises(ModelError, match=r'\[place.lis\] binning = "hard", but it is "soft"'):
        PlaceRecognizer(back, BearingTable.from_calibration(calib()), soft)
    with pytest.raises(ValueError, match="LIS binning: expected one of hard, soft"):
        LisConfig(binning="trilinear")


def test_a_setting_the_model_has_and_the_stage_not_is_named():
    settings = PlaceConfig(lis=LisConfig(n=2)).model_settings()
    settings["lines"]["retired"] = 3
    with pytest.raises(ModelError, match=r"\[lines\] retired = 3, but it is not a setting here"):
        model(settings=settings).check_settings(PlaceConfig(lis=LisConfig(n=2)))


def test_version_1_model_says_to_make_it_again(tmp_path):
    model().save(tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz") as z:
        arrays = {k: z[k] for k in z.files if k != "settings"}
    arrays["version"] = np.array(1)
    np.savez(tmp_path / "old.npz", **arrays)
    with pytest.raises(ModelError) as exc:
        PlaceModel.load(tmp_path / "old.npz")
    message = str(exc.value)
    assert "old.npz" in message and "version-1" in message and "omnihelm train" in message
    # version 2: its LIS had the vertical-edge reference and compared without quadrant shifts
    arrays["version"] = np.array(2)
    np.savez(tmp_path / "v2.npz", **arrays)
    with pytest.raises(ModelError, match=r"v2\.npz: a version-2 place model.*omnihelm train"):
        PlaceModel.load(tmp_path / "v2.npz")
    # version 3: its LIS binned image radii of one camera
    arrays["version"] = np.array(3)
    np.savez(tmp_path / "v3.npz", **arrays)
    with pytest.raises(ModelError, match=r"v3\.npz: a version-3 place model.*omnihelm train"):
        PlaceModel.load(tmp_path / "v3.npz")
    # a version-4 file without its settings is malformed, not old
    arrays["version"] = np.array(4)
    np.savez(tmp_path / "no_settings.npz", **arrays)
    with pytest.raises(ModelError, match=r"missing \['settings'\]"):
        PlaceModel.load(tmp_path / "no_settings.npz")


# ------------------------------------------------------------------ temporal filter
def run_filter(labels, fps=None, **cfg):
    """Online run; each frame gets the label the filter reported for it (lag included)."""
    f = TemporalFilter(CLASSES, FilterConfig(**cfg))
    out = [None] * len(labels)
    changes = []
    for i, x in enumerate(labels):
        best, changed = f.update(x, None if fps is None else int(round(i * 1e9 / fps)))
        out[f.frame] = best
        if changed:
            changes.append(i)
    for i, best in f.finish():
        out[i] = best
    return out, changes


def walk(fps, parts):
    """Labels of consecutive (class, seconds) stays at ``fps``."""
    return [c for c, sec in parts for _ in range(int(round(sec * fps)))]


def test_filter_ignores_one_or_two_odd_frames():
    seq = ["corridor"] * 20 + ["room"] + ["corridor"] * 5 + ["elevator"] * 2 + ["corridor"] * 5
    out, changes = run_filter(seq)
    assert out == ["corridor"] * len(seq)
    assert changes == [0]


def test_filter_keeps_a_short_door_visit_at_any_frame_rate():
    """corridor 8 s, door 1.2 s, room 6 s: the door is reported (most of its frames, from its
    first ones thanks to the lag) at 5, 10 and 30 fps, with the frames' times."""
    for fps in (5.0, 10.0, 30.0):
        truth = walk(fps, [("corridor", 8), ("door", 1.2), ("room", 6)])
        out, changes = run_filter(truth, fps=fps)
        door = [o for o, t in zip(out, truth, strict=True) if t == "door"]
        assert door.count("door") >= 0.8 * len(door), fps
        assert out[-1] == "room" and out[0] == "corridor"
        assert len(changes) == 3, fps  # first frame, door, room


def test_filter_delay_is_at_most_the_lag():
    f = TemporalFilter(CLASSES)  # lag 0.5 s
    t_ns = []
    for i in range(40):
        t_ns.append(i * 133_000_000)  # 7.5 fps
        f.update("corridor", t_ns[-1])
        assert 0 <= t_ns[-1] - t_ns[f.frame] <= 500_000_000
    assert t_ns[-1] - t_ns[f.frame] > 500_000_000 - 133_000_000  # the oldest within the lag
    causal = TemporalFilter(CLASSES, FilterConfig(lag_s=0.0))
    causal.update("room", 0)
    assert causal.update("room", 10**8) == ("room", False) and causal.frame == 1
    assert causal.finish() == []


def test_filter_default_time_is_10_fps():
    seq = walk(10, [("corridor", 5), ("door", 1.0), ("room", 3), ("stairs", 0.2), ("room", 2)])
    assert run_filter(seq) == run_filter(seq, fps=10.0)


def test_filter_rates_follow_the_dwell_times_and_neighbours():
    cfg = FilterConfig()
    Q = cfg.generator(CLASSES)
    i = {c: k for k, c in enumerate(CLASSES)}
    np.testing.assert_allclose(Q.sum(axis=1), 0.0, atol=1e-12)
    assert Q[i["door"], i["door"]] == pytest.approx(-1 / 1.5)
    assert Q[i["corridor"], i["corridor"]] == pytest.approx(-1 / 20.0)
    # a room is left through a door; going straight to the lift is a leak
    assert Q[i["room"], i["door"]] == pytest.approx(Q[i["room"], i["elevator"]] / cfg.leak)
    # unknown classes: every destination alike, the default dwell
    Qu = cfg.generator(("street", "park"))
    np.testing.assert_allclose(Qu, [[-0.1, 0.1], [0.1, -0.1]])
    from pipeline.place import _expm

    P = _expm(Q * 0.37)
    np.testing.assert_allclose(P.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(P @ _expm(Q * 0.63), _expm(Q * 1.0), atol=1e-12)
    assert np.all(P >= 0)


def test_filter_errors_and_single_class():
    with pytest.raises(ValueError, match="not one of"):
        TemporalFilter(CLASSES).update("kitchen")
    with pytest.raises(ValueError, match="p_hit"):
        FilterConfig(p_hit=1.0)
    with pytest.raises(ValueError, match="dwell"):
        FilterConfig(default_dwell_s=0.0)
    with pytest.raises(ValueError, match="lag_s"):
        FilterConfig(lag_s=-1.0)
    f = TemporalFilter(CLASSES)
    f.update("room", 2_000_000_000)
    with pytest.raises(ValueError, match="before the previous"):
        f.update("room", 1_000_000_000)
    assert f.update("room", 2_000_000_000) == ("room", False)  # the same time is fine
    f = TemporalFilter(["only"])
    assert f.update("only") == ("only", True) and f.update("only") == ("only", False)
    f.reset()
    assert f.update("only") == ("only", True)


# ------------------------------------------------------------------ the frame stage
def test_recognizer_on_images():
    c = calib()
    table = BearingTable.from_calibration(c)
    from pipeline.descriptors import LisDescriber

    rng = np.random.default_rng(0)
    imgs = []
    for k in range(3):
        img = np.full((120, 160), 30, np.uint8)
        for _ in range(6):
            x0, y0 = rng.integers(0, 140), rng.integers(0, 100)
            img[y0 : y0 + rng.integers(10, 40), x0 : x0 + rng.integers(10, 40)] = 200 - 40 * k
        imgs.append(img)
    d = LisDescriber(table, 2)
    m = PlaceModel.from_describer(d, np.stack([d.describe(i).values for i in imgs]), "abc", c)
    ticks = iter(np.arange(0, 100, 0.001))
    config = PlaceConfig(lis=LisConfig(n=2))  # the describer's settings, which the model records
    rec = PlaceRecognizer(m, table, config, clock=lambda: float(next(ticks)))
    r = rec.update(imgs[1])
    assert (r.label, r.distance, r.filtered_label, r.changed) == ("b", 0.0, "b", True)
    assert len(r.lines) > 0 and r.labels.shape == (len(r.lines),)
    assert set(r.timings) >= {"lines_ms", "vanishing_ms", "describe_ms", "nearest_ms", "total_ms"}
    assert r.timings["lines_ms"] == pytest.approx(1.0)
    assert rec.update(imgs[1]).changed is False
    with pytest.raises(ValueError, match="image is 80x60"):
        rec.update(np.zeros((60, 80), np.uint8))


def test_quantized_nearest_is_exact_on_lis_like_data():
    """The uint8 bound never prunes the true nearest: same index and distance as brute force."""
    from pipeline.kernels.place import _sad_u8
    from pipeline.place import quantize

    rng = np.random.default_rng(9)
    base = rng.gamma(0.3, 2.0, (30, 192)) * (rng.random((30, 192)) < 0.4)  # sparse histograms
    train = np.repeat(base, 20, axis=0) * rng.uniform(0.8, 1.2, (600, 192))
    m = PlaceModel(train, rng.integers(0, 5, 600), CLASSES, "lis", 4, "quadrant-l1", {}, "")
    scale, t8, err = m._quantized
    q8, _ = quantize(train[:2], scale)
    out = np.empty(600, np.uint32)
    _sad_u8(t8, q8[0], out)
    assert np.array_equal(out, np.abs(t8.astype(int) - q8[0].astype(int)).sum(axis=1))
    for k in range(40):
        q = base[k % 30] * rng.uniform(0.7, 1.3, 192) + (k % 3) * rng.gamma(0.2, 1.0, 192)
        dist = lis_distances(q.astype(np.float32), m.descriptors)
        i, d = nearest_index(m, q)
        assert i == int(np.argmin(dist)) and d == pytest.approx(dist.min(), rel=1e-9)
    # the model's own rows: distance 0, ties to the first copy
    m2 = PlaceModel(
        np.vstack([train[:5], train[:5]]), np.zeros(10), CLASSES, "lis", 4, "quadrant-l1", {}, ""
    )
    assert nearest_index(m2, train[3]) == (3, 0.0)


def test_sector_l2_metric_is_omnigists_rotation_distance():
    from pipeline.baselines import omnigist
    from pipeline.place import METRICS, warm_up

    rng = np.random.default_rng(3)
    train = rng.uniform(0, 1, (30, 4 * 16)).astype(np.float32)
    # a query = training row 7 with its sectors rolled by one (a 90-degree turn) plus noise
    q = np.roll(train[7].reshape(4, 16), 1, axis=0).ravel() + rng.normal(0, 1e-3, 64)
    m = PlaceModel(train, np.arange(30) % 5, CLASSES, "omnigist", 8, "sector-l2", {}, "")
    i, d = nearest_index(m, q.astype(np.float32))
    brute = omnigist.distances(q, train)
    assert i == 7 == int(np.argmin(brute)) and d == pytest.approx(float(brute[7]), rel=1e-6)
    assert d < 0.05 < float(np.abs(train[7] - q).sum())  # the plain distance is large
    assert METRICS["sector-l2"] is omnigist.nearest
    with pytest.raises(ModelError, match="multiple of 4"):
        PlaceModel(train[:, :63], np.zeros(30), CLASSES, "omnigist", 8, "sector-l2", {}, "")
    warm_up()  # every metric's kernel, sector-l2 included


# ------------------------------------------------------------------ models across cameras
def test_a_model_needing_elevations_the_camera_does_not_see_is_refused():
    """A LIS model records its band of elevations: a camera of another calibration that sees
    the band is accepted; one that sees part of it is accepted on the rings both see; one whose
    rings in common span less than MIN_OVERLAP_DEG is refused in one line that gives both
    bands; a model without a band (made in code) only takes its own calibration."""
    from pipeline.lis import MIN_OVERLAP_DEG, field_of_view
    from sim.session import default_calibration

    small = default_calibration("omni", (160, 120))
    other = default_calibration("omni", (200, 150))
    t_small, t_other = (BearingTable.from_calibration(c) for c in (small, other))
    lo, hi = field_of_view(t_small)
    assert lo < -30 and hi > 20  # the helmet's mirror: below and above the horizon

    def lis_model(band, n=2):
        m = model(n=n, c=small)
        return dataclasses.replace(m, elevation_deg=band, field_of_view=(lo, hi))

    rec = PlaceRecognizer(lis_model((lo + 2.0, hi - 2.0)), t_other)  # inside: accepted
    assert rec.rings == (0, 2)
    # half the band above what the cameras see: its lower ring is what both see
    partial = PlaceRecognizer(lis_model((lo, 2 * hi - lo)), t_other)
    assert partial.rings == (0, 1) and partial.describer.rings == (0, 1)
    # rings of 1 degree: the camera sees fewer than MIN_OVERLAP_DEG of them
    narrow = lis_model((hi - MIN_OVERLAP_DEG + 5.0, hi + 35.0), n=int(MIN_OVERLAP_DEG + 30))
    with pytest.raises(ModelError) as exc:
        PlaceRecognizer(narrow, t_other)
    message = str(exc.value)
    assert "\n" not in message and "elevations" in message and "this camera sees" in message
    assert f"{hi - MIN_OVERLAP_DEG + 5.0:.1f}..{hi + 35.0:.1f} deg" in message
    assert f"below the {MIN_OVERLAP_DEG:.0f} deg needed to classify" in message
    # its own camera does not see enough of it either (train would have refused that band)
    with pytest.raises(ModelError, match="this camera sees"):
        PlaceRecognizer(narrow, t_small)
    PlaceRecognizer(lis_model(None), t_small)
    with pytest.raises(ModelError, match="made for another calibration"):
        PlaceRecognizer(lis_model(None), t_other)


def test_the_rings_a_camera_sees_and_the_overlap():
    from pipeline.lis import MIN_OVERLAP_DEG, check_field_of_view, overlap_rings, ring_span

    band = (-20.0, 20.0)  # 8 rings of 5 degrees
    assert ring_span(band, 8, (-41.4, 23.9)) == (0, 8)
    assert ring_span(band, 8, (-41.4, 17.6)) == (0, 8)  # misses under half of the top ring
    assert ring_span(band, 8, (-41.4, 17.4)) == (0, 7)
    assert ring_span(band, 8, (-13.0, 23.9)) == (1, 8)  # misses 3 of 5 degrees of ring 0
    assert ring_span(band, 8, (-87.7, -32.4)) == (0, 0)
    assert ring_span(band, 8, None) == (0, 8)
    assert overlap_rings(band, 8, (-41.4, 6.0), (-13.0, 23.9), None) == (1, 5)
    assert check_field_of_view(band, 8, (-41.4, 23.9)) is None
    top = -20.0 + MIN_OVERLAP_DEG
    assert check_field_of_view(band, 8, (-41.4, top + 1.0)) is None
    why = check_field_of_view(band, 8, (-41.4, top - 5.0), (-30.0, 23.0))
    assert f"the rings both see span -20.0..{top - 5.0:.1f} deg" in why
    assert "its own camera -30.0..23.0" in why and "-41.4..%.1f" % (top - 5.0) in why
    assert "none of the band" in check_field_of_view(band, 8, (-87.7, -32.4))
    # a band narrower than the least overlap: all its rings are enough
    assert check_field_of_view((0.0, 8.0), 2, (-41.4, 23.9)) is None


def test_restricted_descriptors_are_distributions_on_the_rings_kept():
    from pipeline.lis import distance, restrict_rings

    rng = np.random.default_rng(3)
    n = 4
    v = rng.uniform(0, 1, (5, descriptor_size(n)))
    v *= 100.0 / v.sum(axis=1, keepdims=True)
    r = restrict_rings(v, n, (1, 3))
    grid = r.reshape(5, 3, 4 * n, n)
    assert np.all(grid[..., 0] == 0) and np.all(grid[..., 3] == 0)
    np.testing.assert_allclose(r.sum(axis=1), 100.0)
    # the kept bins keep their proportions
    kept = v.reshape(5, 3, 4 * n, n)[..., 1:3]
    np.testing.assert_allclose(
        grid[..., 1:3], kept * 100.0 / kept.sum(axis=(1, 2, 3))[:, None, None, None]
    )
    # L1 over any overlap is a distance of two distributions: 0..200
    for rings in ((0, 1), (0, 4), (2, 4)):
        a, b = restrict_rings(v[0], n, rings), restrict_rings(v[1], n, rings)
        assert 0.0 < distance(a, b) <= 200.0 and distance(a, a) == 0.0
    assert np.all(restrict_rings(np.zeros(descriptor_size(n)), n, (1, 2)) == 0)
    with pytest.raises(ValueError, match="rings"):
        restrict_rings(v, n, (2, 2))


def test_a_model_classifies_a_camera_that_sees_part_of_its_band():
    """A model through the helmet's calibration classifies the same walk's frames through a
    camera whose mirror ring shows the band only up to -2 degrees (its top 22 degrees missing):
    on the rings both see, every frame's own training frame is nearer than any other frame (the
    largest such distance below the smallest to another frame), and the place stage labels it;
    a camera that sees 10 degrees of the band is refused, saying why."""
    from pipeline.eval.place_cameras import Camera, cut_camera
    from pipeline.lis import MIN_OVERLAP_DEG, field_of_view
    from pipeline.lis import distances as lis_distances
    from sim.session import SimOptions, SimSession, default_calibration

    helmet = default_calibration("omni")
    session = SimSession(SimOptions(building=3, walk="route", frames=400))
    view = session.view()
    picks = range(0, 400, 50)  # a room, a door, corridors
    images = [view.render(k, lines=False).image for k in picks]
    places = [str(view.truth(k)["place"]) for k in picks]
    config = PlaceConfig()
    train = config.describer(BearingTable.from_calibration(helmet))
    values = np.stack([train.describe(im).values for im in images])
    m = PlaceModel.from_describer(train, values, places, helmet)
    cut = cut_camera(Camera("helmet", helmet), "top", -2.0).calibration
    t_cut = BearingTable.from_calibration(cut)
    assert field_of_view(t_cut)[1] == pytest.approx(-2.0, abs=0.1)
    rec = PlaceRecognizer(m, t_cut, config)
    assert rec.rings == (0, 4)  # -20..0 deg: the top half of the band is not seen
    grid = rec.model.descriptors.reshape(len(images), 3, 32, 8)
    assert np.all(grid[..., 4:] == 0)
    np.testing.assert_allclose(grid.sum(axis=(1, 2, 3)), 100.0, rtol=1e-5)
    D = np.stack(
        [lis_distances(rec.describer.describe(im), rec.model.descriptors) for im in images]
    )
    own = np.diag(D).copy()
    np.fill_diagonal(D, np.inf)
    assert own.max() < D.min()
    assert [rec.update(im).label for im in images] == places
    # 10 degrees in common: refused, naming both bands
    small = cut_camera(Camera("helmet", helmet), "top", -20.0 + 11.0).calibration
    assert MIN_OVERLAP_DEG > 10.0
    with pytest.raises(ModelError, match=r"-20.0..20.0 deg .*the rings both see span -20.0..-10.0"):
        PlaceRecognizer(m, BearingTable.from_calibration(small), config)


def test_a_model_records_its_band_and_field_of_view(tmp_path):
    m = model(n=2)
    m = dataclasses.replace(m, elevation_deg=(-30.0, 20.0), field_of_view=(-41, 24))
    m.save(tmp_path / "m.npz")
    back = PlaceModel.load(tmp_path / "m.npz")
    assert back.elevation_deg == (-30.0, 20.0) and back.field_of_view == (-41.0, 24.0)
    assert PlaceModel.load(tmp_path / "m.npz").elevation_deg == (-30.0, 20.0)
    with pytest.raises(ModelError, match="elevation_deg must be"):
        dataclasses.replace(m, elevation_deg=(20.0, -30.0))
