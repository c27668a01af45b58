"""ROS 2 message definitions, topics and CDR helpers of the session format.

The definitions are the ROS 2 Humble ``.msg`` files, concatenated with their dependencies in the
format rosbag2 writes to MCAP (``====...`` separator, then ``MSG: pkg/Type``), so Foxglove, the
``ros2 bag`` MCAP plugin and ``mcap_ros2`` decode the messages without the ROS packages installed.
"""

from __future__ import annotations

import json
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

_TRANSFORM_STAMPED = """\
std_msgs/Header header
string child_frame_id
geometry_msgs/Transform transform"""

_TRANSFORM = """\
geometry_msgs/Vector3 translation
geometry_msgs/Quaternion rotation"""

_DIAGNOSTIC_STATUS = """\
byte OK=0
byte WARN=1
byte ERROR=2
byte STALE=3
byte level
string name
string message
string hardware_id
diagnostic_msgs/KeyValue[] values"""

_KEY_VALUE = """\
string key
string value"""

_DEPENDENCIES = {
    "geometry_msgs/TransformStamped": _TRANSFORM_STAMPED,
    "geometry_msgs/Transform": _TRANSFORM,
    "diagnostic_msgs/DiagnosticStatus": _DIAGNOSTIC_STATUS,
    "diagnostic_msgs/KeyValue": _KEY_VALUE,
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
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"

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
    TF_MESSAGE: _concatenate(
        "geometry_msgs/TransformStamped[] transforms",
        (
            "geometry_msgs/TransformStamped",
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/Transform",
            "geometry_msgs/Vector3",
            "geometry_msgs/Quaternion",
        ),
    ),
    DIAGNOSTIC_ARRAY: _concatenate(
        "std_msgs/Header header\ndiagnostic_msgs/DiagnosticStatus[] status",
        (
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "diagnostic_msgs/DiagnosticStatus",
            "diagnostic_msgs/KeyValue",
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
#: JSON: a frame's exposure, written just before its image (same log time), when the camera gave one
TOPIC_EXPOSURE = "/camera/exposure"
#: JSON: a sample whose device time does not follow its channel's clock (format 2, rare)
TOPIC_CLOCK_EXCEPTIONS = "/omnihelm/clock_exceptions"

FRAME_CAMERA = "camera"
FRAME_IMU = "imu"
FRAME_GPS = "gps"

FRAME_WORLD = "world"

#: channel metadata key of format 1 (no longer written): whether header.stamp / publish_time
#: held the device's clock ("true") or the host's ("false"); format 2 maps clocks (clock.py)
DEVICE_CLOCK_KEY_V1 = "omnihelm.device_clock"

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


def ros_header(stamp_ns: int, frame_id: str) -> dict:
    """A ``std_msgs/Header`` as the ROS 2 encoder takes it."""
    sec, nanosec = split_stamp(stamp_ns)
    return {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": frame_id}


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


# ------------------------------------------------------------------------ Foxglove JSON schemas
# Foxglove reads a JSON channel whose schema is named ``foxglove.<Type>`` as that type natively
# (https://docs.foxglove.dev/docs/visualization/message-schemas/introduction); the schemas below
# are the parts of the published ones these recordings fill (field names and enums unchanged).
_TIME_JS = {
    "type": "object",
    "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer"}},
}
_COLOR_JS = {
    "type": "object",
    "properties": {k: {"type": "number"} for k in ("r", "g", "b", "a")},
}
_POINT2_JS = {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}}}
_VEC3_JS = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT_JS = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}

IMAGE_ANNOTATIONS = "foxglove.ImageAnnotations"
SCENE_UPDATE = "foxglove.SceneUpdate"
LOG = "foxglove.Log"
JSON_ANY = "omnihelm/Json"
PLACE = "omnihelm/Place"
CLOCK_EXCEPTION = "omnihelm/ClockException"
GPS_FIX_DETAIL = "omnihelm/GpsFix"
EXPOSURE = "omnihelm/Exposure"

#: PointsAnnotation.type values (foxglove.PointsAnnotationType)
POINTS_LINE_LOOP = 2
POINTS_LINE_STRIP = 3
POINTS_LINE_LIST = 4
#: LinePrimitive.type values (foxglove.LineType)
LINE_LOOP = 1
#: foxglove.Log levels
LOG_INFO = 2
LOG_WARNING = 3
LOG_ERROR = 4
#: diagnostic_msgs/DiagnosticStatus levels
DIAG_OK, DIAG_WARN, DIAG_ERROR, DIAG_STALE = 0, 1, 2, 3

