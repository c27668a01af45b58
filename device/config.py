"""The daemon's configuration: TOML in layers, loaded once into typed, frozen objects.

Precedence, highest first (a key set in a higher layer wins over the same key below it):

1. the command line (``omnihelm run --camera URI --max-frames N ...``);
2. the environment: ``OMNIHELM_<SECTION>_<KEY>`` (``OMNIHELM_SINKS_SOCKET=/run/x.sock``), and
   the short names ``OMNIHELM_CAMERA``, ``OMNIHELM_IMU``, ``OMNIHELM_GPS`` of
   ``/etc/default/omnihelm`` for ``[devices]``; other ``OMNIHELM_*`` variables
   (``OMNIHELM_SHARED``) are not configuration and are ignored;
3. the file: ``--config FILE`` if given (it must exist), else ``/etc/omnihelm/omnihelm.toml`` if it
   exists (``OMNIHELM_CONFIG`` names another system file);
4. the defaults of the dataclasses below (the simulated helmet on a built-in route).

A bad value anywhere is a :class:`ConfigError` (a ``ValueError``): one line naming where it came
from (file, environment variable or option), the key, and what was expected; ``omnihelm`` prints
it and exits with status 2. Unknown keys are errors too (a typo must not be silently ignored).

File format (every key optional)::

    [devices]
    camera = "v4l2:///dev/video0?width=1280&height=1024&fps=15"
    imu = "i2c:///dev/i2c-1?address=0x68&rate=200"
    gps = "/dev/omnihelm-gps"
    [pipeline]
    calibration = "/etc/omnihelm/calibration.toml"
    place_model = "/var/lib/omnihelm/place-model.npz"
    camera_height = 1.75
    stages = ["odometry", "place", "layout"]
    [sinks]
    stdout = true
    events_file = "/var/lib/omnihelm/events.jsonl"
    socket = "/run/omnihelm/events.sock"
    socket_mode = "0660"
    socket_group = "omnihelm"
    [speech]
    enabled = true
    voice = "en"
    output = "default"
    [helmet]
    forward = [0.0, -1.0, 0.0]
    [record]
    path = "/var/lib/omnihelm/sessions/run.mcap"
    [supervisor]
    backoff_initial_s = 0.5
    [daemon]
    health_interval_s = 5.0
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from device.speech import SpeechConfig

#: the system configuration file (layer 3) when ``--config`` is not given
SYSTEM_CONFIG = Path("/etc/omnihelm/omnihelm.toml")
ENV_PREFIX = "OMNIHELM_"
#: the built-in route: the simulated helmet of building 1, paced in real time like hardware
SIM_DEFAULT = "sim:?building=1&walk=route&fps=10&rate=1"


class ConfigError(ValueError):
    """A configuration value is wrong: the message names its source, key and what was expected."""


@dataclass(frozen=True)
class DevicesConfig:
    """Sensor URIs (README "Device URIs"); None or "" = no such sensor.

    Attributes
    ----------
    camera, imu, gps
        HAL URIs. Default: the simulated helmet (:data:`SIM_DEFAULT`) for all three.
    """

    camera: str | None = SIM_DEFAULT
    imu: str | None = SIM_DEFAULT
    gps: str | None = SIM_DEFAULT


@dataclass(frozen=True)
class PipelineConfig:
    """What the pipeline stages need.

    Attributes
    ----------
    calibration
        Camera calibration file; None = the camera's own (sim, DepthAI, recorded sessions).
    place_model
        Place-recognition model (``.npz`` of ``omnihelm train``); None = no place stage.
    camera_height
        Height of the camera above the floor, m (a standing adult's helmet).
    stages
        The stages to run, of ``odometry``, ``place``, ``layout`` (TOML: a list; environment and
        command line: comma-separated). A stage left out keeps its slot empty.
    """

    calibration: Path | None = None
    place_model: Path | None = None
    camera_height: float = 1.75
    stages: tuple[str, ...] = ("odometry", "place", "layout")


@dataclass(frozen=True)
class SinksConfig:
    """Where events go.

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
        events, never slows the pipeline).

    Speech is ``[speech]`` (:class:`device.speech.SpeechConfig`).
    """

    stdout: bool = True
    json: bool = False
    events_file: Path | None = None
    socket: Path | None = None
    socket_mode: int = 0o660
    socket_group: str | None = None
    socket_backlog: int = 256


@dataclass(frozen=True)
class HelmetConfig:
    """How the camera sits on the helmet (set at installation).

    Attributes
    ----------
    forward
        The wearer's forward as a direction in the camera frame (3 numbers, normalised on
        load): the 12 o'clock of the spoken directions. Default ``[0, -1, 0]``: the simulated
        helmet's camera (x right, y backward, z down; image up is forward).
    """

    forward: tuple[float, float, float] = (0.0, -1.0, 0.0)


@dataclass(frozen=True)
class RecordConfig:
    """Recording of sensors and results.

    Attributes
    ----------
    path
        One MCAP file of sensors + pipeline results; None = no recording.
    """

    path: Path | None = None


@dataclass(frozen=True)
class SupervisorConfig:
    """Sensor supervision (:mod:`device.supervisor`).

    Attributes
    ----------
    silence_s
        A sensor that gives nothing for this long is treated as failed (closed and reopened).
    backoff_initial_s, backoff_max_s
        Wait before the first reopen; doubled per consecutive failure up to the cap.
    healthy_s
        Samples for this long after a reopen reset the failure count.
    max_failures
        Consecutive failures of one sensor after which the daemon exits with status 1 (systemd
        restarts it); 0 = never give up.
    """

    silence_s: float = 3.0
    backoff_initial_s: float = 0.5
    backoff_max_s: float = 10.0
    healthy_s: float = 10.0
    max_failures: int = 20


@dataclass(frozen=True)
class DaemonConfig:
    """The processing loop.

    Attributes
    ----------
    health_interval_s
        Seconds between ``health`` events.
    queue_size
        Frames waiting for the pipeline from a live camera before the oldest is dropped.
    max_frames
        Stop after this many processed frames; None = until the sources end or a signal.
    """

    health_interval_s: float = 5.0
    queue_size: int = 2
    max_frames: int | None = None


@dataclass(frozen=True)
class Config:
    """The whole configuration (see the module docstring for its layers)."""

    devices: DevicesConfig = field(default_factory=DevicesConfig)
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    sinks: SinksConfig = field(default_factory=SinksConfig)
    speech: SpeechConfig = field(default_factory=SpeechConfig)
    helmet: HelmetConfig = field(default_factory=HelmetConfig)
    record: RecordConfig = field(default_factory=RecordConfig)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    daemon: DaemonConfig = field(default_factory=DaemonConfig)


# ------------------------------------------------------------------ value parsers
# Each takes the raw value (a TOML value, or a string from the environment / command line) and
# returns the typed value or raises ValueError with the "expected ..." text.
def _uri(v: Any) -> str | None:
    if not isinstance(v, str):
        raise ValueError('a device URI string ("" for none)')
    return v or None


def _path(v: Any) -> Path | None:
    if not isinstance(v, str | os.PathLike):
        raise ValueError('a file path string ("" for none)')
    return Path(v) if str(v) else None


def _bool(v: Any) -> bool:
    if isinstance(v, bool):
        return v
    if isinstance(v, str) and v.lower() in ("1", "true", "yes", "on", "0", "false", "no", "off"):
        return v.lower() in ("1", "true", "yes", "on")
    raise ValueError("true or false")


def _number(v: Any, kind: type) -> float | int:
    if isinstance(v, bool):
        raise ValueError("a number")
    if isinstance(v, str):
        v = kind(v)
    if kind is int and not isinstance(v, int):
        raise ValueError("an integer")
    if not isinstance(v, int | float) or not math.isfinite(v):
        raise ValueError("a finite number")
    return kind(v)


def _positive(kind: type) -> Callable[[Any], Any]:
    def parse(v: Any):
        try:
            x = _number(v, kind)
        except ValueError:
            x = None
        if x is None or x <= 0:
            raise ValueError(f"a positive {'integer' if kind is int else 'number'}")
        return x

    return parse


def _non_negative_int(v: Any) -> int:
    try:
        x = _number(v, int)
    except ValueError:
        x = -1
    if x < 0:
        raise ValueError("an integer >= 0")
    return int(x)


def _fraction(v: Any) -> float:
    try:
        x = _number(v, float)
    except ValueError:
        x = -1.0
    if not 0.0 <= x <= 1.0:
        raise ValueError("a number from 0 to 1")
    return float(x)


def _height(v: Any) -> float:
    try:
        x = _number(v, float)
    except ValueError:
        x = -1.0
    if not 0.3 <= x <= 3.0:
        raise ValueError("a camera height in metres, 0.3 to 3.0")
    return float(x)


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


def _word(v: Any) -> str:
    if not isinstance(v, str) or not v.strip():
        raise ValueError("a non-empty string")
    return v


STAGES = ("odometry", "place", "layout")


def _axis(v: Any) -> tuple[float, float, float]:
    if isinstance(v, str):
        v = v.replace(",", " ").split()
    try:
        xyz = [_number(x, float) for x in v] if isinstance(v, list | tuple) else []
    except ValueError:
        xyz = []
    n = math.sqrt(sum(x * x for x in xyz)) if len(xyz) == 3 else 0.0
    if n < 1e-9:
        raise ValueError("a non-zero direction of 3 numbers, e.g. [0.0, -1.0, 0.0]")
    return (xyz[0] / n, xyz[1] / n, xyz[2] / n)


def _ranged(kind: type, lo: float, hi: float) -> Callable[[Any], Any]:
    def parse(v: Any):
        try:
            x = _number(v, kind)
        except ValueError:
            x = None
        if x is None or not lo <= x <= hi:
            raise ValueError(f"{'an integer' if kind is int else 'a number'} from {lo:g} to {hi:g}")
        return x

    return parse


def _text(v: Any) -> str:
    if not isinstance(v, str):
        raise ValueError("a string")
    return v


def _stages(v: Any) -> tuple[str, ...]:
    items = [x.strip() for x in v.split(",") if x.strip()] if isinstance(v, str) else v
    if not isinstance(items, list | tuple) or any(x not in STAGES for x in items):
        raise ValueError(f"a list of stages out of {', '.join(STAGES)}")
    return tuple(x for x in STAGES if x in items)


def _max_frames(v: Any) -> int | None:
    if v in ("", None):
        return None
    try:
        x = _number(v, int)
    except ValueError:
        x = -1
    if x < 1:
        raise ValueError('a positive integer ("" for no limit)')
    return int(x)


_PARSERS: dict[str, dict[str, Callable[[Any], Any]]] = {
    "devices": {"camera": _uri, "imu": _uri, "gps": _uri},
    "pipeline": {
        "calibration": _path,
        "place_model": _path,
        "camera_height": _height,
        "stages": _stages,
    },
    "sinks": {
        "stdout": _bool,
        "json": _bool,
        "events_file": _path,
        "socket": _path,
        "socket_mode": _mode,
        "socket_group": _group,
        "socket_backlog": _positive(int),
    },
    "speech": {
        "enabled": _bool,
        "command": _word,
        "voice": _word,
        "language": _word,
        "rate": _ranged(int, 80, 500),
        "volume": _ranged(int, 0, 200),
        "player": _text,
        "output": _word,
        "stall_s": _positive(float),
        "dwell_s": _ranged(float, 0, 60),
        "urgent_dwell_s": _ranged(float, 0, 60),
        "min_confidence": _fraction,
        "max_per_minute": _positive(int),
        "place_burst": _positive(int),
        "return_s": _ranged(float, 0, 600),
        "stale_s": _positive(float),
        "retry_s": _positive(float),
        "verbosity": _ranged(int, 0, 2),
        "layout_confidence": _fraction,
        "earcons": _bool,
        "board_check_s": _positive(float),
        "board_repeat_s": _positive(float),
    },
    "helmet": {"forward": _axis},
    "record": {"path": _path},
    "supervisor": {
        "silence_s": _positive(float),
        "backoff_initial_s": _positive(float),
        "backoff_max_s": _positive(float),
        "healthy_s": _positive(float),
        "max_failures": _non_negative_int,
    },
    "daemon": {
        "health_interval_s": _positive(float),
        "queue_size": _positive(int),
        "max_frames": _max_frames,
    },
}
#: short environment names (those of /etc/default/omnihelm) -> (section, key)
ENV_ALIASES = {
    "OMNIHELM_CAMERA": ("devices", "camera"),
    "OMNIHELM_IMU": ("devices", "imu"),
    "OMNIHELM_GPS": ("devices", "gps"),
}


def _parse(section: str, key: str, value: Any, where: str) -> Any:
    """The typed value of ``[section] key``; ConfigError naming ``where`` otherwise."""
    keys = _PARSERS.get(section)
    if keys is None:
        raise ConfigError(f"{where}: unknown section [{section}]; expected one of {list(_PARSERS)}")
    parser = keys.get(key)
    if parser is None:
        raise ConfigError(f"{where}: [{section}] unknown key {key!r}; expected one of {list(keys)}")
    try:
        return parser(value)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{where}: [{section}] {key} = {value!r}: expected {exc}") from None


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
                f"{path}: {section!r} must be a [table]; expected one of {list(_PARSERS)}"
            )
        for key, value in table.items():
            out[section, key] = _parse(section, key, value, str(path))
    return out


def _env_layer(env: Mapping[str, str]) -> dict[tuple[str, str], Any]:
    out: dict[tuple[str, str], Any] = {}
    for name, value in sorted(env.items()):
        if name in ENV_ALIASES:
            section, key = ENV_ALIASES[name]
        else:
            if not name.startswith(ENV_PREFIX):
                continue
            rest = name[len(ENV_PREFIX) :].lower()
            section = next((s for s in _PARSERS if rest.startswith(s + "_")), None)
            if section is None:
                continue  # OMNIHELM_SHARED, OMNIHELM_HW, OMNIHELM_CONFIG: not configuration keys
            key = rest[len(section) + 1 :]
        out[section, key] = _parse(section, key, value, f"environment {name}")
    return out


def load_config(
    cli: Mapping[tuple[str, str], Any] | None = None,
    *,
    config_file: str | os.PathLike | None = None,
    env: Mapping[str, str] | None = None,
) -> Config:
    """Read the layers (module docstring) into one :class:`Config`.

    Parameters
    ----------
    cli
        ``(section, key) -> value`` set on the command line (strings or typed values); keys
        whose value is None are not given.
    config_file
        ``--config FILE``: must exist. None: the system file, if it exists.
    env
        The environment (default ``os.environ``).

    Raises
    ------
    ConfigError
        A bad value, an unknown key, an unreadable or invalid file (one line: source, key,
        expected).
    """
    env = os.environ if env is None else env
    values: dict[tuple[str, str], Any] = {}
    if config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise ConfigError(f"--config {path}: no such file; expected a TOML configuration")
        values.update(_file_layer(path))
    else:
        system = Path(env.get("OMNIHELM_CONFIG", SYSTEM_CONFIG))
        if system.is_file():
            values.update(_file_layer(system))
    values.update(_env_layer(env))
    for (section, key), value in (cli or {}).items():
        if value is not None:
            values[section, key] = _parse(section, key, value, f"--{key.replace('_', '-')}")
    config = Config()
    for section in _PARSERS:
        changes = {k: v for (s, k), v in values.items() if s == section}
        if changes:
            try:
                config = replace(config, **{section: replace(getattr(config, section), **changes)})
            except ValueError as exc:  # a dataclass's own check across keys ([speech])
                raise ConfigError(str(exc)) from None
    s = config.supervisor
    if s.backoff_max_s < s.backoff_initial_s:
        raise ConfigError(
            f"[supervisor] backoff_max_s = {s.backoff_max_s}: expected >= backoff_initial_s "
            f"({s.backoff_initial_s})"
        )
    return config
