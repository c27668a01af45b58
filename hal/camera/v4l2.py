"""USB/CSI cameras through OpenCV's V4L2 backend (Linux).

URI format::

    v4l2:///dev/videoN?width=640&height=480&fps=30&fourcc=MJPG&buffers=2&first_frame_timeout=5

- ``width``, ``height`` (px), ``fps`` (Hz), ``fourcc`` (a V4L2 code, e.g. ``MJPG``, ``YUYV``,
  ``GREY`` for 8-bit grey; ``Y10``, ``Y16`` are padded with spaces as V4L2 defines them):
  asked of the driver, then read back; a setting the driver refuses is a
  :class:`DeviceInitError` that names what was asked and what the camera gave.
- ``buffers`` (1-10, default 2): driver buffers (``CAP_PROP_BUFFERSIZE``, OpenCV's own default
  is 4). With 1, the driver has no buffer to fill while OpenCV converts the one it handed out,
  and on real UVC/CSI drivers the camera skips every other frame (half the rate); 2 keep the
  full rate, and since the reader thread keeps only the newest frame, at most one frame waits.
- ``first_frame_timeout`` (s, default 5): how long an opened camera may stay silent before its
  first frame. A node that opens but never delivers (wrong node, such as a metadata node, or a
  camera held by another program) is a disconnect, reported as :class:`DeviceIOError`.

What OpenCV's V4L2 backend (``cap_v4l.cpp``) does with the settings
-------------------------------------------------------------------
- A frame size is applied only once *both* width and height were set (``icvSetFrameSize``); a
  URI with only one of them is completed from the current mode, and the driver may adjust the
  pair to its nearest mode (``VIDIOC_S_FMT``): what it runs is read back.
- ``CAP_PROP_FPS`` is rounded to an integer (``cvRound``) and asked as 1/N s per frame
  (``VIDIOC_S_PARM``); the driver picks its nearest frame interval, and the rate read back
  (``VIDIOC_G_PARM``, denominator / numerator) can be fractional. A URI ``fps=7.5`` therefore
  asks the driver for 8 (``cvRound`` rounds half to even) and is accepted when the camera then
  runs at 7.5 (within ``FPS_TOLERANCE`` of the URI's value).
- ``delivered_fps``: the rate the camera really delivers, measured from the frames' timestamps
  over the first second of streaming (None before two frames); a rate under
  ``DELIVERED_WARN`` of the mode's is logged as a warning (too few buffers, USB bandwidth, an
  exposure longer than the frame period).

Implementation notes
--------------------
``cv2.VideoCapture.read`` blocks (up to OpenCV's V4L2 select timeout, 10 s), so one reader thread
owns the capture object: it reads continuously and keeps only the newest frame in a one-slot
buffer, so ``read`` hands out the freshest frame with low
latency and respects its own timeout. A frame replaced before anyone read it is counted in
``dropped``. A failed read after frames is a disconnect (the kernel answers ENODEV once the
camera is unplugged), raised from ``read`` as :class:`DeviceIOError` after the frames already
received. ``t_device_ns`` is the driver's buffer timestamp (``CAP_PROP_POS_MSEC``; the kernel
stamps V4L2 buffers with CLOCK_MONOTONIC on current drivers), or None when the driver gives none.
The capture factory is injectable (``capture_factory=`` or the module attribute
``CAPTURE_FACTORY``) so tests drive the real code with a fake capture object.
"""

from __future__ import annotations

import errno
import logging
import os
import threading
import time
from collections.abc import Callable
from typing import Any

import cv2

from hal.camera._image import to_gray
from hal.camera.base import Camera
from hal.device import deadline, remaining
from hal.errors import DeviceInitError, DeviceIOError
from hal.rate import DeliveredRate, RateMeter
from hal.types import Frame
from hal.uri import DeviceUri

log = logging.getLogger(__name__)

#: builds the capture object: (device path, OpenCV API preference) -> cv2.VideoCapture-like object
CAPTURE_FACTORY: Callable[[str, int], Any] = cv2.VideoCapture

#: relative fps tolerance when verifying the rate the driver accepted (drivers report 29.97 for 30)
FPS_TOLERANCE = 0.02

#: delivered rate below this fraction of the mode's is logged as a warning
DELIVERED_WARN = 0.8

#: seconds of streaming over which ``delivered_fps`` is measured
DELIVERED_WINDOW_S = 1.0

#: default driver buffers (see the module doc: 1 halves the rate on real drivers)
DEFAULT_BUFFERS = 2

#: what users write for 8-bit grey that is not a V4L2 code
_NOT_V4L2 = {"Y8": "GREY", "Y800": "GREY", "GRAY": "GREY", "Y8  ": "GREY"}

#: seconds ``close`` waits for the reader thread before leaving it to release the capture itself
CLOSE_JOIN_TIMEOUT = 2.0