_POINTS_ANNOTATION_JS = {
    "type": "object",
    "properties": {
        "timestamp": _TIME_JS,
        "type": {
            "type": "integer",
            "description": "0 UNKNOWN, 1 POINTS, 2 LINE_LOOP, 3 LINE_STRIP, 4 LINE_LIST",
        },
        "points": {"type": "array", "items": _POINT2_JS, "description": "pixels"},
        "outline_color": _COLOR_JS,
        "outline_colors": {"type": "array", "items": _COLOR_JS},
        "fill_color": _COLOR_JS,
        "thickness": {"type": "number", "description": "px"},
    },
}
_LINE_PRIMITIVE_JS = {
    "type": "object",
    "properties": {
        "type": {"type": "integer", "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST"},
        "pose": {"type": "object", "properties": {"position": _VEC3_JS, "orientation": _QUAT_JS}},
        "thickness": {"type": "number"},
        "scale_invariant": {"type": "boolean"},
        "points": {"type": "array", "items": _VEC3_JS, "description": "m, in frame_id"},
        "color": _COLOR_JS,
        "colors": {"type": "array", "items": _COLOR_JS},
        "indices": {"type": "array", "items": {"type": "integer"}},
    },
}
_EMPTY_ARRAY_JS = {"type": "array", "items": {"type": "object"}}
#: the SceneEntity primitives these recordings leave empty
SCENE_UNUSED = ("arrows", "cubes", "spheres", "cylinders", "triangles", "texts", "models")

#: schema name -> JSON schema of every JSON channel a session may hold
JSON_SCHEMAS: dict[str, dict] = {
    JSON_ANY: {"type": "object"},
    GPS_FIX_DETAIL: {
        "type": "object",
        "description": "every field of hal.types.GpsFix; null = not given by the receiver",
        "properties": {
            "t_host_ns": {"type": "integer"},
            "t_device_ns": {"type": ["integer", "null"], "description": "UTC, ns since 1970"},
            "utc": {"type": ["string", "null"], "description": "ISO 8601"},
            "lat": {"type": ["number", "null"]},
            "lon": {"type": ["number", "null"]},
            "alt": {"type": ["number", "null"]},
            "mode": {"type": "integer"},
            "sats": {"type": ["integer", "null"]},
            "hdop": {"type": ["number", "null"]},
            "speed": {"type": ["number", "null"], "description": "m/s"},
            "course": {"type": ["number", "null"], "description": "degrees from true north"},
            "sentences": {"type": "array", "items": {"type": "string"}},
        },
    },
    IMAGE_ANNOTATIONS: {
        "title": IMAGE_ANNOTATIONS,
        "type": "object",
        "properties": {
            "circles": _EMPTY_ARRAY_JS,
            "points": {
                "type": "array",
                "items": _POINTS_ANNOTATION_JS,
                "description": "PointsAnnotation; these recordings use type 4 = LINE_LIST",
            },
            "texts": _EMPTY_ARRAY_JS,
        },
    },
    SCENE_UPDATE: {
        "title": SCENE_UPDATE,
        "type": "object",
        "properties": {
            "deletions": _EMPTY_ARRAY_JS,
            "entities": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "timestamp": _TIME_JS,
                        "frame_id": {"type": "string"},
                        "id": {"type": "string"},
                        "lifetime": _TIME_JS,
                        "frame_locked": {"type": "boolean"},
                        "metadata": _EMPTY_ARRAY_JS,
                        "lines": {"type": "array", "items": _LINE_PRIMITIVE_JS},
                        **dict.fromkeys(SCENE_UNUSED, _EMPTY_ARRAY_JS),
                    },
                },
            },
        },
    },
    CLOCK_EXCEPTION: {
        "type": "object",
        "description": "the next sample of device at t_host_ns (its log time) has this device "
        "time, not the one its channel's clock mapping gives",
        "properties": {
            "device": {"type": "string"},
            "t_host_ns": {"type": "integer"},
            "t_device_ns": {"type": ["integer", "null"]},
        },
    },
    EXPOSURE: {
        "type": "object",
        "description": "the exposure of the next frame at this log time",
        "properties": {"exposure_s": {"type": "number", "description": "s"}},
    },
    PLACE: {
        "type": "object",
        "description": "a place event of the pipeline (numbers for the plot panel)",
        "properties": {
            "category": {"type": "string"},
            "category_index": {
                "type": "integer",
                "description": "0 corridor, 1 room, 2 door, 3 stairs, 4 elevator, 5 outdoor",
            },
            "confidence": {"type": "number"},
            "distance": {"type": "number"},
            "previous": {"type": ["string", "null"]},
            "label": {"type": ["string", "null"]},
            "confirmed": {
                "type": "boolean",
                "description": "the place's second event: its posterior reached 0.5 since",
            },
        },
    },
    LOG: {
        "title": LOG,
        "type": "object",
        "properties": {
            "timestamp": _TIME_JS,
            "level": {
                "type": "integer",
                "description": "0 UNKNOWN, 1 DEBUG, 2 INFO, 3 WARNING, 4 ERROR, 5 FATAL",
            },
            "message": {"type": "string"},
            "name": {"type": "string"},
            "file": {"type": "string"},
            "line": {"type": "integer", "minimum": 0},
        },
    },
}


def json_schema_bytes(name: str) -> bytes:
    """The JSON schema text of a JSON channel's schema ``name`` (KeyError when unknown)."""
    return json.dumps(JSON_SCHEMAS[name], separators=(",", ":")).encode()


def foxglove_time(t_ns: int) -> dict[str, int]:
    """ns -> a Foxglove ``Time`` ``{"sec", "nsec"}``."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}
