"""tools.sizes_said: the daemon's events through the product's announcer, the sizes it says
scored against the truth (synthetic events here; the daemon run is the tool's own)."""

from __future__ import annotations

import pytest

from tools.sizes_said import S, announce, check_stages, score

T0 = 7 * S  # the daemon's clock is the walk's plus an offset


def _events(polygon, confidence=0.9, frames=60, fps=5.0):
    """A walk of ``frames`` frames: a room from frame 0 (its place and layout events), poses."""
    out = []
    for k in range(frames):
        t = T0 + int(k * S / fps)
        out.append(
            {"type": "pose", "seq": k, "t_ns": t, "position": [0.0, 0.0, 0.0],
             "orientation": [1.0, 0.0, 0.0, 0.0], "up": [0.0, 0.0, 1.0]}
        )  # fmt: skip
    out.append({"type": "place", "t_ns": T0, "category": "room", "confidence": 0.9})
    out.append(
        {"type": "layout", "t_ns": T0, "floor_polygon": polygon, "openings": [],
         "confidence": confidence, "consistency": 1.0, "up_cam": [0.0, 0.0, -1.0],
         "refined": False}
    )  # fmt: skip
    return out


BOX = [[0.0, 0.0], [3.0, 0.0], [3.0, 4.0], [0.0, 4.0]]


def test_a_size_said_is_scored_against_the_room_the_camera_stands_in():
    truth = {"place": ["room"] * 60, "size": [(3.1, 4.2)] * 60}
    events = _events(BOX)
    said = announce(events)
    texts = [e["text"] for e in said]
    assert "room, about 3 by 4 metres" in texts
    out = score(said, truth, [e for e in events if e["type"] == "pose"])
    assert out["sizes_said"] == 1 and out["sizes_right"] == 1
    assert out["rooms"] == 1 and out["rooms_said"] == 1
    # the same words in a bigger room are wrong, and so in a corridor
    big = {"place": ["room"] * 60, "size": [(3.1, 6.8)] * 60}
    assert score(said, big, [e for e in events if e["type"] == "pose"])["sizes_right"] == 0
    hall = {"place": ["corridor"] * 60, "size": [(2.0, 4.0)] * 60}
    out = score(said, hall, [e for e in events if e["type"] == "pose"])
    assert out["sizes_right"] == 0 and out["rooms"] == 0


def test_a_layout_below_the_voice_s_confidence_is_not_a_size_said():
    events = _events(BOX, confidence=0.5)
    said = announce(events)
    assert [e["text"] for e in said if e["text"].startswith("room")] == ["room"]
    truth = {"place": ["room"] * 60, "size": [(3.1, 4.2)] * 60}
    out = score(said, truth, [e for e in events if e["type"] == "pose"])
    assert out["sizes_said"] == 0 and out["rooms_said"] == 1


def test_a_place_word_is_right_when_the_camera_was_there_just_before():
    events = _events(BOX)
    said = announce(events)  # "room, about 3 by 4 metres", 1.5 s after the room's first frame
    poses = [e for e in events if e["type"] == "pose"]
    size = [(3.1, 4.2)] * 60
    out = score(said, {"place": ["room"] * 60, "size": size}, poses)
    assert out["words_said"] == 1 and out["words_right"] == 1 and out["words_wrong"] == []
    # the room left 1.1 s before the word (within WORD_BEFORE_S): still its word
    left = {"place": ["room"] * 3 + ["corridor"] * 57, "size": size}
    assert score(said, left, poses)["words_right"] == 1
    # never in a room: a wrong word, named
    out = score(said, {"place": ["corridor"] * 60, "size": size}, poses)
    assert out["words_right"] == 0 and out["words_wrong"] == ["room, about 3 by 4 metres"]


def test_a_walk_whose_daemon_ran_without_a_stage_is_refused_naming_it():
    running = {"place": {"state": "running"}, "layout": {"state": "running"}}
    check_stages([{"type": "health", "stages": running}], "b1.jsonl")  # nothing raised
    off = dict(running, place={"state": "missing", "reason": "no place model at m.npz"})
    events = [{"type": "health", "stages": running}, {"type": "health", "stages": off}]
    with pytest.raises(SystemExit, match=r"^b1.jsonl: the place stage was missing: no place model"):
        check_stages(events, "b1.jsonl")
    with pytest.raises(SystemExit, match="no health event"):
        check_stages(_events(BOX), "b1.jsonl")
