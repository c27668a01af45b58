"""device.speech: the announcement policy with a fake clock and a fake speaker; the catalogue;
the board's readings; the speech events in a recorded MCAP."""

from __future__ import annotations

import math

import numpy as np
import pytest

from device import messages
from device.board import BoardLimits, BoardMonitor
from device.speaker import FAILED
from device.speech import (
    INFO,
    NORMAL,
    URGENT,
    Announcer,
    SpeechConfig,
    clock_hour,
    layout_summary,
)
from tests.fakes.fake_audio import Clock, FakeSpeaker

S = 1_000_000_000


def _start(config=None, **kw):
    """An announcer past its "ready" (said and finished) at t = 0."""
    speaker, clock = FakeSpeaker(), Clock()
    ann = Announcer(speaker, config or SpeechConfig(), clock=clock, **kw)
    events = ann.poll(0)
    assert speaker.said == ["helmet ready"] and events[0]["state"] == "started"
    speaker.end()
    ann.poll(0)
    return ann, speaker, clock


def _place(ann, t, category, confidence=0.9):
    ann.observe({"type": "place", "t_ns": t, "category": category, "confidence": confidence})


def _run(ann, speaker, clock, t_from, t_to, step=0.1, finish=True):
    """Poll every ``step`` s; each started utterance finishes at the next poll (finish=True)."""
    events = []
    t = t_from
    while t <= t_to + 1e-9:
        clock.t = int(t * S)
        events += ann.poll(clock.t)
        if finish and speaker.playing is not None:
            speaker.end()
        t += step
    clock.t = int(t_to * S)
    events += ann.poll(clock.t)
    return events


def test_ready_and_simulation_mode_at_start_are_info():
    speaker = FakeSpeaker()
    ann = Announcer(speaker, simulated=True, clock=Clock())
    (started,) = ann.poll(0)
    assert started["text"] == "helmet ready" and started["priority"] == INFO
    speaker.end()
    events = ann.poll(1)
    assert [e["state"] for e in events] == ["finished", "started"]
    assert speaker.said == ["helmet ready", "simulation mode"]


def test_a_stage_that_cannot_run_is_said_at_start_after_ready():
    speaker = FakeSpeaker()
    ann = Announcer(speaker, simulated=True, clock=Clock())
    ann.stages_off(["place"])
    _run(ann, speaker, Clock(), 0, 1)
    assert speaker.said == ["helmet ready", "simulation mode", "place recognition off"]
    speaker = FakeSpeaker()
    ann = Announcer(speaker, clock=Clock())
    ann.stages_off(["layout"])
    _run(ann, speaker, Clock(), 0, 1)
    assert speaker.said == ["helmet ready", "room sizes off"]


def test_a_place_is_said_after_its_dwell_and_only_above_the_floor():
    ann, speaker, clock = _start(SpeechConfig(dwell_s=1.0, min_confidence=0.6))
    _place(ann, 10 * S, "corridor", 0.9)
    assert ann.poll(int(10.9 * S)) == []
    (started,) = ann.poll(11 * S)
    assert started["text"] == "corridor" and started["priority"] == NORMAL
    speaker.end()
    _place(ann, 20 * S, "room", 0.55)  # below the floor: never said
    _run(ann, speaker, clock, 20, 30)
    assert speaker.said == ["helmet ready", "corridor"]


def test_a_change_below_the_floor_is_said_when_its_confirmation_reaches_it():
    # the place stage's second event of a change (its posterior since reached 0.5): the stay is
    # the change's, so the word comes at once when the dwell has passed, and only then
    ann, speaker, clock = _start(SpeechConfig(dwell_s=1.0, min_confidence=0.45))
    _place(ann, 10 * S, "corridor", 0.36)
    _run(ann, speaker, clock, 10, 20)
    assert speaker.said == ["helmet ready"]
    ann.observe(
        {"type": "place", "t_ns": 20 * S, "category": "corridor", "confidence": 0.51,
         "confirmed": True}
    )  # fmt: skip
    (started,) = ann.poll(20 * S)
    assert started["text"] == "corridor"
    speaker.end()
    # a confirmation of another place than the one held is a change to it: its own dwell
    ann.observe(
        {"type": "place", "t_ns": 30 * S, "category": "room", "confidence": 0.6,
         "confirmed": True}
    )  # fmt: skip
    assert [e for e in ann.poll(int(30.5 * S)) if e["state"] == "started"] == []
    _run(ann, speaker, clock, 30.5, 32)
    assert speaker.said == ["helmet ready", "corridor", "room"]


def test_a_change_that_does_not_last_its_dwell_is_not_said():
    ann, speaker, clock = _start()
    _place(ann, 1 * S, "corridor")
    _run(ann, speaker, clock, 1, 3)
    _place(ann, 5 * S, "door")
    _place(ann, int(5.5 * S), "corridor")  # the filter came back before the dwell ended
    _run(ann, speaker, clock, 5, 10)
    assert speaker.said == ["helmet ready", "corridor"]


def _frames(ann, speaker, clock, f_from, f_to, at, places=(), fps=10):
    """Frames ``f_from``..``f_to`` s (frame time) at ``fps``, each with its pose event (and its
    ``place`` event where ``places`` has its frame time), observed and polled with the
    announcer's clock at ``at(f)`` s; each started utterance finishes at the next frame."""
    places, events = dict(places), []
    for k in range(round((f_to - f_from) * fps) + 1):
        f = round(f_from + k / fps, 6)
        clock.t = int(round(at(f) * S))
        ann.observe(
            {
                "type": "pose",
                "t_ns": int(round(f * S)),
                "position": [0.0, 0.0, 0.0],
                "orientation": [1.0, 0.0, 0.0, 0.0],
            }
        )
        if f in places:
            _place(ann, int(round(f * S)), places[f])
        events += ann.poll(clock.t)
        if speaker.playing is not None:
            speaker.end()
    return events


