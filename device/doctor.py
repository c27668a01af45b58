"""``omnihelm doctor``: check an installation as a whole, and say what is wrong and how to fix it.

Each check gives ``ok``, ``warn`` or ``fail``, one line of what it found and, when not ok, the fix
(a command or a file). ``fail`` is what keeps the daemon from doing its work (it exits, or runs
with nothing to look at): a bad configuration, a camera that is missing or cannot be read, an
unreadable calibration, a place model made for another camera or other settings. A ``warn`` is
a degraded helmet: the daemon runs, but slower to start (a cold numba cache), mute (no audio),
without an IMU, GPS or button, or with a mirror ring that does not fit the frames.

The checks, in order (:func:`run_checks`):

``config``
    The configuration loads (:func:`device.config.load_config_sources`); every key with its value
    and its source: ``default``, ``file PATH``, ``environment VAR``, ``command line --option``.
``environment``
    Who runs it (user, groups), under what: systemd (``INVOCATION_ID``), ``systemd/sandbox-run``
    (``SANDBOX_USER``), and the cache folders the daemon would use there.
``devices``
    Each configured URI (``[devices]`` camera, imu, gps; ``[input] device``; ``[haptic]
    device``): its device node (or file) present and readable and writable by this user; a
    permission error names the node's group (video, i2c, dialout, input; plugdev for a DepthAI
    board) and the udev rule that gives it. ``sim:`` needs nothing.
``groups``
    The groups the configured nodes (and the sound card) belong to that this user is not in, and
    the service user ``omnihelm``'s groups against the unit's ``SupplementaryGroups=``.
``audio``
    ``[speech]``: the ALSA playback nodes, the programs, and one short test utterance through
    the daemon's speaker (:func:`device.speech.build_speaker`, :func:`device.speaker.say_and_wait`;
    skipped with ``no_sound``).
``numba-cache``
    Every kernel the last ``omnihelm warm-up`` cached (its record) has an entry in numba's cache
    index for this source, read as numba reads it (the index's numba version, the source file's
    stamp: its content's hash, then the entry's key: the CPU and the function's bytecode),
    without compiling anything (:mod:`device.kernel_cache`).
``calibration``
    ``[pipeline] calibration`` (or the camera's own) loads; with a ``[mirror]`` ring, one frame of
    the camera, the ring estimated on it (:func:`hal.mirror_ring.estimate_mirror_ring`) agrees with
    the calibration's within :data:`RING_TOLERANCE` of ``r_max``.
``place-model``
    The place model (``[pipeline] place_model`` or the simulated helmet's) was made for this
    calibration and these settings: :meth:`pipeline.place.PlaceModel.check_compatible` and
    ``check_settings``, the checks the place stage makes.

Every boundary is injectable (:class:`Host`): the environment, ``os.access``, ``os.stat``, the
user's groups, the ``/dev`` and ``/proc/asound`` roots, the camera opener, the depthai module.
"""

from __future__ import annotations

import grp
import os
import pwd
import stat as stat_mod
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

OK, WARN, FAIL = "ok", "warn", "fail"
_RANK = {OK: 0, WARN: 1, FAIL: 2}

#: the group that owns each kind of device node (systemd/99-omnihelm.rules)
GROUPS = {
    "v4l2": "video",
    "i2c": "i2c",
    "serial": "dialout",
    "evdev": "input",
    "depthai": "plugdev",
    "audio": "audio",
}
#: the service's user and its groups (omnihelm.service ``User=``, ``SupplementaryGroups=``)
SERVICE_USER = "omnihelm"
SERVICE_GROUPS = ("video", "i2c", "dialout", "plugdev", "input", "audio")
UDEV_FIX = (
    "sudo install -m 644 systemd/99-omnihelm.rules /etc/udev/rules.d/ && sudo udevadm trigger"
)
#: largest centre offset and r_max difference between the calibration's ring and the one of a
#: live frame, as a fraction of r_max (2 %: the estimator is within 1 px on the simulator's 640x480
#: frames, r_max ~ 230 px; a mirror knocked out of place moves by more)
RING_TOLERANCE = 0.02


