"""The daemon's configuration: TOML in layers, loaded once into typed, frozen objects.

Precedence, highest first (a key set in a higher layer wins over the same key below it):

1. the command line (``omnihelm run --camera URI --max-frames N ...``);
2. the environment: ``OMNIHELM_<SECTION>_<KEY>`` (``OMNIHELM_SINKS_SOCKET=/run/x.sock``; a
   sub-table's dot is an underscore: ``OMNIHELM_ODOMETRY_FLOOR_MIN_LEVER=2``), and the short
   names ``OMNIHELM_CAMERA``, ``OMNIHELM_IMU``, ``OMNIHELM_GPS`` of ``/etc/default/omnihelm`` for
   ``[devices]``; other ``OMNIHELM_*`` variables (``OMNIHELM_SHARED``) are not configuration and
   are ignored;
3. the file: ``--config FILE`` if given (it must exist), else ``/etc/omnihelm/omnihelm.toml`` if it
   exists (``OMNIHELM_CONFIG`` names another system file);
4. the defaults of the dataclasses (the simulated helmet on a built-in route; every stage's
   defaults are in ``configs/sim-helmet.toml``).

Sections (every key optional; ``configs/helmet-example.toml`` is a commented real helmet's):

- the daemon's: ``[devices]`` :class:`DevicesConfig`, ``[pipeline]`` :class:`PipelineConfig`,
  ``[sinks]`` :class:`SinksConfig`, ``[record]`` :class:`RecordConfig`, ``[live]``
  :class:`LiveConfig`, ``[supervisor]``
  :class:`SupervisorConfig`, ``[daemon]`` :class:`DaemonConfig`, ``[speech]``
  :class:`device.speech.SpeechConfig`, ``[haptic]`` :class:`device.haptic.HapticConfig`;
- the stages' (:data:`STAGE_SECTIONS`, read into one :class:`pipeline.settings.StageSettings`,
  :meth:`Config.stage_settings`): ``[odometry]`` (``OdometryConfig``; its detector and floor
  scale are the sub-tables ``[odometry.harris]`` and ``[odometry.floor]``), ``[matching]`` (the
  odometry's matcher, ``MatchConfig``), ``[lines]`` (``LineConfig``), ``[place]``
  (``PlaceConfig``: ``[place.vanishing]``, ``[place.lis]``, ``[place.filter]``), ``[layout]``
  (``LayoutConfig``, ``[layout.shapes]``), ``[layout_fusion]`` (``FusionConfig``: the layout over
  a place's frames). The camera's height above the floor is ``[pipeline] camera_height`` only
  (the odometry's scale and the layout's floor).

A nested dataclass is a sub-table. The keys, their types and their ranges are not listed here: they
are the dataclasses' fields, read from their annotations (``int``, ``float``, ``bool``, ``str``,
``Path``, ``X | None`` with ``""`` for None, tuples as TOML arrays or comma-separated strings,
``Literal[...]`` choices) and :func:`pipeline.tunables.tunable` ranges: adding a field adds its key.

A bad value anywhere is a :class:`ConfigError` (a ``ValueError``): one line naming where it came
from (file, environment variable or option), the key, and what was expected; ``omnihelm`` prints
it and exits with status 2. Unknown keys are errors too (a typo must not be silently ignored), and
a key that moved names its new place (``[sinks] speech moved to [speech] enabled``).
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import math
import os
import tomllib
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from device.haptic import HapticConfig
from device.listen_address import parse_listen
from device.speech import SpeechConfig
from device.wearer_input import InputConfig
from pipeline.tunables import Range, field_range, tunable

if TYPE_CHECKING:
    from pipeline.settings import StageSettings

#: the system configuration file (layer 3) when ``--config`` is not given
SYSTEM_CONFIG = Path("/etc/omnihelm/omnihelm.toml")
ENV_PREFIX = "OMNIHELM_"
#: the built-in route: the simulated helmet of building 1, paced in real time like hardware
SIM_DEFAULT = "sim:?building=1&walk=route&fps=10&rate=1"

Stage = Literal["odometry", "place", "layout"]
#: the pipeline's stages, in their order
STAGES: tuple[str, ...] = typing.get_args(Stage)


class ConfigError(ValueError):
    """A configuration value is wrong: the message names its source, key and what was expected."""


def _mode(v: Any) -> int:
    # TOML has no octal strings for users to get wrong: "0660" (string, octal) or 0o660 (integer)
    if isinstance(v, str):
        try:
            v = int(v, 8)
        except ValueError:
            v = -1
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 0o777:
        raise ValueError('permission bits as an octal string, e.g. "0660"')
    return v


def _group(v: Any) -> str | None:
    if isinstance(v, int) and not isinstance(v, bool) and v >= 0:
        return str(v)
    if not isinstance(v, str):
        raise ValueError('a group name or number ("" for the daemon\'s group)')
    return v or None


@dataclass(frozen=True)
class DevicesConfig:
    """``[devices]``: sensor URIs (README "Device URIs"); ``""`` = no such sensor.

    Attributes
    ----------
    camera, imu, gps
        HAL URIs. Default: the simulated helmet (:data:`SIM_DEFAULT`) for all three.
    """

    camera: str | None = SIM_DEFAULT
    imu: str | None = SIM_DEFAULT
    gps: str | None = SIM_DEFAULT


def _axis(v: Any) -> tuple[float, float, float]:
    if isinstance(v, str):
        v = v.replace(",", " ").split()
    try:
        xyz = [float(x) for x in v] if isinstance(v, list | tuple) else []
    except (TypeError, ValueError):
        xyz = []
    n = math.sqrt(sum(x * x for x in xyz)) if len(xyz) == 3 else 0.0
    if not n > 1e-9 or not math.isfinite(n):
        raise ValueError("a non-zero direction of 3 numbers, e.g. [0.0, -1.0, 0.0]")
    return (xyz[0] / n, xyz[1] / n, xyz[2] / n)


@dataclass(frozen=True)
class HelmetConfig:
    """``[helmet]``: how the camera sits on the helmet (set at installation).

    Attributes
    ----------
    forward
        The wearer's forward as a direction in the camera frame (3 numbers, normalised on
        load): the 12 o'clock of the spoken directions. Default ``[0, -1, 0]``: the simulated
        helmet's camera (x right, y backward, z down; image up is forward); a real helmet sets
        its own.
    """

    forward: tuple[float, float, float] = field(default=(0.0, -1.0, 0.0), metadata={"parse": _axis})


@dataclass(frozen=True)
class PipelineConfig:
    """``[pipeline]``: what the stages need besides their settings.

    Attributes
    ----------
    calibration
        Camera calibration file; None = the camera's own (sim, DepthAI, recorded sessions).
    place_model
        Place-recognition model (``.npz`` of ``omnihelm train``); None = the simulated helmet's
        own (trained once), or no place stage for another camera.
    camera_height
        Height of the camera above the floor, m, 0.3 to 3.0: the odometry's metric scale and the
        layout's floor (1.75: a standing adult's 1.65 m eye height plus the helmet, the
        simulator's walker; the one place it is set: :meth:`Config.stage_settings` passes it on,
        and ``pipeline.odometry.CAMERA_HEIGHT`` is the same default, held equal by a test).
    stages
        The stages to run, of ``odometry``, ``place``, ``layout`` (TOML: a list; environment and
        command line: comma-separated). A stage left out keeps its slot empty.
    """

    calibration: Path | None = None
    place_model: Path | None = None
    camera_height: float = tunable(1.75, ge=0.3, le=3.0, unit="m")
    stages: tuple[Stage, ...] = STAGES


@dataclass(frozen=True)
class SinksConfig:
    """``[sinks]``: where events go (speech is ``[speech]``).

    Attributes
    ----------
    stdout
        Print events on standard output (journald under systemd).
    json
        Standard output as JSON lines instead of the human-readable lines.
    events_file
        Append events as JSON lines to this file; None = no file.
    socket
        Unix domain socket (stream) serving the JSON lines to any number of local clients;
        None = no socket.
    socket_mode
        Permission bits of the socket file (octal in TOML/env as a string: ``"0660"``).
    socket_group
        Group owning the socket file (name or number); None = the daemon's group.
    socket_backlog
        Events queued per socket client before its oldest are dropped (a slow client loses
        events, never slows the pipeline; 256: minutes of place and layout events, seconds of
        10 fps poses).
    """

    stdout: bool = True
    json: bool = False
    events_file: Path | None = None
    socket: Path | None = None
    socket_mode: int = field(default=0o660, metadata={"parse": _mode, "dump": "{:04o}"})
    socket_group: str | None = field(default=None, metadata={"parse": _group})
    socket_backlog: int = tunable(256, gt=0)


@dataclass(frozen=True)
class RecordConfig:
    """``[record]``: recording of sensors and results, what is kept and for how long
    (:mod:`device.retention`; ``omnihelm run`` and ``omnihelm record`` apply it).

    Attributes
    ----------
    path
        One MCAP file of sensors + pipeline results (``omnihelm run``); None = no recording.
    images
        Keep the camera's images (true). False keeps only the pipeline's results, the IMU and the
        GPS: no bystander's face is stored (such a recording cannot be replayed through the
        pipeline; its poses, places and layouts can be studied).
    keep_days
        Sessions (``*.mcap``) in the recordings' folder (that of the file being written) older than
        this many days are removed, oldest first, never the one being written; 0 = no age limit
        (30: a month of a rehabilitation centre's walks, then gone).
    max_gb
        The folder's sessions together at most this many GB (10^9 bytes): the oldest are removed
        first until they fit, never the one being written; 0 = no size limit (20: ~4.5 h of the
        simulated helmet's 640x480 frames at 10 fps, 1.2 MB/s; without images 12.5 kB/s, ~440 h;
        a third of a 64 GB card).
    prune_interval_min
        While a recording runs, the limits are applied again at most this often, min (they are
        applied when it starts; 10).
    """

    path: Path | None = None
    images: bool = True
    keep_days: float = tunable(30.0, ge=0, unit="days")
    max_gb: float = tunable(20.0, ge=0, unit="GB")
    prune_interval_min: float = tunable(10.0, gt=0, unit="min")


def _listen(v: Any) -> str | None:
    """``[HOST:]PORT`` -> ``"HOST:PORT"`` (host ``127.0.0.1`` when not given); ``""`` None."""
    return None if v in ("", None) else parse_listen(str(v))


@dataclass(frozen=True)
class LiveConfig:
    """``[live]``: the live view, the recording's channels over the Foxglove WebSocket protocol
    (``omnihelm run --live``, docs/live.md; the ``live`` extra).

    Attributes
    ----------
    listen
        ``[HOST:]PORT`` to serve on; None = off (the default). The host is ``127.0.0.1`` unless
        given: the protocol has no authentication (watch from a laptop through ``ssh -L``).
    max_image_hz
        Images sent per second and image topic at most, 0.1 to 30 (5: the mirror's alignment
        and the overlays are watchable, a few Mbit/s of PNG over Wi-Fi; the rest are skipped).
    image_queue
        Images waiting per image topic for the sender before the oldest is dropped (2: a slow
        link loses images first and shows the newest).
    queue
        Messages waiting per other topic before the oldest is dropped (1000: 5 s of 200 Hz IMU).
    client_backlog
        Messages the server buffers per client before it drops the oldest (256: about a second
        of every topic; at most some 60 MB of 640x480 PNG on the board).
    """

    listen: str | None = field(default=None, metadata={"parse": _listen})
    max_image_hz: float = tunable(5.0, ge=0.1, le=30.0, unit="Hz")
    image_queue: int = tunable(2, gt=0)
    queue: int = tunable(1000, gt=0)
    client_backlog: int = tunable(256, gt=0)


@dataclass(frozen=True)
class SupervisorConfig:
    """``[supervisor]``: sensor supervision (:mod:`device.supervisor`).

    Attributes
    ----------
    silence_s
        A sensor that gives nothing for this long, s, is treated as failed (closed and reopened;
        3 s: 30 frames at 10 fps, 600 IMU samples at 200 Hz, 3 GPS fixes at 1 Hz).
    backoff_initial_s, backoff_max_s
        Wait before the first reopen, s (0.5); doubled per consecutive failure up to the cap
        (10 s: a replugged USB device is back within it).
    healthy_s
        Samples for this long after a reopen, s, reset the failure count (10).
    max_failures
        Consecutive failures of one sensor after which the daemon exits with status 1 (systemd
        restarts it); 0 = never give up (20: a few minutes of backoff).
    """

    silence_s: float = tunable(3.0, gt=0)
    backoff_initial_s: float = tunable(0.5, gt=0)
    backoff_max_s: float = tunable(10.0, gt=0)
    healthy_s: float = tunable(10.0, gt=0)
    max_failures: int = tunable(20, ge=0)


@dataclass(frozen=True)
class DaemonConfig:
    """``[daemon]``: the processing loop.

    Attributes
    ----------
    health_interval_s
        Seconds between ``health`` events (5: a listener sees a stall within seconds).
    queue_size
        Frames waiting for the pipeline from a live camera before the oldest is dropped (2: at
        most a frame behind the camera; more only delays what is said).
    max_frames
        Stop after this many processed frames; None = until the sources end or a signal.
    overlap_stages
        Run each stage on its own thread, frames handed on in order (:mod:`device.scheduler`):
        frame k's place beside frame k + 1's odometry, so a multi-core board keeps the camera's
        rate; the events are the same as one after the other (true: the helmet's board has 4
        cores; false: one thread, for profiling a stage).
    """

    health_interval_s: float = tunable(5.0, gt=0)
    queue_size: int = tunable(2, gt=0)
    max_frames: int | None = tunable(None, gt=0)
    overlap_stages: bool = True


def _default_settings() -> StageSettings:
    # imported here, not at the top: reading this module (``omnihelm --help``) must not load the
    # stages' modules (numba, OpenCV); building a Config does
    from pipeline.settings import StageSettings

    return StageSettings()


@dataclass(frozen=True)
class Config:
    """The whole configuration (see the module docstring for its layers and sections).

    Attributes
    ----------
    devices, pipeline, sinks, record, live, supervisor, daemon, speech, haptic, helmet, input
        The daemon's sections.
    settings
        The stages' sections (:data:`STAGE_SECTIONS`); its ``camera_height`` is always
        ``pipeline.camera_height``.
    """

    devices: DevicesConfig = field(default_factory=DevicesConfig)
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    sinks: SinksConfig = field(default_factory=SinksConfig)
    record: RecordConfig = field(default_factory=RecordConfig)
    live: LiveConfig = field(default_factory=LiveConfig)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    daemon: DaemonConfig = field(default_factory=DaemonConfig)
    speech: SpeechConfig = field(default_factory=SpeechConfig)
    haptic: HapticConfig = field(default_factory=HapticConfig)
    helmet: HelmetConfig = field(default_factory=HelmetConfig)
    input: InputConfig = field(default_factory=InputConfig)
    settings: StageSettings = field(default_factory=_default_settings)

    def __post_init__(self) -> None:
        if self.settings.camera_height != self.pipeline.camera_height:
            height = self.pipeline.camera_height
            object.__setattr__(self, "settings", replace(self.settings, camera_height=height))

    def stage_settings(self) -> StageSettings:
        """The stages' settings of this camera, with ``[pipeline] camera_height``."""
        return self.settings


# ------------------------------------------------------------------ the sections
#: the daemon's sections: each field of :class:`Config` but ``settings`` (its default factory is
#: the section's dataclass), so a new section is one field there
_LIGHT: dict[str, type] = {
    f.name: f.default_factory for f in dataclasses.fields(Config) if f.name != "settings"
}
#: section name -> path of attributes from :class:`Config` to its dataclass; a nested dataclass
#: field of a section is its sub-table ``[section.field]`` unless its path is a section itself
SECTIONS: dict[str, tuple[str, ...]] = {name: (name,) for name in _LIGHT}
#: the stages' sections: name -> path in :class:`pipeline.settings.StageSettings`
STAGE_SECTIONS: dict[str, tuple[str, ...]] = {
    "odometry": ("odometry",),
    "matching": ("odometry", "match"),
    "lines": ("place", "lines"),
    "place": ("place",),
    "layout": ("layout",),
    "layout_fusion": ("layout_fusion",),
}
SECTIONS |= {name: ("settings", *path) for name, path in STAGE_SECTIONS.items()}
#: (section, key) that moved -> their new (section, key)
MOVED = {
    ("sinks", "speech"): ("speech", "enabled"),
    ("sinks", "speech_command"): ("speech", "command"),
    ("sinks", "voice"): ("speech", "voice"),
    # one confidence floor, the speech policy's (issue 18)
    ("pipeline", "min_place_confidence"): ("speech", "min_confidence"),
    # the LIS bins elevations of the bearings, not image radii (issue 17 item 4)
    ("place.lis", "center"): ("place.lis", "elevation_deg"),
    ("place.lis", "r_min"): ("place.lis", "elevation_deg"),
    ("place.lis", "r_max"): ("place.lis", "elevation_deg"),
    # distances on the image in angle, not in one image's pixels (issue 17)
    ("lines", "min_pixels"): ("lines", "alignment_p"),
    ("lines", "min_sample_px"): ("lines", "min_sample_deg"),
    ("lines", "gap_px"): ("lines", "gap_deg"),
    ("lines", "pair_window"): ("lines", "pair_window_deg"),
    ("odometry", "search_radius_px"): ("odometry", "search_radius_deg"),
}
#: (section, key) -> the option that sets it when it is not ``--key`` (named in errors)
OPTIONS = {("record", "path"): "--record", ("live", "listen"): "--live"}
#: what a moved key's error adds when its unit changed from pixels to degrees
TO_DEGREES = (
    " (an angle now, deg, not pixels: a pixel of the simulated helmet's 640x480 frames is "
    "0.3648 deg; yours is printed by omnihelm lines)"
)
#: short environment names (those of /etc/default/omnihelm) -> (section, key)
ENV_ALIASES = {
    "OMNIHELM_CAMERA": ("devices", "camera"),
    "OMNIHELM_IMU": ("devices", "imu"),
    "OMNIHELM_GPS": ("devices", "gps"),
}


@dataclass(frozen=True)
class _Key:
    """One key: its parser (raw value -> typed value, or ValueError with the expected text)."""

    parse: Callable[[Any], Any]
    expected: str | None  # None: the parser's ValueError says it
    dump: str | None = None


@dataclass
class _Table:
    """A section or sub-table: its keys, and the names of its sub-tables."""

    name: str
    path: tuple[str, ...]
    keys: dict[str, _Key]
    tables: list[str]
    elsewhere: dict[str, str]  # a nested field that is another section: key -> that section


_SCHEMA: dict[str, _Table] = {}


def _class_at(path: tuple[str, ...]) -> type:
    """The dataclass at ``path`` from :class:`Config` (the stages' module imported here, lazily:
    only a configuration that is read needs it)."""
    if path[0] == "settings":
        cls = importlib.import_module("pipeline.settings").StageSettings
    else:
        cls = _LIGHT[path[0]]
    for name in path[1:]:
        cls = typing.get_type_hints(cls)[name]
    return cls


def _table(name: str) -> _Table:
    """The schema of section or sub-table ``name`` (built once from the dataclass's fields)."""
    if name in _SCHEMA:
        return _SCHEMA[name]
    if name in SECTIONS:
        path = SECTIONS[name]
    else:
        parent, _, key = name.rpartition(".")
        path = (*_table(parent).path, key)
    cls = _class_at(path)
    hints = typing.get_type_hints(cls)
    keys, tables, elsewhere = {}, [], {}
    by_path = {p: n for n, p in SECTIONS.items()}
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp):
            sub = (*path, f.name)
            if sub in by_path:
                elsewhere[f.name] = by_path[sub]
            else:
                tables.append(f.name)
            continue
        keys[f.name] = _key(tp, f)
    table = _Table(name, path, keys, tables, elsewhere)
    _SCHEMA[name] = table
    return table