def test_a_flicker_is_not_said_when_the_frames_lag_seconds_behind():
    ann, speaker, clock = _start()

    def lag(f):  # the pipeline 5 s behind its frames (the announcer's clock ahead)
        return f + 5.0

    events = _frames(ann, speaker, clock, 10, 13, lag, {10.0: "corridor"})
    (started,) = [e for e in events if e["state"] == "started"]
    # said when the frames since the change span 1.5 s: frame 11.5, come at 16.5
    assert started["text"] == "corridor" and started["t_ns"] == int(16.5 * S)
    # a 0.2 s flicker of the filter: come 5 s after its frame, not a 5 s stay
    _frames(ann, speaker, clock, 13.1, 20, lag, {13.1: "room", 13.3: "corridor"})
    assert speaker.said == ["helmet ready", "corridor"]
    ann.where_am_i()  # the stay in the frames' time too: since frame 13.3, at frame 20 (25 s)
    ann.poll(clock.t)
    assert speaker.said[-1] == "corridor, for 7 seconds"  # not 12


def test_a_place_held_for_its_dwell_in_frame_time_is_said_at_once_when_its_frames_come_late():
    ann, speaker, clock = _start()
    # frames 10-11 come at 20 s (a stall): 1 s of the room in frame time, not said
    _frames(ann, speaker, clock, 10, 11, lambda f: 20.0, {10.0: "room"})
    assert speaker.said == ["helmet ready"]
    # frames to 11.5 at 20.3 s: the room held 1.5 s in frame time, said at once
    events = _frames(ann, speaker, clock, 11.1, 11.5, lambda f: 20.3)
    (started,) = [e for e in events if e["state"] == "started"]
    assert started["text"] == "room" and started["t_ns"] == int(20.3 * S)


def test_frames_ahead_of_the_clock_are_held_in_their_time_the_pacing_on_the_clock():
    # a simulated walk 10x faster than real time: its frames stamped ahead of the clock
    config = SpeechConfig(max_per_minute=4, place_burst=3, return_s=0.0)
    ann, speaker, clock = _start(config)

    def fast(f):
        return 1.0 + (f - 10.0) / 10.0

    places = {10.0 + 2 * i: c for i, c in enumerate(["corridor", "room", "door", "corridor"])}
    events = _frames(ann, speaker, clock, 10, 17.9, fast, places)
    started = [(e["text"], e["t_ns"]) for e in events if e["state"] == "started"]
    # each said at 1.5 s of its frames (0.15 s of the clock); the fourth waits for a token,
    # refilled on the clock (one per 15 s), not on the frames' 8 s
    assert started == [
        ("corridor", int(1.15 * S)),
        ("room", int(1.35 * S)),
        ("door", int(1.55 * S)),
    ]


def test_urgent_interrupts_a_normal_utterance():
    ann, speaker, clock = _start(SpeechConfig(dwell_s=1.0, urgent_dwell_s=0.3))
    _place(ann, 1 * S, "corridor")
    ann.poll(2 * S)
    assert speaker.playing == "corridor"
    _place(ann, int(2.1 * S), "stairs")
    assert ann.poll(int(2.3 * S)) == []  # its dwell
    events = ann.poll(int(2.4 * S))
    assert speaker.said[-1] == "stairs"
    ((started,),) = [[e for e in events if e["state"] == "started"]]
    assert started["priority"] == URGENT and started["place"] == "stairs"
    cut = ann.poll(int(2.5 * S))
    assert [(e["text"], e["state"]) for e in cut] == [("corridor", "cut")]


def test_a_brief_stay_of_the_filter_on_a_lift_is_no_alarm_and_a_held_one_is_said_within_1s():
    # the daemon's false stays on stairs or a lift lasted 0.4-0.6 s, true ones seconds
    ann, speaker, clock = _start()
    _place(ann, 1 * S, "corridor")
    _run(ann, speaker, clock, 1.0, 3.0)
    _place(ann, int(3.0 * S), "elevator")
    _place(ann, int(3.6 * S), "corridor")  # left after 0.6 s
    _run(ann, speaker, clock, 3.0, 6.0)
    assert "elevator" not in speaker.said
    _place(ann, int(6.0 * S), "stairs")  # held
    events = _run(ann, speaker, clock, 6.0, 7.0)
    (word,) = [e for e in events if e.get("place") == "stairs" and e["state"] == "started"]
    assert word["priority"] == URGENT and word["t_ns"] - 6 * S <= S


def test_normal_waits_for_the_current_utterance_and_info_never_interrupts():
    ann, speaker, clock = _start()
    ann.repeat()  # an answer (info): "helmet ready" again
    ann.poll(0)
    assert speaker.playing == "helmet ready"
    _place(ann, 0, "corridor")
    ann.poll(2 * S)
    assert speaker.said == ["helmet ready", "helmet ready"]  # the place waits
    speaker.end()
    ann.poll(int(2.1 * S))
    assert speaker.playing == "corridor"
    clock.t = int(2.2 * S)
    ann.where_am_i()
    ann.poll(int(2.2 * S))
    assert speaker.playing == "corridor"  # the answer does not cut it
    speaker.end()
    ann.poll(int(2.3 * S))
    assert speaker.playing.startswith("corridor, for")


