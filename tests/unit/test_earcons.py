"""device.earcons: the tones of each place kind, as WAV bytes (played by the speaker's thread:
tests/unit/test_speaker.py)."""

from __future__ import annotations

import io
import wave

import numpy as np
import pytest

from device.earcons import (
    EARCONS,
    LEVEL,
    SAMPLE_RATE,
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
