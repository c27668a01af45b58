"""Recorded frames as a camera: video files, folders of images, image lists, recorded sessions.

URI format::

    file:///path/video.mp4?rate=1.0&loop=0             any video OpenCV/FFmpeg decodes
    file:///path/folder?rate=1.0&loop=0&fps=30&skip_bad=0
    file:///path/list.txt?rate=1.0&loop=0&skip_bad=0   a TUM-style list (below) anywhere
    file:///path/session.mcap?rate=1.0&strict=0        a recorded session (SessionCamera)

A bare path (no scheme) works too. Options:

- ``rate``: pace, 1.0 = recorded pace (default), 2.0 twice as fast, 0 = as fast as possible;
  the pace starts with the first frame read, so a late first ``read`` causes no burst.
- ``loop``: 1 starts again at the end (not for sessions, whose timestamps are the recorded ones).
- ``fps``: pace of a folder without ``timestamps.txt`` (default 30), and of a video without
  timestamps.
- ``skip_bad``: 1 skips (and counts in ``skipped``, with a warning) an image that does not
  decode; by default it is a :class:`DeviceIOError` naming the file, after every frame before it.
- ``strict``: sessions only, see :mod:`hal.recording.replay`.

Folders: images (``.png .jpg .jpeg .pgm .ppm .pnm .bmp .tif .tiff .webp``) in name order, digit
runs compared by value (``2.png`` before ``10.png``). If the folder holds ``timestamps.txt``,
that list decides instead: lines ``TIMESTAMP FILENAME`` with the timestamp in seconds and the
file name relative to the list's folder, ``#`` comments and blank lines ignored, as in the TUM
RGB-D ``rgb.txt`` lists; timestamps must not decrease. Every image must have the size of the
first one.

Timestamps: ``t_host_ns`` is ``time.monotonic_ns()`` when the frame is handed out (these sources
have no host clock of their own: ``clocked`` is False; sessions are the exception and keep their
recorded host times); once anchored (:meth:`hal.device.Device.anchor`, as :mod:`hal.stream`
does) it is the anchor plus the frame's offset from the first frame (list time, PTS or
``seq / fps``), whatever ``rate``;
``t_device_ns`` is the list's timestamp, or the video's presentation time (PTS), in ns, or None
for a folder without list. With ``loop=1`` each pass adds the source's duration (plus one
frame period) to ``t_device_ns``, so device times keep increasing.
"""

from __future__ import annotations

import errno
import logging
import math
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from hal.camera._image import to_gray
from hal.camera.base import Camera
from hal.device import pace_now, wait_until
from hal.errors import DeviceIOError, SourceError
from hal.types import Frame
from hal.uri import DeviceUri, parse_bool, parse_rate

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = frozenset(
    {".png", ".jpg", ".jpeg", ".pgm", ".ppm", ".pnm", ".bmp", ".tif", ".tiff", ".webp"}
)
SESSION_SUFFIX = ".mcap"
LIST_NAME = "timestamps.txt"
DEFAULT_FPS = 30.0


