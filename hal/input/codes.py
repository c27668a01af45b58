"""Event types and the key codes of buttons a helmet's wearer may hold, from the kernel's
``linux/input-event-codes.h`` (the values are the kernel's ABI and never change).

Only the keys a media button, a headset's remote, a Bluetooth AVRCP bridge (BlueZ's uinput
device) or a GPIO key through gpio-keys sends are named here; any other key is given by number
(``evtest`` prints the code of each key pressed).
"""

from __future__ import annotations

EV_SYN = 0x00
EV_KEY = 0x01
EV_MSC = 0x04
EV_REP = 0x14
EV_FF = 0x15

SYN_REPORT = 0
#: the kernel's buffer of this reader overflowed: events were lost until the next SYN_REPORT
SYN_DROPPED = 3

#: ``EV_KEY`` values
KEY_RELEASE, KEY_PRESS, KEY_AUTOREPEAT = 0, 1, 2

#: force-feedback effect type of a vibration motor (gpio-vibra, pwm-vibra, DRV260x drivers)
FF_RUMBLE = 0x50

#: key name -> code
KEYS: dict[str, int] = {
    "KEY_ESC": 1,
    "KEY_ENTER": 28,
    "KEY_SPACE": 57,
    "KEY_UP": 103,
    "KEY_LEFT": 105,
    "KEY_RIGHT": 106,
    "KEY_DOWN": 108,
    "KEY_MUTE": 113,
    "KEY_VOLUMEDOWN": 114,
    "KEY_VOLUMEUP": 115,
    "KEY_POWER": 116,
    "KEY_PAUSE": 119,
    "KEY_HELP": 138,
    "KEY_PROG1": 148,
    "KEY_PROG2": 149,
    "KEY_BACK": 158,
    "KEY_FORWARD": 159,
    "KEY_NEXTSONG": 163,
    "KEY_PLAYPAUSE": 164,
    "KEY_PREVIOUSSONG": 165,
    "KEY_STOPCD": 166,
    "KEY_RECORD": 167,
    "KEY_REWIND": 168,
    "KEY_PHONE": 169,
    "KEY_PLAYCD": 200,
    "KEY_PAUSECD": 201,
    "KEY_PLAY": 207,
    "KEY_FASTFORWARD": 208,
    "KEY_CAMERA": 212,
    "KEY_MEDIA": 226,
    "KEY_MICMUTE": 248,
    "BTN_0": 0x100,
    "BTN_1": 0x101,
    "BTN_2": 0x102,
    "BTN_3": 0x103,
    "BTN_LEFT": 0x110,
    "BTN_RIGHT": 0x111,
    "BTN_MIDDLE": 0x112,
    "BTN_SELECT": 0x13A,
    "BTN_START": 0x13B,
    "KEY_OK": 0x160,
    "KEY_SELECT": 0x161,
    "KEY_INFO": 0x166,
    "KEY_NEXT": 0x197,
    "KEY_PREVIOUS": 0x19C,
    "KEY_VOICECOMMAND": 0x246,
}
_NAMES = {code: name for name, code in KEYS.items()}
#: largest key code (``KEY_MAX``)
KEY_MAX = 0x2FF


def key_code(text: str | int) -> int:
    """The code of a key given by name (``KEY_PLAYPAUSE``, case-insensitive) or number.

    Raises
    ------
    ValueError
        Unknown name, or a number outside 1..KEY_MAX.
    """
    if isinstance(text, int) and not isinstance(text, bool):
        code = text
    else:
        word = str(text).strip()
        if word.upper() in KEYS:
            return KEYS[word.upper()]
        try:
            code = int(word, 0)
        except ValueError:
            raise ValueError(
                f"key {text!r}: not a key name (KEY_PLAYPAUSE, KEY_VOLUMEUP, BTN_0 ... see "
                "hal/input/codes.py) nor a key code (evtest shows it)"
            ) from None
    if not 1 <= code <= KEY_MAX:
        raise ValueError(f"key {text!r}: a key code is 1..{KEY_MAX}")
    return code


def key_name(code: int) -> str:
    """``KEY_PLAYPAUSE`` for 164; the number as text for a key not named here."""
    return _NAMES.get(code, str(code))
