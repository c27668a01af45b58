"""What the helmet's board reports that keeps it from working: battery low, too hot, disk full.

Read from sysfs where the board has it: ``/sys/class/power_supply/*/`` with ``type`` Battery,
``capacity`` (%) and ``status`` (Discharging ...); ``/sys/class/thermal/thermal_zone*/temp``
(millidegrees Celsius); the free space of the recording's folder (``os.statvfs``). A board
without a battery or thermal zone reports nothing of it. The roots are parameters (tests point
them at a fake tree).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

#: condition keys, as in the message catalogue (``board.<key>``)
BATTERY_LOW, TOO_HOT, DISK_FULL = "battery_low", "too_hot", "disk_full"


@dataclass(frozen=True)
class BoardLimits:
    """When a reading is a problem.

    Attributes
    ----------
    battery_percent
        A discharging battery at or below this capacity is low (%).
    temperature_c
        A thermal zone at or above this is too hot (degrees C; a Raspberry Pi throttles at 80-85).
    disk_free_mb
        The recording folder's file system with less free space than this is full (MiB).
    """

    battery_percent: int = 15
    temperature_c: float = 80.0
    disk_free_mb: float = 200.0


def _read(path: Path) -> str | None:
    try:
        return path.read_text().strip()
    except (OSError, UnicodeDecodeError):
        return None


class BoardMonitor:
    """Read the board's battery, temperatures and the recording disk's free space.

    Parameters
    ----------
    power_root, thermal_root
        sysfs folders (``/sys/class/power_supply``, ``/sys/class/thermal``).
    disk_path
        A folder on the recording's file system; None: no disk check.
    limits
        The thresholds.
    """

    def __init__(
        self,
        power_root: str | os.PathLike = "/sys/class/power_supply",
        thermal_root: str | os.PathLike = "/sys/class/thermal",
        disk_path: str | os.PathLike | None = None,
        limits: BoardLimits | None = None,
    ) -> None:
        self.power_root = Path(power_root)
        self.thermal_root = Path(thermal_root)
        self.disk_path = None if disk_path is None else Path(disk_path)
        self.limits = limits or BoardLimits()

    def problems(self) -> dict[str, dict[str, float]]:
        """Condition key -> its reading (``percent``, ``celsius``, ``free_mb``), for each
        condition present now."""
        out: dict[str, dict[str, float]] = {}
        battery = self.battery_percent()
        if battery is not None and battery <= self.limits.battery_percent:
            out[BATTERY_LOW] = {"percent": battery}
        hottest = self.max_temperature_c()
        if hottest is not None and hottest >= self.limits.temperature_c:
            out[TOO_HOT] = {"celsius": round(hottest, 1)}
        free = self.disk_free_mb()
        if free is not None and free < self.limits.disk_free_mb:
            out[DISK_FULL] = {"free_mb": round(free, 1)}
        return out

    def battery_percent(self) -> int | None:
        """The lowest capacity of a discharging battery (%), or None (none, or charging)."""
        if not self.power_root.is_dir():
            return None
        lowest = None
        for supply in sorted(self.power_root.iterdir()):
            if _read(supply / "type") != "Battery" or _read(supply / "status") == "Charging":
                continue
            cap = _read(supply / "capacity")
            if cap is not None and cap.isdigit():
                lowest = int(cap) if lowest is None else min(lowest, int(cap))
        return lowest

    def max_temperature_c(self) -> float | None:
        """The hottest thermal zone, degrees C, or None (no zone)."""
        if not self.thermal_root.is_dir():
            return None
        temps = []
        for zone in sorted(self.thermal_root.glob("thermal_zone*")):
            raw = _read(zone / "temp")
            if raw is not None and raw.lstrip("-").isdigit():
                temps.append(int(raw) / 1000.0)
        return max(temps) if temps else None

    def disk_free_mb(self) -> float | None:
        """Free space for the recording (MiB), or None (no recording folder)."""
        if self.disk_path is None:
            return None
        try:
            st = os.statvfs(self.disk_path)
        except OSError:
            return None
        return st.f_bavail * st.f_frsize / 2**20


__all__ = ["BATTERY_LOW", "DISK_FULL", "TOO_HOT", "BoardLimits", "BoardMonitor"]