def _is_section(name: str) -> bool:
    if name in SECTIONS:
        return True
    parent, _, key = name.rpartition(".")
    return bool(parent) and _is_section(parent) and key in _table(parent).tables


# ------------------------------------------------------------------ value parsers from types
def _number(v: Any, kind: type) -> int | float:
    if isinstance(v, bool):
        raise ValueError
    if isinstance(v, str):
        v = kind(v.strip())
    if kind is int and not isinstance(v, int):
        raise ValueError
    if not isinstance(v, int | float) or not math.isfinite(v):
        raise ValueError
    return kind(v)


def _bool(v: Any) -> bool:
    if isinstance(v, bool):
        return v
    if isinstance(v, str) and v.lower() in ("1", "true", "yes", "on", "0", "false", "no", "off"):
        return v.lower() in ("1", "true", "yes", "on")
    raise ValueError


def _items(v: Any) -> list:
    """A TOML array, a table (its ``[key, value]`` pairs) or a string (a TOML array, or
    comma-separated items) as a list."""
    if isinstance(v, dict):
        return [[k, x] for k, x in v.items()]
    if isinstance(v, str):
        text = v.strip()
        if text.startswith("["):
            try:
                return tomllib.loads(f"v = {text}")["v"]
            except tomllib.TOMLDecodeError:
                raise ValueError from None
        return [x.strip() for x in text.split(",") if x.strip()]
    if isinstance(v, list | tuple):
        return list(v)
    raise ValueError


