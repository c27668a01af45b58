"""Sessions: one MCAP file per recording, in standard ROS 2 and Foxglove message types.

Format (``FORMAT_VERSION`` "2", MCAP profile ``ros2``, zstd chunks), one channel per topic::

    topic                       type                              from
    /camera/image/compressed    sensor_msgs/msg/CompressedImage   Frame (format "png", mono8)
    /imu/data_raw               sensor_msgs/msg/Imu               ImuSample (rad/s, m/s^2; no
                                                                  orientation: covariance[0] = -1)
    /imu/temperature            sensor_msgs/msg/Temperature       ImuSample.temperature, if any
    /gps/nmea_sentence          nmea_msgs/msg/Sentence            GpsFix.sentences, one each
    /gps/fix                    sensor_msgs/msg/NavSatFix         GpsFix (status -1 without fix,
                                                                  NaN = unknown, covariance from
                                                                  HDOP x 4 m, APPROXIMATED)
    /camera/exposure            JSON (omnihelm/Exposure)          Frame.exposure_s, if given, just
                                                                  before its image (same log time)
    /gps/fix_detail             JSON (omnihelm/GpsFix)            every GpsFix field, exact
    /omnihelm/clock_exceptions  JSON (omnihelm/ClockException)    a sample whose device time its
                                                                  channel's clock cannot give back
    write_ros topics            PoseStamped, TFMessage,           the daemon's results
                                DiagnosticArray                   (device/recorder.py)
    write_json topics           JSON: omnihelm/Json, .../Place,   ground truth, events; Foxglove
                                foxglove.ImageAnnotations,        draws the foxglove.* ones
                                foxglove.SceneUpdate, foxglove.Log

    attachments: calibration.toml (product calibration format), device.json, rig-mask.png (the
                 calibration's rig mask file, which the attached calibration names)
    metadata:    omnihelm.session (format_version, created_utc, log_time, stamp), device

Time (:mod:`hal.recording.clock`): ``log_time`` = ``t_host_ns``, the stream's timebase;
``publish_time`` = ``header.stamp`` = when the sample was taken, on the same base: a device's
clock mapped by an offset fixed at its first sample (offset, reference and drift in the channel
metadata ``omnihelm.clock.*``, so :attr:`SessionMessage.device_time` gives its own time back),
else the host time (GPS: on receipt; its UTC is in ``/gps/fix_detail``). A pipeline result
carries its frame's log time and stamp. ``sequence`` = the frame counter. So replay rebuilds
every Frame / ImuSample / GpsFix exactly. Format 1 files (log time host, stamp = device time
where ``omnihelm.device_clock`` is "true", a topic split in two channels when that changed) are
read and replayed as they were.

Power loss: chunks are closed and the file fsync-ed every 0.5 s, so SIGKILL or a power cut loses
at most that. :class:`SessionReader` reads files without a footer and stops at the first damage,
yielding everything before it and then raising :class:`hal.errors.RecordingError`.
"""

from hal.recording.reader import SessionMessage, SessionReader
from hal.recording.replay import SessionCamera, SessionGps, SessionImu
from hal.recording.writer import FORMAT_VERSION, SessionWriter

__all__ = [
    "FORMAT_VERSION",
    "SessionCamera",
    "SessionGps",
    "SessionImu",
    "SessionMessage",
    "SessionReader",
    "SessionWriter",
]