@dataclass
class Check:
    """One check's result: ``name``, ``status`` (ok, warn, fail), ``summary`` (one line of what
    was found), ``fix`` (a command or file; "" when ok), ``details`` (JSON-ready)."""

    name: str
    status: str
    summary: str
    fix: str = ""
    details: dict[str, Any] = field(default_factory=dict)


@dataclass
class Host:
    """The machine the checks look at: every boundary, injectable for tests."""

    env: Mapping[str, str] = field(default_factory=lambda: dict(os.environ))
    access: Callable[[str, int], bool] = os.access
    stat: Callable[[str], os.stat_result] = os.stat
    groups: Callable[[], list[int]] = lambda: sorted({os.getegid(), *os.getgroups()})
    uid: Callable[[], int] = os.geteuid
    dev_root: str = "/dev"
    asound_root: str = "/proc/asound"
    open_camera: Callable[[str], Any] | None = None
    dai_module: ModuleType | None = None
    frame_timeout_s: float = 10.0


@dataclass
class Report:
    """All checks; ``status`` the worst; ``exit_status`` 1 when one failed, else 0."""

    checks: list[Check]

    @property
    def status(self) -> str:
        return max((c.status for c in self.checks), key=_RANK.__getitem__, default=OK)

    @property
    def exit_status(self) -> int:
        return 1 if self.status == FAIL else 0

    def as_json(self) -> dict[str, Any]:
        return {"status": self.status, "checks": [asdict(c) for c in self.checks]}


def _worst(*statuses: str) -> str:
    return max(statuses, key=_RANK.__getitem__, default=OK)


def _group_name(gid: int) -> str:
    try:
        return grp.getgrgid(gid).gr_name
    except KeyError:
        return str(gid)


def _user_name(uid: int) -> str:
    try:
        return pwd.getpwuid(uid).pw_name
    except KeyError:
        return str(uid)


# ------------------------------------------------------------------ config
def check_config(cli, config_file, env) -> tuple[Check, Any]:
    """The configuration and the source of each value; (check, config or None)."""
    from device.config import ConfigError, effective_values, load_config_sources

    try:
        config, sources = load_config_sources(cli, config_file=config_file, env=env)
    except ConfigError as exc:
        return Check("config", FAIL, str(exc), "correct that value (docs/configuration.md)"), None
    values = effective_values(config, sources)
    by: dict[str, int] = {}
    for v in values:
        if v["source"] != "default":
            by[v["source"]] = by.get(v["source"], 0) + 1
    told = ", ".join(f"{n} from {where}" for where, n in by.items()) or "none set"
    summary = f"{len(values)} keys: {told}; the rest defaults"
    return Check("config", OK, summary, details={"values": values}), config


# ------------------------------------------------------------------ environment
def check_environment(host: Host) -> Check:
    """Who runs the checks and in what sandbox (the places the daemon caches to there)."""
    env = host.env
    uid = host.uid()
    user = _user_name(uid)
    groups = sorted({_group_name(g) for g in host.groups()})
    if env.get("SANDBOX_USER"):
        under = "systemd/sandbox-run (omnihelm.service's sandbox by hand)"
    elif env.get("INVOCATION_ID"):
        under = "systemd"
    else:
        under = "a shell"
    numba = env.get("NUMBA_CACHE_DIR") or "beside the sources (__pycache__)"
    from device.place_model import cache_dir

    caches = f"numba cache {numba}, place models {cache_dir(dict(env))}"
    details = {"user": user, "uid": uid, "groups": groups, "under": under, "caches": caches}
    summary = f"user {user} (groups {', '.join(groups) or 'none'}) in {under}; {caches}"
    if under == "a shell" and user != SERVICE_USER:
        summary += (
            "; the service runs as omnihelm with NUMBA_CACHE_DIR=/var/cache/omnihelm/numba: "
            "check it so with systemd/sandbox-run"
        )
    return Check("environment", OK, summary, details=details)