def _scalar(tp: Any, rng: Range | None) -> tuple[Callable[[Any], Any], str]:
    """Parser and expected text of a value of type ``tp`` (no None)."""
    origin = typing.get_origin(tp)
    if origin is Literal:
        choices = typing.get_args(tp)

        def choice(v: Any) -> Any:
            if v not in choices:
                raise ValueError
            return v

        return choice, "one of " + ", ".join(repr(c) for c in choices)
    if origin is tuple:
        args = typing.get_args(tp)
        variadic = len(args) == 2 and args[1] is Ellipsis
        parts = [_scalar(a, rng) for a in (args[:1] if variadic else args)]

        def tup(v: Any) -> tuple:
            items = _items(v)
            if not variadic and len(items) != len(parts):
                raise ValueError
            ps = parts * len(items) if variadic else parts
            return tuple(p(x) for (p, _), x in zip(ps, items, strict=True))

        if variadic:
            what = f"a list of {_plural(parts[0][1])}"
        else:
            what = "a list [" + ", ".join(e for _, e in parts) + "]"
        return tup, what
    if tp is bool:
        return _bool, "true or false"
    if tp in (int, float):
        noun = "integer" if tp is int else "number"

        def num(v: Any) -> int | float:
            x = _number(v, tp)
            if rng is not None and not rng.holds(x):
                raise ValueError
            return x

        return num, (rng.describe(noun) if rng else f"a{'n' if tp is int else ''} {noun}")
    if tp is str:

        def text(v: Any) -> str:
            if not isinstance(v, str) or not v.strip():
                raise ValueError
            return v

        return text, "a non-empty string"
    if tp is Path:

        def path(v: Any) -> Path:
            if not isinstance(v, str | os.PathLike) or not str(v):
                raise ValueError
            return Path(v)

        return path, "a file path string"
    raise TypeError(f"configuration: no parser for the type {tp!r}")


