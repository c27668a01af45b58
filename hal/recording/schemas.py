"""ROS 2 message definitions, topics and CDR helpers of the session format.

The definitions are the ROS 2 Humble ``.msg`` files, concatenated with their dependencies in the
format rosbag2 writes to MCAP (``====...`` separator, then ``MSG: pkg/Type``), so Foxglove, the
``ros2 bag`` MCAP plugin and ``mcap_ros2`` decode the messages without the ROS packages installed.
"""

from __future__ import annotations

import struct

#: separator between a message definition and each of its dependencies
_SEP = "=" * 80

_TIME = """\
int32 sec
uint32 nanosec"""

_HEADER = """\
builtin_interfaces/Time stamp
string frame_id"""

_QUATERNION = """\
float64 x 0
float64 y 0
float64 z 0
float64 w 1"""

_VECTOR3 = """\
float64 x
float64 y
float64 z"""

_POINT = """\
float64 x
float64 y
float64 z"""

_POSE = """\
geometry_msgs/Point position
geometry_msgs/Quaternion orientation"""

_NAVSATSTATUS = """\
int8 STATUS_NO_FIX = -1
int8 STATUS_FIX = 0
int8 STATUS_SBAS_FIX = 1
int8 STATUS_GBAS_FIX = 2
int8 status
uint16 SERVICE_GPS = 1
uint16 SERVICE_GLONASS = 2
uint16 SERVICE_COMPASS = 4
uint16 SERVICE_GALILEO = 8
uint16 service"""

_DEPENDENCIES = {
    "std_msgs/Header": _HEADER,
    "builtin_interfaces/Time": _TIME,
    "geometry_msgs/Quaternion": _QUATERNION,
    "geometry_msgs/Vector3": _VECTOR3,
    "sensor_msgs/NavSatStatus": _NAVSATSTATUS,
    "geometry_msgs/Pose": _POSE,
    "geometry_msgs/Point": _POINT,
}


def _concatenate(main: str, deps: tuple[str, ...]) -> str:
    parts = [main]
    for name in deps:
        parts.append(f"{_SEP}\nMSG: {name}\n{_DEPENDENCIES[name]}")
    return "\n".join(parts) + "\n"


COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
IMU = "sensor_msgs/msg/Imu"
TEMPERATURE = "sensor_msgs/msg/Temperature"
NAVSATFIX = "sensor_msgs/msg/NavSatFix"
SENTENCE = "nmea_msgs/msg/Sentence"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"

#: schema name -> full concatenated ROS 2 message definition
MSGDEFS: dict[str, str] = {
    COMPRESSED_IMAGE: _concatenate(
        "std_msgs/Header header\nstring format\nuint8[] data",
        ("std_msgs/Header", "builtin_interfaces/Time"),
    ),
    IMU: _concatenate(
        "std_msgs/Header header\n"
        "geometry_msgs/Quaternion orientation\n"
        "float64[9] orientation_covariance\n"
        "geometry_msgs/Vector3 angular_velocity\n"
        "float64[9] angular_velocity_covariance\n"
        "geometry_msgs/Vector3 linear_acceleration\n"
        "float64[9] linear_acceleration_covariance",
        (
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/Quaternion",
            "geometry_msgs/Vector3",
        ),
    ),
    TEMPERATURE: _concatenate(
        "std_msgs/Header header\nfloat64 temperature\nfloat64 variance",
        ("std_msgs/Header", "builtin_interfaces/Time"),
    ),
    NAVSATFIX: _concatenate(
        "uint8 COVARIANCE_TYPE_UNKNOWN = 0\n"
        "uint8 COVARIANCE_TYPE_APPROXIMATED = 1\n"
        "uint8 COVARIANCE_TYPE_DIAGONAL_KNOWN = 2\n"
        "uint8 COVARIANCE_TYPE_KNOWN = 3\n"
        "std_msgs/Header header\n"
        "sensor_msgs/NavSatStatus status\n"
        "float64 latitude\n"
        "float64 longitude\n"
        "float64 altitude\n"
        "float64[9] position_covariance\n"
        "uint8 position_covariance_type",
        ("std_msgs/Header", "builtin_interfaces/Time", "sensor_msgs/NavSatStatus"),
    ),
    SENTENCE: _concatenate(
        "std_msgs/Header header\nstring sentence",
        ("std_msgs/Header", "builtin_interfaces/Time"),
    ),
    POSE_STAMPED: _concatenate(
        "std_msgs/Header header\ngeometry_msgs/Pose pose",
        (
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/Pose",
            "geometry_msgs/Point",
            "geometry_msgs/Quaternion",
        ),
    ),
}

# Topics of a session (REP-105 frame ids: "camera", "imu", "gps").
TOPIC_IMAGE = "/camera/image/compressed"
TOPIC_IMU = "/imu/data_raw"  # "raw": no orientation estimate, as imu_tools names it
TOPIC_IMU_TEMPERATURE = "/imu/temperature"
TOPIC_FIX = "/gps/fix"
TOPIC_NMEA = "/gps/nmea_sentence"
TOPIC_FIX_DETAIL = "/gps/fix_detail"  # JSON: every GpsFix field, for exact replay

FRAME_CAMERA = "camera"
FRAME_IMU = "imu"
FRAME_GPS = "gps"

#: channel metadata key telling whether header.stamp / publish_time hold a device clock
DEVICE_CLOCK_KEY = "omnihelm.device_clock"

#: NavSatStatus values
STATUS_NO_FIX = -1
STATUS_FIX = 0
SERVICE_GPS = 1
COVARIANCE_TYPE_UNKNOWN = 0
COVARIANCE_TYPE_APPROXIMATED = 1

#: 1-sigma horizontal user range error per unit of HDOP, m; nmea_navsat_driver's value for a
#: plain GPS fix ("epe" of fix quality 1). The vertical sigma is taken as twice the horizontal.
UERE_M = 4.0

_U32 = struct.Struct("<I")
_CDR_LE = b"\x00\x01\x00\x00"  # CDR encapsulation header, little endian


def split_stamp(t_ns: int) -> tuple[int, int]:
    """ns -> (sec, nanosec) of a ``builtin_interfaces/Time`` (sec fits an int32)."""
    sec, nanosec = divmod(int(t_ns), 1_000_000_000)
    if not -(2**31) <= sec < 2**31:
        raise ValueError(f"timestamp {t_ns} ns does not fit builtin_interfaces/Time")
    return sec, nanosec


def encode_compressed_image(sec: int, nanosec: int, frame_id: str, fmt: str, data: bytes) -> bytes:
    """CDR bytes of a ``sensor_msgs/msg/CompressedImage``.

    Written by hand because the generic encoder of ``mcap_ros2`` packs ``uint8[]`` one byte per
    Python call (tens of ms for one PNG); the unit tests check the bytes against that encoder.
    """
    out = bytearray(_CDR_LE)
    out += struct.pack("<iI", sec, nanosec)
    for text in (frame_id, fmt):
        raw = text.encode("utf-8") + b"\x00"
        _pad4(out)
        out += _U32.pack(len(raw)) + raw
    _pad4(out)
    out += _U32.pack(len(data))
    out += data
    return bytes(out)


def _pad4(out: bytearray) -> None:
    # CDR aligns each primitive to its size, counted from after the 4-byte encapsulation header
    misalign = (len(out) - 4) % 4
    if misalign:
        out += b"\x00" * (4 - misalign)