def parse_fourcc(text: str) -> str:
    """A V4L2 four-character code such as ``MJPG``; shorter ones are padded with spaces, as
    V4L2 defines ``Y10 `` or ``Y16 ``. 8-bit grey is ``GREY`` (``Y8``/``Y800`` are not V4L2
    codes and are refused with that hint)."""
    if not 1 <= len(text) <= 4 or not text.isascii() or not text.isprintable():
        raise ValueError(f"expected 1 to 4 printable ASCII characters, got {text!r}")
    if text.upper() in _NOT_V4L2:
        raise ValueError(f"{text!r} is not a V4L2 pixel format (8-bit grey is GREY)")
    return text.ljust(4)


def decode_fourcc(value: float) -> str:
    """The four characters of a ``CAP_PROP_FOURCC`` value."""
    code = int(value) & 0xFFFFFFFF
    return "".join(chr((code >> (8 * i)) & 0xFF) for i in range(4))


class V4L2Camera(DeliveredRate, Camera):
    """A V4L2 video node read through OpenCV.

    Parameters
    ----------
    uri
        The parsed ``v4l2:`` URI.
    capture_factory
        Builds the capture object from (path, api preference); default :data:`CAPTURE_FACTORY`.

    Attributes
    ----------
    dropped
        Frames replaced in the one-slot buffer before ``read`` took them.
    fourcc
        The pixel format the driver runs (after ``open``).
    fps
        The frame rate of the mode the driver runs (``VIDIOC_G_PARM``, after ``open``).
    delivered_fps
        The rate frames really arrive at, from their timestamps over the first second (or
        what of it has passed); None before two frames.

    Raises
    ------
    ValueError
        Unknown or invalid URI option, or a URI that does not name a device path.
    """

    OPTIONS = {
        "width": int,
        "height": int,
        "fps": float,
        "fourcc": parse_fourcc,
        "buffers": int,
        "first_frame_timeout": float,
    }

    def __init__(
        self, uri: DeviceUri, *, capture_factory: Callable[[str, int], Any] | None = None
    ) -> None:
        super().__init__()
        self.uri = uri.text
        opts = uri.take_options(self.OPTIONS)
        if uri.authority or not uri.path:
            raise ValueError(
                f"device URI {uri.text!r}: expected v4l2:///dev/videoN (a device path after '//')"
            )
        for key in ("width", "height", "fps", "first_frame_timeout"):
            if key in opts and opts[key] <= 0:
                raise ValueError(f"device URI {uri.text!r}: {key} must be positive")
        self.path = uri.path
        self.width: int | None = opts.get("width")
        self.height: int | None = opts.get("height")
        self.fps: float | None = opts.get("fps")
        self.fourcc: str | None = opts.get("fourcc")
        self.first_frame_timeout: float = opts.get("first_frame_timeout", 5.0)
        self.buffers: int = opts.get("buffers", DEFAULT_BUFFERS)
        if not 1 <= self.buffers <= 10:  # OpenCV's MAX_V4L_BUFFERS is 10
            raise ValueError(f"device URI {uri.text!r}: buffers must be 1 to 10")
        self._asked = (self.width, self.height, self.fps)
        self._meter = RateMeter(DELIVERED_WINDOW_S)
        self._warned = False
        self._factory = capture_factory
        self.dropped = 0
        self._cond = threading.Condition()
        self._slot: Frame | None = None
        self._error: DeviceIOError | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # ------------------------------------------------------------------ open / close
    def _open(self) -> None:
        if not os.path.exists(self.path):
            raise DeviceInitError(
                f"{self.uri}: no such device {self.path} (see `omnihelm probe`)", errno.ENOENT
            )
        if not os.access(self.path, os.R_OK | os.W_OK):
            raise DeviceInitError(
                f"{self.uri}: no permission on {self.path} (is the user in the 'video' group?)",
                errno.EACCES,
            )
        factory = self._factory or CAPTURE_FACTORY
        cap = factory(self.path, cv2.CAP_V4L2)
        try:
            if not cap.isOpened():
                raise DeviceInitError(
                    f"{self.uri}: OpenCV's V4L2 backend cannot open {self.path} "
                    "(not a capture node, or busy in another program)"
                )
            self._configure(cap)
        except BaseException:
            cap.release()
            raise
        self.dropped = 0
        self._meter.reset()
        self._warned = False
        self._slot = None
        self._error = None
        # a fresh event per reader: a reader left blocked in the driver by an earlier close()
        # keeps its own set event and exits when the driver returns, instead of resuming
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._reader, args=(cap, self._stop), name=f"v4l2 {self.path}", daemon=True
        )
        self._thread.start()

    def _configure(self, cap: Any) -> None:
        """Ask for the URI's settings and check that the driver took them."""
        # a reopen asks for what the URI asked, not for what the last session read back
        self.width, self.height, self.fps = self._asked
        cap.set(cv2.CAP_PROP_BUFFERSIZE, self.buffers)
        # V4L2 wants the pixel format first: changing it may reset the size and the rate
        if self.fourcc is not None:
            cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*self.fourcc))
        if self.width is not None or self.height is not None:
            # OpenCV applies a size only once both were set: complete it from the current mode
            w = self.width or int(round(cap.get(cv2.CAP_PROP_FRAME_WIDTH)))
            h = self.height or int(round(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, w)
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, h)
        if self.fps is not None:
            cap.set(cv2.CAP_PROP_FPS, self.fps)  # OpenCV rounds it: see the module doc
        got_w = int(round(cap.get(cv2.CAP_PROP_FRAME_WIDTH)))
        got_h = int(round(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        got_fps = float(cap.get(cv2.CAP_PROP_FPS))
        got_fourcc = decode_fourcc(cap.get(cv2.CAP_PROP_FOURCC))
        refused = []
        if self.width is not None and got_w != self.width:
            refused.append(f"width={self.width} (camera gave {got_w})")
        if self.height is not None and got_h != self.height:
            refused.append(f"height={self.height} (camera gave {got_h})")
        if self.fps is not None and abs(got_fps - self.fps) > FPS_TOLERANCE * self.fps:
            refused.append(f"fps={self.fps:g} (camera gave {got_fps:g})")
        if self.fourcc is not None and got_fourcc != self.fourcc:
            refused.append(f"fourcc={self.fourcc.strip()} (camera gave {got_fourcc.strip()!r})")
        if refused:
            raise DeviceInitError(
                f"{self.uri}: the camera refused "
                + ", ".join(refused)
                + " (list its modes with `v4l2-ctl -d "
                + self.path
                + " --list-formats-ext`)"
            )
        self.width, self.height, self.fourcc = got_w, got_h, got_fourcc
        self.fps = got_fps if got_fps > 0 else self.fps
        log.info(
            "%s: %dx%d %s at %g fps, %d buffers",
            self.uri, got_w, got_h, got_fourcc, got_fps, self.buffers,
        )  # fmt: skip

    def _note_stamp(self, t_ns: int) -> None:
        """Measure the delivered rate; at the end of the first second, say if it is low."""
        self._meter.add(t_ns)
        if self._meter.complete and not self._warned:
            self._warned = True
            got = self._meter.rate
            if self.fps and got is not None and got < DELIVERED_WARN * self.fps:
                log.warning(
                    "%s: delivers %.1f fps of the mode's %g (buffers=%d; more buffers, a "
                    "shorter exposure or less USB traffic may help)",
                    self.uri, got, self.fps, self.buffers,
                )  # fmt: skip

    def _close(self) -> None:
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(CLOSE_JOIN_TIMEOUT)
            if thread.is_alive():
                # cv2.read is stuck in the driver; the thread releases the capture when it returns
                log.warning("%s: reader still blocked in the driver after close", self.uri)

    # ------------------------------------------------------------------ reader thread
    def _reader(self, cap: Any, stop: threading.Event) -> None:
        """Own ``cap``: read frames into the slot until ``stop`` is set or a disconnect."""
        seq = 0
        first_by = time.monotonic() + self.first_frame_timeout
        try:
            while not stop.is_set():
                ok, image = cap.read()
                t_host_ns = time.monotonic_ns()
                if stop.is_set():
                    break
                if not ok or image is None:
                    if seq == 0 and time.monotonic() < first_by:
                        time.sleep(0.01)  # some drivers fail the first reads while streaming starts
                        continue
                    if seq == 0:
                        why = f"opened but gave no frame within {self.first_frame_timeout:g} s"
                    else:
                        why = f"read failed after {seq} frames (camera disconnected?)"
                    self._fail(DeviceIOError(f"{self.uri}: {why}", errno.ENODEV), stop)
                    return
                try:
                    gray = to_gray(image, self.uri)
                except ValueError as exc:
                    self._fail(DeviceIOError(str(exc)), stop)
                    return
                pos_ms = float(cap.get(cv2.CAP_PROP_POS_MSEC))
                t_device_ns = int(round(pos_ms * 1e6)) if pos_ms > 0 else None
                frame = Frame(gray, seq, t_host_ns, t_device_ns)
                seq += 1
                self._note_stamp(t_device_ns if t_device_ns is not None else t_host_ns)
                with self._cond:
                    if stop.is_set():  # closed meanwhile: the slot belongs to the next reader
                        break
                    if self._slot is not None:
                        self.dropped += 1
                        if self.dropped == 1 or self.dropped % 100 == 0:
                            log.debug(
                                "%s: %d frames dropped (reader faster than consumer)",
                                self.uri,
                                self.dropped,
                            )
                    self._slot = frame
                    self._cond.notify_all()
        except Exception as exc:  # a driver fault must reach read(), not die in this thread
            err = getattr(exc, "errno", None)  # an OSError's errno is kept
            self._fail(DeviceIOError(f"{self.uri}: capture failed: {exc}", err), stop)
        finally:
            cap.release()

    def _fail(self, error: DeviceIOError, stop: threading.Event) -> None:
        if stop.is_set():  # a reader closed before it failed reports to nobody
            return
        log.warning("%s", error)
        with self._cond:
            self._error = error
            self._cond.notify_all()

    # ------------------------------------------------------------------ read
    def _read(self, timeout: float | None) -> Frame | None:
        until = deadline(timeout)
        with self._cond:
            while self._slot is None and self._error is None:
                left = remaining(until)
                if left is not None and left <= 0:
                    return None
                self._cond.wait(left)
            if self._slot is not None:
                frame, self._slot = self._slot, None
                return frame
            raise self._error