def _plural(expected: str) -> str:
    """``"a number"`` -> ``"numbers"``; ``"one of 'a', 'b'"`` -> ``"items out of 'a', 'b'"``;
    ``"a list [a, b]"`` -> ``"lists [a, b]"``."""
    if expected.startswith("one of "):
        return "items out of " + expected[len("one of ") :]
    if expected.startswith("a list"):
        return "lists" + expected[len("a list") :]
    for article in ("an ", "a "):
        if expected.startswith(article):
            expected = expected[len(article) :]
            break
    word, _, rest = expected.partition(" ")
    if word in ("integer", "number", "string"):
        return f"{word}s {rest}".strip()
    return f"{expected}s"


def _key(tp: Any, f: dataclasses.Field) -> _Key:
    """The key of field ``f`` of type ``tp``: its parser from the type and the declared range,
    or the field's own ``metadata["parse"]``."""
    dump = f.metadata.get("dump")
    if "parse" in f.metadata:  # its ValueError's text is what it expects
        return _Key(f.metadata["parse"], None, dump)
    args = typing.get_args(tp)
    optional = typing.get_origin(tp) in (typing.Union, types.UnionType) and type(None) in args
    if optional:
        rest = [a for a in args if a is not type(None)]
        if len(rest) != 1:
            raise TypeError(f"configuration: no parser for the type {tp!r}")
        parse, expected = _scalar(rest[0], field_range(f))

        def none_or(v: Any, parse=parse) -> Any:
            return None if v is None or v == "" else parse(v)

        return _Key(none_or, f'{expected} ("" for none)', dump)
    parse, expected = _scalar(tp, field_range(f))
    return _Key(parse, expected, dump)