def test_waiting_places_are_merged_into_the_newest_and_stale_ones_dropped():
    # return_s 0: the corridor at 3 s is a change, not a return to the one never heard
    ann, speaker, clock = _start(SpeechConfig(dwell_s=1.0, stale_s=4.0, return_s=0.0))
    ann.repeat()
    ann.poll(0)  # a long answer plays and is not ended for a while
    _place(ann, 0, "corridor")
    ann.poll(int(1.0 * S))
    _place(ann, int(1.5 * S), "room")
    ann.poll(int(2.6 * S))
    speaker.end()
    ann.poll(int(2.7 * S))
    assert speaker.said[-1] == "room"  # corridor never said: superseded while it waited
    speaker.end()
    ann.repeat()
    ann.poll(3 * S)
    _place(ann, 3 * S, "corridor")
    ann.poll(4 * S)  # queued behind the answer ...
    speaker.end()
    ann.poll(9 * S)  # ... 5 s later: stale, dropped
    assert speaker.said[-1] == "room" and speaker.playing is None


def test_places_are_paced_by_a_token_bucket_urgent_not_counted():
    config = SpeechConfig(dwell_s=1.0, max_per_minute=4, place_burst=3, return_s=0.0)
    ann, speaker, clock = _start(config)
    for i, category in enumerate(["corridor", "room", "door", "corridor", "stairs"]):
        _place(ann, (1 + 2 * i) * S, category)
        _run(ann, speaker, clock, 1 + 2 * i, 2.9 + 2 * i)
    # a burst of 3, then the bucket is empty (one token per 15 s): the corridor at 7 s waits
    # and is superseded by the stairs, which are urgent and said at once
    assert speaker.said[1:] == ["corridor", "room", "door", "stairs"]
    _place(ann, 20 * S, "corridor")
    _run(ann, speaker, clock, 20, 20.9)
    assert speaker.said[-1] == "stairs"  # 0.27 + 14/15 tokens: not yet
    _run(ann, speaker, clock, 21, 22)
    assert speaker.said[-1] == "corridor"  # a token: said, the place still held


def test_a_quick_return_to_the_previous_place_is_not_said_twice():
    ann, speaker, clock = _start(SpeechConfig(return_s=6.0))
    _place(ann, 1 * S, "corridor")
    _run(ann, speaker, clock, 1, 3)
    _place(ann, 4 * S, "room")
    _run(ann, speaker, clock, 4, 6)
    _place(ann, 7 * S, "corridor")  # back within 6 s of leaving it
    _run(ann, speaker, clock, 7, 12)
    assert speaker.said[1:] == ["corridor", "room"]
    _place(ann, 30 * S, "room")  # a later return is a change again
    _run(ann, speaker, clock, 30, 33)
    assert speaker.said[-1] == "room" and len(speaker.said) == 4


def test_a_quick_return_that_then_holds_is_said_when_the_last_word_heard_was_another_place():
    # corridor heard, then room heard; back in the corridor within return_s: silent at first
    # (a doorway stepped through and back), said once the corridor holds return_s past its dwell
    ann, speaker, clock = _start(SpeechConfig(dwell_s=1.0, return_s=4.0))
    _place(ann, 1 * S, "corridor")
    _run(ann, speaker, clock, 1, 3)
    _place(ann, 4 * S, "room")
    _run(ann, speaker, clock, 4, 6)
    _place(ann, 7 * S, "corridor")
    _run(ann, speaker, clock, 7, 11.8)
    assert speaker.said[1:] == ["corridor", "room"]
    _run(ann, speaker, clock, 11.8, 12.5)  # 1 s of dwell and 4 s of return_s after 7 s
    assert speaker.said[1:] == ["corridor", "room", "corridor"]
    _run(ann, speaker, clock, 12.5, 30)
    assert len(speaker.said) == 4  # once
    # a return whose place between was not heard (its word never started) stays silent
    ann, speaker, clock = _start(SpeechConfig(dwell_s=1.0, return_s=4.0))
    _place(ann, 1 * S, "corridor")
    _run(ann, speaker, clock, 1, 3)
    _place(ann, 4 * S, "room")
    _run(ann, speaker, clock, 4, 4.5)  # the filter leaves the room before its dwell
    _place(ann, int(4.6 * S), "corridor")
    _run(ann, speaker, clock, 4.6, 20)
    assert speaker.said[1:] == ["corridor"]


def test_a_failure_is_an_error_in_health_and_is_retried():
    ann, speaker, clock = _start(SpeechConfig(retry_s=1.0))
    _place(ann, 0, "stairs")
    ann.poll(1 * S)
    speaker.end(FAILED, "aplay: main:850: audio open error: No such file or directory")
    events = ann.poll(int(1.1 * S))
    kinds = [(e["type"], e.get("state")) for e in events]
    assert kinds == [("speech", "failed"), ("error", None)]
    assert events[1]["source"] == "speech" and "audio open error" in events[1]["message"]
    assert ann.health()["state"] == "failed" and "audio open error" in ann.health()["error"]
    assert ann.poll(int(1.5 * S)) == []  # waits retry_s
    ann.poll(int(2.2 * S))
    assert speaker.said[-1] == "stairs"  # retried
    speaker.end()
    ann.poll(int(2.3 * S))
    assert ann.health()["state"] == "ok" and ann.health()["played"] == 2


