"""The place-recognition evaluation's parts: scores, populations, the frame cache, tables, plots."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pipeline.baselines import gist
from pipeline.eval import place, place_report
from pipeline.eval.frames import render_walk
from sim.session import SimOptions


def test_confusion_and_scores_by_hand():
    truth = np.array(["corridor"] * 6 + ["room"] * 3 + ["door"])
    pred = np.array(["corridor"] * 5 + ["room"] + ["room", "room", "corridor"] + ["corridor"])
    s = place.scores(truth, pred)
    cm = np.array(s["confusion"])
    assert cm[0, 0] == 5 and cm[0, 1] == 1 and cm[1, 1] == 2 and cm[1, 0] == 1 and cm[2, 0] == 1
    assert cm.sum() == 10
    assert s["precision"] == pytest.approx(7 / 10)
    # only the classes present in the truth count in the average
    assert s["class_precision"] == pytest.approx({"corridor": 5 / 6, "room": 2 / 3, "door": 0.0})
    assert s["average_class_precision"] == pytest.approx((5 / 6 + 2 / 3 + 0.0) / 3)


def test_a_walk_outdoors_is_scored_with_its_own_class():
    """Buildings 1, 2 and 4 have a street: their survey walks it, and its frames are scored as
    "outdoor" (before, ``eval place --building 1`` stopped with a KeyError)."""
    from types import SimpleNamespace

    walks = [
        SimpleNamespace(places=np.array(["corridor", "outdoor", "room"])),
        SimpleNamespace(places=np.array(["stairs"])),
    ]
    classes = place.walk_classes(*walks)
    assert classes == (*place.CLASSES, "outdoor")
    assert place.walk_classes(walks[1]) == place.CLASSES
    truth = np.array(["outdoor", "outdoor", "room"])
    s = place.scores(truth, np.array(["outdoor", "corridor", "room"]), classes)
    assert np.array(s["confusion"]).shape == (6, 6) and s["class_precision"]["outdoor"] == 0.5
    filtered = place.temporal_filter_labels(truth, np.arange(3) / 2.0, classes)
    assert set(filtered) <= set(classes)
    assert place.shares(truth, classes)["outdoor"] == pytest.approx(200 / 3)
    with pytest.raises(KeyError):
        place.scores(truth, truth)  # the five classes alone cannot score it


def test_shares_sum_to_100():
    labels = np.array(["corridor"] * 7 + ["elevator"] * 1 + ["room"] * 2)
    sh = place.shares(labels)
    assert sh["corridor"] == pytest.approx(70.0) and sh["stairs"] == 0.0
    assert sum(sh.values()) == pytest.approx(100.0)


def _described(values):
    v = np.asarray(values, dtype=np.float32)
    return place.Described("gist", v, np.zeros(len(v)), gist.distances)


def test_between_place_population_uses_only_pairs_of_different_places():
    # two places far apart, frames of one place identical: every between pair is at distance 5
    values = [[0.0, 0.0]] * 5 + [[3.0, 4.0]] * 5
    labels = np.array(["corridor"] * 5 + ["room"] * 5)
    mean, std = place.between_place_population(_described(values), labels, 200, seed=1)
    assert mean == pytest.approx(5.0) and std == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(ValueError, match="single place"):
        place.between_place_population(_described(values), np.array(["room"] * 10), 50, 1)


def test_rotation_curve_units():
    d = _described([[0.0, 0.0], [0.0, 1.0], [0.0, 2.0], [0.0, 3.0]])
    c = place.rotation_curve(d, mean_b=2.0, std_b=0.5)
    assert c["distance"] == pytest.approx([0, 1, 2, 3])
    assert c["normalised"] == pytest.approx([0, 0.5, 1.0, 1.5])
    assert c["zscore"] == pytest.approx([-4, -2, 0, 2])
    assert c["mean_normalised"] == pytest.approx(1.0)  # the first frame itself left out


def test_nearest_labels_is_1nn():
    train = _described([[0, 0], [10, 0], [0, 10]])
    test = _described([[1, 1], [9, 1], [1, 8]])
    labels, dist = place.nearest_labels(test, train, np.array(["corridor", "room", "door"]))
    assert labels.tolist() == ["corridor", "room", "door"]
    assert dist == pytest.approx([np.sqrt(2), np.sqrt(2), np.sqrt(5)])


def test_render_walk_caches_frames(tmp_path):
    opts = SimOptions(building=1, walk="rotation", frames=3, size=(64, 48))
    first = render_walk("rotation", opts, cache_dir=tmp_path)
    files = sorted(tmp_path.rglob("*.png"))
    assert len(files) == 3
    again = render_walk("rotation", opts, cache_dir=tmp_path)
    np.testing.assert_array_equal(first.images, again.images)
    assert first.images.shape == (3, 48, 64) and first.images.dtype == np.uint8
    # a rotation on the spot, head level: the front end's gravity (down) is the camera's +z
    g = first.gravity_cam[np.isfinite(first.gravity_cam[:, 0])]
    assert len(g) >= 0.8 * len(first.gravity_cam)
    assert np.all(g @ np.array([0.0, 0.0, 1.0]) > np.cos(np.radians(2.0)))
    np.testing.assert_allclose(first.up_cam_truth, [[0, 0, -1]] * 3, atol=1e-9)
    # another visit is another cache entry, with other textures and lighting
    other = render_walk("rotation", SimOptions(**{**opts.__dict__, "visit": 1}), cache_dir=tmp_path)
    assert len(list(tmp_path.rglob("*.png"))) == 6
    assert not np.array_equal(other.images, first.images)


def test_frames_cached_by_another_simulator_are_not_read_back(tmp_path, monkeypatch):
    from pipeline.eval import frames

    opts = SimOptions(building=1, walk="rotation", frames=2, size=(64, 48))
    first = render_walk("rotation", opts, cache_dir=tmp_path)
    # the cached frames overwritten: read back while the simulator's sources are the same
    for path in tmp_path.rglob("*.png"):
        cv2.imwrite(str(path), np.zeros((48, 64), np.uint8))
    assert not render_walk("rotation", opts, cache_dir=tmp_path).images.any()
    # another simulator (its sources changed since): rendered again, into another folder
    monkeypatch.setattr(frames, "simulator_digest", lambda: "another")
    again = render_walk("rotation", opts, cache_dir=tmp_path)
    np.testing.assert_array_equal(again.images, first.images)
    assert len({p.parent for p in tmp_path.rglob("*.png")}) == 2


def test_config_checks():
    with pytest.raises(ValueError, match="train_frames"):
        place.PlaceEvalConfig(train_frames=3)
    with pytest.raises(ValueError, match="lis_n"):
        place.PlaceEvalConfig(ns=(2, 4), lis_n=8)


def _fake_report():
    """A report of the shape place.run returns, with made-up numbers, for the printers."""
    classes = list(place.CLASSES)
    cm = np.diag([5, 2, 1, 1, 1]).tolist()
    sc = {
        "precision": 0.8,
        "class_precision": dict.fromkeys(classes, 0.8),
        "average_class_precision": 0.8,
        "confusion": cm,
    }
    methods = [
        {"name": n, "size": s, "ms_median": 3.0, **sc, "filtered": sc}
        for n, s in (("lis-n2", 48), ("lis-n8", 768), ("gist", 512), ("omnigist", 2048))
    ]
    curve = {
        "normalised": [0.0] + [0.3] * 35,
        "zscore": [-3.0] + [-1.0] * 35,
        "mean_normalised": 0.3,
    }
    sh = dict.fromkeys(classes, 20.0)
    return {
        "config": {"lis_n": 8},
        "classes": classes,
        "shares": {
            "train": sh,
            "test": sh,
            "paper_train": sh,
            "paper_test": sh,
            "frames": {"train": 10, "test": 10, "tilt": 5},
        },
        "methods": methods,
        "rotation": {
            "angles_deg": [10.0 * k for k in range(36)],
            "place": "room",
            "methods": {m["name"]: curve for m in methods},
        },
        "tilt": {
            "head_tilt_deg_median": 5.0,
            "head_tilt_deg_p90": 9.0,
            "methods": [
                {**methods[1], "name": "lis-n8-gravity", "vertical_vp_error_deg_median": 0.5}
            ],
        },
        "targets": [{"target": "x", "value": 0.9, "bound": ">= 0.85", "reached": True}],
        "seconds": {"total": 1.0, "render": 0.5},
    }


def test_tables_name_every_descriptor():
    text = place_report.format_tables(_fake_report())
    for name in ("LIS n=2", "LIS n=8", "Gist", "OmniGist", "LIS n=8 (gravity)", "Targets"):
        assert name in text
    assert " 80.0" in text


def test_plots_are_written(tmp_path):
    pytest.importorskip("matplotlib")
    paths = place_report.write_plots(_fake_report(), tmp_path)
    assert sorted(p.name for p in paths) == ["confusion.png", "precision_size.png", "rotation.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000


def test_temporal_filter_on_a_stream_drops_one_odd_frame_and_keeps_a_real_change():
    labels = np.array(["corridor"] * 20 + ["room"] + ["corridor"] * 20 + ["door"] * 10)
    t = np.arange(len(labels)) / 10.0  # 10 fps, the filter's own rate
    out = place.temporal_filter_labels(labels, t)
    assert set(out[:41]) == {"corridor"}
    assert out[-1] == "door" and (out[41:] == "door").sum() >= 6


def test_temporal_filter_scales_to_the_frame_rate():
    """The same 1.5-s door visit survives the filter at 2 fps (3 frames) and at 10 fps (15)."""
    for fps in (2.0, 10.0):
        n = int(1.5 * fps)
        labels = np.array(["corridor"] * int(10 * fps) + ["door"] * n + ["corridor"] * int(5 * fps))
        out = place.temporal_filter_labels(labels, np.arange(len(labels)) / fps)
        assert "door" in set(out), fps


def test_subsets_keep_frames_and_truth_together(tmp_path):
    opts = SimOptions(building=1, walk="rotation", frames=4, size=(32, 24))
    w = render_walk("rotation", opts, cache_dir=None)
    s = w.subset(2)
    assert len(s) == 2 and np.array_equal(s.images, w.images[::2])
    np.testing.assert_array_equal(s.t_s, w.t_s[::2])
    d = _described(np.arange(8.0).reshape(4, 2)).subset(3)
    assert d.values.tolist() == [[0.0, 1.0], [6.0, 7.0]]


def test_plots_without_matplotlib_is_a_clear_error(monkeypatch, tmp_path):
    import sys

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    with pytest.raises(ValueError, match=r"omnihelm\[plots\]"):
        place_report.write_plots(_fake_report(), tmp_path)
