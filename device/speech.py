"""Speech: the ``[speech]`` section of the configuration (:class:`SpeechConfig`)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SpeechConfig:
    """``[speech]``: the spoken announcements (moved from ``[sinks]``: ``speech`` is now
    ``enabled``, ``speech_command`` is ``command``; ``voice`` kept its name).

    Attributes
    ----------
    enabled
        Speak place changes when the program is installed (True: the helmet's purpose).
    command
        The text-to-speech program, called as ``COMMAND -v VOICE TEXT`` (``espeak-ng``: in
        Debian, small, offline).
    voice
        The program's voice (``en``: espeak-ng's English).
    """

    enabled: bool = True
    command: str = "espeak-ng"
    voice: str = "en"


__all__ = ["SpeechConfig"]
