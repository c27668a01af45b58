"""Speech output: espeak-ng to the system's audio, in its own thread, with its failures detected.

``espeak-ng`` writes its audio as WAV on stdout (``--stdout``) and a player sends it to one
output device: ``aplay -q -N -D OUTPUT -`` (ALSA; ``default`` follows the system's choice, so on
a PipeWire system pipewire-alsa takes it to the wired, bone-conduction or Bluetooth headset
that PipeWire routes to; ``bluealsa:DEV=...`` or ``plughw:1,0`` name one) or
``pw-play --target OUTPUT -`` (PipeWire's own client). Why a player rather than espeak-ng's own
audio: espeak-ng exits 0 when it cannot open the device (its ALSA errors only go to stderr),
while aplay exits non-zero on every failure to play (no device, a busy one: ``-N`` opens
without waiting for it, a device gone mid-utterance). ``player = ""`` lets espeak-ng play
itself; then any stderr line is taken as a failure.

A failure (a program's exit status, an error on stderr, a program that is gone, a playback that
outlasts the text's duration by ``stall_s``) ends the utterance as ``failed`` with the reason
(the first stderr line); the announcer reports it (``error`` event, health) and retries.

An earcon (:mod:`device.earcons`: a WAV of a few tones) goes through the same player and the
same thread, before the text or instead of it (``say(text, sound=wav)``, ``text`` empty): it is
cut like a word, and a player that fails on it is a failure like speech's (exit status, error
line, a device that blocks past the sound's length plus ``stall_s``). The WAV is written to the
player's standard input without blocking (the thread keeps watching for a cut meanwhile).

The speaker never blocks its caller: :meth:`EspeakSpeaker.say` hands the text to the speaker's
thread and returns; the outcome comes back through the ``on_end`` callback.
"""

from __future__ import annotations

import io
import logging
import os
import shutil
import subprocess
import threading
import time
import wave
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

log = logging.getLogger(__name__)

FINISHED, CUT, FAILED = "finished", "cut", "failed"
#: players known by name: the argv after the program, for an output device
PLAYERS: dict[str, Callable[[str], list[str]]] = {
    "aplay": lambda output: ["-q", "-N", "-D", output, "-"],
    "pw-play": lambda output: ["--target", output, "-"],
}


class Speaker(Protocol):
    """Says one text at a time, without blocking the caller."""

    def say(
        self,
        text: str,
        *,
        rate: int,
        volume: int,
        on_end: Callable[[str, str], None],
        sound: bytes | None = None,
    ) -> None:
        """Start ``text`` now, cutting what is being said (its ``on_end`` gets ``"cut"``).

        ``rate`` words per minute, ``volume`` espeak-ng amplitude 0..200. ``sound``: a WAV
        file's bytes (an earcon) played before the text, one utterance with it; ``text`` ""
        plays the sound alone. ``on_end(outcome, reason)`` is called once, from any thread:
        outcome ``finished``, ``cut`` or ``failed`` (reason: why, else "").
        """

    def cut(self) -> None:
        """Stop the current utterance (its ``on_end`` gets ``"cut"``)."""

    def close(self, timeout: float = 3.0) -> None:
        """Let the current utterance end (up to ``timeout`` s), then stop the thread."""


@dataclass
class _Job:
    text: str
    rate: int
    volume: int
    on_end: Callable[[str, str], None]
    sound: bytes | None = None
    sound_s: float = 0.0  # the sound's length, s


def wav_duration_s(wav: bytes) -> float:
    """The length of a WAV file's sound, s.

    Raises
    ------
    ValueError
        Not a WAV file.
    """
    try:
        with wave.open(io.BytesIO(wav)) as w:
            return w.getnframes() / w.getframerate()
    except (wave.Error, EOFError) as exc:
        raise ValueError(f"sound: expected a WAV file's bytes ({exc})") from None


def expected_duration_s(text: str, rate: int) -> float:
    """Rough spoken duration of ``text`` at ``rate`` words per minute, s (espeak-ng's pace:
    a word is about 5.5 characters with its space; pauses at commas of ~0.3 s)."""
    words = max(1.0, len(text) / 5.5)
    return words * 60.0 / max(rate, 1) + 0.3 * text.count(",") + 0.2


