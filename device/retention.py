"""How long recordings are kept: ``[record] keep_days`` and ``max_gb`` over the recordings' folder.

A recording holds the wearer's walks and, with ``[record] images = true``, bystanders' faces: it
must not outlive its use. The sessions of a folder are its ``*.mcap`` files (regular files, not
in sub-folders) that omnihelm wrote (their MCAP header's library is ``omnihelm-session/...``: an
MCAP file of another tool in the same folder is never removed); their age is their modification
time (a session's last write). The limits:

1. every session older than ``keep_days`` is removed;
2. then, while the sessions together exceed ``max_gb``, the oldest is removed.

The session being written is never removed, and counts in the total (a recording alone larger
than ``max_gb`` stays: the next one to start removes it). 0 turns a limit off. They are applied
when a recording starts (:meth:`Retention.apply`) and, while it runs, at most every
``prune_interval_min`` minutes (:meth:`Retention.due`, called from the writing loop: a clock
check per call). A file that cannot be removed (permissions, a read-only card) is logged and
skipped: a full disk is the writer's error, said by the recording itself.
"""

from __future__ import annotations

import logging
import os
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

log = logging.getLogger(__name__)

GB = 1_000_000_000
DAY_S = 86_400.0
#: what :class:`hal.recording.SessionWriter` puts in the MCAP header's library field
LIBRARY_PREFIX = b"omnihelm-session/"
_MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True)
class Session:
    """One session file of the folder: ``path``, ``mtime`` (s, wall clock), ``size`` (bytes)."""

    path: Path
    mtime: float
    size: int


def sessions(folder: str | os.PathLike) -> list[Session]:
    """The ``*.mcap`` regular files of ``folder``, oldest first (modification time, then name);
    [] when the folder does not exist."""
    out = []
    try:
        entries = list(os.scandir(folder))
    except FileNotFoundError:
        return []
    for entry in entries:
        if not entry.name.endswith(".mcap"):
            continue
        try:
            if not entry.is_file(follow_symlinks=False):
                continue
            st = entry.stat(follow_symlinks=False)
        except OSError:  # removed meanwhile
            continue
        if not is_omnihelm_session(entry.path):
            continue
        out.append(Session(Path(entry.path), st.st_mtime, st.st_size))
    out.sort(key=lambda s: (s.mtime, s.path.name))
    return out


def is_omnihelm_session(path: str | os.PathLike) -> bool:
    """Whether ``path`` starts as an MCAP file omnihelm wrote: the magic, then the Header record
    (opcode 0x01, u64 length, profile and library as u32-length strings) whose library starts
    with :data:`LIBRARY_PREFIX`. Unreadable or another writer's file: False (kept)."""
    try:
        with open(path, "rb") as f:
            head = f.read(512)
    except OSError:
        return False
    if not head.startswith(_MAGIC) or len(head) < 22 or head[8] != 0x01:
        return False
    at = 17  # magic 8, opcode 1, record length 8
    (n,) = struct.unpack_from("<I", head, at)
    at += 4 + n  # skip the profile
    if at + 4 > len(head):
        return False
    (n,) = struct.unpack_from("<I", head, at)
    return head[at + 4 : at + 4 + n].startswith(LIBRARY_PREFIX)


def to_remove(
    found: list[Session], *, keep_days: float, max_gb: float, current: Path | None, now: float
) -> list[Session]:
    """The sessions the limits remove, oldest first (never ``current``).

    Parameters
    ----------
    found
        The folder's sessions, oldest first (:func:`sessions`).
    keep_days, max_gb
        The limits; 0 = none.
    current
        The session being written (kept, counted in the total).
    now
        Wall-clock time, s (the clock of the files' modification times).
    """
    keep = [s for s in found if current is None or not _same(s.path, current)]
    gone = []
    if keep_days > 0:
        cutoff = now - keep_days * DAY_S
        gone = [s for s in keep if s.mtime < cutoff]
        keep = [s for s in keep if s.mtime >= cutoff]
    if max_gb > 0:
        total = sum(s.size for s in found) - sum(s.size for s in gone)
        while keep and total > max_gb * GB:
            oldest = keep.pop(0)
            gone.append(oldest)
            total -= oldest.size
    return sorted(gone, key=lambda s: (s.mtime, s.path.name))


def _same(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve()
    except OSError:
        return a == b


class Retention:
    """The ``[record]`` limits over the folder of the session being written.

    Parameters
    ----------
    current
        The session being written (its folder is the recordings' folder).
    keep_days, max_gb, prune_interval_min
        ``[record]``'s (:class:`device.config.RecordConfig`).
    clock
        Wall-clock seconds (``time.time``: the files' ages); ``monotonic`` seconds for the
        interval (``time.monotonic``); ``remove`` deletes a file (``os.unlink``). Injectable
        for tests.
    """

    def __init__(
        self,
        current: str | os.PathLike,
        *,
        keep_days: float,
        max_gb: float,
        prune_interval_min: float,
        clock: Callable[[], float] = time.time,
        monotonic: Callable[[], float] = time.monotonic,
        remove: Callable[[Path], None] = os.unlink,
    ) -> None:
        self.current = Path(current)
        self.folder = self.current.parent
        self.keep_days, self.max_gb = float(keep_days), float(max_gb)
        self.interval_s = float(prune_interval_min) * 60.0
        self._clock, self._monotonic, self._remove = clock, monotonic, remove
        self._last: float | None = None
        #: every session removed so far
        self.removed: list[Path] = []

    @classmethod
    def of(cls, current: str | os.PathLike, config, **kwargs) -> Retention:
        """The retention of ``config`` (a :class:`device.config.RecordConfig`)."""
        return cls(
            current,
            keep_days=config.keep_days,
            max_gb=config.max_gb,
            prune_interval_min=config.prune_interval_min,
            **kwargs,
        )

    @property
    def active(self) -> bool:
        """Whether any limit is set."""
        return self.keep_days > 0 or self.max_gb > 0

    def apply(self) -> list[Path]:
        """Remove what the limits say now; returns the paths removed."""
        self._last = self._monotonic()
        if not self.active:
            return []
        found = sessions(self.folder)
        now = self._clock()
        doomed = to_remove(
            found, keep_days=self.keep_days, max_gb=self.max_gb, current=self.current, now=now
        )
        removed = []
        for s in doomed:
            try:
                self._remove(s.path)
            except FileNotFoundError:
                continue
            except OSError as exc:
                log.warning("recordings: cannot remove %s: %s", s.path, exc.strerror or exc)
                continue
            age_days = (now - s.mtime) / DAY_S
            log.warning(  # a deletion is said where it is seen (the terminal, journald)
                "recordings: removed %s (%.1f days old, %.2f GB; [record] keep_days %g, max_gb %g)",
                s.path,
                age_days,
                s.size / GB,
                self.keep_days,
                self.max_gb,
            )
            removed.append(s.path)
        self.removed.extend(removed)
        return removed

    def due(self) -> list[Path]:
        """:meth:`apply` when ``prune_interval_min`` has passed since the last, else nothing."""
        if self._last is not None and self._monotonic() - self._last < self.interval_s:
            return []
        return self.apply()


__all__ = ["GB", "Retention", "Session", "sessions", "to_remove"]
