"""What the wearer asks of the helmet: commands from a button and from the events socket.

Commands, one line each (the socket's grammar; the ``[input]`` key tables use the same)::

    repeat            say the last utterance again
    where             where am I: the current place, its layout, how long since the change
    mute | unmute     silence the speech / speak again (what a mute lets through is the
                      announcer's policy)
    volume +N | -N    louder / softer by N steps (N = 1..10, the sign is required)
    verbose +N | -N   say more / less

They drive an announcer (:class:`WearerControls`: the speech policy's ``Announcer`` of
:mod:`device.speech`). Button presses are decoded from the kernel's key events
(:class:`PressDecoder`): a short press, a long press (held ``long_press_s``), and for the
stepped commands (volume, verbose) on a key without a long press, a repeat every ``repeat_s``
while it is held (hold "louder" to turn it up). The kernel's own auto-repeat events only tell
the time: gpio-keys sends none unless told to, so holds are timed here.

Threads: the button is read in its own thread (:meth:`WearerInput.start`), socket lines arrive
in the socket's thread; both only queue the command (bounded, never blocking). The daemon's
processing loop calls :meth:`WearerInput.drain` on each turn (at least every 0.25 s): the
commands run there, in the thread that drives the announcer, and each becomes a ``command``
event (``command``, ``source``) so that the journal and the event stream show what was asked.

Default keys (a media button, a headset remote, or BlueZ's AVRCP device of a Bluetooth one)::

    key                                                  press       long press (held)
    play/pause (KEY_PLAYPAUSE; KEY_PLAYCD, KEY_PAUSECD)  repeat      where
    volume up (KEY_VOLUMEUP)                             volume +1   unmute
    volume down (KEY_VOLUMEDOWN)                         volume -1   mute
    next (KEY_NEXTSONG)                                  verbose +1  (repeats while held)
    previous (KEY_PREVIOUSSONG)                          verbose -1  (repeats while held)

A one-key GPIO button (gpio-keys, e.g. ``BTN_0``): ``[input.keys] BTN_0 = "repeat"`` and
``[input.long_keys] BTN_0 = "where"``.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

from hal.device import Device
from hal.errors import HalError
from hal.input.base import InputEvent
from hal.input.codes import (
    EV_KEY,
    EV_SYN,
    KEY_AUTOREPEAT,
    KEY_PRESS,
    KEY_RELEASE,
    SYN_DROPPED,
    SYN_REPORT,
    key_code,
    key_name,
)
from pipeline.tunables import check_ranges, tunable

log = logging.getLogger(__name__)

#: the commands, and whether each takes a signed step
COMMANDS: dict[str, bool] = {
    "repeat": False,
    "where": False,
    "mute": False,
    "unmute": False,
    "volume": True,
    "verbose": True,
}
#: the largest step of one ``volume`` or ``verbose`` command
MAX_STEP = 10
#: commands waiting for the loop before new ones are refused (a flood from a socket client)
QUEUE_SIZE = 16
#: longest socket line, bytes (a command is a few words)
MAX_LINE = 256
_GRAMMAR = "repeat, where, mute, unmute, volume +N|-N, verbose +N|-N"


@dataclass(frozen=True, slots=True)
class Command:
    """One command of the wearer.

    Attributes
    ----------
    name
        One of :data:`COMMANDS`.
    step
        The signed step of ``volume`` and ``verbose`` (1..10 either way); 0 for the others.
    """

    name: str
    step: int = 0

    def __str__(self) -> str:
        return f"{self.name} {self.step:+d}" if COMMANDS.get(self.name) else self.name


def parse_command(text: str) -> Command:
    """The command of one line (``volume +1``); case and surrounding blanks do not matter.

    Raises
    ------
    ValueError
        Not a command: the message names it and the grammar.
    """
    words = text.strip().lower().split()
    if not words or words[0] not in COMMANDS:
        raise ValueError(f"unknown command {text.strip()!r}; expected one of: {_GRAMMAR}")
    name, args = words[0], words[1:]
    if not COMMANDS[name]:
        if args:
            raise ValueError(f"command {text.strip()!r}: {name} takes no argument")
        return Command(name)
    if len(args) != 1 or args[0][:1] not in "+-" or not args[0][1:].isdigit():
        raise ValueError(f"command {text.strip()!r}: expected {name} +N or {name} -N")
    step = int(args[0])
    if not 1 <= abs(step) <= MAX_STEP:
        raise ValueError(f"command {text.strip()!r}: the step is 1..{MAX_STEP} either way")
    return Command(name, step)


class WearerControls(Protocol):
    """What the commands drive: the speech policy's announcer."""

    def repeat(self) -> None: ...

    def where_am_i(self) -> None: ...

    def mute(self) -> None: ...

    def unmute(self) -> None: ...

    def volume(self, delta: int) -> None: ...

    def verbosity(self, delta: int) -> None: ...