# ------------------------------------------------------------------ devices
@dataclass(frozen=True)
class Target:
    """What a URI opens: ``kind`` (sim, file, v4l2, i2c, serial, evdev, depthai, network) and the
    device node or file (None for sim, network and DepthAI)."""

    kind: str
    path: str | None = None
    board: str = ""


def target_of(role: str, uri: str) -> Target:
    """The :class:`Target` of ``uri`` configured as ``role`` (camera, imu, gps, button,
    vibrator), parsed as the HAL's openers parse it.

    Raises
    ------
    ValueError
        A URI no backend of that role takes.
    """
    from hal.uri import DeviceUri

    if role in ("button", "vibrator") and uri.startswith("/"):
        return Target("evdev", uri)  # hal.input: a bare path is an event device
    if role == "gps" and uri.startswith("/dev/"):
        return Target("serial", uri)  # hal.gps: a /dev path is a serial port
    u = DeviceUri.parse(uri)
    schemes = {
        "camera": {"v4l2", "depthai", "file", "sim"},
        "imu": {"i2c", "depthai-imu", "file", "sim"},
        "gps": {"serial", "loop", "socket", "hwgrep", "rfc2217", "file", "sim"},
        "button": {"evdev"},
        "vibrator": {"evdev"},
    }[role]
    if u.scheme not in schemes:
        raise ValueError(f"{uri!r}: expected a URI of {', '.join(sorted(schemes))}")
    if u.scheme == "sim":
        return Target("sim")
    if u.scheme in ("depthai", "depthai-imu"):
        return Target("depthai", None, u.authority)
    if u.scheme in ("loop", "socket", "hwgrep", "rfc2217"):
        return Target("network")
    if u.scheme == "i2c":
        path = u.path or (f"/dev/i2c-{u.authority}" if u.authority.isdigit() else "")
        return Target("i2c", path)
    if u.scheme == "serial":
        return Target("serial", u.path or u.authority)
    if u.scheme == "evdev":
        return Target("evdev", u.path or u.authority)
    return Target(u.scheme, u.path)


def _node_problem(target: Target, host: Host) -> tuple[str, str, int | None] | None:
    """None when ``target``'s node or file is there and usable; else (what, fix, its gid)."""
    path = target.path or ""
    if not path:
        return "no device path in the URI", "give the node, e.g. v4l2:///dev/video0", None
    try:
        st = host.stat(path)
    except FileNotFoundError:
        if target.kind == "file":
            return f"{path}: no such file", "record or copy the session there", None
        return (
            f"{path}: no such device node (unplugged, or another name)",
            "plug it in; `omnihelm probe` lists the nodes here with their URIs"
            + ("; /dev/omnihelm-* names come from " + UDEV_FIX if "omnihelm-" in path else ""),
            None,
        )
    except OSError as exc:
        return f"{path}: {exc.strerror}", "", None
    mode = os.R_OK if target.kind == "file" else os.R_OK | os.W_OK
    if host.access(path, mode):
        return None
    gid = st.st_gid
    group = _group_name(gid)
    expected = GROUPS.get(target.kind)
    if expected and (gid == 0 or group != expected):
        fix = f"the node belongs to {group}, not {expected}: {UDEV_FIX}"
    elif target.kind == "file":
        fix = f"chmod o+r {path}, or run as its owner"
    else:
        fix = f"sudo usermod -aG {group} $USER and log in again (the service has it)"
    perms = stat_mod.filemode(st.st_mode)
    return f"{path}: permission denied ({perms}, group {group})", fix, gid


def _depthai_problem(target: Target, host: Host) -> tuple[str, str] | None:
    from hal.probe import list_depthai

    notes: list[str] = []
    boards = list_depthai(host.dai_module, notes)
    ids = [b["device_id"] for b in boards]
    if target.board and target.board in ids or not target.board and boards:
        return None
    what = f"board {target.board} not available" if target.board else "no board available"
    why = "; ".join(notes) or f"found {ids or 'none'}"
    fix = "plug the OAK in (USB 3); `omnihelm probe` lists boards; " + UDEV_FIX
    return f"DepthAI {what} ({why})", fix