def test_sensor_lost_is_urgent_and_back_is_info():
    ann, speaker, clock = _start()
    ann.poll(1 * S, {"camera": "ok", "imu": "ok"})
    ann.repeat()
    ann.poll(2 * S, {"camera": "ok", "imu": "ok"})
    events = ann.poll(3 * S, {"camera": "reopening", "imu": "ok"})
    assert speaker.said[-1] == "camera lost"
    assert [e["priority"] for e in events if e["state"] == "started"] == [URGENT]
    speaker.end()
    ann.poll(4 * S, {"camera": "reopening", "imu": "ok"})
    ann.poll(5 * S, {"camera": "ok", "imu": "ok"})
    assert speaker.said[-1] == "camera back"
    assert speaker.said.count("camera lost") == 1


def test_the_wearer_commands():
    ann, speaker, clock = _start(SpeechConfig(volume=100))
    ann.repeat()
    ann.poll(0)
    assert speaker.said[-1] == "helmet ready"
    speaker.end()
    ann.volume(+1)
    ann.poll(0)
    assert speaker.said[-1] == "volume 6" and speaker.volumes[-1] == 120
    speaker.end()
    ann.verbosity(-1)
    ann.poll(0)
    assert speaker.said[-1] == "places only"
    speaker.end()
    ann.where_am_i()
    ann.poll(0)
    assert speaker.said[-1] == "place not known yet"
    speaker.end()
    ann.mute()
    ann.poll(0)
    assert speaker.said[-1] == "speech muted"
    speaker.end()
    _place(ann, 1 * S, "corridor")
    _run(ann, speaker, clock, 1, 4)
    assert speaker.said[-1] == "speech muted"  # muted: the normal place is not said
    _place(ann, 5 * S, "stairs")
    _run(ann, speaker, clock, 5, 6)
    assert speaker.said[-1] == "stairs"  # urgent: said even muted
    ann.unmute()
    ann.poll(6 * S)
    assert speaker.said[-1] == "speech on"
    speaker.end()
    clock.t = 50 * S
    ann.where_am_i()
    ann.poll(50 * S)
    assert speaker.said[-1] == "stairs, for 45 seconds"


def test_stairs_going_up_from_the_odometry():
    ann, speaker, clock = _start()
    for k in range(21):  # 2 s climbing 0.3 m/s along world up = -y
        ann.observe(
            {
                "type": "pose",
                "t_ns": k * S // 10,
                "position": [0.5 * k / 10, -0.3 * k / 10, 0.0],
                "orientation": [1.0, 0.0, 0.0, 0.0],
                "up": [0.0, -1.0, 0.0],
            }
        )
    _place(ann, 2 * S, "stairs")
    _run(ann, speaker, clock, 2, 3)
    assert speaker.said[-1] == "stairs going up"


def test_clock_hours():
    forward, up = np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.0, -1.0])  # the sim's camera
    right = np.cross(forward, up)
    assert np.allclose(right, [1.0, 0.0, 0.0])  # camera x is the wearer's right
    assert clock_hour(forward, forward, up) == 12
    assert clock_hour(right, forward, up) == 3
    assert clock_hour(-forward, forward, up) == 6
    sixty_left = -right * math.sin(math.pi / 3) + forward * math.cos(math.pi / 3)
    assert clock_hour(sixty_left, forward, up) == 10


LAYOUT = {
    "type": "layout",
    "t_ns": 0,
    "floor_polygon": [[-2.0, -1.5], [2.1, -1.5], [2.1, 3.6], [-2.0, 3.6]],
    # floor frame: x = camera x (right), y = up x x; with up = -z_cam: y = -y_cam = forward
    "openings": [{"from": [2.1, 0.0], "to": [2.1, 1.0]}, {"from": [-0.5, 3.6], "to": [0.5, 3.6]}],
    "consistency": 1.03,  # the box's score: not what the voice goes by
    "confidence": 0.9,  # the share of the walls' outline under seen boundary lines
    "up_cam": [0.0, 0.0, -1.0],
}


def test_layout_summary_in_clock_directions_at_the_moment_of_speaking():
    fwd = (0.0, -1.0, 0.0)
    text = layout_summary(LAYOUT, None, None, fwd, min_confidence=0.6)
    assert text == "about 4 by 5 metres, openings at 3 and 12 o'clock"
    # the head turned 90 degrees right since the layout: the door ahead is now at 9 o'clock,
    # the one on the right is ahead
    c, s = math.cos(math.pi / 2), math.sin(math.pi / 2)
    yaw_right = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # about camera z (down)
    text = layout_summary(LAYOUT, np.eye(3), yaw_right, fwd, min_confidence=0.6)
    assert text == "about 4 by 5 metres, openings at 9 and 12 o'clock"
    low = dict(LAYOUT, confidence=0.5, consistency=1.1)  # a high box score does not help
    assert layout_summary(low, None, None, fwd, min_confidence=0.6) is None
    # a layout event recorded before the layout had a confidence: its shape is not said
    old = {k: v for k, v in LAYOUT.items() if k != "confidence"}
    assert layout_summary(old, None, None, fwd, min_confidence=0.6) is None


def test_a_room_is_said_with_its_layout():
    ann, speaker, clock = _start()
    _place(ann, 1 * S, "room")
    ann.observe(dict(LAYOUT, t_ns=1 * S))
    _run(ann, speaker, clock, 1, 3)
    assert speaker.said[-1] == "room, about 4 by 5 metres"  # its openings not by default
    ann, speaker, clock = _start(SpeechConfig(say_openings=True))
    _place(ann, 1 * S, "room")
    ann.observe(dict(LAYOUT, t_ns=1 * S))
    _run(ann, speaker, clock, 1, 3)
    assert speaker.said[-1] == "room, about 4 by 5 metres, openings at 3 and 12 o'clock"