def execute(command: Command, controls: WearerControls) -> None:
    """Call the announcer's method for ``command``."""
    name = command.name
    if name == "repeat":
        controls.repeat()
    elif name == "where":
        controls.where_am_i()
    elif name == "mute":
        controls.mute()
    elif name == "unmute":
        controls.unmute()
    elif name == "volume":
        controls.volume(command.step)
    elif name == "verbose":
        controls.verbosity(command.step)
    else:  # parse_command makes no other
        raise ValueError(f"unknown command {name!r}")


# ------------------------------------------------------------------ configuration
def _map(pairs: Mapping[str, str]) -> dict[int, Command]:
    return {key_code(k): parse_command(v) for k, v in pairs.items()}


DEFAULT_KEYS = _map(
    {
        "KEY_PLAYPAUSE": "repeat",
        "KEY_PLAYCD": "repeat",
        "KEY_PAUSECD": "repeat",
        "KEY_VOLUMEUP": "volume +1",
        "KEY_VOLUMEDOWN": "volume -1",
        "KEY_NEXTSONG": "verbose +1",
        "KEY_PREVIOUSSONG": "verbose -1",
    }
)
DEFAULT_LONG_KEYS = _map(
    {
        "KEY_PLAYPAUSE": "where",
        "KEY_PLAYCD": "where",
        "KEY_PAUSECD": "where",
        "KEY_VOLUMEUP": "unmute",
        "KEY_VOLUMEDOWN": "mute",
    }
)


def parse_key_map(value: Any) -> dict[int, Command]:
    """A key table of the configuration: TOML ``{KEY_NAME = "command"}``, or from the environment
    and the command line ``"KEY_PLAYPAUSE=repeat, KEY_VOLUMEUP=volume +1"`` ("" for none).

    Keys are names of :mod:`hal.input.codes` or numbers (``evtest`` shows them).

    Raises
    ------
    ValueError
        The "expected ..." text for :class:`device.config.ConfigError`.
    """
    if isinstance(value, str):
        pairs: dict[str, str] = {}
        for item in filter(None, (x.strip() for x in value.split(","))):
            key, sep, command = item.partition("=")
            if not sep:
                raise ValueError(f"KEY=command pairs separated by commas; got {item!r}")
            pairs[key.strip()] = command.strip()
        value = pairs
    if not isinstance(value, Mapping) or not all(isinstance(v, str) for v in value.values()):
        raise ValueError('a table of key = "command" (KEY_PLAYPAUSE = "repeat")')
    try:
        return _map(value)
    except ValueError as exc:
        raise ValueError(f"key = command with a known key and a command ({exc})") from None


def dump_key_map(keys: Mapping[int, Command]) -> str:
    """``keys`` as a TOML inline table that :func:`parse_key_map` reads back."""
    return "{" + ", ".join(f'{key_name(k)} = "{c}"' for k, c in keys.items()) + "}"


#: how the configuration reads and writes a key table (``device.config``)
_KEY_MAP = {"parse": parse_key_map, "dump": dump_key_map}


@dataclass(frozen=True)
class InputConfig:
    """The wearer's button (``[input]``).

    Attributes
    ----------
    device
        The button's URI (:mod:`hal.input`: ``/dev/omnihelm-button``, the udev rule's name, or
        ``evdev:///dev/input/eventN?grab=1``); None = no button (socket commands still work).
    keys
        Key code -> command of a short press (TOML ``[input.keys]``, key names or numbers).
        Default: :data:`DEFAULT_KEYS` (a media button's).
    long_keys
        Key code -> command of a long press (``[input.long_keys]``); a key in both tables says
        its short command on release before ``long_press_s``, its long one at ``long_press_s``.
        Default: :data:`DEFAULT_LONG_KEYS`.
    long_press_s
        Seconds held that make a long press (0.7: longer than a deliberate tap of 0.1-0.3 s by
        a margin that forgives a slow press; phones use 0.4-0.5 s for sighted users).
    repeat_s
        Seconds between repeats of a held volume or verbose key without a long press, after a
        first wait of ``long_press_s``; 0 = no repeat (0.4: 2.5 steps a second, slow enough to
        hear each step).
    """

    device: str | None = None
    keys: Mapping[int, Command] = field(
        default_factory=lambda: dict(DEFAULT_KEYS), metadata=_KEY_MAP
    )
    long_keys: Mapping[int, Command] = field(
        default_factory=lambda: dict(DEFAULT_LONG_KEYS), metadata=_KEY_MAP
    )
    long_press_s: float = tunable(0.7, gt=0)
    repeat_s: float = tunable(0.4, ge=0)

    def __post_init__(self) -> None:
        check_ranges(self)


