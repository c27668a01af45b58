"""``omnihelm imu --source URI [--count N] [--duration S] [--json]``: print IMU samples.

One line per sample. With ``--json`` each line is a JSON object with ``t_ns`` (host monotonic ns;
for files and sessions the recorded time), ``t_device_ns``, ``gyro`` [x, y, z] rad/s, ``accel``
[x, y, z] m/s^2 (gravity included) and ``temperature`` (degC or ``null``). URI: an MPU-6050 family
chip (``i2c:///dev/i2c-1?address=0x68&rate=200``), a CSV table (``file:///path/imu.csv?rate=0``),
a recorded session (``file:///path/session.mcap``), or any other IMU backend.
"""

from __future__ import annotations

import argparse

from device.commands._common import check_limits, print_json, read_samples


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``imu`` subcommand."""
    parser = subparsers.add_parser(
        "imu",
        description=__doc__.split("\n\n", 1)[1],
    )
    parser.add_argument("--source", required=True, metavar="URI", help="IMU URI")
    parser.add_argument("--count", type=int, metavar="N", help="stop after N samples")
    parser.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    parser.add_argument("--json", action="store_true", help="JSON lines")
    parser.set_defaults(func=run)


def sample_to_json(sample) -> dict:
    """The JSON object of one :class:`hal.types.ImuSample`."""
    return {
        "t_ns": sample.t_host_ns,
        "t_device_ns": sample.t_device_ns,
        "gyro": list(sample.gyro),
        "accel": list(sample.accel),
        "temperature": sample.temperature,
    }


def run(args: argparse.Namespace) -> int:
    """Read and print samples until the source ends, ``--count`` or ``--duration``."""
    from hal.imu import open_imu

    check_limits(args.count, args.duration)  # before the device is opened
    with open_imu(args.source) as imu:
        for sample in read_samples(imu, args.source, count=args.count, duration=args.duration):
            if args.json:
                print_json(sample_to_json(sample))
            else:
                g, a = sample.gyro, sample.accel
                temp = "-" if sample.temperature is None else f"{sample.temperature:.2f}"
                print(
                    f"{sample.t_host_ns:>20d}  gyro {g[0]:+.5f} {g[1]:+.5f} {g[2]:+.5f} rad/s  "
                    f"accel {a[0]:+.4f} {a[1]:+.4f} {a[2]:+.4f} m/s^2  temp {temp}",
                    flush=True,
                )
    return 0
