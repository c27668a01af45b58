"""Stand-ins for espeak-ng and aplay at the process boundary, with their failure behaviours;
and a speaker that only records (:class:`FakeSpeaker`, for the announcer's policy).

The folder they are made in is the "sound card": ``snd`` present = a device to play on (remove
it: the device is gone), ``busy`` = another program holds it, ``hang`` = the player never ends,
``voices/NAME`` = an installed voice. Like the real programs: espeak-ng playing itself exits 0
with an ALSA error on stderr when there is no device (the trap of issue 18); with ``--stdout``
it writes WAV bytes; an unknown voice is "Failed to read voice" and exit 1; aplay exits 1 with
"audio open error" when the device is missing or busy. ``said.log`` gets espeak-ng's arguments,
``played.log`` a line per playback (aplay's: with the bytes it played), ``last.wav`` what aplay
was last given.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from device.speaker import CUT, FINISHED

ESPEAK = r"""#!/bin/sh
dir='{dir}'
echo "$@" >> "$dir/said.log"
voice=en; stdout=0
while [ $# -gt 0 ]; do
    case "$1" in -v) voice="$2"; shift;; --stdout) stdout=1;; esac
    shift
done
if [ ! -f "$dir/voices/$voice" ]; then echo "Failed to read voice '$voice'" >&2; exit 1; fi
if [ $stdout = 1 ]; then printf 'RIFF\044\000\000\000WAVEfmt '; exit 0; fi
if [ ! -e "$dir/snd" ]; then
    echo "ALSA lib confmisc.c:855:(parse_card) cannot find card '0'" >&2
    echo "ALSA lib pcm.c:2664:(snd_pcm_open_noupdate) Unknown PCM default" >&2
    exit 0
fi
if [ -e "$dir/hang" ]; then exec sleep 30; fi
echo played >> "$dir/played.log"
"""

APLAY = r"""#!/bin/sh
dir='{dir}'
cat > "$dir/last.wav"
if [ ! -e "$dir/snd" ]; then
    echo "aplay: main:850: audio open error: No such file or directory" >&2; exit 1
fi
if [ -e "$dir/busy" ]; then
    echo "aplay: main:850: audio open error: Device or resource busy" >&2; exit 1
fi
if [ -e "$dir/hang" ]; then exec sleep 30; fi
echo "played $(wc -c < "$dir/last.wav")" >> "$dir/played.log"
"""


@dataclass
class FakeAudio:
    """The fake programs (``espeak``, ``aplay``: absolute paths) and their sound card ``dir``."""

    dir: Path
    espeak: str
    aplay: str

    def which(self, name: str) -> str | None:
        """``shutil.which`` of a machine where only these two are installed."""
        return {"espeak-ng": self.espeak, "aplay": self.aplay}.get(name) or (
            name if Path(name).is_file() else None
        )

    def set(self, flag: str, on: bool = True) -> None:
        path = self.dir / flag
        if on:
            path.touch()
        else:
            path.unlink(missing_ok=True)

    @property
    def played(self) -> int:
        log = self.dir / "played.log"
        return len(log.read_text().splitlines()) if log.exists() else 0

    @property
    def played_bytes(self) -> list[int]:
        """The size of each sound aplay played, in order."""
        log = self.dir / "played.log"
        lines = log.read_text().splitlines() if log.exists() else []
        return [int(ln.split()[1]) for ln in lines if len(ln.split()) == 2]

    @property
    def last_wav(self) -> bytes:
        """What aplay read from its standard input last (an earcon's WAV, espeak-ng's output)."""
        return (self.dir / "last.wav").read_bytes()

    @property
    def said(self) -> list[str]:
        log = self.dir / "said.log"
        return log.read_text().splitlines() if log.exists() else []


def make_fake_audio(folder: Path, voices=("en",)) -> FakeAudio:
    """The two programs in ``folder``, a device present, ``voices`` installed."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "voices").mkdir(exist_ok=True)
    for voice in voices:
        (folder / "voices" / voice).touch()
    (folder / "snd").touch()
    paths = []
    for name, text in (("espeak-ng", ESPEAK), ("aplay", APLAY)):
        prog = folder / name
        prog.write_text(text.replace("{dir}", str(folder)))
        prog.chmod(0o755)
        paths.append(str(prog))
    return FakeAudio(folder, *paths)


class FakeSpeaker:
    """Records what it is asked to say; the test ends utterances (as the speaker thread would)."""

    def __init__(self):
        self.said = []  # texts, in order
        self._open = []  # (text, on_end) not ended yet
        self.volumes = []
        self.sounds = []  # the WAV given with each text (an earcon), or None

    def say(self, text, *, rate, volume, on_end, sound=None):
        for _, cb in self._open:  # a new utterance cuts the one playing
            cb(CUT, "")
        self._open = [(text, on_end)]
        self.said.append(text)
        self.volumes.append(volume)
        self.sounds.append(sound)

    def cut(self):
        for _, cb in self._open:
            cb(CUT, "")
        self._open = []

    def end(self, outcome=FINISHED, reason=""):
        text, cb = self._open.pop(0)
        cb(outcome, reason)
        return text

    @property
    def playing(self):
        return self._open[0][0] if self._open else None

    def close(self, timeout=3.0):
        pass


class Clock:
    def __init__(self):
        self.t = 0

    def __call__(self):
        return self.t
