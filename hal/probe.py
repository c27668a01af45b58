"""Find the helmet's devices: V4L2 video nodes, DepthAI boards, IMUs on I2C buses, serial ports.

Nothing here runs at import time: each ``list_*`` function looks when called, with its roots and
helpers injectable so tests can point it at a fake ``/dev`` and ``/sys``. Every finding carries
the URI that opens it (``uri``), so ``omnihelm probe`` output can be pasted into a command line.

- V4L2: ``/dev/video*`` in number order; the name is ``/sys/class/video4linux/videoN/name``;
  ``capture`` says whether the node captures frames (``VIDIOC_QUERYCAP`` device caps; a USB
  camera also exposes a metadata node that does not), None when the node cannot be opened;
  ``by_id`` lists the stable ``/dev/v4l/by-id`` links to it.
- DepthAI: ``dai.Device.getAllAvailableDevices()`` (boards not in use by another program); a
  missing SDK is a note, not an error.
- I2C: each ``/dev/i2c-*`` bus, and which of 0x68/0x69 answers WHO_AM_I as an MPU-6050 family
  chip (one read per address, no configuration change, via ``hal.imu.mpu6050.probe_mpu``).
- Serial: ``serial.tools.list_ports.comports()`` with USB ids (a GPS is usually a u-blox 1546:xxxx
  or a USB-serial bridge).
- Input: the event devices with keys (the wearer's button) or a vibration motor, from
  ``/sys/class/input/eventN``: name, the media keys they have, force-feedback rumble, the stable
  ``/dev/input/by-id`` links and whether ``/dev/omnihelm-button`` (the udev rule's) points there.
- Audio outputs (the voice): the ALSA cards of ``/proc/asound/cards`` and their playback nodes
  ``/dev/snd/pcmC<card>D<device>p``, each with the ``[speech] output`` that names it
  (``plughw:CARD=<id>,DEV=<device>``) and whether this user may open it; the speech programs
  (espeak-ng, aplay, pw-play) found on ``PATH``; a PipeWire socket seen is a note.

Problems (permission denied, SDK missing) are collected in ``notes`` instead of raised: a probe
reports what it can see.

Rates (:func:`measure_rates`, ``omnihelm probe --measure``; a plain probe streams and configures
nothing, as an installer expects of a listing, and takes well under a second): the capture nodes
and the DepthAI boards found are opened for about a second each and what they really deliver is
added under ``rates``: ``mode_fps`` (what the driver says it runs) and ``delivered_fps`` (from
the frames' own timestamps) for a camera, ``imu_rate_hz`` and ``accel_rate_hz`` for a board's
IMU (its chip rounds the asked rate). A device another program holds fails to open (V4L2 busy,
DepthAI board not available) and gets ``rate_error`` instead; it is not disturbed (a board the
SDK lists as ``X_LINK_BOOTED`` is not even tried: booting it would search for 10 s and fail).
I2C IMUs are opened only when asked (``i2c=True``, ``--open-i2c``): opening
one resets and reconfigures the chip, under a daemon that may be reading it.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import logging
import os
import re
import struct
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

log = logging.getLogger(__name__)

#: ``_IOR('V', 0, struct v4l2_capability)``: the capability struct is 104 bytes
VIDIOC_QUERYCAP = 0x80685600
_V4L2_CAPABILITY = struct.Struct("16s32s32sIII12x")
V4L2_CAP_VIDEO_CAPTURE = 0x00000001
V4L2_CAP_VIDEO_CAPTURE_MPLANE = 0x00001000
V4L2_CAP_DEVICE_CAPS = 0x80000000

#: I2C addresses of the MPU-6050 family (AD0 low, AD0 high)
IMU_ADDRESSES = (0x68, 0x69)


def natural_key(name: str) -> list:
    """Sort key comparing digit runs by value: ``video2`` before ``video10``."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name)]


def _read_text(path: Path) -> str | None:
    try:
        return path.read_text(encoding="utf-8", errors="replace").strip()
    except OSError:
        return None