# ------------------------------------------------------------------ the layers
def _parse(section: str, key: str, value: Any, where: str) -> Any:
    """The typed value of ``[section] key``; ConfigError naming ``where`` otherwise."""
    if (section, key) in MOVED:
        new_section, new_key = MOVED[section, key]
        to_deg = section in ("lines", "odometry", "layout") and new_key.endswith("_deg")
        unit = TO_DEGREES if to_deg and not key.endswith("_deg") else ""
        raise ConfigError(f"{where}: [{section}] {key} moved to [{new_section}] {new_key}{unit}")
    if not _is_section(section):
        raise ConfigError(f"{where}: unknown section [{section}]; expected one of {list(SECTIONS)}")
    table = _table(section)
    if key in table.elsewhere:
        raise ConfigError(
            f"{where}: [{section}] {key}: is the section [{table.elsewhere[key]}]; set it there"
        )
    spec = table.keys.get(key)
    if spec is None:
        subs = [f"[{section}.{t}]" for t in table.tables]
        raise ConfigError(
            f"{where}: [{section}] unknown key {key!r}; expected one of {list(table.keys) + subs}"
        )
    try:
        return spec.parse(value)
    except (ValueError, TypeError) as exc:
        expected = spec.expected or str(exc)
        raise ConfigError(f"{where}: [{section}] {key} = {value!r}: expected {expected}") from None


