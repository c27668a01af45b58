"""device.earcons: the tones of each place kind, as WAV bytes, played through a fake aplay."""

from __future__ import annotations

import io
import os
import threading
import wave

import numpy as np
import pytest

from device.earcons import (
    EARCONS,
    LEVEL,
    SAMPLE_RATE,
    EarconError,
    EarconPlayer,
    earcon_duration_s,
    earcon_wav,
    synthesize,
)


def _samples(wav: bytes) -> np.ndarray:
    with wave.open(io.BytesIO(wav)) as w:
        assert (w.getnchannels(), w.getsampwidth(), w.getframerate()) == (1, 2, SAMPLE_RATE)
        return np.frombuffer(w.readframes(w.getnframes()), dtype="<i2").astype(float)


@pytest.mark.parametrize("kind", list(EARCONS))
def test_each_earcon_is_its_tones_at_their_pitch_without_clicks(kind):
    x = _samples(earcon_wav(kind))
    assert len(x) == pytest.approx(earcon_duration_s(kind) * SAMPLE_RATE, abs=len(EARCONS[kind]))
    assert earcon_duration_s(kind) <= 0.5
    assert np.abs(x).max() == pytest.approx(LEVEL * 32767, abs=1)
    assert abs(x[0]) < 1 and abs(x[-1]) < 0.02 * 32767  # ramps: no step at the ends
    start = 0
    for tone in EARCONS[kind]:
        n = int(round(tone.dur_s * SAMPLE_RATE))
        seg = x[start : start + n]
        spectrum = np.abs(np.fft.rfft(seg * np.hanning(n), 8 * n))
        peak_hz = np.argmax(spectrum) * SAMPLE_RATE / (8 * n)
        assert peak_hz == pytest.approx(tone.freq_hz, rel=0.01)
        gap = x[start + n : start + n + int(round(tone.gap_s * SAMPLE_RATE))]
        assert not gap.any()
        start += n + len(gap)


def test_kinds_differ_and_volume_scales():
    assert len({earcon_wav(k) for k in EARCONS}) == len(EARCONS)
    assert np.abs(_samples(earcon_wav("room", volume=0.5))).max() == pytest.approx(
        0.5 * LEVEL * 32767, abs=1
    )
    assert not _samples(earcon_wav("room", volume=0.0)).any()


def test_bad_kind_and_volume():
    with pytest.raises(ValueError, match="unknown place kind; expected one of corridor, room"):
        earcon_wav("kitchen")
    with pytest.raises(ValueError, match="0..1"):
        earcon_wav("room", volume=1.5)
    with pytest.raises(ValueError, match="at least"):
        synthesize((EARCONS["door"][0].__class__(440.0, 0.01),))


def _program(tmp_path, name, body):
    path = tmp_path / name
    path.write_text("#!/bin/sh\n" + body)
    path.chmod(0o755)
    return str(path)


def test_the_player_gives_the_wav_to_aplay_on_the_device(tmp_path):
    out, args = tmp_path / "played.wav", tmp_path / "args"
    exe = _program(tmp_path, "aplay", f'echo "$@" > {args}\ncat > {out}\n')
    wav = earcon_wav("door")
    assert EarconPlayer("plughw:1,0", command=exe).play(wav) is True
    assert out.read_bytes() == wav
    assert args.read_text().split() == ["-q", "-D", "plughw:1,0", "-"]


def test_a_failing_aplay_is_an_error_with_its_message(tmp_path):
    exe = _program(
        tmp_path,
        "aplay",
        "cat > /dev/null\n"
        "echo 'ALSA lib pcm.c:2666:(snd_pcm_open_noupdate) Unknown PCM plughw:9' >&2\n"
        "echo 'aplay: main:831: audio open error: No such file or directory' >&2\nexit 1\n",
    )
    with pytest.raises(EarconError, match="status 1: aplay: main:831: audio open error"):
        EarconPlayer("plughw:9", command=exe).play(earcon_wav("room"))


def test_a_player_that_dies_before_reading_is_an_error(tmp_path):
    exe = _program(tmp_path, "aplay", "echo 'aplay: cannot open' >&2\nexit 2\n")
    with pytest.raises(EarconError, match="status 2: aplay: cannot open"):
        EarconPlayer(command=exe).play(earcon_wav("elevator"))


def test_a_blocked_device_is_a_failure_in_time(tmp_path):
    exe = _program(tmp_path, "aplay", "exec sleep 30\n")
    with pytest.raises(EarconError, match=r"still playing .*\(a blocked audio device\?\)"):
        EarconPlayer(command=exe, slack_s=0.1).play(earcon_wav("corridor"))


def test_stop_cuts_the_earcon_from_another_thread(tmp_path):
    started = tmp_path / "started"
    os.mkfifo(started)
    exe = _program(tmp_path, "aplay", f"echo go > {started}\nexec sleep 30\n")
    player = EarconPlayer(command=exe)
    result = []
    thread = threading.Thread(target=lambda: result.append(player.play(earcon_wav("stairs"))))
    thread.start()
    with open(started) as fifo:  # blocks until the player has started
        assert fifo.read().strip() == "go"
    player.stop()
    thread.join(10.0)
    assert result == [False]


def test_a_missing_player_is_said_at_construction():
    with pytest.raises(FileNotFoundError, match="alsa-utils"):
        EarconPlayer(command="no-such-aplay-omnihelm")
