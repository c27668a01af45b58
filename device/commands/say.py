"""``omnihelm say TEXT``: say one text through the configured voice and output, and say whether
it played.

Uses ``[speech]`` of the configuration (``--config`` or ``/etc/omnihelm/omnihelm.toml``):
command, voice, rate, volume, player and output, as the daemon would; ``--output`` tries
another device. Exit status 0 when it played, 1 with the player's or espeak-ng's error when it
did not (no device, a busy one, a missing voice, a missing program), 2 for a bad configuration.
``--earcon KIND`` plays that place kind's tones (``[speech] earcons``) before the text, or
alone when no text is given. ``--catalogue`` prints every message the helmet says instead (a
Markdown table).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``omnihelm say``."""
    parser = subparsers.add_parser(
        "say",
        description=__doc__.split("\n\n", 1)[1],
    )
    parser.add_argument("text", nargs="*", help='what to say (default: "omnihelm speech test")')
    parser.add_argument("--config", type=Path, metavar="FILE", help="TOML configuration")
    parser.add_argument("--output", metavar="DEVICE", help="output device instead of [speech]'s")
    parser.add_argument("--voice", metavar="VOICE", help="espeak-ng voice instead of [speech]'s")
    parser.add_argument(
        "--earcon",
        metavar="KIND",
        help="play the tones of a place kind first (corridor, room, door, elevator, stairs, "
        "'stairs up', 'stairs down'); alone without TEXT",
    )
    parser.add_argument(
        "--catalogue", action="store_true", help="print the message catalogue and exit"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Say the text; returns the exit status."""
    from device import messages

    if args.catalogue:
        print(messages.markdown_table(), end="")
        return 0
    from device.config import load_config
    from device.speaker import FINISHED, EspeakSpeaker, say_and_wait

    cli = {("speech", "output"): args.output, ("speech", "voice"): args.voice}
    config = load_config(cli, config_file=args.config).speech
    sound = None
    if args.earcon is not None:
        from device.earcons import earcon_volume, earcon_wav

        sound = earcon_wav(args.earcon, volume=earcon_volume(config.volume))  # as the daemon
    default = "" if sound is not None else messages.text("speech.test", config.language)
    text = " ".join(args.text) or default
    speaker = EspeakSpeaker(
        config.command,
        config.voice,
        player=config.player,
        output=config.output,
        stall_s=config.stall_s,
    )
    outcome, reason = say_and_wait(
        speaker, text, rate=config.rate, volume=config.volume, sound=sound, stall_s=config.stall_s
    )
    if outcome != FINISHED:
        print(f"omnihelm say: error: {reason} ({speaker.describe()})", file=sys.stderr)
        return 1
    what = " and ".join(
        w for w in (f"the {args.earcon} tones" if sound else "", repr(text) if text else "") if w
    )
    print(f"said {what} through {speaker.describe()}")
    return 0