def configured_devices(config) -> list[tuple[str, str]]:
    """(role, URI) of every configured device."""
    out = [(r, getattr(config.devices, r)) for r in ("camera", "imu", "gps")]
    out += [("button", config.input.device), ("vibrator", config.haptic.device)]
    return [(role, str(uri)) for role, uri in out if uri]


def check_devices(config, host: Host) -> tuple[Check, list[int]]:
    """The configured devices; (check, the gids of the nodes this user cannot open)."""
    lines, fixes, status, denied = [], [], OK, []
    details: dict[str, Any] = {}
    for role, uri in configured_devices(config):
        try:
            target = target_of(role, uri)
        except ValueError as exc:
            lines.append(f"{role} {exc}")
            fixes.append(f"[devices] {role}: a URI of docs/hal.md")
            status = FAIL
            details[role] = {"uri": uri, "status": FAIL}
            continue
        problem: tuple | None = None
        if target.kind == "depthai":
            problem = _depthai_problem(target, host)
        elif target.kind not in ("sim", "network"):
            problem = _node_problem(target, host)
        if problem is None:
            what = {"sim": "simulated", "network": "network port, not checked"}.get(
                target.kind, target.path or target.board or "present"
            )
            lines.append(f"{role} ok ({what})")
            details[role] = {"uri": uri, "status": OK}
            continue
        # the camera is what the pipeline looks at: without it the daemon has no work
        level = FAIL if role == "camera" else WARN
        status = _worst(status, level)
        lines.append(f"{role} {problem[0]}")
        if problem[1]:
            fixes.append(f"{role}: {problem[1]}")
        if len(problem) > 2 and problem[2] is not None:
            denied.append(problem[2])
        details[role] = {"uri": uri, "status": level, "problem": problem[0]}
    if not lines:
        lines.append("none configured")
    return Check("devices", status, "; ".join(lines), "; ".join(fixes), details), denied


# ------------------------------------------------------------------ groups
def _service_groups() -> tuple[bool, list[str]]:
    """Whether the service user exists, and the unit's groups it is not a member of."""
    try:
        user = pwd.getpwnam(SERVICE_USER)
    except KeyError:
        return False, []
    missing = []
    for name in SERVICE_GROUPS:
        try:
            g = grp.getgrnam(name)
        except KeyError:
            continue  # a group this system does not have: the unit's own problem (check-units)
        if SERVICE_USER not in g.gr_mem and g.gr_gid != user.pw_gid:
            missing.append(name)
    return True, missing


def check_groups(config, host: Host, denied: list[int]) -> Check:
    """The groups the configured nodes need that this user lacks, and the service user's."""
    mine = set(host.groups())
    need = {g for g in denied if g not in mine}
    if config.speech.enabled:
        snd = Path(host.dev_root) / "snd"
        try:
            nodes = [p for p in snd.iterdir() if p.name.startswith("pcm")]
        except OSError:
            nodes = []
        for node in nodes:
            try:
                st = host.stat(str(node))
            except OSError:
                continue
            if st.st_gid not in mine and not host.access(str(node), os.R_OK | os.W_OK):
                need.add(st.st_gid)
    names = sorted(_group_name(g) for g in need)
    exists, service_missing = _service_groups()
    parts, fixes, status = [], [], OK
    if names:
        status = WARN
        parts.append(f"not in {', '.join(names)}, which the configured devices need")
        fixes.append(f"sudo usermod -aG {','.join(names)} $USER, then log in again")
    else:
        parts.append("this user reaches every configured device")
    if not exists:
        parts.append(f"no {SERVICE_USER} user (the service is not installed here)")
    elif service_missing:
        status = WARN
        parts.append(f"the {SERVICE_USER} user is not in {', '.join(service_missing)}")
        fixes.append(f"sudo usermod -aG {','.join(service_missing)} {SERVICE_USER}")
    details = {"missing": names, "service_user": exists, "service_missing": service_missing}
    return Check("groups", status, "; ".join(parts), "; ".join(fixes), details)