# ------------------------------------------------------------------ presses
@dataclass(frozen=True, slots=True)
class Press:
    """A decoded press: the key, the command it stands for, and how (``press``, ``long``,
    ``repeat``)."""

    code: int
    command: Command
    how: str

    @property
    def source(self) -> str:
        """``button KEY_VOLUMEUP (long)``, the ``source`` of the command event."""
        return f"button {key_name(self.code)}" + ("" if self.how == "press" else f" ({self.how})")


@dataclass(slots=True)
class _Hold:
    down_ns: int
    long_done: bool = False
    next_repeat_ns: int | None = None


class PressDecoder:
    """Key events -> presses, on the events' own clock (pure: no threads, no clock of its own).

    Parameters
    ----------
    config
        The key tables and the hold times.
    """

    def __init__(self, config: InputConfig) -> None:
        self._keys = dict(config.keys)
        self._long = dict(config.long_keys)
        self._long_ns = int(config.long_press_s * 1e9)
        self._repeat_ns = int(config.repeat_s * 1e9)
        self._holds: dict[int, _Hold] = {}
        self._dropping = False
        self.dropped_reports = 0

    def reset(self) -> None:
        """Forget every held key (the device went away: their releases will never come)."""
        self._holds.clear()

    def feed(self, event: InputEvent) -> list[Press]:
        """The presses ``event`` completes (time: ``event.t_device_ns``)."""
        if event.type == EV_SYN:
            if event.code == SYN_DROPPED:
                # the kernel lost events for this reader: the keys' states are unknown until
                # the next report, so every hold ends without a command
                self._dropping = True
                self.reset()
                self.dropped_reports += 1
            elif event.code == SYN_REPORT:
                self._dropping = False
            return []
        if event.type != EV_KEY or self._dropping:
            return []
        t, code = event.t_device_ns, event.code
        out = self.poll(t)
        if event.value == KEY_PRESS:
            if code in self._long:
                self._holds[code] = _Hold(t)
            elif code in self._keys:
                command = self._keys[code]
                out.append(Press(code, command, "press"))
                stepped = COMMANDS[command.name] and self._repeat_ns > 0
                self._holds[code] = _Hold(t, next_repeat_ns=t + self._long_ns if stepped else None)
        elif event.value == KEY_RELEASE:
            hold = self._holds.pop(code, None)
            if hold is not None and code in self._long and not hold.long_done:
                if code in self._keys:
                    out.append(Press(code, self._keys[code], "press"))
        elif event.value != KEY_AUTOREPEAT:
            log.debug("key %s: value %d ignored", key_name(code), event.value)
        return out

    def poll(self, now_ns: int) -> list[Press]:
        """The long presses and repeats due by ``now_ns`` (on the events' clock)."""
        out = []
        for code, hold in self._holds.items():
            if code in self._long and not hold.long_done and now_ns >= hold.down_ns + self._long_ns:
                hold.long_done = True
                out.append(Press(code, self._long[code], "long"))
            if hold.next_repeat_ns is not None and now_ns >= hold.next_repeat_ns:
                hold.next_repeat_ns = now_ns + self._repeat_ns
                out.append(Press(code, self._keys[code], "repeat"))
        return out

    def next_due_ns(self) -> int | None:
        """When :meth:`poll` has something next (events' clock), or None when no key is held."""
        due = [
            hold.down_ns + self._long_ns
            for code, hold in self._holds.items()
            if code in self._long and not hold.long_done
        ]
        due += [h.next_repeat_ns for h in self._holds.values() if h.next_repeat_ns is not None]
        return min(due) if due else None


