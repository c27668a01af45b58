"""device.speaker: espeak-ng through a player, its failures detected (fake programs at the
process boundary: tests/fakes/fake_audio.py)."""

from __future__ import annotations

import threading

import pytest

from device.speaker import CUT, FAILED, FINISHED, EspeakSpeaker
from tests.fakes.fake_audio import make_fake_audio


class Outcomes:
    def __init__(self):
        self.items = []
        self._cond = threading.Condition()

    def __call__(self, outcome, reason):
        with self._cond:
            self.items.append((outcome, reason))
            self._cond.notify_all()

    def wait(self, n=1, timeout=10.0):
        with self._cond:
            assert self._cond.wait_for(lambda: len(self.items) >= n, timeout), self.items
        return self.items


def _speaker(audio, **kw):
    return EspeakSpeaker(audio.espeak, "en", which=audio.which, **kw)


@pytest.fixture
def audio(tmp_path):
    return make_fake_audio(tmp_path / "card")


def test_plays_through_the_player_with_voice_rate_and_volume(audio):
    speaker = _speaker(audio)
    done = Outcomes()
    speaker.say("corridor", rate=160, volume=120, on_end=done)
    assert done.wait() == [(FINISHED, "")]
    speaker.close()
    assert audio.said == ["-v en -s 160 -a 120 --stdout corridor"]
    assert audio.played == 1


@pytest.mark.parametrize(
    ("flag", "expect"),
    [
        ("snd", "aplay: main:850: audio open error: No such file or directory"),
        ("busy", "aplay: main:850: audio open error: Device or resource busy"),
    ],
)
def test_no_device_or_busy_device_is_a_failure(audio, flag, expect):
    audio.set(flag, on=flag != "snd")  # the device removed, or held by another program
    speaker = _speaker(audio)
    done = Outcomes()
    speaker.say("stairs", rate=175, volume=100, on_end=done)
    assert done.wait() == [(FAILED, expect)]
    speaker.close()


def test_espeak_playing_itself_exits_0_without_a_device_and_is_still_a_failure(audio):
    audio.set("snd", on=False)
    speaker = _speaker(audio, player="")
    done = Outcomes()
    speaker.say("room", rate=175, volume=100, on_end=done)
    ((outcome, reason),) = done.wait()
    speaker.close()
    assert outcome == FAILED and "ALSA lib confmisc.c:855" in reason


def test_missing_voice_and_missing_program_are_failures(audio):
    done = Outcomes()
    speaker = EspeakSpeaker(audio.espeak, "xx", which=audio.which)
    speaker.say("room", rate=175, volume=100, on_end=done)
    speaker.close()
    gone = EspeakSpeaker("espeak-ng", which=lambda name: None)
    gone.say("room", rate=175, volume=100, on_end=done)
    gone.close()
    (a, why_a), (b, why_b) = done.wait(2)
    assert a == b == FAILED
    assert why_a == "espeak-ng: Failed to read voice 'xx'"
    assert why_b.startswith("espeak-ng: not installed")


def test_a_new_utterance_cuts_the_current_one(audio):
    audio.set("hang")  # the player never ends by itself
    speaker = _speaker(audio)
    first, second = Outcomes(), Outcomes()
    speaker.say("corridor, about 4 by 5 metres", rate=175, volume=100, on_end=first)
    assert first.items == []  # say() returned while the player runs: nothing waits for audio
    speaker.say("stairs", rate=175, volume=100, on_end=second)
    assert first.wait() == [(CUT, "")]
    speaker.cut()
    assert second.wait() == [(CUT, "")]
    speaker.close()


def test_a_playback_that_never_ends_is_a_failure(audio):
    audio.set("hang")
    ticks = iter(range(0, 10_000, 5))  # each look at the clock: 5 s later
    speaker = _speaker(audio, clock=lambda: float(next(ticks)))
    done = Outcomes()
    speaker.say("room", rate=175, volume=100, on_end=done)
    ((outcome, reason),) = done.wait()
    speaker.close()
    assert outcome == FAILED and reason.startswith("playback stalled past 2 s")


def test_unknown_player_is_refused():
    with pytest.raises(ValueError, match="speech player 'mpv'"):
        EspeakSpeaker(player="mpv")


# ------------------------------------------------------------------ earcons, same thread
def test_an_earcon_goes_to_the_player_then_the_words(audio):
    from device.earcons import earcon_wav

    speaker = _speaker(audio, output="plughw:1,0")
    done = Outcomes()
    wav = earcon_wav("door")
    speaker.say("", rate=175, volume=100, on_end=done, sound=wav)  # the earcon alone
    assert done.wait() == [(FINISHED, "")]
    assert audio.last_wav == wav and audio.played == 1 and audio.said == []
    speaker.say("stairs", rate=175, volume=100, on_end=done, sound=earcon_wav("stairs"))
    assert done.wait(2)[1] == (FINISHED, "")
    speaker.close()
    assert audio.played == 3  # the tones, then the word: one utterance
    assert audio.said == ["-v en -s 175 -a 100 --stdout stairs"]


@pytest.mark.parametrize(
    ("flag", "expect"),
    [
        ("snd", "aplay: main:850: audio open error: No such file or directory"),
        ("busy", "aplay: main:850: audio open error: Device or resource busy"),
    ],
)
def test_an_earcon_that_cannot_play_is_a_failure_and_its_words_are_not_started(audio, flag, expect):
    from device.earcons import earcon_wav

    audio.set(flag, on=flag != "snd")
    speaker = _speaker(audio)
    done = Outcomes()
    speaker.say("room", rate=175, volume=100, on_end=done, sound=earcon_wav("room"))
    assert done.wait() == [(FAILED, expect)]
    speaker.close()
    assert audio.said == []


def test_an_earcon_on_a_blocked_device_is_a_failure_in_time(audio):
    from device.earcons import earcon_wav

    audio.set("hang")
    ticks = iter(range(0, 10_000, 5))
    speaker = _speaker(audio, clock=lambda: float(next(ticks)))
    done = Outcomes()
    speaker.say("", rate=175, volume=100, on_end=done, sound=earcon_wav("corridor"))
    ((outcome, reason),) = done.wait()
    speaker.close()
    assert outcome == FAILED and reason.startswith("playback stalled past 2 s")


def test_an_urgent_word_cuts_an_earcon(audio):
    from device.earcons import earcon_wav

    audio.set("hang")
    speaker = _speaker(audio)
    first, second = Outcomes(), Outcomes()
    speaker.say("", rate=175, volume=100, on_end=first, sound=earcon_wav("elevator"))
    speaker.say("camera lost", rate=175, volume=100, on_end=second)
    assert first.wait() == [(CUT, "")]
    speaker.cut()
    assert second.wait() == [(CUT, "")]
    speaker.close()


def test_earcons_need_a_player_and_a_wav(audio):
    from device.earcons import earcon_wav

    speaker = _speaker(audio, player="")
    done = Outcomes()
    speaker.say("", rate=175, volume=100, on_end=done, sound=earcon_wav("room"))
    assert done.wait() == [(FAILED, "earcons need a player ([speech] player aplay or pw-play)")]
    with pytest.raises(ValueError, match="expected a WAV file's bytes"):
        speaker.say("", rate=175, volume=100, on_end=done, sound=b"not a wav")
    speaker.close()