# ------------------------------------------------------------------ audio
def check_audio(config, host: Host, *, sound: bool = True) -> Check:
    """The voice: playback nodes, programs, and (``sound``) one test utterance."""
    from hal.probe import list_audio

    speech = config.speech
    if not speech.enabled:
        return Check("audio", OK, "speech off ([speech] enabled = false)")
    notes: list[str] = []
    found = list_audio(host.asound_root, host.dev_root, notes, runtime_root="/run/user")
    outputs = found["outputs"]
    parts, fixes, status = [], [], OK
    if not outputs:
        status = WARN
        parts.append(f"no ALSA playback device ({Path(host.asound_root) / 'cards'}: none)")
        fixes.append("a sound card or headset; in a sandbox or container /dev/snd is not there")
    elif not all(o["access"] for o in outputs):
        status = WARN
        parts.append("playback nodes not writable by this user")
        fixes.append("sudo usermod -aG audio $USER")
    else:
        parts.append(f"{len(outputs)} playback device(s)")
    details: dict[str, Any] = {"outputs": outputs, "programs": found["programs"], "notes": notes}
    if sound:
        from device import messages
        from device.speaker import FINISHED, say_and_wait
        from device.speech import build_speaker

        speaker = build_speaker(speech)
        text = messages.text("speech.test", speech.language)
        outcome, reason = say_and_wait(
            speaker, text, rate=speech.rate, volume=speech.volume, stall_s=speech.stall_s
        )
        details["utterance"] = {"outcome": outcome, "reason": reason, "via": speaker.describe()}
        if outcome == FINISHED:
            parts.append(f"test utterance played ({speaker.describe()})")
        else:
            status = WARN
            parts.append(f"test utterance failed: {reason}: the wearer hears nothing")
            fixes.append(
                "apt-get install espeak-ng alsa-utils; set [speech] output to a device of "
                "`omnihelm probe`; try it with `omnihelm say`"
            )
    else:
        parts.append("test utterance skipped (--no-sound)")
    return Check("audio", status, "; ".join(parts), "; ".join(fixes), details)


# ------------------------------------------------------------------ numba cache
def check_numba_cache(host: Host, config_file: str | os.PathLike | None = None) -> Check:
    """Every kernel the last ``omnihelm warm-up`` cached still has its cache entry for this
    source (:mod:`device.kernel_cache`; nothing compiled)."""
    from device.kernel_cache import cache_location, cold_kernels, record_path

    where = cache_location(host.env)
    recorded, cold = cold_kernels(host.env)
    env = (
        f"NUMBA_CACHE_DIR={host.env['NUMBA_CACHE_DIR']} " if host.env.get("NUMBA_CACHE_DIR") else ""
    )
    config_flag = f" --config {config_file}" if config_file else ""
    fix = (
        f"{env}omnihelm warm-up{config_flag}, as the daemon's user and with its environment "
        "(systemd/README.md)"
    )
    details: dict[str, Any] = {"cache": where, "record": str(record_path(host.env)), "cold": cold}
    if recorded is None:
        summary = (
            f"no warm-up recorded for the numba cache {where}: the daemon compiles every kernel "
            "at start (tens of seconds, minutes on the helmet's board)"
        )
        return Check("numba-cache", WARN, summary, fix, details)
    details["kernels"] = len(recorded)
    if not cold:
        summary = f"the {len(recorded)} kernels of warm-up cached for this source ({where})"
        return Check("numba-cache", OK, summary, details=details)
    summary = (
        f"{len(cold)} of the {len(recorded)} kernels of warm-up not cached for this source "
        f"({where}; a source or numba changed since): the daemon compiles them at start; "
        f"first: {', '.join(cold[:3])}"
    )
    return Check("numba-cache", WARN, summary, fix, details)


# ------------------------------------------------------------------ calibration and mirror ring
def _read_frame(config, host: Host):
    from hal.camera import open_camera

    opener = host.open_camera or open_camera
    with opener(config.devices.camera) as camera:
        return camera.read(timeout=host.frame_timeout_s)


