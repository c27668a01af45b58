"""What the helmet says and when: the announcement policy between the events and the speaker.

:class:`Announcer` is pure (its clock and speaker are given): the daemon feeds it every event
(:meth:`Announcer.observe`, through :class:`SpeechSink`) and calls :meth:`Announcer.poll` each
turn of its loop with the time and the sensors' states; ``poll`` starts what is due and returns
the ``speech`` (and ``error``) events to emit and record. The wearer's input (buttons, socket
commands) calls :meth:`~Announcer.repeat`, :meth:`~Announcer.where_am_i`, :meth:`~Announcer.mute`,
:meth:`~Announcer.unmute`, :meth:`~Announcer.volume`, :meth:`~Announcer.verbosity` from its own
thread.

Priorities:

- ``urgent``: stairs, elevator, the camera or IMU lost, the daemon stopping, the board too hot
  or its battery low. Said at once (a place after ``urgent_dwell_s``), cutting a normal or info
  utterance; never rate-limited, said even muted.
- ``normal``: other place changes with their layout, the GPS lost, the recording's disk full.
  They wait for the current utterance; a newer place replaces a waiting one (merged: only the
  newest place is said, with its room's layout); a place is dropped when older than ``stale_s``.
- ``info``: ready, simulation mode, a stage that cannot run ("place recognition off": no place
  model; :meth:`Announcer.stages_off`), a sensor back, answers to the wearer. Never interrupt;
  the answers go before waiting normal ones (the wearer asked).

A place change (a ``place`` event: the filter's change) is said once it is stable: the filter
stayed on it ``dwell_s`` and its confidence at the change, or at the change's confirmation (the
place stage's second event of a change below half, ``"confirmed": true``, when the filter's
posterior of the place reaches it), was at least ``min_confidence`` (the one confidence floor:
the place stage announces every change of the filter); the stay is
measured on the frames' clock (:meth:`Announcer._frames_now`), not the announcer's, so that a
pipeline running seconds behind does not spend the dwell on its lag; paced to
``max_per_minute`` place utterances a minute (a token bucket of ``place_burst``; urgent ones not
counted); a return to the previously said place is not said again when the filter was in the
place between for at most ``return_s``, unless it then holds ``return_s`` past its dwell while
the last word the wearer heard was of another place (a doorway stepped through and back is
brief; a room left for the corridor heard as "room" is not).

A room's size (verbosity 2) is said with its word when the layout of the place change is
confident (``layout_confidence``). When it is not, the fused layouts that follow (``layout``
events with ``"refined": true``, steadier) may be: the first confident layout of the place the
filter is still on, once its word was heard, is said alone ("about 3 by 4 metres"), as a normal
``size`` utterance that takes a token of the place words' bucket, waits while the bucket is
empty, is dropped when stale (``stale_s``) or when the filter left the place before it is said,
and is said at most once per place (a return to it, unsaid, is the same place); never a size
within the layout's resolution (the event's ``resolution_m``, ``resolution_rel``) of one the
wearer already heard of the place (a ``where_am_i`` answer), nor one in the same words.

Each utterance gives two ``speech`` events: ``state`` ``started``, then ``finished``, ``cut``
(an urgent one took over) or ``failed`` (the speaker could not play it: also an ``error``
event, ``health`` says it, and it is retried with a doubling delay while it is fresh). A place
cut by an urgent utterance that is not a place (a sensor lost, the board) is said again after
it while the filter still holds it and it is not stale (``stale_s`` from its decision; the
same ``id``: ``started``, ``cut``, ``started``, ``finished``).

Earcons (``earcons = true``, :mod:`device.earcons`): a place change is its tones instead of its
word at verbosity 1, the tones then the word (and a room's layout) at verbosity 2; stairs and
elevators always keep their word after the tones (a tone alone is not enough for a hazard).
The tones are part of the utterance (the ``speech`` event's ``earcon``: the place kind), played
by the speaker's thread, cut and failed like words. ``repeat`` says the place's word; a place
with no tones of its own (``outdoor``) keeps its word.

The haptic channel (``[haptic] device``, :class:`device.haptic.HapticChannel`) pulses the
place's pattern as a place utterance first starts (earcons or not, verbosity 1 or 2) and
:data:`device.haptic.URGENT_PATTERN` as any other urgent one does, stopping what pulses first;
muted, only the urgent ones (as the voice). It pulses whether or not the audio plays (a
retried utterance does not pulse again). Its failures are ``error`` events (source ``haptic``)
and ``health``'s ``haptic``.
"""

from __future__ import annotations

import collections
import functools
import logging
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from device import messages
from device.board import DISK_FULL, BoardMonitor
from device.earcons import EARCONS, earcon_volume, earcon_wav
from device.haptic import PATTERNS, URGENT_PATTERN, HapticChannel
from device.speaker import CUT, FAILED, FINISHED, Speaker
from pipeline.geometry import floor_size
from pipeline.tunables import check_ranges, tunable

log = logging.getLogger(__name__)

URGENT, NORMAL, INFO = "urgent", "normal", "info"
#: places that interrupt (a fall or a door that moves)
URGENT_PLACES = ("stairs", "elevator")
#: places whose layout is said with them
LAYOUT_PLACES = ("room",)
#: verbosity levels: 0 urgent only (and answers), 1 + place changes, 2 + rooms' layout
VERBOSITY_MAX = 2
#: one volume step of :meth:`Announcer.volume`, espeak-ng amplitude
VOLUME_STEP = 20
#: a vertical speed beyond this over the last seconds is going up or down the stairs, m/s
STAIRS_SPEED = 0.12
#: over this window, s (the stairs word comes within a second of the climb's start)
STAIRS_WINDOW_S = 1.5