def _file_table(section: str, table: dict, where: str, out: dict[tuple[str, str], Any]) -> None:
    for key, value in table.items():
        sub = f"{section}.{key}"
        if isinstance(value, dict) and key not in _table(section).keys and _is_section(sub):
            _file_table(sub, value, where, out)
        else:
            out[section, key] = _parse(section, key, value, where)


def _file_layer(path: Path) -> dict[tuple[str, str], Any]:
    try:
        with open(path, "rb") as fh:
            doc = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the configuration: {exc.strerror}") from None
    out: dict[tuple[str, str], Any] = {}
    for section, table in doc.items():
        if not isinstance(table, dict):
            raise ConfigError(
                f"{path}: {section!r} must be a [table]; expected one of {list(SECTIONS)}"
            )
        if not _is_section(section):
            raise ConfigError(
                f"{path}: unknown section [{section}]; expected one of {list(SECTIONS)}"
            )
        _file_table(section, table, str(path), out)
    return out


def _env_sections(section: str) -> list[str]:
    """``section`` and its sub-tables, deepest first."""
    table = _table(section)
    subs = [s for t in table.tables for s in _env_sections(f"{section}.{t}")]
    return [*subs, section]


def _env_key(rest: str) -> tuple[str, str] | None:
    """``odometry_floor_min_lever`` -> ``("odometry.floor", "min_lever")``; None: not a
    configuration variable."""
    top = next((s for s in SECTIONS if rest.startswith(s + "_")), None)
    if top is None:
        return None
    for section in _env_sections(top):
        prefix = section.replace(".", "_") + "_"
        key = rest[len(prefix) :]
        known = key in _table(section).keys or (section, key) in MOVED
        if rest.startswith(prefix) and (known or section == top):
            return section, key
    return None