def test_board_problems_from_a_fake_sysfs(tmp_path):
    power, thermal = tmp_path / "power_supply", tmp_path / "thermal"
    (power / "BAT0").mkdir(parents=True)
    (power / "BAT0" / "type").write_text("Battery\n")
    (power / "BAT0" / "status").write_text("Discharging\n")
    (power / "BAT0" / "capacity").write_text("12\n")
    (power / "AC").mkdir()
    (power / "AC" / "type").write_text("Mains\n")
    (thermal / "thermal_zone0").mkdir(parents=True)
    (thermal / "thermal_zone0" / "temp").write_text("83500\n")
    board = BoardMonitor(power, thermal, tmp_path, BoardLimits(disk_free_mb=1e12))
    problems = board.problems()
    assert problems["battery_low"] == {"percent": 12}
    assert problems["too_hot"] == {"celsius": 83.5}
    assert "disk_full" in problems
    speaker, clock = FakeSpeaker(), Clock()
    ann = Announcer(speaker, clock=clock, board=board)
    _run(ann, speaker, clock, 0, 1)
    # urgent first, then the disk (normal), then "ready" (info)
    assert speaker.said == [
        "battery low, 12 percent",
        "helmet too hot",
        "recording disk full",
        "helmet ready",
    ]
    _run(ann, speaker, clock, 1, 60)
    assert len(speaker.said) == 4  # not repeated within board_repeat_s
    assert BoardMonitor(tmp_path / "no", tmp_path / "no").problems() == {}


def test_catalogue_has_every_key_and_fills_fields():
    assert messages.text("layout.openings", clocks="2 and 9") == "openings at 2 and 9 o'clock"
    assert messages.join(["2", "5", "9"]) == "2, 5 and 9"
    assert messages.duration(3) == "3 seconds" and messages.duration(200) == "3 minutes"
    assert messages.text("ready", "xx") == "helmet ready"  # unknown language: English
    assert "| `place.stairs` | stairs |" in messages.markdown_table()


def test_speech_config_checks():
    with pytest.raises(ValueError, match=r"volume = 300: expected an integer from 0 to 200"):
        SpeechConfig(volume=300)
    with pytest.raises(ValueError, match=r"\[speech\] language = 'xx'"):
        SpeechConfig(language="xx")
    # a share of the walls' outline now, no longer the box score (up to 1.25)
    with pytest.raises(ValueError, match=r"layout_confidence = 1.1: expected a number from 0 to 1"):
        SpeechConfig(layout_confidence=1.1)


def test_speech_events_in_a_recorded_mcap_read_back(tmp_path):
    from device.recorder import TOPIC_SPEECH, ResultsRecorder
    from hal.recording import SessionWriter
    from hal.recording.reader import SessionReader

    ann, speaker, clock = _start()
    _place(ann, 1 * S, "stairs")
    events = _run(ann, speaker, clock, 1, 2)
    path = tmp_path / "s.mcap"
    writer = SessionWriter(path)
    recorder = ResultsRecorder(writer)
    for event in events:
        recorder.write_event(event)
    writer.close()
    with SessionReader(path) as reader:
        got = [m for m in reader.messages() if m.topic == TOPIC_SPEECH]
    assert [(m.message["text"], m.message["state"]) for m in got] == [
        ("stairs", "started"),
        ("stairs", "finished"),
    ]


def test_speech_and_helmet_sections_of_the_configuration(tmp_path):
    from device.config import ConfigError, load_config

    path = tmp_path / "omnihelm.toml"
    path.write_text(
        '[speech]\nrate = 150\noutput = "plughw:1,0"\nmin_confidence = 0.7\n'
        "[helmet]\nforward = [0, 0, 2]\n"
    )
    config = load_config(config_file=path, env={})
    assert config.speech.rate == 150 and config.speech.output == "plughw:1,0"
    assert config.speech.min_confidence == 0.7 and config.helmet.forward == (0.0, 0.0, 1.0)
    path.write_text("[speech]\nvolume = 300\n")
    with pytest.raises(ConfigError, match=r"\[speech\] volume = 300: expected an integer from 0"):
        load_config(config_file=path, env={})
    with pytest.raises(ConfigError, match="non-zero direction"):
        load_config({("helmet", "forward"): "0,0,0"}, env={})


# ------------------------------------------------------------------ earcons, re-said places
def _wav_kind(wav):
    from device.earcons import EARCONS, earcon_wav

    return next(k for k in EARCONS if earcon_wav(k) == wav) if wav is not None else None


def test_earcons_instead_of_the_word_at_verbosity_1_and_before_it_at_2():
    ann, speaker, clock = _start(SpeechConfig(earcons=True, verbosity=1, say_openings=True))
    _place(ann, 1 * S, "corridor")
    events = _run(ann, speaker, clock, 1, 3)
    assert speaker.said[-1] == "" and _wav_kind(speaker.sounds[-1]) == "corridor"
    (started,) = [e for e in events if e["state"] == "started"]
    assert started["earcon"] == "corridor" and started["text"] == "" and started["place"]
    ann.repeat()  # the wearer did not know the tones: repeat says the word
    _run(ann, speaker, clock, 3, 4)
    assert speaker.said[-1] == "corridor" and speaker.sounds[-1] is None
    ann.verbosity(+1)
    _run(ann, speaker, clock, 4, 5)
    _place(ann, 10 * S, "room")
    ann.observe(dict(LAYOUT, t_ns=10 * S))
    _run(ann, speaker, clock, 10, 13)
    assert speaker.said[-1] == "room, about 4 by 5 metres, openings at 3 and 12 o'clock"
    assert _wav_kind(speaker.sounds[-1]) == "room"