@dataclass(frozen=True)
class SpeechConfig:
    """The ``[speech]`` section: the voice, the output, and the announcement policy.

    Attributes
    ----------
    enabled
        Speak at all (false: no announcer, no ``speech`` events: replays and benches).
    command
        The synthesizer, espeak-ng's command line (``-v VOICE -s RATE -a VOLUME --stdout``).
    voice
        espeak-ng voice (``en``, ``en-gb``, ``fr`` ...).
    language
        Message catalogue language (:mod:`device.messages`); default ``en``.
    rate
        Speaking rate, words per minute (espeak-ng ``-s``; its default 175).
    volume
        Amplitude, espeak-ng ``-a``, 0..200 (its default 100); the wearer steps it by 20.
    player
        ``aplay`` (ALSA), ``pw-play`` (PipeWire), or ``""`` (espeak-ng plays itself; failures
        then seen on its stderr only).
    output
        The player's output device: ALSA PCM name (``default``, ``plughw:1,0``,
        ``bluealsa:DEV=XX:XX:XX:XX:XX:XX``) or a PipeWire node; default ``default``.
    stall_s
        A playback running this long past its text's duration is a failure, s (default 2).
    dwell_s
        A place change is said after the filter stayed on it this long in the frames' time
        (the newest frame's ``t_ns``, not the lag behind it), s (default 1.5, chosen
        on ``omnihelm eval speech``'s six walks, floor 0.45: 1.0 says 90 % of the true changes,
        75 % within 2.5 s, at 4.75 place words a minute; 1.5: 94 %, 85 %, 4.26; 2.0: 94 %,
        71 %, 4.04).
    urgent_dwell_s
        The same for stairs and elevators, s (default 0.7: their word must come within 1 s of
        the filter's change, the announcer's 0.1 s poll included; a filter's false stay of a
        stair or lift lasted 0.4-0.6 s on the daemon's walks at 10 fps, a true one 7 s or more:
        0.3 said 3 false "elevator" in 4 walks, 0.7 none, every true one still said;
        docs/speech.md, "The urgent dwell"; 0.0 adds 3 false alarms on the six walks of
        ``omnihelm eval speech``).
    min_confidence
        The filter's posterior at the change below which it is not said (0..1, default 0.45,
        chosen on the walks: a true change out of a stairwell comes at 0.47; with 0.6 only 81 %
        of the true changes are said, 71 % within 2.5 s), until the change's confirmation
        brings the posterior since (0.5, :data:`pipeline.frontend.CONFIRMED_POSTERIOR`; a
        floor above that is passed by the changes' own posteriors only).
    max_per_minute
        Place utterances a minute on average, urgent ones not counted (default 4, the issue's
        target): a token bucket refilled at this rate and holding ``place_burst``.
    place_burst
        Place utterances that may follow each other unpaced (default 3: the walks change place
        about 4 times a minute; a burst of 1 says 80 % of the true changes, 49 % within 2.5 s;
        3 says 94 %, 85 % within 2.5 s; a 60 s window of 4 said 88 %, 69 %).
    return_s
        A return to the previously said place is not said when the filter stayed in the place
        between for at most this long, s (default 4); when the place returned to then holds
        this long past its dwell and the last word heard was of another place, it is said.
    stale_s
        A place utterance waiting longer than this is dropped, s (default 4).
    retry_s
        First wait before a failed utterance is tried again, doubled per failure up to 30 s.
    verbosity
        0 urgent only (and answers), 1 + place changes, 2 + the layout of rooms (default 2).
    layout_confidence
        The layout's ``confidence`` (0..1, :attr:`pipeline.layout.Layout.confidence`: the share
        of the closed walls' length under seen wall-floor or wall-ceiling boundary lines) from
        which its summary (size, openings) is said; below, nothing about the room's shape
        (default 0.7). Until issue 17 this was a cut on the box score ``consistency`` (0..1.25),
        which tells right layouts from wrong ones less well (figures below); a configuration
        written for it (1.0) now says almost no room's shape. 0.7 is issue 17's
        "confident layout" (:data:`pipeline.eval.real.CONFIDENT`), set before these figures:
        at least 70 % of the outline measured, about all but one wall of a box. The layout
        stage gives no layout below ``[layout] min_confidence`` (0.3). Measured per threshold
        (0.3 / 0.5 / 0.6 / 0.7 / 0.8 / 0.9; main after branch `height`, 2026-12-25): on the 99
        room layouts of the three buildings' routes (``python -m tools.layout_speech``:
        640x480, ceiling estimated) 96 / 79 / 60 / 38 / 25 / 10 said, IoU >= 0.6 in 75 / 79 /
        78 / 84 / 92 / 100 %, the size within 1 m on both sides 69 / 70 / 72 / 79 / 88 / 100 %
        (correlation of the confidence with IoU 0.42); on the real rooms (``python -m
        tools.layout_speech --real``: the 19 panoramas through the four calibrations of
        :mod:`pipeline.eval.real`, the 44 layouts of those taken inside their room, ceiling
        estimated) 39 / 26 / 20 / 11 / 5 / 0 said, IoU >= 0.6 in 49 / 69 / 65 / 100 / 100 %
        (correlation 0.43; before `height` 0.62, with 43 / 28 / 21 / 11 / 5 / 0 said: the
        real Mei mirror's pano_25, IoU 0.93, went from 0.68 to 0, its height measured on no
        wall of its layout, ``docs/layout.md``). The old cut (consistency >= 1.0) said 23 of
        39 there (ZInD's 17), 57 % right. The openings found are right 10-15 % of the time
        whatever the threshold (the layout's doorway test, ``docs/layout.md``).
    say_openings
        Say a room's openings by clock direction after its size (default false: the layout's
        doorways are right 13 % of the time on the simulator's rooms, ``docs/layout.md``, and a
        doorway said where there is a wall sends the wearer at it; a size that is wrong costs
        less. Turn it on where the layout's doorways have been measured good).
    earcons
        Place changes as short tones (:mod:`device.earcons`) where the wearer prefers them:
        the tones alone at verbosity 1, before the word at 2; stairs and elevators keep their
        word (default false). Needs a ``player`` (the tones are WAVs played by it).
    board_check_s
        Seconds between reads of the battery, temperatures and disk (default 10).
    board_repeat_s
        A board problem still present is said again after this long, s (default 300).
    """

    enabled: bool = True
    command: str = "espeak-ng"
    voice: str = "en"
    language: str = "en"
    rate: int = tunable(175, ge=80, le=500)
    volume: int = tunable(100, ge=0, le=200)
    player: Literal["aplay", "pw-play", ""] = "aplay"
    output: str = "default"
    stall_s: float = tunable(2.0, gt=0)
    dwell_s: float = tunable(1.5, ge=0, le=60)
    urgent_dwell_s: float = tunable(0.7, ge=0, le=60)
    min_confidence: float = tunable(0.45, ge=0, le=1)
    max_per_minute: int = tunable(4, gt=0)
    place_burst: int = tunable(3, gt=0)
    return_s: float = tunable(4.0, ge=0, le=600)
    stale_s: float = tunable(4.0, gt=0)
    retry_s: float = tunable(1.0, gt=0)
    verbosity: int = tunable(2, ge=0, le=VERBOSITY_MAX)
    layout_confidence: float = tunable(0.7, ge=0, le=1)
    say_openings: bool = False
    earcons: bool = False
    board_check_s: float = tunable(10.0, gt=0)
    board_repeat_s: float = tunable(300.0, gt=0)

    def __post_init__(self) -> None:
        check_ranges(self)
        if self.language not in messages.CATALOGUE:
            raise ValueError(
                f"[speech] language = {self.language!r}: expected one of {list(messages.CATALOGUE)}"
            )
        if self.earcons and not self.player:
            raise ValueError(
                '[speech] earcons = true with player = "": expected a player (aplay or '
                "pw-play: the tones are WAVs it plays)"
            )


