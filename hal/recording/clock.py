"""The session's one time base, and each device's clock mapped onto it.

Every message of a session (format 2) is on the stream's timebase: ``log_time`` is the sample's
``t_host_ns`` (the host monotonic clock, or the anchored time of a source without one, as
:mod:`hal.stream` merges them), and ``header.stamp`` = ``publish_time`` is the time the sample was
*taken*, on the same base: a device with its own clock has it mapped by

    stamp = t_device + offset_ns + round((t_device - ref_ns) * drift_ppm * 1e-6)

with ``offset_ns``, ``ref_ns`` and ``drift_ppm`` in the channel metadata (keys below), so the
device's own time is given back by :meth:`ClockMap.to_device`. A device without a clock (or whose
clock appears only later, as a GPS receiver's UTC after its first fix) is stamped with its host
time: ``omnihelm.clock`` is then ``host``.
"""

from __future__ import annotations

from dataclasses import dataclass

#: channel metadata keys of format 2
CLOCK_KEY = "omnihelm.clock"  # "device" (mapped, the keys below) or "host"
CLOCK_DEVICE_KEY = "omnihelm.clock.device"  # which device's clock: camera, imu, gps
OFFSET_KEY = "omnihelm.clock.offset_ns"
REF_KEY = "omnihelm.clock.ref_ns"
DRIFT_KEY = "omnihelm.clock.drift_ppm"


@dataclass(frozen=True, slots=True)
class ClockMap:
    """A device clock mapped onto the session's base (ns, integers: exact when drift is 0).

    Attributes
    ----------
    device
        The device whose clock this is (``camera``, ``imu``...).
    offset_ns
        Base time minus device time at ``ref_ns``, ns.
    ref_ns
        Device time at which the drift starts counting, ns.
    drift_ppm
        The device clock's rate error against the base, parts per million (0: the writer fixes
        the mapping at the device's first sample, before any drift could be measured).
    """

    device: str
    offset_ns: int
    ref_ns: int = 0
    drift_ppm: float = 0.0

    @classmethod
    def at_first_sample(cls, device: str, t_host_ns: int, t_device_ns: int) -> ClockMap:
        """The mapping that puts a device's first sample at its host time."""
        return cls(device, int(t_host_ns) - int(t_device_ns), int(t_device_ns))

    def to_base(self, t_device_ns: int) -> int:
        """Device time -> base time, ns."""
        t = int(t_device_ns)
        return t + self.offset_ns + round((t - self.ref_ns) * self.drift_ppm * 1e-6)

    def to_device(self, stamp_ns: int) -> int:
        """Base time -> device time, ns (the inverse of :meth:`to_base`; exact for drift 0)."""
        u = int(stamp_ns) - self.offset_ns - self.ref_ns
        return self.ref_ns + (u if not self.drift_ppm else round(u / (1.0 + self.drift_ppm * 1e-6)))

    def metadata(self) -> dict[str, str]:
        """The channel metadata of this mapping."""
        return {
            CLOCK_KEY: "device",
            CLOCK_DEVICE_KEY: self.device,
            OFFSET_KEY: str(self.offset_ns),
            REF_KEY: str(self.ref_ns),
            DRIFT_KEY: repr(float(self.drift_ppm)),
        }

    @classmethod
    def from_metadata(cls, metadata: dict[str, str]) -> ClockMap | None:
        """The mapping of a channel's metadata, None when it is on the host clock.

        Raises
        ------
        ValueError
            ``omnihelm.clock`` is ``device`` but a number is missing or malformed.
        """
        if metadata.get(CLOCK_KEY) != "device":
            return None
        try:
            return cls(
                metadata.get(CLOCK_DEVICE_KEY, ""),
                int(metadata[OFFSET_KEY]),
                int(metadata[REF_KEY]),
                float(metadata[DRIFT_KEY]),
            )
        except (KeyError, ValueError) as exc:
            raise ValueError(
                f"channel clock metadata {dict(metadata)!r}: expected integers {OFFSET_KEY}, "
                f"{REF_KEY} and a number {DRIFT_KEY}"
            ) from exc


def host_metadata(device: str, note: str = "") -> dict[str, str]:
    """Channel metadata of a topic stamped with host (base) time."""
    out = {CLOCK_KEY: "host", CLOCK_DEVICE_KEY: device}
    if note:
        out["omnihelm.clock.note"] = note
    return out
