"""device.speech_eval on a synthetic walk (no rendering): the filter, the announcer and the
figures against a known truth."""

from __future__ import annotations

import numpy as np
import pytest

from device.speech_eval import pooled, score, simulate, stable_segments


def _walk():
    parts = [
        ("corridor", 12.0),
        ("door", 1.0),
        ("room", 12.0),
        ("door", 1.0),
        ("corridor", 12.0),
        ("stairs", 8.0),
        ("corridor", 12.0),
    ]
    t, truth = [], []
    fps = 5.0
    t0 = 0.0
    for label, seconds in parts:
        n = int(seconds * fps)
        t += list(t0 + np.arange(n) / fps)
        truth += [label] * n
        t0 += n / fps
    t_s, truth = np.array(t), np.array(truth)
    labels = truth.copy()
    labels[[7, 31, 90, 150]] = "room"  # a few 1-NN mistakes the filter must absorb
    positions = np.zeros((len(t_s), 3))
    climbing = truth == "stairs"
    positions[:, 2] = np.cumsum(climbing) * 0.06  # 0.3 m/s up the stairs
    R_wc = np.repeat(np.eye(3)[None], len(t_s), axis=0)
    return truth, t_s, labels, positions, R_wc


def test_stable_segments_merge_short_visits_into_the_one_before():
    truth, t_s, *_ = _walk()
    segs = stable_segments(truth, t_s, 3.0)
    assert [s[0] for s in segs] == ["corridor", "room", "corridor", "stairs", "corridor"]
    assert segs[1][1] == 13.0  # the room starts after the doorway (merged into the corridor)


def test_the_walk_is_said_and_scored():
    truth, t_s, labels, positions, R_wc = _walk()
    sim = simulate(truth, t_s, labels, positions, R_wc, loss_at_s=20.0)
    result = score(truth, t_s, sim, 20.0)
    said = [text for _, text, _ in result["said"]]
    assert said[0] == "helmet ready" and "stairs going up" in said and "camera lost" in said
    (urgent,) = result["urgent"]
    assert urgent["said"] and urgent["after_filter_s"] <= 1.0
    assert all(c["said_after_s"] is not None for c in result["true_changes"])
    assert result["sensor_loss_said_after_s"] <= 1.0
    report = pooled({"synthetic": result})
    reached = {t["target"]: t["reached"] for t in report["targets"]}
    assert reached["urgent places said"] and reached["sensor loss said after, s (max)"]


def test_eval_speech_refuses_bad_arguments(capsys):
    from device.cli import main

    assert main(["eval", "speech", "--frames", "10"]) == 2
    assert "--frames 10: expected at least 50" in capsys.readouterr().err
    assert main(["eval", "speech", "--fps", "0"]) == 2


def test_timeline_plot_is_written(tmp_path):
    import pytest

    pytest.importorskip("matplotlib")
    from device.speech_eval import write_plots

    truth, t_s, labels, positions, R_wc = _walk()
    sim = simulate(truth, t_s, labels, positions, R_wc)
    (path,) = write_plots({"walks": {"synthetic": score(truth, t_s, sim, None)}}, tmp_path)
    assert path.name == "speech-synthetic.png" and path.stat().st_size > 10_000


def test_the_walk_with_earcons_is_tones_and_the_hazard_keeps_its_word():
    from device.earcons import earcon_duration_s
    from device.speech import SpeechConfig

    truth, t_s, labels, positions, R_wc = _walk()
    config = SpeechConfig(earcons=True, verbosity=1)
    sim = simulate(truth, t_s, labels, positions, R_wc, config=config)
    result = score(truth, t_s, sim, None)
    said = [text for _, text, _ in result["said"]]
    assert "(room tones)" in said and "(corridor tones)" in said and "room" not in said
    assert "(stairs up tones) stairs going up" in said
    (urgent,) = result["urgent"]
    assert urgent["said"] and urgent["after_filter_s"] <= 1.0
    # an utterance lasts its tones: the corridor's ends 0.12 s after it started
    events = sim["events"]
    corridor = next(e for e in events if e.get("earcon") == "corridor" and e["state"] == "started")
    (end,) = [e for e in events if e["id"] == corridor["id"] and e["state"] == "finished"]
    assert end["t_s"] - corridor["t_s"] == pytest.approx(earcon_duration_s("corridor"), abs=0.11)