@dataclass
class Utterance:
    """One thing to say."""

    id: int
    text: str
    priority: str
    kind: str  # place, size (a room's, alone), sensor, board, record, status, answer
    created_ns: int
    place: str | None = None
    retry_at_ns: int = 0
    started_ns: int | None = None
    #: the place kind of its earcon and haptic pattern (a key of EARCONS), or None
    motif: str | None = None
    #: its motif's tones are played before the text (``text`` "": the tones alone)
    earcon: bool = False
    #: what ``repeat`` says when the text is the tones alone (the place's word)
    word: str = ""
    #: its haptic pattern was played (a retried or re-said utterance does not pulse again)
    pulsed: bool = False
    #: a room's place change (ns): its layout's summary is added to ``word`` at each start (a
    #: ``size`` utterance: the filter's change to the room, its layout's summary is the text)
    layout_since: int | None = None
    #: the announced place it tells of (category, the filter's change, ns): noted when finished
    room: tuple[str, int] | None = None
    #: the floor's extents (shorter first, m) its text says, set as it starts
    size: tuple[float, float] | None = None


@dataclass
class _Heard:
    """What the wearer heard of the announced place (its word, its size): the size rule."""

    #: its word finished (a size alone is said only after it)
    word: bool = False
    #: the extents of the last size heard of it (shorter first, m), or None
    size: tuple[float, float] | None = None
    #: the voice said its size unprompted (with its word, or alone): never again
    said_size: bool = False
    #: the ``t_ns`` of the layout its size alone was last queued for (dropped stale or when no
    #: longer due, it is not queued again for that layout)
    queued_for: int | None = None


def _rank(u: Utterance) -> tuple[int, int]:
    order = {URGENT: 0, NORMAL: 2, INFO: 3}[u.priority]
    if u.kind == "answer":
        order = 1
    return order, u.created_ns