def ring_agrees(calib_ring, estimate, tolerance: float = RING_TOLERANCE) -> tuple[bool, str]:
    """Whether a ring estimated on a frame agrees with the calibration's, and the figures."""
    (cx, cy), (_, r1) = calib_ring.center, calib_ring.radius
    (ex, ey), (_, e1) = estimate.center, estimate.radius
    offset = float(((ex - cx) ** 2 + (ey - cy) ** 2) ** 0.5)
    dr = abs(e1 - r1)
    text = (
        f"frame's ring centre ({ex:.1f}, {ey:.1f}) r_max {e1:.1f} px vs the calibration's "
        f"({cx:.1f}, {cy:.1f}) {r1:.1f} px: {offset:.1f} px off, r_max {dr:.1f} px apart"
    )
    return offset <= tolerance * r1 and dr <= tolerance * r1, text


def check_calibration(config, host: Host) -> tuple[Check, Any]:
    """The calibration loads and its mirror ring fits a live frame; (check, calibration)."""
    from hal.errors import CalibrationError, HalError

    path = config.pipeline.calibration
    where = f"[pipeline] calibration {path}" if path else "the camera's own calibration"
    try:
        from device.runtime import probe_calibration

        calibration = probe_calibration(config)
    except CalibrationError as exc:
        fix = "correct the file, or convert it: omnihelm calib convert (docs/calibration.md)"
        return Check("calibration", FAIL, f"{where}: {exc}", fix), None
    except (HalError, OSError, ValueError) as exc:
        fix = (
            "the devices check says why the camera does not open; a running daemon holds it "
            "(systemctl stop omnihelm first)"
        )
        return Check("calibration", FAIL, f"{where}: the camera cannot be opened: {exc}", fix), None
    if calibration is None:
        fix = "give [pipeline] calibration (omnihelm calib convert writes one)"
        return Check("calibration", WARN, "no calibration: the stages' slots stay empty", fix), None
    details: dict[str, Any] = {"model": calibration.model, "size": list(calibration.size)}
    head = f"{where}: {calibration.model} {calibration.size[0]}x{calibration.size[1]}"
    ring = calibration.mirror
    if ring is None:
        if calibration.model == "pinhole":
            return Check(
                "calibration", OK, head + ", no mirror (pinhole)", details=details
            ), calibration
        fix = "find it with omnihelm calib ring IMAGE; add it with omnihelm calib convert --mirror"
        return Check("calibration", WARN, head + ": no [mirror] ring", fix, details), calibration
    try:
        frame = _read_frame(config, host)
    except (HalError, OSError, ValueError) as exc:
        msg = f"{head}; no live frame to check the mirror ring on: {exc}"
        return Check("calibration", WARN, msg, "see the devices check", details), calibration
    if frame is None:
        msg = f"{head}; the camera gave no frame in {host.frame_timeout_s:g} s: ring not checked"
        return Check("calibration", WARN, msg, "see the devices check", details), calibration
    if frame.size != tuple(calibration.size):
        msg = f"{head}, but the camera's frames are {frame.size[0]}x{frame.size[1]}"
        fix = "the calibration of this camera and mode (its size), or the camera's mode"
        return Check("calibration", FAIL, msg, fix, details), calibration
    from hal.mirror_ring import NoMirrorError, estimate_mirror_ring

    try:
        est = estimate_mirror_ring(frame.image, prior=ring.center)
    except NoMirrorError as exc:
        msg = f"{head}; no mirror ring found on a live frame ({exc})"
        fix = "is the mirror in view and lit? omnihelm calib ring on a saved frame"
        return Check("calibration", WARN, msg, fix, details), calibration
    agrees, text = ring_agrees(ring, est)
    details["ring"] = {"frame": est.to_dict(), "calibration": ring.to_dict()}
    if agrees:
        return Check("calibration", OK, f"{head}; {text}", details=details), calibration
    fix = (
        "the mirror moved or the calibration is another camera's: save a frame, run "
        "omnihelm calib ring IMAGE --calib FILE, then omnihelm calib convert --mirror"
    )
    return Check("calibration", WARN, f"{head}; {text}", fix, details), calibration