def _env_layer(
    env: Mapping[str, str], names: dict[tuple[str, str], str] | None = None
) -> dict[tuple[str, str], Any]:
    """The environment's keys; ``names`` gets the variable that set each."""
    out: dict[tuple[str, str], Any] = {}
    names = {} if names is None else names
    for name, value in sorted(env.items()):
        if name in ENV_ALIASES:
            section, key = ENV_ALIASES[name]
        else:
            if not name.startswith(ENV_PREFIX):
                continue
            found = _env_key(name[len(ENV_PREFIX) :].lower())
            if found is None:
                continue  # OMNIHELM_SHARED, OMNIHELM_HW, OMNIHELM_CONFIG: not configuration keys
            section, key = found
        out[section, key] = _parse(section, key, value, f"environment {name}")
        names[section, key] = name
    return out


def _path_of(section: str) -> tuple[str, ...]:
    return _table(section).path


def _apply(obj: Any, changes: dict[tuple[str, ...], dict[str, Any]], prefix: tuple[str, ...]):
    """``obj`` (the dataclass at ``prefix``) with the changes at and below ``prefix``."""
    own = dict(changes.get(prefix, {}))
    for f in dataclasses.fields(obj):
        sub = (*prefix, f.name)
        if any(p[: len(sub)] == sub for p in changes):
            own[f.name] = _apply(getattr(obj, f.name), changes, sub)
    if not own:
        return obj
    try:
        return replace(obj, **own)
    except ValueError as exc:
        name = next((s for s in _SCHEMA if _SCHEMA[s].path == prefix), ".".join(prefix))
        raise ConfigError(f"configuration: [{name}] {exc}") from None


def load_config(
    cli: Mapping[tuple[str, str], Any] | None = None,
    *,
    config_file: str | os.PathLike | None = None,
    env: Mapping[str, str] | None = None,
) -> Config:
    """Read the layers (module docstring) into one :class:`Config`: :func:`load_config_sources`
    without the sources."""
    return load_config_sources(cli, config_file=config_file, env=env)[0]


#: the source of a key no layer sets
DEFAULT_SOURCE = "default"