def quat_to_matrix(q) -> np.ndarray:
    """(3, 3) rotation of a unit quaternion ``[w, x, y, z]``."""
    w, x, y, z = (float(v) for v in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def clock_hour(direction_cam, forward_cam, up_cam) -> int:
    """The clock direction (1..12, 12 = straight ahead, 3 = right) of a direction.

    All three are 3-vectors in the same camera frame; ``direction`` and ``forward`` are taken
    in the horizontal plane (perpendicular to ``up``).
    """
    up = np.asarray(up_cam, float) / np.linalg.norm(up_cam)
    f = np.asarray(forward_cam, float)
    f = f - (f @ up) * up
    d = np.asarray(direction_cam, float)
    d = d - (d @ up) * up
    right = np.cross(f, up)
    angle = np.degrees(np.arctan2(d @ right, d @ f)) % 360.0  # clockwise seen from above
    hour = int(round(angle / 30.0)) % 12
    return 12 if hour == 0 else hour


def layout_summary(
    layout: Mapping[str, Any],
    R_then: np.ndarray | None,
    R_now: np.ndarray | None,
    forward_cam,
    *,
    min_confidence: float,
    openings: bool = True,
    language: str = "en",
) -> str | None:
    """The room's size and its openings by clock direction now, or None (no layout, or one
    whose ``confidence`` is below ``min_confidence``; an event without one, as a recording
    made before the layout had it, counts as 0).

    Parameters
    ----------
    layout
        A ``layout`` event: ``floor_polygon`` (K, 2) m in the layout's floor frame (x: the
        camera's x on the floor, y = up x x), ``openings`` [{from, to}], ``confidence`` (0..1,
        :attr:`pipeline.layout.Layout.confidence`), ``up_cam`` (the up direction in the camera
        frame of the layout's frame).
    R_then, R_now
        Camera-in-world rotations (3, 3) at the layout's frame and now (odometry); None: the
        head has not turned (no odometry).
    forward_cam
        The helmet's forward, camera frame (``[helmet] forward``).
    openings
        Say the openings (``[speech] say_openings``); False: the size alone.
    """
    polygon = layout.get("floor_polygon")
    up = layout.get("up_cam")
    if not polygon or up is None or float(layout.get("confidence", 0.0)) < min_confidence:
        return None
    w, d = (max(1, round(v)) for v in floor_size(polygon))
    parts = [messages.text("layout.size", language, width=w, depth=d)]
    up_then = np.asarray(up, float) / np.linalg.norm(up)
    x = np.array([1.0, 0.0, 0.0]) - up_then[0] * up_then
    if np.linalg.norm(x) < 1e-6:
        x = np.array([0.0, 0.0, 1.0]) - up_then[2] * up_then
    x /= np.linalg.norm(x)
    y = np.cross(up_then, x)
    R_rel = np.eye(3) if R_then is None or R_now is None else R_now.T @ R_then
    up_now = R_rel @ up_then
    hours = []
    for opening in (layout.get("openings") or []) if openings else []:
        mid = (np.asarray(opening["from"], float) + np.asarray(opening["to"], float)) / 2.0
        d_now = R_rel @ (mid[0] * x + mid[1] * y)
        hours.append(clock_hour(d_now, forward_cam, up_now))
    hours = sorted(set(hours))
    if hours:
        key = "layout.opening" if len(hours) == 1 else "layout.openings"
        parts.append(messages.text(key, language, clocks=messages.join([str(h) for h in hours])))
    return ", ".join(parts)


class Announcer:
    """The announcement policy (module docstring).

    Parameters
    ----------
    speaker
        Where utterances go (:class:`device.speaker.Speaker`).
    config
        The ``[speech]`` settings.
    forward_cam
        The helmet's forward in the camera frame (``[helmet] forward``), for clock directions.
    board
        The board's battery, temperature and disk; None: not checked.
    simulated
        The sensors are simulated: "simulation mode" is said at start.
    clock
        Monotonic ns, for the wearer's commands and when a frame's events come (``poll`` gets
        its time from the caller, on the same clock).
    haptic
        The vibration motor (``[haptic] device``); None: none.
    """

    def __init__(
        self,
        speaker: Speaker,
        config: SpeechConfig | None = None,
        *,
        forward_cam=(0.0, -1.0, 0.0),
        board: BoardMonitor | None = None,
        simulated: bool = False,
        clock: Callable[[], int] = time.monotonic_ns,
        haptic: HapticChannel | None = None,
    ) -> None:
        self.speaker = speaker
        self.haptic = haptic
        self.config = config or SpeechConfig()
        self.forward_cam = np.asarray(forward_cam, float)
        self.board = board
        self.simulated = simulated
        self._clock = clock
        self._lock = threading.RLock()
        self._ended: collections.deque[tuple[int, str, str]] = collections.deque()
        self._inflight: dict[int, Utterance] = {}
        self._current: Utterance | None = None
        self._queue: list[Utterance] = []
        self._out: list[dict[str, Any]] = []
        self._next_id = 1
        self._started = False
        self._stages_off: tuple[str, ...] = ()
        self.muted = False
        self.volume_level = self.config.volume
        self.verbosity_level = self.config.verbosity
        self.last_text: str | None = None
        # place state
        self._candidate: tuple[str, int, float] | None = None  # category, since, confidence
        self._said: str | None = None
        self._said_ns = 0
        self._said_since = 0  # the filter's change to the said place, ns
        self._prev_said: str | None = None
        #: the place of the last place word the wearer heard to its end
        self._last_word: str | None = None
        #: a return said nothing at ``since``: its word is due if the place holds ``return_s``
        self._silent_return: int | None = None
        # the frames' clock (_frames_now): the newest frame time seen in pose and place events,
        # and the announcer's clock when it came
        self._frame_ns: int | None = None
        self._frame_seen_ns = 0
        # what the wearer heard of the said place and of the one before (a return to it)
        self._heard = _Heard()
        self._prev_heard = _Heard()
        # the pacing's token bucket: max_per_minute tokens a minute, at most place_burst saved
        self._tokens = float(self.config.place_burst)
        self._tokens_ns: int | None = None
        self._layout: tuple[dict[str, Any], np.ndarray | None, int] | None = None
        self._poses: collections.deque[tuple[int, np.ndarray, np.ndarray]] = collections.deque()
        self._up_world: np.ndarray | None = None
        # sensors and board
        self._sensor_ok: dict[str, bool] = {}
        self._lost: set[str] = set()
        self._board_next_ns = 0
        self._board_said: dict[str, int] = {}
        # failures
        self.failures = 0
        self.error: str | None = None
        self.played = 0
        self._retry_ns = 0

    # ------------------------------------------------------------------ inputs
    def observe(self, event: Mapping[str, Any]) -> None:
        """Take one daemon event (pose, place, layout, error; others are ignored)."""
        kind = event.get("type")
        t = int(event.get("t_ns", 0))
        with self._lock:
            if kind in ("pose", "place"):
                self._saw_frame(t)
            if kind == "pose":
                R = quat_to_matrix(event["orientation"])
                self._poses.append((t, np.asarray(event["position"], float), R))
                while self._poses and t - self._poses[0][0] > 5_000_000_000:
                    self._poses.popleft()
                if event.get("up") is not None:
                    self._up_world = np.asarray(event["up"], float)
            elif kind == "place":
                cand, category = self._candidate, str(event["category"])
                if event.get("confirmed") and cand is not None and cand[0] == category:
                    # the same stay, its posterior since: the dwell still counts from the change
                    self._candidate = (category, cand[1], float(event["confidence"]))
                else:
                    self._candidate = (category, t, float(event["confidence"]))
            elif kind == "layout":
                R = self._poses[-1][2] if self._poses else None
                self._layout = (dict(event), R, t)
            elif kind == "error" and event.get("source") == "record":
                message = str(event.get("message", ""))
                full = "No space" in message or "ENOSPC" in message or "disk full" in message
                key = "board.disk_full" if full else "record.stopped"
                self._enqueue(messages.text(key, self._lang), NORMAL, "record", t)

    def poll(self, now_ns: int, sensors: Mapping[str, str] | None = None) -> list[dict[str, Any]]:
        """One turn: take the speaker's outcomes, decide, start what is due.

        Parameters
        ----------
        now_ns
            The daemon's monotonic time, ns (that of its events).
        sensors
            Sensor kind -> supervisor state (``ok``, ``starting``, ``reopening``, ``failed``).

        Returns
        -------
        The ``speech`` and ``error`` events of this turn (for the bus and the recording).
        """
        with self._lock:
            self._take_outcomes(now_ns)
            if not self._started:
                self._started = True
                self._enqueue(messages.text("ready", self._lang), INFO, "status", now_ns)
                if self.simulated:
                    self._enqueue(messages.text("simulation", self._lang), INFO, "status", now_ns)
                for name in self._stages_off:
                    self._enqueue(
                        messages.text(f"stage.{name}", self._lang), INFO, "status", now_ns
                    )
            self._sensors(sensors or {}, now_ns)
            self._check_board(now_ns)
            self._place(now_ns)
            self._size(now_ns)
            self._drop_stale(now_ns)
            self._start_due(now_ns)
            if self.haptic is not None:
                self._out.extend(self.haptic.poll(now_ns))
            out, self._out = self._out, []
            return out

    def stages_off(self, names: Sequence[str]) -> None:
        """The stages (``"place"``, ``"layout"``) that cannot run on this helmet: said once at
        start, after "helmet ready" (a wearer who hears no place must know it is not the
        building's silence). Call it before the first :meth:`poll`."""
        with self._lock:
            self._stages_off = tuple(names)

    def shutdown(self, now_ns: int) -> list[dict[str, Any]]:
        """Say the daemon is stopping (urgent); the caller closes the speaker after."""
        with self._lock:
            self._queue.clear()
            self._enqueue(messages.text("stopping", self._lang), URGENT, "status", now_ns)
            return self.poll(now_ns)

    # ------------------------------------------------------------------ the wearer
    def repeat(self) -> None:
        """Say the last utterance again (not an answer)."""
        with self._lock:
            text = self.last_text or messages.text("answer.nothing_yet", self._lang)
            self._answer(text)

    def where_am_i(self) -> None:
        """Say the current place, for how long, and its room's layout (directions as now)."""
        with self._lock:
            # the filter's place when above the floor (it may not be said yet: paced, muted)
            cand = self._candidate
            if cand is not None and cand[2] >= self.config.min_confidence:
                place, t0 = cand[0], cand[1]
            else:
                place, t0 = self._said, self._said_since
            if place is None:
                self._answer(messages.text("answer.where_unknown", self._lang))
                return
            now = self._frames_now(self._clock())  # the stay in the frames' time, as the dwell
            since = messages.duration(max(0.0, (now - t0) * 1e-9), self._lang)
            text = messages.text(
                "answer.where", self._lang, place=self._place_word(place), duration=since
            )
            summary = self._summary() if place in LAYOUT_PLACES else None
            self._answer(text + (", " + summary if summary else ""))
            if summary and place == self._said:
                self._heard.size = floor_size(self._layout[0]["floor_polygon"])

    def mute(self) -> None:
        """Silence all but urgent utterances (said: "speech muted")."""
        with self._lock:
            self._answer(messages.text("answer.muted", self._lang))
            self._queue = [u for u in self._queue if u.priority == URGENT or u.kind == "answer"]
            self.muted = True

    def unmute(self) -> None:
        """Speak again (said: "speech on")."""
        with self._lock:
            self.muted = False
            self._answer(messages.text("answer.unmuted", self._lang))

    def volume(self, delta: int) -> None:
        """Louder (+1) or softer (-1) by steps of :data:`VOLUME_STEP`, within 0..200."""
        with self._lock:
            self.volume_level = int(np.clip(self.volume_level + VOLUME_STEP * delta, 0, 200))
            level = round(self.volume_level / VOLUME_STEP)
            self._answer(messages.text("answer.volume", self._lang, level=level))

    def verbosity(self, delta: int) -> None:
        """More (+1) or less (-1) said, within 0..2 (:data:`VERBOSITY_MAX`)."""
        with self._lock:
            self.verbosity_level = int(np.clip(self.verbosity_level + delta, 0, VERBOSITY_MAX))
            self._answer(messages.text(f"answer.verbosity.{self.verbosity_level}", self._lang))

    def health(self) -> dict[str, Any]:
        """``state`` ok | failed (with ``error``), played and failed counts, and the settings the
        wearer changed."""
        with self._lock:
            out: dict[str, Any] = {
                "state": "failed" if self.error else "ok",
                "played": self.played,
                "failures": self.failures,
                "muted": self.muted,
                "volume": self.volume_level,
                "verbosity": self.verbosity_level,
            }
            if self.error:
                out["error"] = self.error
            if self.haptic is not None:
                out["haptic"] = self.haptic.health()
            return out

    # ------------------------------------------------------------------ internals
    @property
    def _lang(self) -> str:
        return self.config.language

    def _saw_frame(self, t_ns: int) -> None:
        """A frame's event (``t_ns``: its frame time): the frames' clock moves when it is the
        newest (the stages' events of one frame may come out of order)."""
        if self._frame_ns is None or t_ns > self._frame_ns:
            self._frame_ns, self._frame_seen_ns = t_ns, self._clock()

    def _frames_now(self, now_ns: int) -> int:
        """The frames' time at the announcer's ``now_ns``, ns: the newest frame's time seen
        (pose and place events) plus the announcer's time since it came, never ahead of
        ``now_ns`` and never behind that frame.

        A place's stay (its dwell, a ``where_am_i``'s duration) is measured on it: frames that
        come seconds late (a loaded board, the simulator behind its pace) do not count their
        lag as the filter's stay, and frames stamped ahead of the announcer's clock (a
        simulated walk faster than real time) count their own time. Between two frames it
        runs on the announcer's clock (a place event without pose events has no other).
        None seen: ``now_ns``. The wall clock's own rules (the pacing's bucket, ``stale_s``,
        retries, the board) stay on ``now_ns``.
        """
        if self._frame_ns is None:
            return now_ns
        since_seen = self._frame_ns + (now_ns - self._frame_seen_ns)
        # at most now_ns: frames are not later than the clock that sees them (what is not
        # stamped behind it has no lag); at least the frame: frames ahead keep their own time
        return max(self._frame_ns, min(now_ns, since_seen))

    def _answer(self, text: str) -> None:
        self._enqueue(text, INFO, "answer", self._clock())

    def _enqueue(
        self, text: str, priority: str, kind: str, now_ns: int, place=None, **extra
    ) -> None:
        if self.muted and priority != URGENT and kind != "answer":
            return
        if kind == "place":  # merged: only the newest place waits
            self._queue = [u for u in self._queue if u.kind != "place"]
        self._queue.append(Utterance(self._next_id, text, priority, kind, now_ns, place, **extra))
        self._next_id += 1
        self._queue.sort(key=_rank)

    def _on_end(self, uid: int, outcome: str, reason: str) -> None:
        self._ended.append((uid, outcome, reason))  # from the speaker's thread; poll takes it

    def _take_outcomes(self, now_ns: int) -> None:
        while self._ended:
            uid, outcome, reason = self._ended.popleft()
            u = self._inflight.pop(uid, None)
            if u is None:
                continue
            if self._current is not None and self._current.id == uid:
                self._current = None
            self._out.append(self._speech_event(u, outcome, now_ns, reason))
            if outcome == FAILED:
                self.failures += 1
                delay = min(30.0, self.config.retry_s * 2 ** min(self.failures - 1, 5))
                self._retry_ns = now_ns + int(delay * 1e9)
                if self.error != reason:
                    self._out.append(
                        {"type": "error", "t_ns": now_ns, "source": "speech", "message": reason}
                    )
                self.error = reason
                fresh = u.priority == URGENT or (now_ns - u.created_ns) * 1e-9 < self.config.stale_s
                if fresh and not any(q.id == u.id for q in self._queue):
                    u.retry_at_ns = self._retry_ns
                    self._queue.append(u)
                    self._queue.sort(key=_rank)
            elif outcome == FINISHED:
                self.played += 1
                self.error = None
                self.failures = 0
                self._note_heard(u)
            elif outcome == CUT and self._still_current(u, now_ns):
                self._queue.append(u)  # cut by a sensor's or the board's word: said after it
                self._queue.sort(key=_rank)

    def _note_heard(self, u: Utterance) -> None:
        """A finished place word or size of the announced place: the wearer heard it."""
        if u.room is None or u.room[0] != self._said or u.room[1] < self._said_since:
            return  # of an earlier place
        if u.kind == "place":
            self._heard.word = True
            self._last_word = u.place
        if u.size is not None:
            self._heard.size, self._heard.said_size = u.size, True

    def _still_current(self, u: Utterance, now_ns: int) -> bool:
        """A cut place utterance that is still worth saying: the place said last, the filter
        still on it, not stale, not muted, not queued already."""
        cand = self._candidate
        return (
            u.kind == "place"
            and u.priority == NORMAL
            and u.place == self._said
            and cand is not None
            and cand[0] == u.place
            and (now_ns - u.created_ns) * 1e-9 <= self.config.stale_s
            and not self.muted
            and not any(q.id == u.id for q in self._queue)
        )

    def _speech_event(self, u: Utterance, state: str, now_ns: int, reason: str = "") -> dict:
        event = {
            "type": "speech",
            "t_ns": now_ns,
            "state": state,
            "text": u.text,
            "priority": u.priority,
            "kind": u.kind,
            "id": u.id,
        }
        if u.place is not None:
            event["place"] = u.place
        if u.earcon:
            event["earcon"] = u.motif
        if u.started_ns is not None and state != "started":
            event["started_ns"] = u.started_ns
        if reason:
            event["reason"] = reason
        return event

    def _sensors(self, sensors: Mapping[str, str], now_ns: int) -> None:
        for kind, state in sensors.items():
            ok = state == "ok"
            was = self._sensor_ok.get(kind)
            self._sensor_ok[kind] = ok
            known = kind in ("camera", "imu", "gps")
            name = messages.text(f"sensor.{kind}", self._lang) if known else kind
            if was and not ok and kind not in self._lost:
                self._lost.add(kind)
                text = messages.text("sensor.lost", self._lang, sensor=name)
                # the wearer walks blind without the camera or the IMU; a GPS lost is news
                priority = URGENT if kind in ("camera", "imu") else NORMAL
                self._enqueue(text, priority, "sensor", now_ns)
            elif ok and kind in self._lost:
                self._lost.discard(kind)
                text = messages.text("sensor.back", self._lang, sensor=name)
                self._enqueue(text, INFO, "sensor", now_ns)

    def _check_board(self, now_ns: int) -> None:
        if self.board is None or now_ns < self._board_next_ns:
            return
        self._board_next_ns = now_ns + int(self.config.board_check_s * 1e9)
        problems = self.board.problems()
        for key in list(self._board_said):
            if key not in problems:
                del self._board_said[key]
        for key, reading in problems.items():
            last = self._board_said.get(key)
            if last is not None and (now_ns - last) * 1e-9 < self.config.board_repeat_s:
                continue
            self._board_said[key] = now_ns
            fields = {"percent": int(reading.get("percent", 0))}
            text = messages.text(f"board.{key}", self._lang, **fields)
            self._enqueue(text, URGENT if key != DISK_FULL else NORMAL, "board", now_ns)

    def _place(self, now_ns: int) -> None:
        cand = self._candidate
        if cand is None:
            return
        category, since, confidence = cand
        if category == self._said:
            self._held_return(category, since, now_ns)
            return
        if confidence < self.config.min_confidence:
            return
        urgent = category in URGENT_PLACES
        dwell = self.config.urgent_dwell_s if urgent else self.config.dwell_s
        if (self._frames_now(now_ns) - since) * 1e-9 < dwell:
            return  # not held dwell in the frames' time (their lag behind now_ns not counted)
        # the filter's time in the place between: a doorway stepped through and back
        returning = (
            category == self._prev_said
            and (since - self._said_since) * 1e-9 <= self.config.return_s
        )
        self._refill(now_ns)
        if not urgent and not returning and self._tokens < 1.0:
            return  # paced: said when the minute has room, if the place still holds
        self._prev_said, self._said = self._said, category
        self._said_ns, self._said_since = now_ns, since
        if returning:  # the same place to the wearer: what was heard of it holds
            self._heard, self._prev_heard = self._prev_heard, self._heard
        else:
            self._heard, self._prev_heard = _Heard(), self._heard
        if returning and not urgent:
            # the wearer stepped out and back: no new word; a waiting one is now wrong
            self._queue = [u for u in self._queue if u.kind != "place"]
            self._silent_return = since
            return
        self._silent_return = None
        if not urgent and self.verbosity_level < 1:
            return
        # a room's layout is summed up as its utterance starts (the clock directions of then)
        layout = since if category in LAYOUT_PLACES and self.verbosity_level >= 2 else None
        self._say_place(category, since, now_ns, urgent, layout)

    def _say_place(
        self, category: str, since: int, now_ns: int, urgent: bool, layout: int | None
    ) -> None:
        """Queue the word of ``category`` (the filter on it since ``since``), its earcon, and
        its room's layout summed up from ``layout`` (the ``since`` of its frames; None: the
        word alone); a normal one takes a token of the bucket."""
        kind = self._place_kind(category)
        word = self._place_word(category, kind)
        text = word
        earcon = self.config.earcons and kind in EARCONS
        if earcon and not urgent and self.verbosity_level < 2:
            text = ""  # the tones alone (a hazard keeps its word)
        if not urgent:
            self._tokens -= 1.0
        motif = kind if kind in EARCONS else None
        priority = URGENT if urgent else NORMAL
        self._enqueue(
            text,
            priority,
            "place",
            now_ns,
            category,
            motif=motif,
            earcon=earcon,
            word=word,
            layout_since=layout,
            room=(category, since),
        )

    def _held_return(self, category: str, since: int, now_ns: int) -> None:
        """A silent return that the filter holds ``return_s`` past its dwell is no doorway
        stepped through and back: when the last word the wearer heard was of another place,
        its word is said then (paced, once; what was heard of the place before holds, so not
        its size)."""
        if self._silent_return != since or self.verbosity_level < 1:
            return
        held = (self._frames_now(now_ns) - since) * 1e-9
        if held < self.config.dwell_s + self.config.return_s:
            return
        if self._last_word in (None, category):
            self._silent_return = None
            return
        self._refill(now_ns)
        if self._tokens < 1.0:
            return
        self._silent_return = None
        self._say_place(category, since, now_ns, urgent=False, layout=None)

    def _refill(self, now_ns: int) -> None:
        """The place words' token bucket up to ``now_ns``."""
        if self._tokens_ns is not None:
            gained = (now_ns - self._tokens_ns) * 1e-9 * self.config.max_per_minute / 60.0
            self._tokens = min(float(self.config.place_burst), self._tokens + gained)
        self._tokens_ns = now_ns

    def _size(self, now_ns: int) -> None:
        """The announced room's size alone, when its word was said without it and a later
        layout of it is confident (module docstring): queued, paced as a place word."""
        cand = self._candidate
        if cand is None or any(u.kind == "size" for u in self._queue):
            return
        if self._current is not None and self._current.kind == "size":
            return
        if not self._heard.word or not self._size_due(cand[0], cand[1]):
            return
        if self._layout[2] == self._heard.queued_for:
            return  # queued once for this layout: dropped since
        self._refill(now_ns)
        if self._tokens < 1.0:
            return  # paced: said when the minute has room, if the layout still holds
        self._tokens -= 1.0
        self._heard.queued_for = self._layout[2]
        room = (cand[0], cand[1])
        self._enqueue("", NORMAL, "size", now_ns, cand[0], layout_since=cand[1], room=room)

    def _size_due(self, place: str, since_ns: int) -> bool:
        """Whether the size of ``place`` (the filter on it since ``since_ns``) is to be said
        alone now: the announced room, the filter still on it, verbosity 2, no size said of it,
        its latest layout of these frames confident and not one the wearer heard."""
        cand = self._candidate
        if (
            self.verbosity_level < 2
            or self.muted
            or place != self._said
            or place not in LAYOUT_PLACES
            or cand is None
            or cand[:2] != (place, since_ns)
            or self._heard.said_size
            or self._layout is None
            # cheap first (each poll of a stay): its confidence, then the whole summary
            or float(self._layout[0].get("confidence", 0.0)) < self.config.layout_confidence
            or self._summary(since_ns, slack_ns=0) is None
        ):
            return False
        event = self._layout[0]
        return not self._heard_already(event, floor_size(event["floor_polygon"]))

    def _heard_already(self, event: Mapping[str, Any], size: tuple[float, float]) -> bool:
        """Whether ``size`` (extents, m) is the one the wearer heard of the announced place:
        the same words, or each extent within the layout's resolution (``max(resolution_m,
        resolution_rel x extent)``, :func:`pipeline.layout_fusion.same_layout`'s)."""
        heard = self._heard.size
        if heard is None:
            return False
        if [max(1, round(v)) for v in heard] == [max(1, round(v)) for v in size]:
            return True
        res_m = float(event.get("resolution_m", 0.0))
        res_rel = float(event.get("resolution_rel", 0.0))
        return all(
            abs(a - b) <= max(res_m, res_rel * max(a, b)) for a, b in zip(heard, size, strict=True)
        )

    def _place_kind(self, category: str) -> str:
        """The place's kind: its category, stairs with their direction where the odometry's
        vertical speed tells (``stairs up``, ``stairs down``)."""
        if category == "stairs":
            vz = self._vertical_speed()
            if vz is not None and abs(vz) >= STAIRS_SPEED:
                return "stairs up" if vz > 0 else "stairs down"
        return category

    def _place_word(self, category: str, kind: str | None = None) -> str:
        key = "place." + (kind or self._place_kind(category)).replace(" ", "_")
        if key not in messages.CATALOGUE["en"]:
            return messages.text("place.other", self._lang, category=category)
        return messages.text(key, self._lang)

    def _vertical_speed(self) -> float | None:
        """Up speed over the last :data:`STAIRS_WINDOW_S` of poses, m/s (odometry units), or
        None (no poses, no up)."""
        if self._up_world is None or len(self._poses) < 2:
            return None
        t1, p1, _ = self._poses[-1]
        t0, p0, _ = next(p for p in self._poses if t1 - p[0] <= STAIRS_WINDOW_S * 1e9)
        if t1 - t0 < 500_000_000:
            return None
        return float((p1 - p0) @ self._up_world) / ((t1 - t0) * 1e-9)

    def _summary(self, since_ns: int | None = None, slack_ns: int = 1_000_000_000) -> str | None:
        """The latest layout's summary, or None (none, not confident, or made before
        ``since_ns - slack_ns``: of an earlier place)."""
        if self._layout is None:
            return None
        event, R_then, t = self._layout
        if since_ns is not None and t < since_ns - slack_ns:
            return None  # the layout of an earlier place
        R_now = self._poses[-1][2] if self._poses else None
        return layout_summary(
            event,
            R_then,
            R_now,
            self.forward_cam,
            min_confidence=self.config.layout_confidence,
            openings=self.config.say_openings,
            language=self._lang,
        )

    def _drop_stale(self, now_ns: int) -> None:
        keep = []
        for u in self._queue:
            age = (now_ns - u.created_ns) * 1e-9
            if u.priority == NORMAL and u.kind in ("place", "size") and u.place != self._said:
                continue  # superseded by a newer place
            if u.priority == NORMAL and u.kind in ("place", "size") and age > self.config.stale_s:
                continue
            if u.kind == "size" and not self._size_due(u.place, u.layout_since):
                continue  # the filter left the room, its size was heard, or no longer confident
            keep.append(u)
        self._queue = keep

    def _start_due(self, now_ns: int) -> None:
        if not self._queue:
            return
        head = self._queue[0]
        if head.retry_at_ns > now_ns:
            return
        busy = self._current is not None
        if busy and not (head.priority == URGENT and self._current.priority != URGENT):
            return
        self._queue.pop(0)
        head.started_ns = now_ns
        self._current = head
        self._inflight[head.id] = head
        if head.kind == "size":  # the latest layout of the room's frames (due: confident)
            head.text = self._summary(head.layout_since, slack_ns=0) or ""
            head.size = floor_size(self._layout[0]["floor_polygon"])
        elif head.layout_since is not None:  # waited, or re-said: the head may have turned
            summary = self._summary(head.layout_since)
            head.text = f"{head.word}, {summary}" if summary else head.word
            head.size = floor_size(self._layout[0]["floor_polygon"]) if summary else None
        if head.kind != "answer":
            self.last_text = head.text or head.word
        self._out.append(self._speech_event(head, "started", now_ns))
        sound = None
        if head.earcon and head.motif is not None:
            sound = _earcon(head.motif, self.volume_level)
        self.speaker.say(
            head.text,
            rate=self.config.rate,
            volume=self.volume_level,
            on_end=functools.partial(self._on_end, head.id),
            sound=sound,
        )
        if self.haptic is not None and not head.pulsed:
            head.pulsed = True
            if head.motif is not None:
                pattern = PATTERNS[head.motif]
            elif head.priority == URGENT:
                pattern = URGENT_PATTERN
            else:
                return  # info, answers, normal news: no pulse
            self.haptic.pulse(pattern, now_ns, cut=head.priority == URGENT)


@functools.lru_cache(maxsize=128)
def _earcon(kind: str, amplitude: int) -> bytes:
    """The WAV of ``kind``'s earcon at the words' espeak-ng ``amplitude``."""
    return earcon_wav(kind, volume=earcon_volume(amplitude))


class SpeechSink:
    """The event sink that feeds an :class:`Announcer` (and closes its speaker)."""

    name = "speech"

    def __init__(self, announcer: Announcer) -> None:
        self.announcer = announcer

    def emit(self, event: dict[str, Any], line: bytes) -> None:
        self.announcer.observe(event)

    def poll(self, now_ns: int, sensors: Mapping[str, str]) -> list[dict[str, Any]]:
        return self.announcer.poll(now_ns, sensors)

    def health(self) -> dict[str, Any]:
        return self.announcer.health()

    def close(self) -> None:
        self.announcer.speaker.close()
        if self.announcer.haptic is not None:
            self.announcer.haptic.close()


def build_speaker(config: SpeechConfig) -> Speaker:
    """The speaker of ``config``: espeak-ng through its player."""
    from device.speaker import EspeakSpeaker

    return EspeakSpeaker(
        config.command,
        config.voice,
        player=config.player,
        output=config.output,
        stall_s=config.stall_s,
    )


__all__ = [
    "CUT",
    "INFO",
    "NORMAL",
    "URGENT",
    "URGENT_PLACES",
    "Announcer",
    "SpeechConfig",
    "SpeechSink",
    "Utterance",
    "build_speaker",
    "clock_hour",
    "floor_size",
    "layout_summary",
    "quat_to_matrix",
]