def test_with_earcons_a_hazard_keeps_its_word_after_its_tones():
    ann, speaker, clock = _start(SpeechConfig(earcons=True, verbosity=1))
    for k in range(21):  # going down the stairs: world up = +z
        ann.observe(
            {
                "type": "pose",
                "t_ns": k * S // 10,
                "position": [0.0, 0.0, -0.3 * k / 10],
                "orientation": [1.0, 0.0, 0.0, 0.0],
                "up": [0.0, 0.0, 1.0],
            }
        )
    _place(ann, 2 * S, "stairs")
    events = _run(ann, speaker, clock, 2, 3)
    assert speaker.said[-1] == "stairs going down"
    assert _wav_kind(speaker.sounds[-1]) == "stairs down"
    (started,) = [e for e in events if e["state"] == "started"]
    assert started["priority"] == URGENT and started["earcon"] == "stairs down"
    _place(ann, 10 * S, "elevator")
    _run(ann, speaker, clock, 10, 11)
    assert speaker.said[-1] == "elevator" and _wav_kind(speaker.sounds[-1]) == "elevator"


def test_earcons_are_cut_and_failed_like_words():
    ann, speaker, clock = _start(SpeechConfig(earcons=True, verbosity=1, retry_s=1.0))
    _place(ann, 1 * S, "door")
    ann.poll(int(2.5 * S))
    assert speaker.playing == "" and _wav_kind(speaker.sounds[-1]) == "door"
    speaker.end(FAILED, "aplay: main:850: audio open error: Device or resource busy")
    events = ann.poll(int(2.6 * S))
    assert [(e["type"], e.get("state")) for e in events] == [("speech", "failed"), ("error", None)]
    assert ann.health()["state"] == "failed"
    ann.poll(int(3.7 * S))
    assert _wav_kind(speaker.sounds[-1]) == "door"  # retried
    ann.poll(int(3.8 * S), {"camera": "ok"})
    events = ann.poll(4 * S, {"camera": "reopening"})
    assert speaker.said[-1] == "camera lost"
    assert [(e["text"], e["state"]) for e in ann.poll(int(4.1 * S))] == [("", "cut")]


def test_earcons_need_a_player():
    with pytest.raises(ValueError, match=r'earcons = true with player = "": expected a player'):
        SpeechConfig(earcons=True, player="")


def test_a_place_cut_by_a_sensor_word_is_said_again_if_still_current():
    ann, speaker, clock = _start()
    ann.poll(0, {"camera": "ok"})
    _place(ann, 1 * S, "corridor")
    ann.poll(int(2.5 * S), {"camera": "ok"})
    assert speaker.playing == "corridor"
    ann.poll(3 * S, {"camera": "reopening"})  # urgent: cuts the corridor
    assert speaker.playing == "camera lost"
    events = ann.poll(int(3.1 * S), {"camera": "reopening"})
    assert [(e["text"], e["state"]) for e in events] == [("corridor", "cut")]
    speaker.end()
    events = ann.poll(int(4.0 * S), {"camera": "reopening"})
    assert speaker.playing == "corridor"  # said again after the urgent word, the same id
    started = [e for e in events if e["state"] == "started"]
    assert started[0]["id"] == [e["id"] for e in events if e["text"] == "corridor"][0]
    speaker.end()
    ann.poll(int(4.1 * S), {"camera": "reopening"})
    # a place the filter left while the urgent word played is not said again; nor a stale one
    _place(ann, 10 * S, "room")
    ann.poll(int(11.5 * S), {"camera": "reopening"})
    assert speaker.playing == "room"
    ann.poll(12 * S, {"camera": "ok"})
    ann.poll(int(12.1 * S), {"imu": "ok"})
    ann.poll(int(12.2 * S), {"imu": "failed"})
    assert speaker.playing == "motion sensor lost"
    _place(ann, int(12.3 * S), "door")  # the filter moved on (not said yet: its dwell)
    speaker.end()
    ann.poll(int(12.4 * S))
    assert speaker.playing != "room"
    assert speaker.said.count("room") == 1


def test_a_place_cut_by_its_own_stale_age_is_dropped():
    ann, speaker, clock = _start(SpeechConfig(stale_s=2.0))
    ann.poll(0, {"camera": "ok"})
    _place(ann, 1 * S, "corridor")
    ann.poll(int(2.5 * S), {"camera": "ok"})
    ann.poll(3 * S, {"camera": "reopening"})
    ann.poll(int(3.1 * S))
    ann.poll(int(5.0 * S))  # the urgent word still plays: the corridor is now 2.5 s old
    speaker.end()
    ann.poll(int(5.1 * S))
    assert speaker.said.count("corridor") == 1 and speaker.playing is None


def test_a_room_seen_at_an_angle_is_said_with_its_own_size():
    from device.stages import layout_line
    from pipeline.geometry import floor_size

    c, s = math.cos(math.radians(40)), math.sin(math.radians(40))
    R = np.array([[c, -s], [s, c]])
    box = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 6.0], [0.0, 6.0]]) @ R.T
    assert floor_size(box) == pytest.approx((4.0, 6.0))
    ell = np.array([[0, 0], [5, 0], [5, 2], [2, 2], [2, 4], [0, 4]], float) @ R.T
    assert floor_size(ell) == pytest.approx((4.0, 5.0))
    text = layout_summary(
        dict(LAYOUT, floor_polygon=box.tolist(), openings=[]),
        None,
        None,
        (0.0, -1.0, 0.0),
        min_confidence=0.6,
    )
    assert text == "about 4 by 6 metres"  # the camera-frame bounding box would be 7 by 7
    # the console's and the recording's line gives the same size (it gave the bounding box)
    line = layout_line({"floor_polygon": box.tolist(), "openings": [{}]})
    assert line == "4.0 x 6.0 m, 1 opening"
    assert layout_line({"floor_polygon": None, "reason": "no floor lines"}) == (
        "no layout: no floor lines"
    )