def load_config_sources(
    cli: Mapping[tuple[str, str], Any] | None = None,
    *,
    config_file: str | os.PathLike | None = None,
    env: Mapping[str, str] | None = None,
) -> tuple[Config, dict[tuple[str, str], str]]:
    """Read the layers (module docstring) into one :class:`Config`, and where each value set
    by a layer came from.

    Parameters
    ----------
    cli
        ``(section, key) -> value`` set on the command line (strings or typed values); keys
        whose value is None are not given. A sub-table's section is dotted
        (``("place.lis", "n")``).
    config_file
        ``--config FILE``: must exist. None: the system file, if it exists.
    env
        The environment (default ``os.environ``).

    Returns
    -------
    (config, sources)
        ``sources``: ``(section, key) -> where`` its value came from, the winning layer's
        ``"file PATH"``, ``"environment VAR"`` or ``"command line --option"``; a key not in it
        has its :data:`DEFAULT_SOURCE` value (:func:`effective_values` lists both).

    Raises
    ------
    ConfigError
        A bad value, an unknown or moved key, an unreadable or invalid file (one line: source,
        key, expected).
    """
    env = os.environ if env is None else env
    values: dict[tuple[str, str], Any] = {}
    sources: dict[tuple[str, str], str] = {}

    def layer(found: dict[tuple[str, str], Any], source: str | Callable[[str, str], str]) -> None:
        values.update(found)
        sources.update({k: source if isinstance(source, str) else source(*k) for k in found})

    if config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise ConfigError(f"--config {path}: no such file; expected a TOML configuration")
        layer(_file_layer(path), f"file {path}")
    else:
        system = Path(env.get("OMNIHELM_CONFIG", SYSTEM_CONFIG))
        if system.is_file():
            layer(_file_layer(system), f"file {system}")
    env_names: dict[tuple[str, str], str] = {}
    layer(_env_layer(env, env_names), lambda s, k: f"environment {env_names[s, k]}")
    for (section, key), value in (cli or {}).items():
        if value is not None:
            option = OPTIONS.get((section, key), f"--{key.replace('_', '-')}")
            layer({(section, key): _parse(section, key, value, option)}, f"command line {option}")
    changes: dict[tuple[str, ...], dict[str, Any]] = {}
    for (section, key), value in values.items():
        changes.setdefault(_path_of(section), {})[key] = value
    config = _apply(Config(), changes, ())
    s = config.supervisor
    if s.backoff_max_s < s.backoff_initial_s:
        raise ConfigError(
            f"[supervisor] backoff_max_s = {s.backoff_max_s}: expected >= backoff_initial_s "
            f"({s.backoff_initial_s})"
        )
    return config, sources


# ------------------------------------------------------------------ writing
def _toml_value(v: Any, dump: str | Callable[[Any], str] | None = None) -> str:
    if callable(dump):  # the field's own TOML text (a key table)
        return dump(v)
    if dump is not None:
        return json.dumps(dump.format(v))
    if v is None:
        return '""'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str | Path):
        return json.dumps(str(v))
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML form for {v!r}")


def to_toml(config: Config) -> str:
    """Every key of every section of ``config`` as TOML that :func:`load_config` reads back to
    the same configuration (``configs/sim-helmet.toml`` is ``to_toml(Config())``)."""
    out: list[str] = []
    for name, keys in _walk(config):
        out.append(f"[{name}]")
        out.extend(f"{key} = {text}" for key, text in keys)
        out.append("")
    return "\n".join(out)


def _walk(config: Config) -> list[tuple[str, list[tuple[str, str]]]]:
    """Every section and sub-table of ``config`` in file order, each with its keys' TOML text."""
    out: list[tuple[str, list[tuple[str, str]]]] = []

    def emit(name: str, obj: Any) -> None:
        table = _table(name)
        out.append(
            (name, [(k, _toml_value(getattr(obj, k), s.dump)) for k, s in table.keys.items()])
        )
        for sub in table.tables:
            emit(f"{name}.{sub}", getattr(obj, sub))

    for name, path in SECTIONS.items():
        obj = config
        for attr in path:
            obj = getattr(obj, attr)
        emit(name, obj)
    return out


def effective_values(
    config: Config, sources: Mapping[tuple[str, str], str]
) -> list[dict[str, str]]:
    """Every key of ``config`` with its value and where it came from (``omnihelm doctor``).

    Returns
    -------
    list of dict
        ``{"section", "key", "value" (its TOML text), "source"}`` in file order; ``source`` is
        that of :func:`load_config_sources`, or :data:`DEFAULT_SOURCE`.
    """
    return [
        {
            "section": name,
            "key": key,
            "value": text,
            "source": sources.get((name, key), DEFAULT_SOURCE),
        }
        for name, keys in _walk(config)
        for key, text in keys
    ]


__all__ = [
    "MOVED",
    "SECTIONS",
    "STAGES",
    "STAGE_SECTIONS",
    "Config",
    "ConfigError",
    "DEFAULT_SOURCE",
    "DaemonConfig",
    "DevicesConfig",
    "PipelineConfig",
    "RecordConfig",
    "SinksConfig",
    "SupervisorConfig",
    "effective_values",
    "load_config",
    "load_config_sources",
    "to_toml",
]