def query_capture(path: str) -> bool | None:
    """Whether the V4L2 node at ``path`` captures video; None when it cannot be asked.

    Opens the node (read-only, non-blocking) for one ``VIDIOC_QUERYCAP``; no streaming starts.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError:
        return None
    try:
        buf = bytearray(_V4L2_CAPABILITY.size)
        fcntl.ioctl(fd, VIDIOC_QUERYCAP, buf)
    except OSError:
        return None
    finally:
        os.close(fd)
    _, _, _, _, caps, device_caps = _V4L2_CAPABILITY.unpack(bytes(buf))
    if caps & V4L2_CAP_DEVICE_CAPS:
        caps = device_caps
    return bool(caps & (V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_VIDEO_CAPTURE_MPLANE))


def list_v4l2(
    dev_root: str | os.PathLike = "/dev",
    sys_root: str | os.PathLike = "/sys/class/video4linux",
    querycap: Callable[[str], bool | None] = query_capture,
) -> list[dict[str, Any]]:
    """The V4L2 video nodes.

    Returns
    -------
    list of dict
        ``{"path", "name", "capture", "by_id", "uri"}`` per node, in number order.
    """
    dev, sysfs = Path(dev_root), Path(sys_root)
    links: dict[str, list[str]] = {}
    by_id = dev / "v4l" / "by-id"
    if by_id.is_dir():
        for link in sorted(by_id.iterdir()):
            with contextlib.suppress(OSError):
                links.setdefault(link.resolve().name, []).append(str(link))
    out = []
    for node in sorted(dev.glob("video*"), key=lambda p: natural_key(p.name)):
        if not node.name[len("video") :].isdigit():
            continue
        out.append(
            {
                "path": str(node),
                "name": _read_text(sysfs / node.name / "name"),
                "capture": querycap(str(node)),
                "by_id": links.get(node.name, []),
                "uri": f"v4l2://{node}",
            }
        )
    return out


def list_depthai(
    dai_module: ModuleType | None = None, notes: list[str] | None = None
) -> list[dict[str, Any]]:
    """The DepthAI boards available to this process.

    Parameters
    ----------
    dai_module
        The depthai module (tests pass a fake); default: import it now, if installed.
    notes
        Collects why nothing could be listed (SDK missing, USB not reachable).

    Returns
    -------
    list of dict
        ``{"device_id", "name", "state", "protocol", "platform", "uri", "imu_uri"}`` per board.
    """
    from hal.depthai_board import import_depthai, stdout_to_stderr
    from hal.errors import DriverNotAvailableError

    notes = [] if notes is None else notes
    try:
        with stdout_to_stderr():
            dai = import_depthai(dai_module)
            infos = list(dai.Device.getAllAvailableDevices())
    except DriverNotAvailableError as exc:
        notes.append(str(exc))
        return []
    except RuntimeError as exc:
        notes.append(f"depthai: cannot list devices: {exc}")
        return []
    out = []
    for info in infos:
        device_id = str(info.getDeviceId())
        entry = {
            "device_id": device_id,
            "uri": f"depthai://{device_id}",
            "imu_uri": f"depthai-imu://{device_id}",
        }
        for key in ("name", "state", "protocol", "platform"):
            value = getattr(info, key, None)
            entry[key] = None if value is None else str(getattr(value, "name", value))
        out.append(entry)
    return out


def _open_smbus(path: str) -> Any:
    from smbus2 import SMBus

    return SMBus(path)


def list_i2c(
    dev_root: str | os.PathLike = "/dev",
    open_bus: Callable[[str], Any] = _open_smbus,
    notes: list[str] | None = None,
) -> list[dict[str, Any]]:
    """The I2C buses and the MPU-6050 family IMUs answering on them.

    Parameters
    ----------
    dev_root
        Where the ``i2c-N`` nodes are.
    open_bus
        ``open_bus(path)`` -> an object with ``read_byte_data`` and ``close`` (``smbus2.SMBus``).
    notes
        Collects buses that could not be opened.

    Returns
    -------
    list of dict
        ``{"path", "imus": [{"address", "chip", "uri"}]}`` per bus (``imus`` empty when nothing
        answers), plus ``"error"`` for a bus that could not be opened.
    """
    try:
        from hal.imu.mpu6050 import probe_mpu_detail as probe_mpu
    except ImportError as exc:  # the I2C driver's own dependency (smbus2) is missing
        probe_mpu = None
        if notes is not None:
            notes.append(f"i2c: cannot identify IMUs ({exc})")
    out = []
    for node in sorted(Path(dev_root).glob("i2c-*"), key=lambda p: natural_key(p.name)):
        if not node.name[len("i2c-") :].isdigit():
            continue
        entry: dict[str, Any] = {"path": str(node), "imus": []}
        out.append(entry)
        if probe_mpu is None:
            continue
        try:
            bus = open_bus(str(node))
        except OSError as exc:
            entry["error"] = exc.strerror or str(exc)
            if notes is not None:
                hint = " (is the user in the 'i2c' group?)" if exc.errno == errno.EACCES else ""
                notes.append(f"i2c: cannot open {node}: {entry['error']}{hint}")
            continue
        try:
            for address in IMU_ADDRESSES:
                chip, err = probe_mpu(bus, address)
                if err == errno.EBUSY:  # i2c-dev: a kernel driver (inv_mpu6050) is bound to it
                    entry["imus"].append(
                        {
                            "address": f"0x{address:02x}",
                            "chip": None,
                            "busy": True,
                            "uri": f"i2c://{node}?address=0x{address:02x}",
                        }
                    )
                    if notes is not None:
                        notes.append(
                            f"i2c: 0x{address:02x} on {node} is held by a kernel driver "
                            "(inv_mpu6050, dtoverlay=mpu6050?): omnihelm cannot use it"
                        )
                    continue
                if chip is not None:
                    entry["imus"].append(
                        {
                            "address": f"0x{address:02x}",
                            "chip": chip,
                            "uri": f"i2c://{node}?address=0x{address:02x}",
                        }
                    )
        finally:
            with contextlib.suppress(OSError):
                bus.close()
    return out


def _comports() -> list[Any]:
    from serial.tools import list_ports

    return list(list_ports.comports())


def list_serial(lister: Callable[[], list[Any]] = _comports) -> list[dict[str, Any]]:
    """The serial ports pyserial sees, with their USB ids.

    Returns
    -------
    list of dict
        ``{"device", "description", "hwid", "vid", "pid", "serial_number", "manufacturer",
        "product", "uri"}`` per port (USB fields None for a non-USB port).
    """
    out = []
    for port in sorted(lister(), key=lambda p: natural_key(p.device)):
        entry = {"device": port.device, "uri": f"serial://{port.device}"}
        for key in (
            "description",
            "hwid",
            "vid",
            "pid",
            "serial_number",
            "manufacturer",
            "product",
        ):
            value = getattr(port, key, None)
            entry[key] = None if value in ("n/a", "") else value
        out.append(entry)
    return out


#: the keys that make an event device look like a media button (hal.input.codes)
MEDIA_KEYS = {
    "KEY_PLAYPAUSE": 164,
    "KEY_PLAYCD": 200,
    "KEY_VOLUMEUP": 115,
    "KEY_VOLUMEDOWN": 114,
    "KEY_NEXTSONG": 163,
    "KEY_PREVIOUSSONG": 165,
}
_FF_RUMBLE = 0x50


def _bitmap(text: str | None) -> int:
    """A sysfs capability bitmap (hex C longs, the most significant first) as one integer."""
    if not text:
        return 0
    bits = 8 * struct.calcsize("@l")
    value = 0
    for word in text.split():
        value = (value << bits) | int(word, 16)
    return value


def list_inputs(
    dev_root: str | os.PathLike = "/dev", sys_root: str | os.PathLike = "/sys/class/input"
) -> list[dict[str, Any]]:
    """The input event devices with keys or a rumble motor.

    Returns
    -------
    list of dict
        ``{"path", "name", "media_keys", "keys", "rumble", "by_id", "button", "uri"}`` per
        device in number order: ``media_keys`` the names of :data:`MEDIA_KEYS` it has, ``keys``
        how many keys, ``button`` True when ``/dev/omnihelm-button`` links to it.
    """
    dev, sysfs = Path(dev_root), Path(sys_root)
    links: dict[str, list[str]] = {}
    by_id = dev / "input" / "by-id"
    if by_id.is_dir():
        for link in sorted(by_id.iterdir()):
            with contextlib.suppress(OSError):
                links.setdefault(link.resolve().name, []).append(str(link))
    button = None
    with contextlib.suppress(OSError):
        if (dev / "omnihelm-button").exists():
            button = (dev / "omnihelm-button").resolve().name
    out = []
    for node in sorted(sysfs.glob("event*"), key=lambda p: natural_key(p.name)):
        if not node.name[len("event") :].isdigit():
            continue
        caps = node / "device" / "capabilities"
        keys = _bitmap(_read_text(caps / "key"))
        rumble = bool(_bitmap(_read_text(caps / "ff")) >> _FF_RUMBLE & 1)
        if not keys and not rumble:
            continue  # a mouse wheel, a lid switch, an accelerometer...
        path = str(dev / "input" / node.name)
        out.append(
            {
                "path": path,
                "name": _read_text(node / "device" / "name"),
                "media_keys": [k for k, code in MEDIA_KEYS.items() if keys >> code & 1],
                "keys": keys.bit_count(),
                "rumble": rumble,
                "by_id": links.get(node.name, []),
                "button": button == node.name,
                "uri": f"evdev://{path}",
            }
        )
    return out


_CARD_LINE = re.compile(r"^\s*(\d+)\s+\[(\S+)\s*\]:\s*(.*)$")


def list_audio(
    asound_root: str | os.PathLike = "/proc/asound",
    dev_root: str | os.PathLike = "/dev",
    notes: list[str] | None = None,
    which: Callable[[str], str | None] | None = None,
    runtime_root: str | os.PathLike = "/run/user",
) -> dict[str, Any]:
    """``outputs`` (one per ALSA playback device) and ``programs`` (name -> path or None)."""
    import shutil

    which = which or shutil.which
    notes = notes if notes is not None else []
    outputs: list[dict[str, Any]] = []
    cards_text = _read_text(Path(asound_root) / "cards")
    if cards_text is None:
        notes.append(f"audio: no {Path(asound_root) / 'cards'} (no ALSA sound card, or no driver)")
    snd = Path(dev_root) / "snd"
    for line in (cards_text or "").splitlines():
        m = _CARD_LINE.match(line)
        if m is None:
            continue
        card, card_id, name = int(m.group(1)), m.group(2), m.group(3).strip()
        nodes = sorted(snd.glob(f"pcmC{card}D*p"), key=lambda p: natural_key(p.name))
        for node in nodes:
            dev = int(node.name[len(f"pcmC{card}D") : -1])
            outputs.append(
                {
                    "card": card,
                    "id": card_id,
                    "name": name,
                    "device": dev,
                    "path": str(node),
                    "output": f"plughw:CARD={card_id},DEV={dev}",
                    "access": os.access(node, os.R_OK | os.W_OK),
                }
            )
    if any(not o["access"] for o in outputs):
        notes.append("audio: playback nodes not writable: add the user to the 'audio' group")
    root = Path(runtime_root)
    if root.is_dir() and any(root.glob("*/pipewire-0")):
        notes.append('audio: PipeWire runs here: [speech] output = "default" goes through it')
    programs = {name: which(name) for name in ("espeak-ng", "aplay", "pw-play")}
    if programs["espeak-ng"] is None:
        notes.append("audio: espeak-ng not installed (Debian: apt-get install espeak-ng)")
    return {"outputs": outputs, "programs": programs}


def probe_all(
    dev_root: str | os.PathLike = "/dev",
    sys_root: str | os.PathLike = "/sys/class/video4linux",
    *,
    asound_root: str | os.PathLike = "/proc/asound",
    which: Callable[[str], str | None] | None = None,
    querycap: Callable[[str], bool | None] = query_capture,
    dai_module: ModuleType | None = None,
    open_bus: Callable[[str], Any] = _open_smbus,
    serial_lister: Callable[[], list[Any]] = _comports,
    input_root: str | os.PathLike = "/sys/class/input",
) -> dict[str, Any]:
    """Everything above in one JSON-ready dict: ``v4l2``, ``depthai``, ``i2c``, ``serial``,
    ``input``, ``audio``, ``notes``."""
    notes: list[str] = []
    result = {
        "v4l2": list_v4l2(dev_root, sys_root, querycap),
        "depthai": list_depthai(dai_module, notes),
        "i2c": list_i2c(dev_root, open_bus, notes),
    }
    try:
        result["serial"] = list_serial(serial_lister)
    except (ImportError, OSError) as exc:
        notes.append(f"serial: cannot list ports ({exc})")
        result["serial"] = []
    result["input"] = list_inputs(dev_root, input_root)
    result["audio"] = list_audio(asound_root, dev_root, notes, which)
    result["notes"] = notes
    return result


# ---------------------------------------------------------------------------------- rates
def _stream_until(devices: list[tuple[Any, Callable[[Any], bool]]], seconds: float) -> None:
    """Read every device until each says its rate is measured (its first second of timestamps
    is covered), or ``seconds`` + 5 s pass (a camera's first frame may take seconds)."""
    give_up = time.monotonic() + seconds + 5.0
    while time.monotonic() < give_up:
        pending = [(dev, done) for dev, done in devices if not done(dev)]
        if not pending:
            return
        for dev, done in pending:
            if dev.read(timeout=0.2) is not None:
                for _ in range(1000):  # drain what is queued (an IMU batch), until measured
                    if done(dev) or dev.read(timeout=0) is None:
                        break


def _rounded(value: float | None) -> float | None:
    return None if value is None else round(value, 2)


def measure_camera(uri: str, seconds: float, open_camera: Callable[[str], Any]) -> dict:
    """``{"mode_fps", "delivered_fps", "size", "dropped"}`` of the camera at ``uri``."""
    cam = open_camera(uri)
    with cam:
        _stream_until([(cam, lambda c: c.rate_measured)], seconds)
        return {
            "mode_fps": _rounded(getattr(cam, "fps", None)),
            "delivered_fps": _rounded(cam.delivered_fps),
            "size": list(getattr(cam, "size", None) or (cam.width, cam.height)),
            "dropped": cam.dropped,
        }


def measure_board(board: dict, seconds: float, open_camera, open_imu) -> dict:
    """Camera and IMU rates of a DepthAI board (one pipeline: the camera carries the IMU)."""
    cam = open_camera(board["uri"])
    with cam:
        devices = [(cam, lambda c: c.rate_measured)]
        imu = None
        try:
            imu = open_imu(board["imu_uri"])
            imu.open()
            devices.append((imu, lambda i: i.rate_measured))
        except Exception as exc:  # a board without IMU: the camera's figures still count
            log.info("probe: %s: no IMU stream (%s)", board["uri"], exc)
            imu = None
        try:
            _stream_until(devices, seconds)
            out = {
                "mode_fps": _rounded(cam.fps),
                "delivered_fps": _rounded(cam.delivered_fps),
                "dropped": cam.dropped,
                "imu_rate_hz": _rounded(imu.rate_hz) if imu else None,
                "accel_rate_hz": _rounded(imu.accel_rate_hz) if imu else None,
                "imu_dropped": imu.dropped if imu else None,
            }
        finally:
            if imu is not None:
                imu.close()
    return out


def measure_i2c_imu(uri: str, seconds: float, open_imu: Callable[[str], Any]) -> dict:
    """``{"chip_rate_hz", "read_rate_hz", "duplicates", "skipped"}`` of an MPU-6050 family IMU."""
    from hal.rate import RateMeter

    meter = RateMeter(min(seconds, 1.0))
    imu = open_imu(uri)
    with imu:
        give_up = time.monotonic() + seconds + 5.0
        while not meter.complete and time.monotonic() < give_up:
            sample = imu.read(timeout=0.5)
            if sample is not None:
                meter.add(sample.t_host_ns)
        return {
            "chip": imu.chip,
            "chip_rate_hz": _rounded(imu.actual_rate),
            "read_rate_hz": _rounded(meter.rate),
            "duplicates": imu.duplicates,
            "skipped": imu.skipped,
        }


def measure_rates(
    found: dict[str, Any],
    seconds: float = 1.0,
    *,
    i2c: bool = False,
    open_camera: Callable[[str], Any] | None = None,
    open_imu: Callable[[str], Any] | None = None,
) -> dict[str, Any]:
    """Add ``rates`` (or ``rate_error``) to the devices of a :func:`probe_all` result.

    Parameters
    ----------
    found
        What :func:`probe_all` returned; changed in place and returned.
    seconds
        Longest wait, with 5 s more for a slow first frame; each rate is over the first second
        of the device's own timestamps, so streaming ends when that is covered.
    i2c
        Also open the I2C IMUs (this resets them: see the module doc).
    open_camera, open_imu
        Device factories (default ``hal.camera.open_camera``, ``hal.imu.open_imu``).
    """
    from hal.errors import HalError

    if open_camera is None:
        from hal.camera import open_camera
    if open_imu is None:
        from hal.imu import open_imu
    notes = found.setdefault("notes", [])

    def attempt(entry: dict, what: str, fn: Callable[[], dict]) -> None:
        try:
            entry["rates"] = fn()
        except (HalError, OSError, ValueError, RuntimeError) as exc:
            entry["rates"] = None
            entry["rate_error"] = str(exc)
            notes.append(f"{what}: rates not measured: {exc}")

    for node in found.get("v4l2", []):
        if node.get("capture"):
            attempt(
                node, node["uri"], lambda n=node: measure_camera(n["uri"], seconds, open_camera)
            )
    for board in found.get("depthai", []):
        if board.get("state") == "X_LINK_BOOTED":  # running another program's pipeline
            board["rates"] = None
            board["rate_error"] = "in use by another program (X_LINK_BOOTED): not opened"
            notes.append(f"{board['uri']}: rates not measured: {board['rate_error']}")
            continue
        attempt(
            board, board["uri"], lambda b=board: measure_board(b, seconds, open_camera, open_imu)
        )
    if i2c:
        for bus in found.get("i2c", []):
            for imu in (i for i in bus.get("imus", []) if not i.get("busy")):
                attempt(imu, imu["uri"], lambda i=imu: measure_i2c_imu(i["uri"], seconds, open_imu))
    return found