class EspeakSpeaker:
    """espeak-ng through a player (module docstring), one utterance at a time, in a thread.

    Parameters
    ----------
    command
        The synthesizer (``espeak-ng``), looked up on ``PATH`` at each utterance (a program
        removed or installed while the daemon runs is seen at the next one).
    voice
        espeak-ng voice (``-v``): ``en``, ``en-gb``, ``fr``, ``mb-en1`` ...
    player
        ``aplay``, ``pw-play``, or ``""`` (espeak-ng plays itself).
    output
        The output device of the player (ALSA PCM name for aplay, a node for pw-play).
    stall_s
        An utterance still playing this long past its expected duration is a failure (s).
    popen, which, clock
        Injectable for tests (``subprocess.Popen``, ``shutil.which``, monotonic seconds).
    """

    def __init__(
        self,
        command: str = "espeak-ng",
        voice: str = "en",
        *,
        player: str = "aplay",
        output: str = "default",
        stall_s: float = 2.0,
        popen: Callable[..., subprocess.Popen] = subprocess.Popen,
        which: Callable[[str], str | None] = shutil.which,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if player and player not in PLAYERS:
            raise ValueError(f"speech player {player!r}: expected one of {list(PLAYERS)} or ''")
        self.command, self.voice, self.player, self.output = command, voice, player, output
        self._stall_s = stall_s
        self._popen, self._which, self._clock = popen, which, clock
        self._cond = threading.Condition()
        self._next: _Job | None = None
        self._cut = False
        self._closed = False
        self._last_error: str | None = None
        self._thread = threading.Thread(target=self._run, name="speaker", daemon=True)
        self._thread.start()

    def describe(self) -> str:
        """The output in one line ("espeak-ng -v en | aplay -D default")."""
        if not self.player:
            return f"{self.command} -v {self.voice}"
        args = " ".join(PLAYERS[self.player](self.output))
        return f"{self.command} -v {self.voice} --stdout | {self.player} {args}"

    def say(
        self,
        text: str,
        *,
        rate: int,
        volume: int,
        on_end: Callable[[str, str], None],
        sound: bytes | None = None,
    ) -> None:
        sound_s = 0.0 if sound is None else wav_duration_s(sound)  # a bad WAV: the caller's
        with self._cond:
            if self._next is not None:  # never started: it was cut before it began
                self._next.on_end(CUT, "")
            self._next = _Job(text, int(rate), int(volume), on_end, sound, sound_s)
            self._cut = True  # the one playing, if any, stops
            self._cond.notify_all()

    def cut(self) -> None:
        with self._cond:
            if self._next is not None:
                self._next.on_end(CUT, "")
                self._next = None
            self._cut = True
            self._cond.notify_all()

    def close(self, timeout: float = 3.0) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._thread.join(timeout)
        if self._thread.is_alive():
            self.cut()
            self._thread.join(1.0)

    # ------------------------------------------------------------------ the thread
    def _run(self) -> None:
        while True:
            with self._cond:
                while self._next is None and not self._closed:
                    self._cond.wait()
                if self._next is None:
                    return
                job, self._next, self._cut = self._next, None, False
            outcome, reason = self._play(job)
            if outcome == FAILED and reason != self._last_error:
                log.error("speech failed: %s", reason)  # once per cause: retries are not news
            if outcome == FINISHED and self._last_error is not None:
                log.warning("speech plays again")
            if outcome != CUT:
                self._last_error = reason if outcome == FAILED else None
            try:
                job.on_end(outcome, reason)
            except Exception:  # the announcer's bug must not kill the speaker
                log.exception("speech on_end callback failed")

    def _argv(self, job: _Job) -> tuple[list[str], list[str] | None] | str:
        exe = self._which(self.command)
        if exe is None:
            return f"{self.command}: not installed (Debian: apt-get install espeak-ng)"
        speak = [exe, "-v", self.voice, "-s", str(job.rate), "-a", str(job.volume)]
        if not self.player:
            return [*speak, job.text], None
        player = self._player_argv()
        if isinstance(player, str):
            return player
        return [*speak, "--stdout", job.text], player

    def _player_argv(self) -> list[str] | str:
        player = self._which(self.player)
        if player is None:
            return f"{self.player}: not installed (Debian: apt-get install alsa-utils)"
        return [player, *PLAYERS[self.player](self.output)]

    def _play(self, job: _Job) -> tuple[str, str]:
        if job.sound is not None:
            outcome, reason = self._play_sound(job)
            if outcome != FINISHED or not job.text:
                return outcome, reason
            with self._cond:
                if self._cut:  # cut as the sound ended: the words are not started
                    return CUT, ""
        return self._speak(job)

    def _play_sound(self, job: _Job) -> tuple[str, str]:
        if not self.player:
            return FAILED, "earcons need a player ([speech] player aplay or pw-play)"
        argv = self._player_argv()
        if isinstance(argv, str):
            return FAILED, argv
        try:
            proc = self._popen(
                argv, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
            )
        except OSError as exc:
            return FAILED, f"{argv[0]}: cannot start: {exc.strerror or exc}"
        os.set_blocking(proc.stdin.fileno(), False)  # a player that does not read: no hang here
        feed = _Feed(proc.stdin, job.sound)
        deadline = self._clock() + job.sound_s + self._stall_s
        ended = self._wait([proc], deadline, feed)
        if ended is not None:
            return ended
        return _verdict([proc], [argv])

    def _speak(self, job: _Job) -> tuple[str, str]:
        argv = self._argv(job)
        if isinstance(argv, str):
            return FAILED, argv
        speak_argv, play_argv = argv
        procs: list[subprocess.Popen] = []
        try:
            synth = self._popen(
                speak_argv,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE if play_argv else subprocess.DEVNULL,
                stderr=subprocess.PIPE,
            )
            procs.append(synth)
            if play_argv:
                player = self._popen(
                    play_argv,
                    stdin=synth.stdout,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.PIPE,
                )
                synth.stdout.close()  # the player holds the pipe: synth gets SIGPIPE if it dies
                procs.append(player)
        except OSError as exc:  # the program vanished between the lookup and the start
            _stop(procs)
            return FAILED, f"{speak_argv[0]}: cannot start: {exc.strerror or exc}"
        deadline = self._clock() + expected_duration_s(job.text, job.rate) * 1.5 + self._stall_s
        ended = self._wait(procs, deadline)
        if ended is not None:
            return ended
        return _verdict(procs, [speak_argv, *([play_argv] if play_argv else [])])

    def _wait(
        self, procs: list[subprocess.Popen], deadline: float, feed: _Feed | None = None
    ) -> tuple[str, str] | None:
        """Until the programs end (None), a cut or the deadline (their outcome: stopped)."""
        while any(p.poll() is None for p in procs):
            if feed is not None:
                feed()
            with self._cond:
                if self._cut:
                    _stop(procs)
                    return CUT, ""
                self._cond.wait(0.02)
            if self._clock() > deadline:
                _stop(procs)
                why = f"playback stalled past {self._stall_s:g} s (output {self.output} busy?)"
                return FAILED, why
        if feed is not None:
            feed.close()
        return None


def say_and_wait(
    speaker: EspeakSpeaker,
    text: str,
    *,
    rate: int,
    volume: int,
    sound: bytes | None = None,
    stall_s: float = 2.0,
) -> tuple[str, str]:
    """Say ``text`` (and ``sound`` first) through ``speaker``, wait for the end, close it.

    The test of an output (``omnihelm say``, ``omnihelm doctor``): the daemon's code path, one
    utterance. Returns ``(outcome, reason)`` as :meth:`Speaker.say`'s ``on_end`` gets them
    (``failed`` with "no answer from the speaker" past a backstop bound).
    """
    done = threading.Event()
    result: list[tuple[str, str]] = []

    def on_end(outcome: str, reason: str) -> None:
        result.append((outcome, reason))
        done.set()

    speaker.say(text, rate=rate, volume=volume, on_end=on_end, sound=sound)
    # the speaker's own stall check ends a playback that hangs; this bound is only a backstop
    sound_s = 0.0 if sound is None else wav_duration_s(sound)
    done.wait(expected_duration_s(text, rate) * 1.5 + sound_s + 2 * stall_s + 5.0)
    speaker.close(1.0)
    return result[0] if result else (FAILED, "no answer from the speaker")


class _Feed:
    """Writes bytes to a non-blocking pipe as it takes them (a WAV to a player's stdin)."""

    def __init__(self, pipe, data: bytes) -> None:
        self._pipe, self._data, self._at = pipe, memoryview(data), 0

    def __call__(self) -> None:
        if self._pipe.closed:
            return
        try:
            while self._at < len(self._data):
                self._at += os.write(self._pipe.fileno(), self._data[self._at :])
        except BlockingIOError:  # the pipe is full: the rest at the next turn
            return
        except BrokenPipeError:  # the player died: its exit status and error line say why
            pass
        self.close()

    def close(self) -> None:
        if not self._pipe.closed:
            try:
                self._pipe.close()
            except BrokenPipeError:
                pass


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
        if p.stdin is not None and not p.stdin.closed:
            try:
                p.stdin.close()
            except BrokenPipeError:
                pass
    for p in procs:
        try:
            p.wait(1.0)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
        if p.stderr is not None:
            p.stderr.close()


def _verdict(procs, argvs) -> tuple[str, str]:
    """finished, or failed with the first error line of the program that failed (the player
    first: when it fails, the synthesizer dies of SIGPIPE and says nothing useful)."""
    outcome = (FINISHED, "")
    for p, argv in reversed(list(zip(procs, argvs, strict=True))):
        err = p.stderr.read().decode("utf-8", "replace") if p.stderr is not None else ""
        if p.stderr is not None:
            p.stderr.close()
        lines = [ln.strip() for ln in err.splitlines() if ln.strip()]
        # espeak-ng playing itself exits 0 on ALSA errors: its stderr is the only sign (and
        # neither program writes anything to stderr when all is well: aplay runs with -q)
        if outcome[0] == FINISHED and (p.returncode != 0 or lines):
            why = lines[0] if lines else f"exit status {p.returncode}"
            name = argv[0].rsplit("/", 1)[-1]
            outcome = (FAILED, why if why.startswith(name + ":") else f"{name}: {why}")
    return outcome


__all__ = [
    "CUT",
    "FAILED",
    "FINISHED",
    "PLAYERS",
    "EspeakSpeaker",
    "Speaker",
    "expected_duration_s",
    "say_and_wait",
    "wav_duration_s",
]
