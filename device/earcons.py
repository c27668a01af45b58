"""Earcons: short tones that stand for a place, for a wearer who prefers them to words.

Each place kind has a motif of one to three tones (:data:`EARCONS`), synthesized with numpy
into a WAV (16-bit mono PCM at :data:`SAMPLE_RATE`) by :func:`earcon_wav`, and played by
the speaker's thread through the speech's own player and output (:class:`device.speaker.
EspeakSpeaker`: ``aplay -D OUTPUT`` of the WAV on standard input), so that it is cut and its
failures reported like a word. The announcer (:mod:`device.speech`, ``[speech] earcons``)
decides when one is played instead of the word or before it.

How the motifs were chosen (no listening study yet: to be checked with wearers):

- pitches 520-1000 Hz: where hearing is most sensitive after 2-4 kHz, above most of a
  building's low rumble (ventilation, traffic), and well inside what bone-conduction headsets
  reproduce (they roll off below about 300 Hz); each tone carries its second harmonic at 30 %
  so that it stays audible on small transducers with a weak fundamental;
- one motif shape per kind, told apart by the number of tones and their direction, not by
  absolute pitch (few listeners keep absolute pitch): corridor one tone, room two rising (the
  space opens), door two short equal knocks, elevator the two-tone "ding-dong" of a lift's
  bell, stairs three quick high tones (urgent), rising for up, falling for down;
- the longest motif lasts 0.5 s, no longer than the word itself at espeak-ng's default rate
  (about 0.4-0.6 s for "corridor"); 8 ms raised-cosine ramps at each tone's ends (no click),
  the peak at -6 dBFS (:data:`LEVEL`) at full volume, headroom for the output chain.
"""

from __future__ import annotations

import io
import wave
from dataclasses import dataclass

import numpy as np

#: samples per second of the WAV: espeak-ng's own output rate, so one ALSA set-up plays both
SAMPLE_RATE = 22050
#: length of the raised-cosine ramp at each end of a tone, s (shorter ramps click)
RAMP_S = 0.008
#: peak amplitude at volume 1.0, as a fraction of full scale (-6 dBFS)
LEVEL = 0.5
#: amplitude of the second harmonic relative to the fundamental
HARMONIC = 0.3


@dataclass(frozen=True, slots=True)
class Tone:
    """One tone of a motif.

    Attributes
    ----------
    freq_hz
        Fundamental frequency, Hz.
    dur_s
        Duration of the tone, s (ramps included).
    gap_s
        Silence after it, s.
    """

    freq_hz: float
    dur_s: float
    gap_s: float = 0.0


#: the motif of each place kind (the place categories, and stairs with their direction)
EARCONS: dict[str, tuple[Tone, ...]] = {
    "corridor": (Tone(659.3, 0.12),),  # E5: one neutral tone, the most frequent place
    "room": (Tone(523.3, 0.10, 0.04), Tone(659.3, 0.14)),  # C5 -> E5, rising
    "door": (Tone(880.0, 0.06, 0.06), Tone(880.0, 0.06)),  # A5 twice, a knock
    "elevator": (Tone(784.0, 0.18, 0.04), Tone(587.3, 0.28)),  # G5 -> D5, a lift's bell
    "stairs": (Tone(987.8, 0.08, 0.04),) * 3,  # B5 three times: urgent
    "stairs up": (Tone(659.3, 0.08, 0.04), Tone(784.0, 0.08, 0.04), Tone(987.8, 0.10)),
    "stairs down": (Tone(987.8, 0.08, 0.04), Tone(784.0, 0.08, 0.04), Tone(659.3, 0.10)),
}


def _motif(kind: str) -> tuple[Tone, ...]:
    try:
        return EARCONS[kind]
    except KeyError:
        raise ValueError(
            f"earcon {kind!r}: unknown place kind; expected one of {', '.join(EARCONS)}"
        ) from None


def earcon_duration_s(kind: str) -> float:
    """How long the earcon of ``kind`` plays, s (tones and the gaps between them).

    Raises
    ------
    ValueError
        Unknown kind.
    """
    motif = _motif(kind)
    return sum(t.dur_s + t.gap_s for t in motif) - motif[-1].gap_s


def synthesize(
    tones: tuple[Tone, ...], *, volume: float = 1.0, rate: int = SAMPLE_RATE
) -> np.ndarray:
    """The samples of a motif.

    Parameters
    ----------
    tones
        The motif.
    volume
        0..1, a factor on :data:`LEVEL`.
    rate
        Samples per second.

    Returns
    -------
    ndarray
        ``int16`` of shape (n_samples,), mono; the last tone's gap is not included.

    Raises
    ------
    ValueError
        A volume outside 0..1, or a tone shorter than its two ramps.
    """
    if not 0.0 <= volume <= 1.0:
        raise ValueError(f"earcon volume {volume}: expected 0..1")
    ramp = int(round(RAMP_S * rate))
    parts = []
    for i, tone in enumerate(tones):
        n = int(round(tone.dur_s * rate))
        if n < 2 * ramp:
            raise ValueError(f"tone of {tone.dur_s} s: expected at least {2 * RAMP_S} s")
        t = np.arange(n) / rate
        wave_ = np.sin(2 * np.pi * tone.freq_hz * t) + HARMONIC * np.sin(
            4 * np.pi * tone.freq_hz * t
        )
        envelope = np.ones(n)
        edge = 0.5 - 0.5 * np.cos(np.pi * np.arange(ramp) / ramp)
        envelope[:ramp] = edge
        envelope[n - ramp :] = edge[::-1]
        parts.append(wave_ * envelope)
        if i < len(tones) - 1:
            parts.append(np.zeros(int(round(tone.gap_s * rate))))
    samples = np.concatenate(parts)
    peak = float(np.max(np.abs(samples))) or 1.0
    return np.round(samples * (LEVEL * volume * 32767 / peak)).astype(np.int16)


def earcon_volume(amplitude: int) -> float:
    """The earcon volume (0..1) that goes with espeak-ng amplitude ``amplitude`` (0..200): its
    default, 100, plays the tones at their level (:data:`LEVEL`), softer steps scale them down,
    louder ones keep the headroom."""
    return max(0, min(100, int(amplitude))) / 100.0


def earcon_wav(kind: str, *, volume: float = 1.0) -> bytes:
    """The earcon of a place kind as a WAV file's bytes (16-bit mono PCM at SAMPLE_RATE).

    Parameters
    ----------
    kind
        A key of :data:`EARCONS` (``corridor``, ``room``, ``door``, ``elevator``, ``stairs``,
        ``stairs up``, ``stairs down``).
    volume
        0..1.

    Raises
    ------
    ValueError
        Unknown kind or a volume outside 0..1.
    """
    samples = synthesize(_motif(kind), volume=volume)
    out = io.BytesIO()
    with wave.open(out, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(SAMPLE_RATE)
        w.writeframes(samples.astype("<i2").tobytes())
    return out.getvalue()


__all__ = [
    "EARCONS",
    "LEVEL",
    "SAMPLE_RATE",
    "Tone",
    "earcon_duration_s",
    "earcon_volume",
    "earcon_wav",
    "synthesize",
]