def test_a_room_whose_walls_the_lines_hardly_measure_is_said_without_its_shape():
    ann, speaker, clock = _start()
    _place(ann, 1 * S, "room")
    ann.observe(dict(LAYOUT, t_ns=1 * S, confidence=0.65))  # below the default 0.7
    _run(ann, speaker, clock, 1, 3)
    assert speaker.said[-1] == "room"


def test_a_waiting_room_is_summed_up_with_the_directions_of_when_it_starts():
    from pipeline.geometry import quat_from_matrix

    def pose(t, R):
        q = quat_from_matrix(R).tolist()
        ann.observe({"type": "pose", "t_ns": t, "position": [0.0, 0.0, 0.0], "orientation": q})

    ann, speaker, clock = _start(SpeechConfig(say_openings=True))
    pose(0, np.eye(3))
    _place(ann, 1 * S, "room")
    ann.observe(dict(LAYOUT, t_ns=1 * S))
    ann.repeat()  # an answer plays while the room's dwell ends: the room waits
    ann.poll(int(1.0 * S))
    ann.poll(int(2.6 * S))
    assert speaker.playing == "helmet ready"
    c, s = math.cos(math.pi / 2), math.sin(math.pi / 2)
    pose(int(2.8 * S), np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]))  # turned right
    speaker.end()
    ann.poll(3 * S)
    assert speaker.playing == "room, about 4 by 5 metres, openings at 9 and 12 o'clock"


def test_with_earcons_a_place_without_tones_keeps_its_word():
    ann, speaker, clock = _start(SpeechConfig(earcons=True, verbosity=1))
    _place(ann, 1 * S, "outdoor")
    events = _run(ann, speaker, clock, 1, 3)
    assert speaker.said[-1] == "outside" and speaker.sounds[-1] is None
    assert "earcon" not in [e for e in events if e["state"] == "started"][0]


def test_openings_are_said_only_when_the_setting_asks_for_them():
    fwd = (0.0, -1.0, 0.0)
    assert not SpeechConfig().say_openings  # the layout's doorways are right 13 % of the time
    assert layout_summary(LAYOUT, None, None, fwd, min_confidence=0.6, openings=False) == (
        "about 4 by 5 metres"
    )


# ---------------------------------------------------------------- a refined layout's size
#: a room of 2.6 by 3.4 m (said "about 3 by 3 metres"), another of 4.1 by 5.1 m ("4 by 5")
SMALL = [[-1.3, -1.0], [1.3, -1.0], [1.3, 2.4], [-1.3, 2.4]]
RESOLUTION = {"resolution_m": 0.15, "resolution_rel": 0.05}  # [layout] merge_m, merge_rel


def _refined(ann, t, confidence=0.8, polygon=None):
    """A fused layout of the room's frames (the layout stage's ``"refined": true``)."""
    event = dict(LAYOUT, t_ns=int(t * S), confidence=confidence, refined=True, **RESOLUTION)
    if polygon is not None:
        event["floor_polygon"] = polygon
    ann.observe(event)


def _room_said_without_its_size(config=None):
    """ "room" said at 2.5 s (1.5 s dwell) and finished: its change's layout not confident."""
    ann, speaker, clock = _start(config)
    _place(ann, 1 * S, "room")
    ann.observe(dict(LAYOUT, t_ns=1 * S, confidence=0.5, refined=False, **RESOLUTION))
    _run(ann, speaker, clock, 1, 3)
    assert speaker.said[1:] == ["room"]
    return ann, speaker, clock


def test_a_refined_confident_layout_after_the_word_is_said_once_alone():
    ann, speaker, clock = _room_said_without_its_size()
    _refined(ann, 3.5)
    events = _run(ann, speaker, clock, 3.5, 5)
    assert speaker.said[1:] == ["room", "about 4 by 5 metres"]
    (started,) = [e for e in events if e["state"] == "started"]
    assert (started["kind"], started["priority"], started["place"]) == ("size", NORMAL, "room")
    assert ann.last_text == "about 4 by 5 metres"  # what "repeat" says
    # a second refined layout, another size and more confident: not said (once per place)
    _refined(ann, 6, confidence=0.95, polygon=SMALL)
    _run(ann, speaker, clock, 6, 20)
    assert speaker.said[1:] == ["room", "about 4 by 5 metres"]


def test_a_size_said_with_the_word_is_not_said_again_alone():
    ann, speaker, clock = _start()
    _place(ann, 1 * S, "room")
    ann.observe(dict(LAYOUT, t_ns=1 * S, refined=False, **RESOLUTION))  # confident at once
    _run(ann, speaker, clock, 1, 3)
    _refined(ann, 3.5, polygon=SMALL)
    _run(ann, speaker, clock, 3.5, 10)
    assert speaker.said[1:] == ["room, about 4 by 5 metres"]


def test_a_refined_layout_that_comes_while_the_word_waits_is_said_with_it():
    ann, speaker, clock = _start()
    ann.repeat()  # an answer plays past the room's dwell: the room waits
    ann.poll(0)
    _place(ann, 1 * S, "room")
    ann.observe(dict(LAYOUT, t_ns=1 * S, confidence=0.5, refined=False, **RESOLUTION))
    ann.poll(int(2.6 * S))
    _refined(ann, 2.7)
    speaker.end()
    _run(ann, speaker, clock, 2.8, 10)
    assert speaker.said[2:] == ["room, about 4 by 5 metres"]