# ------------------------------------------------------------------ place model
def check_place_model(config, calibration) -> Check:
    """The place model was made for this calibration and these settings (the stage's checks)."""
    if "place" not in config.pipeline.stages:
        return Check("place-model", OK, "place stage left out ([pipeline] stages)")
    if calibration is None:
        return Check(
            "place-model", WARN, "not checked: no calibration", "see the calibration check"
        )
    from pipeline.place import ModelError, PlaceModel

    settings = config.stage_settings()
    path = config.pipeline.place_model
    what = f"[pipeline] place_model {path}"
    if path is None:
        from device.place_model import default_model

        path, reason = default_model(calibration, settings.place)
        if path is None:
            fix = reason.split(": ", 1)[-1]
            return Check("place-model", WARN, f"{reason}: no place or layout events", fix)
        what = f"the simulated helmet's place model {path}"
    try:
        model = PlaceModel.load(path)
        fov = None
        if model.elevation_deg is not None:  # a LIS model with a band serves any camera that
            from pipeline.lines import BearingTable  # sees enough of it, as the stage accepts
            from pipeline.lis import field_of_view

            fov = field_of_view(BearingTable.from_calibration(calibration))
        model.check_compatible(
            descriptor="lis",
            n=model.n,
            fingerprint=calibration.fingerprint(),
            field_of_view=fov,
            what=what,
        )
        model.check_settings(settings.place, what=what)
    except ModelError as exc:
        fix = "make it for this camera and settings: omnihelm train (docs/place.md)"
        return Check("place-model", FAIL, str(exc), fix)
    summary = f"{what}: made for this calibration and these settings ({len(model.classes)} places)"
    return Check("place-model", OK, summary, details={"path": str(path)})


# ------------------------------------------------------------------ all
def run_checks(
    cli: Mapping[tuple[str, str], Any] | None = None,
    *,
    config_file: str | os.PathLike | None = None,
    host: Host | None = None,
    sound: bool = True,
) -> Report:
    """Every check of the module docstring, in order; a failed configuration stops there."""
    host = host or Host()
    first, config = check_config(cli, config_file, host.env)
    checks = [first, check_environment(host)]
    if config is None:
        return Report(checks)
    devices, denied = check_devices(config, host)
    checks += [devices, check_groups(config, host, denied), check_audio(config, host, sound=sound)]
    checks.append(check_numba_cache(host, config_file))
    calib, calibration = check_calibration(config, host)
    checks += [calib, check_place_model(config, calibration)]
    return Report(checks)


def format_text(report: Report, *, every_key: bool = False) -> str:
    """The report as lines: one per check (status, name, what), its fix, then the configuration's
    values set by a layer (every key with ``every_key``)."""
    lines = []
    for c in report.checks:
        lines.append(f"{c.status.upper():4s}  {c.name:12s} {c.summary}")
        if c.fix:
            lines.append(f"{'':18s} fix: {c.fix}")
    values = next((c.details.get("values") for c in report.checks if c.name == "config"), None)
    if values:
        shown = [v for v in values if every_key or v["source"] != "default"]
        title = "every key" if every_key else "keys not at their defaults (--all: every key)"
        lines.append(f"configuration, {title}:")
        lines.extend(
            f"  [{v['section']}] {v['key']} = {v['value']}    ({v['source']})" for v in shown
        )
        if not shown:
            lines.append("  none: every key at its default")
    verdict = {OK: "all ok", WARN: "ok with warnings", FAIL: "FAILED: the daemon cannot work"}
    lines.append(f"doctor: {verdict[report.status]}")
    return "\n".join(lines) + "\n"


__all__ = [
    "FAIL",
    "GROUPS",
    "OK",
    "WARN",
    "Check",
    "Host",
    "Report",
    "check_audio",
    "check_calibration",
    "check_config",
    "check_devices",
    "check_environment",
    "check_groups",
    "check_numba_cache",
    "check_place_model",
    "format_text",
    "ring_agrees",
    "run_checks",
    "target_of",
]