def natural_key(name: str) -> list:
    """Sort key comparing digit runs by value: ``frame2`` before ``frame10``."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name)]


@dataclass(frozen=True)
class ListedImage:
    """One image of a folder or list: its path and its timestamp (s) or None."""

    path: Path
    t_s: float | None


def read_timestamps(list_path: Path) -> list[ListedImage]:
    """Parse a TUM-style list of ``TIMESTAMP FILENAME`` lines.

    Parameters
    ----------
    list_path
        The list file; names in it are relative to its folder.

    Returns
    -------
    list of ListedImage
        In the list's order.

    Raises
    ------
    ValueError
        A malformed line, a decreasing timestamp or a listed file that does not exist (the
        message names the list, the line number and the line).
    """
    try:
        text = list_path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{list_path}: cannot read the timestamp list ({exc})") from exc
    out: list[ListedImage] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        where = f"{list_path}:{number}: {line!r}"
        parts = line.split(maxsplit=1)
        if len(parts) != 2:
            raise ValueError(f"{where}: expected 'TIMESTAMP FILENAME'")
        try:
            t_s = float(parts[0])
        except ValueError:
            raise ValueError(f"{where}: timestamp {parts[0]!r} is not a number (seconds)") from None
        if not math.isfinite(t_s):
            raise ValueError(f"{where}: timestamp must be finite")
        if out and t_s < out[-1].t_s:
            raise ValueError(f"{where}: timestamp goes back in time (previous {out[-1].t_s})")
        path = list_path.parent / parts[1].strip()
        if not path.is_file():
            raise ValueError(f"{where}: no such image {path}")
        out.append(ListedImage(path, t_s))
    if not out:
        raise ValueError(f"{list_path}: the timestamp list names no image")
    return out


def list_folder(folder: Path) -> list[ListedImage]:
    """The images of ``folder``: from its ``timestamps.txt`` if any, else in natural name order.

    Raises
    ------
    ValueError
        The folder holds no image, or its list is malformed.
    """
    listing = folder / LIST_NAME
    if listing.is_file():
        return read_timestamps(listing)
    names = sorted(
        (p.name for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()),
        key=natural_key,
    )
    if not names:
        raise ValueError(
            f"{folder}: no image ({', '.join(sorted(IMAGE_SUFFIXES))}) and no {LIST_NAME}"
        )
    return [ListedImage(folder / name, None) for name in names]


#: the end of the image data of each format (a cut file lacks it; libjpeg would decode its first
#: part and fill the rest with gray, with only a warning on stderr)
_PNG_END = b"IEND\xaeB`\x82"
_JPEG_EOI, _JPEG_SOS = b"\xff\xd9", b"\xff\xda"


def _truncated(suffix: str, data: bytes) -> bool:
    """True when a JPEG or PNG file's image data is cut short.

    A JPEG is whole when an end-of-image marker follows its last start-of-scan (entropy-coded
    data cannot hold ``FF D9``: an ``FF`` byte there is stuffed ``FF 00``); bytes after it (a
    camera's trailer, padding) are allowed, and an EXIF thumbnail's own end marker, which comes
    before the main image's scans, does not count. A PNG is whole when it holds its IEND chunk.
    """
    if suffix in (".jpg", ".jpeg"):
        return data.rfind(_JPEG_EOI) < data.rfind(_JPEG_SOS)
    if suffix == ".png":
        return _PNG_END not in data
    return False


def _decode(path: Path) -> tuple[np.ndarray | None, str | None]:
    """(image, None), or (None, what is wrong with the file)."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        return None, f"does not decode as an image: cannot be read ({exc.strerror or exc})"
    if _truncated(path.suffix.lower(), data):
        kind = path.suffix.lstrip(".").upper()
        return None, f"does not decode as an image: truncated (no {kind} end marker)"
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None:
        return None, "does not decode as an image"
    return image, None


# ---------------------------------------------------------------------------------- the sources
class _ImageSource:
    """Frames of a folder or list, decoded one at a time when read."""

    def __init__(self, images: list[ListedImage], fps: float, skip_bad: bool, uri: str) -> None:
        self.images = images
        self.fps = fps
        self.skip_bad = skip_bad
        self.uri = uri
        self.skipped = 0
        self.size: tuple[int, int] | None = None
        times = [im.t_s for im in images]
        self.has_times = times[0] is not None
        if self.has_times:
            steps = np.diff(times)
            self.period_s = float(np.median(steps)) if steps.size else 1.0 / fps
            self.duration_s = times[-1] - times[0] + self.period_s
        else:
            self.period_s = 1.0 / fps
            self.duration_s = len(images) / fps
        self._index = 0

    def restart(self) -> None:
        self._index = 0

    def next(self) -> tuple[np.ndarray, float, int | None] | None:
        """(gray image, offset from the first frame in s, device ns) or None at the end."""
        while self._index < len(self.images):
            i = self._index
            self._index += 1
            item = self.images[i]
            image, problem = _decode(item.path)
            if problem is None:
                try:
                    image = to_gray(image, str(item.path))
                except ValueError as exc:
                    problem = str(exc)
            if problem is None and self.size is not None and image.shape[::-1] != self.size:
                problem = f"is {image.shape[1]}x{image.shape[0]}, the first image {self.size}"
            if problem is not None:
                message = f"{self.uri}: image {i} {item.path} {problem}"
                if not self.skip_bad:
                    raise DeviceIOError(message, errno.EINVAL)
                self.skipped += 1
                log.warning("%s; skipped (%d so far)", message, self.skipped)
                continue
            self.size = (image.shape[1], image.shape[0])
            if self.has_times:
                offset = item.t_s - self.images[0].t_s
                return image, offset, int(round(item.t_s * 1e9))
            return image, i / self.fps, None
        return None

    def close(self) -> None:
        pass


class _VideoSource:
    """Frames of a video file decoded by OpenCV (FFmpeg)."""

    def __init__(self, path: Path, fps: float, uri: str) -> None:
        self.path = path
        self.uri = uri
        self._cap: Any = None
        self._open()
        video_fps = float(self._cap.get(cv2.CAP_PROP_FPS))
        self.fps = video_fps if video_fps > 0 and math.isfinite(video_fps) else fps
        self.period_s = 1.0 / self.fps
        count = float(self._cap.get(cv2.CAP_PROP_FRAME_COUNT))
        self.frame_count = int(count) if count > 0 and math.isfinite(count) else None
        self.duration_s = (self.frame_count or 0) * self.period_s
        self._last_pts_s = -self.period_s
        self._n = 0

    def _open(self) -> None:
        cap = cv2.VideoCapture(str(self.path), cv2.CAP_FFMPEG)
        if not cap.isOpened():
            cap.release()
            raise SourceError(f"{self.uri}: {self.path} does not open as a video")
        self._cap = cap

    def restart(self) -> None:
        # reopening is reliable for every container; seeking back is not
        self._cap.release()
        self._open()
        self._last_pts_s = -self.period_s
        self._n = 0

    def next(self) -> tuple[np.ndarray, float, int | None] | None:
        ok, image = self._cap.read()
        if not ok or image is None:
            if self.frame_count is not None and self._n < self.frame_count:
                log.warning(
                    "%s: video ended after %d of %d frames (damaged file?)",
                    self.uri,
                    self._n,
                    self.frame_count,
                )
            self.duration_s = max(self.duration_s, self._last_pts_s + self.period_s)
            return None
        pts_s = float(self._cap.get(cv2.CAP_PROP_POS_MSEC)) / 1000.0
        if not math.isfinite(pts_s) or pts_s <= self._last_pts_s:  # no PTS: count frames
            pts_s = self._last_pts_s + self.period_s
        self._last_pts_s = pts_s
        self._n += 1
        try:
            gray = to_gray(image, self.uri)
        except ValueError as exc:
            raise DeviceIOError(str(exc)) from exc
        return gray, pts_s, int(round(pts_s * 1e9))

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None


# ---------------------------------------------------------------------------------- the camera
class FileCamera(Camera):
    """Frames from a video, a folder of images, a timestamp list or a recorded session.

    Parameters
    ----------
    uri
        The parsed ``file:`` URI (or a bare path).

    Attributes
    ----------
    skipped
        Undecodable images skipped (``skip_bad=1``).
    calibration
        A session's recorded calibration; None for the other sources.

    Raises
    ------
    ValueError
        Unknown or invalid option, or an option that does not apply to this kind of source.
    """

    OPTIONS = {
        "rate": parse_rate,
        "loop": parse_bool,
        "fps": float,
        "skip_bad": parse_bool,
        "strict": parse_bool,
    }

    def __init__(self, uri: DeviceUri) -> None:
        super().__init__()
        self.uri = uri.text
        if uri.authority not in ("", "localhost"):
            raise ValueError(
                f"device URI {uri.text!r}: expected file:///absolute/path (three slashes)"
            )
        opts = uri.take_options(self.OPTIONS)
        self.path = Path(uri.path)
        self.rate = opts.get("rate", 1.0)
        self.realtime = self.rate > 0  # rate 0: frames come as fast as they are read
        self.fps = opts.get("fps", DEFAULT_FPS)
        if not self.fps > 0 or not math.isfinite(self.fps):
            raise ValueError(f"device URI {uri.text!r}: fps must be positive")
        self.loop = opts.get("loop", False)
        self.skip_bad = opts.get("skip_bad", False)
        self.kind = self._kind()
        self.clocked = self.kind == "session"  # the others have no host clock (hal.stream)
        allowed = {
            "session": {"rate", "strict"},
            "video": {"rate", "loop", "fps"},
            "folder": {"rate", "loop", "fps", "skip_bad"},
            "list": {"rate", "loop", "skip_bad"},
        }[self.kind]
        extra = sorted(set(opts) - allowed)
        if extra:
            raise ValueError(
                f"device URI {uri.text!r}: option(s) {', '.join(extra)} do not apply to a "
                f"{self.kind} (it accepts {', '.join(sorted(allowed))})"
            )
        self._session: Camera | None = None
        if self.kind == "session":
            # imported here: the recording module pulls in mcap, only needed for sessions
            from hal.recording.replay import SessionCamera

            self._session = SessionCamera(
                self.path, rate=self.rate, strict=opts.get("strict", False)
            )
        self._source: _ImageSource | _VideoSource | None = None
        self._seq = 0
        self._pass = 0
        self._t0: float | None = None
        self._pending: tuple[np.ndarray, float, int | None] | None = None

    def _kind(self) -> str:
        if self.path.is_dir():
            return "folder"
        suffix = self.path.suffix.lower()
        if suffix == SESSION_SUFFIX:
            return "session"
        if suffix == ".txt":
            return "list"
        return "video"

    @property
    def skipped(self) -> int:
        return self._source.skipped if isinstance(self._source, _ImageSource) else 0

    @property
    def calibration(self):  # type: ignore[override]
        """The recorded calibration of a session, else None."""
        return None if self._session is None else self._session.calibration

    def _open(self) -> None:
        if not self.path.exists():
            raise SourceError(f"{self.uri}: no such file or folder {self.path}", errno.ENOENT)
        if self._session is not None:
            self._session.open()
            return
        try:
            if self.kind == "folder":
                self._source = _ImageSource(
                    list_folder(self.path), self.fps, self.skip_bad, self.uri
                )
            elif self.kind == "list":
                self._source = _ImageSource(
                    read_timestamps(self.path), self.fps, self.skip_bad, self.uri
                )
            else:
                self._source = _VideoSource(self.path, self.fps, self.uri)
        except OSError as exc:
            raise SourceError(
                f"{self.uri}: cannot read {self.path}: {exc.strerror}", exc.errno
            ) from exc
        except ValueError as exc:  # no image, a malformed list: the source given is wrong
            raise SourceError(str(exc)) from exc
        self._seq = 0
        self._pass = 0
        self._pending = None
        self._t0 = None

    def _close(self) -> None:
        if self._session is not None:
            self._session.close()
        if self._source is not None:
            self._source.close()
            self._source = None

    def _next(self) -> tuple[np.ndarray, float, int | None]:
        """Next (image, offset s from the first frame of pass 0, device ns); EOFError at the end."""
        source = self._source
        item = source.next()
        if item is None:
            if not self.loop or self._seq == 0:
                raise EOFError
            self._pass += 1
            source.restart()
            item = source.next()
            if item is None:
                raise EOFError
        image, offset, t_dev = item
        shift = self._pass * source.duration_s
        if t_dev is not None:
            t_dev += int(round(shift * 1e9))
        return image, offset + shift, t_dev

    def _read(self, timeout: float | None) -> Frame | None:
        if self._session is not None:
            return self._session.read(timeout)
        if self._pending is None:
            self._pending = self._next()
        image, offset, t_dev = self._pending
        if self._t0 is None:  # the pace starts at the first frame, not at open
            self._t0 = pace_now() - (offset / self.rate if self.rate > 0 else 0.0)
        if self.rate > 0 and not wait_until(self._t0 + offset / self.rate, timeout):
            return None
        self._pending = None
        if self._anchor_ns is None:
            t_host = time.monotonic_ns()
        else:  # on a stream's timeline: the frame's place on the source's own schedule
            t_host = self._anchor_ns + int(round(offset * 1e9))
        frame = Frame(image, self._seq, t_host, t_dev)
        self._seq += 1
        return frame