def test_a_place_change_before_the_size_is_due_drops_it():
    # the word took the only token: the size waits for the next (15 s) ...
    config = SpeechConfig(max_per_minute=4, place_burst=1)
    ann, speaker, clock = _room_said_without_its_size(config)
    _refined(ann, 3.5)
    _run(ann, speaker, clock, 3.5, 10)
    assert speaker.said[1:] == ["room"]
    _place(ann, 12 * S, "corridor")  # ... and the filter leaves the room before it
    _run(ann, speaker, clock, 12, 40)
    assert speaker.said[1:] == ["room", "corridor"]
    # queued behind an answer, the size is dropped when the filter leaves the room
    ann, speaker, clock = _room_said_without_its_size()
    ann.repeat()
    ann.poll(int(3.1 * S))
    _refined(ann, 3.2)
    ann.poll(int(3.2 * S))
    assert [u.kind for u in ann._queue] == ["size"]
    _place(ann, int(3.3 * S), "corridor")
    ann.poll(int(3.4 * S))
    assert ann._queue == []
    speaker.end()
    _run(ann, speaker, clock, 3.5, 10)
    assert speaker.said[1:] == ["room", "room", "corridor"]  # the answer was "room" again
    # the filter out of the room and back while the size waits: dropped as well
    ann, speaker, clock = _room_said_without_its_size()
    ann.repeat()
    ann.poll(int(3.1 * S))
    _refined(ann, 3.2)
    ann.poll(int(3.2 * S))
    _place(ann, int(3.3 * S), "corridor")
    _place(ann, int(3.35 * S), "room")
    ann.poll(int(3.4 * S))
    assert ann._queue == []


def test_a_size_waiting_past_stale_s_is_dropped():
    ann, speaker, clock = _room_said_without_its_size(SpeechConfig(stale_s=2.0))
    ann.repeat()  # a long answer holds the speaker
    ann.poll(int(3.1 * S))
    _refined(ann, 3.2)
    ann.poll(int(3.2 * S))
    ann.poll(int(5.3 * S))  # 2.1 s queued
    speaker.end()
    _run(ann, speaker, clock, 5.4, 20)
    assert speaker.said[1:] == ["room", "room"]


def test_an_unconfident_refined_layout_says_nothing():
    ann, speaker, clock = _room_said_without_its_size()
    _refined(ann, 3.5, confidence=0.65)  # below [speech] layout_confidence 0.7
    _run(ann, speaker, clock, 3.5, 20)
    assert speaker.said[1:] == ["room"]


def test_at_verbosity_1_no_size_is_said():
    ann, speaker, clock = _room_said_without_its_size(SpeechConfig(verbosity=1))
    _refined(ann, 3.5)
    _run(ann, speaker, clock, 3.5, 20)
    assert speaker.said[1:] == ["room"]


def test_a_refined_layout_of_another_place_is_not_said():
    ann, speaker, clock = _room_said_without_its_size()
    _place(ann, 4 * S, "corridor")  # not said yet (dwell), the room still announced
    _refined(ann, 4.5)  # the corridor's frames
    _run(ann, speaker, clock, 4, 5)
    assert speaker.said[1:] == ["room"]
    # back in the room before the corridor was said: a layout of its frames from before the
    # filter came back is not this stay's
    _place(ann, 5 * S, "room")
    _run(ann, speaker, clock, 5, 10)
    assert speaker.said[1:] == ["room"]
    _refined(ann, 10)
    _run(ann, speaker, clock, 10, 12)
    assert speaker.said[1:] == ["room", "about 4 by 5 metres"]


def test_a_size_the_wearer_heard_in_an_answer_is_said_only_when_it_changed():
    for polygon, said in (
        (np.add(LAYOUT["floor_polygon"], [[0.1, 0.0]] * 4).tolist(), []),  # same words
        ([[-2.0, -1.5], [2.2, -1.5], [2.2, 3.7], [-2.0, 3.7]], []),  # within 0.15 m / 5 %
        (SMALL, ["about 3 by 3 metres"]),
    ):
        ann, speaker, clock = _room_said_without_its_size()
        _refined(ann, 3.2, confidence=0.75)
        clock.t = int(3.2 * S)
        ann.where_am_i()  # answered before the size was due: "room, for 2 seconds, about 4 by 5"
        events = _run(ann, speaker, clock, 3.2, 3.4)
        answer = [e["text"] for e in events if e["state"] == "started"]
        assert answer == ["room, for 2 seconds, about 4 by 5 metres"]
        _refined(ann, 4, polygon=polygon)
        _run(ann, speaker, clock, 4, 10)
        assert speaker.said[3:] == said, polygon


def test_a_return_to_the_room_does_not_say_its_size_again():
    ann, speaker, clock = _room_said_without_its_size(SpeechConfig(return_s=6.0))
    _refined(ann, 3.5)
    _run(ann, speaker, clock, 3.5, 5)
    _place(ann, 6 * S, "door")
    _run(ann, speaker, clock, 6, 8)
    _place(ann, 9 * S, "room")  # back within 6 s: not announced, the same room
    ann.observe(dict(LAYOUT, t_ns=9 * S, confidence=0.5, refined=False, **RESOLUTION))
    _refined(ann, 10, polygon=SMALL)
    _run(ann, speaker, clock, 9, 16)
    assert speaker.said[1:] == ["room", "about 4 by 5 metres", "door"]
    # held past its dwell and return_s, after "door" was heard: the word again, not the size
    _run(ann, speaker, clock, 16, 25)
    assert speaker.said[1:] == ["room", "about 4 by 5 metres", "door", "room"]