# ------------------------------------------------------------------ the running part
class WearerInput:
    """Commands from the button and the socket, run in the daemon's loop.

    Parameters
    ----------
    controls
        The announcer the commands drive.
    config
        ``[input]``.
    device
        The button (opened by :meth:`start`; normally a :class:`device.supervisor.
        SupervisedDevice` over :func:`hal.input.open_input`, which reopens it after an unplug),
        or None for socket commands only.
    clock
        Host monotonic ns (tests inject one); the button's hold times are measured on the
        events' own clock, this one only tells how long since the last event.
    """

    #: longest wait of one button read: how soon :meth:`close` is heard
    POLL_S = 0.25

    def __init__(
        self,
        controls: WearerControls,
        config: InputConfig | None = None,
        *,
        device: Device[InputEvent] | None = None,
        clock: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        self.controls = controls
        self.config = config or InputConfig()
        self.device = device
        self._clock = clock
        self.decoder = PressDecoder(self.config)
        self._lock = threading.Lock()
        self._queue: collections.deque[tuple[int, Command, str]] = collections.deque()
        self._errors: collections.deque[tuple[int, str, str]] = collections.deque(maxlen=16)
        self._offset_ns: int | None = None  # our clock minus the events' clock
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.refused = 0  # commands refused on a full queue
        self.done = 0  # commands run

    # ---------------------------------------------------------------- queueing (any thread)
    def submit(self, command: Command, source: str) -> bool:
        """Queue ``command`` for the loop; False (and counted) when the queue is full."""
        with self._lock:
            if len(self._queue) >= QUEUE_SIZE:
                self.refused += 1
                return False
            self._queue.append((self._clock(), command, source))
            return True

    def submit_line(self, line: str) -> str | None:
        """A socket line: queue its command; the error text to answer, or None when queued.
        Blank lines are ignored."""
        if not line.strip():
            return None
        try:
            command = parse_command(line)
        except ValueError as exc:
            return str(exc)
        if not self.submit(command, "socket"):
            return f"busy: {QUEUE_SIZE} commands are waiting; {command} not taken"
        return None

    def report_error(self, source: str, message: str) -> None:
        """A fault to show as an ``error`` event at the next :meth:`drain` (any thread)."""
        with self._lock:
            self._errors.append((self._clock(), source, message))

    def device_failed(self, kind: str, message: str) -> None:
        """The supervisor's ``on_error`` for the button (called in the button's thread): held
        keys are forgotten, so that a volume key held while the headset dropped does not
        repeat for ever, and the fault becomes an ``error`` event."""
        self.decoder.reset()
        self._offset_ns = None  # a reopened device may stamp on another clock
        self.report_error(kind, message)

    # ---------------------------------------------------------------- the loop's side
    def drain(self) -> list[dict[str, Any]]:
        """Run the queued commands on the announcer (in the caller's thread: the daemon's loop)
        and return their ``command`` events and any ``error`` events, oldest first."""
        with self._lock:
            queued, self._queue = list(self._queue), collections.deque()
            errors, self._errors = list(self._errors), collections.deque(maxlen=16)
        events: list[dict[str, Any]] = [
            {"type": "error", "t_ns": t, "source": source, "message": message}
            for t, source, message in errors
        ]
        for t_ns, command, source in queued:
            event: dict[str, Any] = {
                "type": "command",
                "t_ns": t_ns,
                "command": str(command),
                "source": source,
            }
            try:
                execute(command, self.controls)
            except Exception as exc:  # the announcer's fault must not stop the loop
                log.exception("command %s from %s failed", command, source)
                event["error"] = f"{type(exc).__name__}: {exc}"
            else:
                self.done += 1
            events.append(event)
        return events

    # ---------------------------------------------------------------- the button
    def step(self, timeout: float) -> InputEvent | None:
        """One read of the button (up to ``timeout`` s) and the presses it completes, queued.

        Returns
        -------
        InputEvent or None
            The event read, None when the timeout ran out.

        Raises
        ------
        EOFError
            A file of events has ended.
        HalError
            The device failed (an unsupervised one; a supervised one reopens instead).
        """
        assert self.device is not None
        event = self.device.read(timeout)
        now = self._clock()
        presses = []
        if event is not None:
            self._offset_ns = now - event.t_device_ns
            presses = self.decoder.feed(event)
        if self._offset_ns is not None:
            presses += self.decoder.poll(now - self._offset_ns)
        for press in presses:
            if not self.submit(press.command, press.source):
                log.warning("%s: %s dropped, the loop is behind", press.source, press.command)
        return event

    def timeout(self) -> float:
        """How long the next :meth:`step` may wait: until a held key's long press or repeat is
        due, at most :attr:`POLL_S`."""
        due = self.decoder.next_due_ns()
        if due is None or self._offset_ns is None:
            return self.POLL_S
        left = (due - (self._clock() - self._offset_ns)) * 1e-9
        return min(self.POLL_S, max(0.0, left))

    def _run(self) -> None:
        assert self.device is not None
        try:
            while not self._stop.is_set():
                self.step(self.timeout())
        except EOFError:
            log.info("button %s: its events have ended", self.device.uri)
        except HalError as exc:  # an unsupervised device: nothing reopens it
            log.error("button %s failed: %s", self.device.uri, exc)
            self.report_error("button", str(exc))

    def start(self) -> None:
        """Open the button and read it in a thread of its own (nothing without a button).

        Raises
        ------
        HalError
            An unsupervised device cannot be opened (a supervised one retries instead).
        """
        if self.device is None or self._thread is not None:
            return
        self.device.open()
        self._thread = threading.Thread(target=self._run, name="wearer-input", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the button's thread and close the device; safe to call twice."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2 * self.POLL_S + 1.0)
            self._thread = None
        if self.device is not None:
            self.device.close()


__all__ = [
    "COMMANDS",
    "DEFAULT_KEYS",
    "DEFAULT_LONG_KEYS",
    "Command",
    "InputConfig",
    "Press",
    "PressDecoder",
    "WearerControls",
    "WearerInput",
    "execute",
    "parse_command",
    "parse_key_map",
]
