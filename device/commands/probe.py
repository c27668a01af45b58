"""``omnihelm probe [--json]``: list the cameras, DepthAI boards, I2C IMUs, serial ports, the
wearer's buttons and the audio outputs here."""

from __future__ import annotations

import argparse
from typing import Any

from device.commands._common import print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``probe`` subcommand."""
    parser = subparsers.add_parser(
        "probe",
        description=(
            "List the devices the helmet can use, each with the URI that opens it: V4L2 video "
            "nodes, DepthAI boards, MPU-6050 family IMUs answering on I2C buses (0x68/0x69), "
            "serial ports, ALSA audio outputs and the speech programs. Read-only by default: "
            "nothing is opened or configured. --measure "
            "then streams each capture node and DepthAI board for its first second (a few "
            "seconds each) to report the frame and IMU rates it really delivers; a device in "
            "use is not disturbed (it fails to open and says so). Exit status 0 even when "
            "nothing is found."
        ),
    )
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    parser.add_argument(
        "--dev-root", default="/dev", metavar="DIR", help="where device nodes live (default /dev)"
    )
    parser.add_argument(
        "--sys-root",
        default="/sys/class/video4linux",
        metavar="DIR",
        help="sysfs class folder of V4L2 nodes (default /sys/class/video4linux)",
    )
    parser.add_argument(
        "--measure",
        action="store_true",
        help="open each capture node and DepthAI board for about a second and report the rates "
        "it delivers (delivered_fps, imu_rate_hz, accel_rate_hz)",
    )
    parser.add_argument(
        "--open-i2c",
        action="store_true",
        help="with --measure, also open the I2C IMUs to measure their rate (resets them)",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Probe and print; returns the exit status."""
    from hal.probe import measure_rates, probe_all

    if args.open_i2c and not args.measure:
        raise ValueError("--open-i2c: expected together with --measure")
    found = probe_all(args.dev_root, args.sys_root)
    if args.measure:
        measure_rates(found, i2c=args.open_i2c)
    if args.json:
        print_json(found)
    else:
        print(format_text(found), end="")
    return 0


def format_text(found: dict[str, Any]) -> str:
    """The probe result as short human-readable lines."""
    lines = ["V4L2 video nodes:"]
    for node in found["v4l2"]:
        kind = {True: "capture", False: "no capture (metadata?)", None: "not queried"}[
            node["capture"]
        ]
        lines.append(
            f"  {node['path']}  {node['name'] or '?'}  [{kind}]  {node['uri']}{_rates(node)}"
        )
    lines.append("DepthAI boards:")
    for board in found["depthai"]:
        lines.append(
            f"  {board['device_id']}  {board.get('state') or ''}  {board['uri']}  "
            f"{board['imu_uri']}{_rates(board)}"
        )
    lines.append("I2C buses:")
    for bus in found["i2c"]:
        if "error" in bus:
            lines.append(f"  {bus['path']}: cannot open ({bus['error']})")
        elif not bus["imus"]:
            lines.append(f"  {bus['path']}: no MPU-6050 family IMU at 0x68/0x69")
        for imu in bus["imus"]:
            chip = imu["chip"] or "held by a kernel driver"
            lines.append(f"  {bus['path']}: {chip} at {imu['address']}  {imu['uri']}{_rates(imu)}")
    lines.append("Serial ports:")
    for port in found["serial"]:
        usb = f"  USB {port['vid']:04x}:{port['pid']:04x}" if port.get("vid") is not None else ""
        lines.append(f"  {port['device']}  {port.get('description') or ''}{usb}  {port['uri']}")
    lines.append("Input devices (buttons, vibration):")
    for dev in found.get("input", []):
        what = ", ".join(dev["media_keys"]) or f"{dev['keys']} keys"
        what += ", rumble" if dev["rumble"] else ""
        link = "  = /dev/omnihelm-button" if dev["button"] else ""
        lines.append(f"  {dev['path']}  {dev['name'] or '?'}  [{what}]  {dev['uri']}{link}")
    audio = found.get("audio") or {"outputs": [], "programs": {}}
    lines.append("Audio outputs ([speech] output):")
    for out in audio["outputs"]:
        access = "" if out["access"] else "  [no access: audio group?]"
        lines.append(f"  {out['path']}  {out['name']}  {out['output']}{access}")
    if not audio["outputs"]:
        lines[-1] += " none"
    programs = ", ".join(f"{k} {v or 'missing'}" for k, v in audio["programs"].items())
    lines.append(f"Speech programs: {programs or 'none'}")
    for title in ("v4l2", "depthai", "i2c", "serial", "input"):
        if not found.get(title):
            header = {
                "v4l2": "V4L2 video nodes:",
                "depthai": "DepthAI boards:",
                "i2c": "I2C buses:",
                "serial": "Serial ports:",
                "input": "Input devices (buttons, vibration):",
            }[title]
            lines[lines.index(header)] = header + " none"
    if found["notes"]:
        lines.append("Notes:")
        lines.extend(f"  {note}" for note in found["notes"])
    return "\n".join(lines) + "\n"


def _rates(entry: dict[str, Any]) -> str:
    """``  [29.9 fps delivered of 30, IMU 100 Hz]`` for a measured device, else ""."""
    rates = entry.get("rates")
    if not rates:
        return "  [rates: " + entry["rate_error"] + "]" if entry.get("rate_error") else ""
    parts = []
    if rates.get("delivered_fps") is not None:
        parts.append(f"{rates['delivered_fps']:g} fps delivered of {rates.get('mode_fps')}")
    if rates.get("imu_rate_hz") is not None:
        parts.append(f"IMU gyro {rates['imu_rate_hz']:g} Hz, accel {rates['accel_rate_hz']:g} Hz")
    if rates.get("read_rate_hz") is not None:
        parts.append(f"{rates['read_rate_hz']:g} Hz read, chip {rates['chip_rate_hz']:g} Hz")
    return "  [" + ", ".join(parts) + "]" if parts else ""
