"""Events of the daemon and the sinks they go to.

An event is a JSON object with ``type`` and ``t_ns`` (the host monotonic time of the frame or
sample it is about; for ``health``, of the moment it was made):

- ``pose``: per frame with odometry: ``seq``, ``position`` [x, y, z] m (world), ``orientation``
  [w, x, y, z] (camera in world), ``ok``;
- ``place``: on a change of the filtered place: ``category``, ``confidence`` (0..1), ``previous``;
- ``layout``: when computed (after a place change): what the layout stage returned;
- ``gps``: per fix: ``lat``, ``lon``, ``alt``, ``mode``, ``sats``, ``hdop`` (null when not given);
- ``health``: every few seconds: ``sensors`` (state, fps, drops, failures per sensor), ``fps``,
  ``latency_ms`` (median and p99 over the interval), ``frames``, ``dropped``, ``stages`` (each
  stage's state, "missing: reason" for an empty slot), ``sinks``;
- ``error``: ``source`` and ``message`` (a sensor fault, a sink that failed, speech that does
  not play: source ``speech``);
- ``command``: a command of the wearer (:mod:`device.wearer_input`): ``command`` (``volume +1``),
  ``source`` (``socket``, ``button KEY_PLAYPAUSE (long)``), ``error`` when it failed;
- ``speech``: per utterance, ``state`` ``started`` then ``finished``, ``cut`` or ``failed``, with
  ``text``, ``priority`` (urgent, normal, info), ``kind``, ``id`` (:mod:`device.speech`).

Sinks: :class:`StdoutSink` (JSON lines or human-readable lines), :class:`JsonlFileSink`,
:class:`SocketSink` (a Unix domain socket any number of local clients read; a slow or dead client
loses its own events and never blocks the pipeline; what a client writes are commands of the
wearer, one per line) and :class:`device.speech.SpeechSink` (what the wearer hears).
:class:`EventBus` sends each event to every sink; a sink that fails is reported
once by an ``error`` event and closed, the others go on.
"""

from __future__ import annotations

import collections
import grp
import json
import logging
import os
import selectors
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, Protocol, TextIO

log = logging.getLogger(__name__)


def encode(event: dict[str, Any]) -> bytes:
    """One event as a JSON line (UTF-8, compact, keys sorted so that replays compare bytewise)."""
    text = json.dumps(event, allow_nan=False, sort_keys=True, separators=(",", ":"))
    return text.encode("utf-8") + b"\n"


class Sink(Protocol):
    """Where events go. ``emit`` must not block the pipeline for long."""

    name: str

    def emit(self, event: dict[str, Any], line: bytes) -> None: ...

    def close(self) -> None: ...


class StdoutSink:
    """Events on a text stream: JSON lines, or what a person wants to read.

    Human-readable: a line per place change, layout, command of the wearer and utterance
    (``said``; a cut or failed one again), a status line per ``health`` event (fps, drops,
    latency, position), and errors; poses and fixes only move the status line's position.
    """

    name = "stdout"

    def __init__(self, stream: TextIO | None = None, *, json_lines: bool = False) -> None:
        self._stream = stream or sys.stdout
        self._json = json_lines
        self._position: list[float] | None = None
        self._place: str | None = None
        self._t0: int | None = None  # times are shown from the first event on

    def emit(self, event: dict[str, Any], line: bytes) -> None:
        if self._json:
            self._stream.write(line.decode("utf-8"))
            self._stream.flush()
            return
        text = self.format(event)
        if text is not None:
            self._stream.write(text + "\n")
            self._stream.flush()

    def format(self, event: dict[str, Any]) -> str | None:
        """The human-readable line of ``event``, or None for events that print nothing."""
        kind = event["type"]
        if kind == "health":  # stamped "now", not with a sensor time: no time column
            t = "  status"
        else:
            if self._t0 is None:
                self._t0 = int(event["t_ns"])
            t = f"{(event['t_ns'] - self._t0) * 1e-9:6.1f} s"
        if kind == "pose":
            self._position = event["position"]
            return None
        if kind == "place":
            self._place = event["category"]
            was = f" (was {event['previous']})" if event.get("previous") else ""
            if event.get("confirmed"):
                was = " (confirmed)"
            return f"{t}  place: {event['category']}, confidence {event['confidence']:.2f}{was}"
        if kind == "layout":
            return f"{t}  layout: {event.get('summary') or event.get('reason') or 'computed'}"
        if kind == "error":
            return f"{t}  error: {event['source']}: {event['message']}"
        if kind == "command":
            failed = f", failed: {event['error']}" if event.get("error") else ""
            return f"{t}  command: {event['command']} ({event['source']}){failed}"
        if kind == "speech":  # what the wearer hears (a cut or failed one says so)
            state = event["state"]
            if state == "started":
                return f"{t}  said ({event['priority']}): {event['text']}"
            return None if state == "finished" else f"{t}  speech {state}: {event['text']}"
        if kind == "health":
            sensors = ", ".join(
                f"{name} {s['state']}" + (f" {s['fps']:.1f}/s" if s.get("fps") else "")
                for name, s in event["sensors"].items()
            )
            lat = event.get("latency_ms") or {}
            lat_text = f", latency {lat['median']:.1f} ms (p99 {lat['p99']:.1f})" if lat else ""
            pos = self._position
            pos_text = f", at ({pos[0]:.1f}, {pos[1]:.1f}, {pos[2]:.1f}) m" if pos else ""
            place = f", in {self._place}" if self._place else ""
            return (
                f"{t}  {event['fps']:.1f} frames/s, {event['dropped']} dropped{lat_text}"
                f"{pos_text}{place} | {sensors}"
            )
        return None  # gps: in the JSON output only

    def close(self) -> None:
        self._stream.flush()


class JsonlFileSink:
    """Append events as JSON lines to a file, each line handed to the OS at once (a SIGKILL loses
    nothing already emitted).

    Raises
    ------
    OSError
        The file cannot be opened (at construction).
    """

    name = "events-file"

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND | os.O_CLOEXEC, 0o640)

    def emit(self, event: dict[str, Any], line: bytes) -> None:
        view = memoryview(line)
        while view:
            view = view[os.write(self._fd, view) :]

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


class _Client:
    __slots__ = ("sock", "queue", "pending", "dropped", "inbox", "skipping")

    def __init__(self, sock: socket.socket, backlog: int) -> None:
        self.sock = sock
        self.queue: collections.deque[bytes] = collections.deque(maxlen=backlog)
        self.pending = memoryview(b"")  # the rest of a line being sent (lines are never cut)
        self.dropped = 0
        self.inbox = b""  # what the client wrote after its last newline
        self.skipping = False  # inside a line too long to be a command, until its newline


#: the longest line a client may write, bytes (a command is a few words)
MAX_COMMAND_LINE = 256


class SocketSink:
    """Serve events as JSON lines on a Unix domain (stream) socket to any number of clients.

    ``emit`` only appends the line to each client's queue (bounded: a full queue drops its oldest
    line, counted per client) and wakes the sender thread, which writes with non-blocking sends.
    A client that does not read therefore loses its own oldest events; one that is gone (EPIPE,
    ECONNRESET) is closed.

    What a client writes are commands, one per line (UTF-8, at most :data:`MAX_COMMAND_LINE`
    bytes), handed to ``on_line`` in the socket's thread; a line it refuses (or any line, when
    there is no ``on_line``) is answered to that client alone with one ``error`` line
    (``source`` "socket command"). Nothing a client writes can block the sender: ``on_line``
    only queues (:meth:`device.wearer_input.WearerInput.submit_line`).

    Parameters
    ----------
    path
        Socket file; a stale one (nobody listening) is replaced.
    mode
        Permission bits of the socket file (who may connect).
    group
        Group of the socket file (name or number); None keeps the daemon's.
    backlog
        Lines queued per client.
    on_line
        Takes one command line (without its newline) and returns the error text to answer, or
        None when it was taken; None: the daemon takes no commands (each line is answered so).

    Raises
    ------
    OSError
        The socket cannot be created (path in use by a live server, directory missing...).
    ValueError
        Unknown group.
    """

    name = "socket"

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        mode: int = 0o660,
        group: str | None = None,
        backlog: int = 256,
        on_line: Callable[[str], str | None] | None = None,
    ) -> None:
        self.path = Path(path)
        self._backlog = backlog
        self._on_line = on_line
        gid = None
        if group is not None:
            try:
                gid = int(group) if group.isdigit() else grp.getgrnam(group).gr_gid
            except KeyError:
                raise ValueError(f"socket group {group!r}: no such group") from None
        _remove_stale_socket(self.path)
        self._server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM | socket.SOCK_CLOEXEC)
        try:
            self._server.bind(str(self.path))
            os.chmod(self.path, mode)
            if gid is not None:
                os.chown(self.path, -1, gid)
            self._server.listen(16)
            self._server.setblocking(False)
        except BaseException:
            self._server.close()
            raise
        self._lock = threading.Lock()
        self._clients: list[_Client] = []
        self._wake_r, self._wake_w = os.pipe2(os.O_NONBLOCK | os.O_CLOEXEC)
        self._stop = False
        self.dropped = 0  # lines dropped over all clients
        self.served = 0  # clients accepted so far
        self._thread = threading.Thread(target=self._run, name="events-socket", daemon=True)
        self._thread.start()

    @property
    def clients(self) -> int:
        with self._lock:
            return len(self._clients)

    def emit(self, event: dict[str, Any], line: bytes) -> None:
        with self._lock:
            for client in self._clients:
                if len(client.queue) == client.queue.maxlen:
                    client.dropped += 1
                    self.dropped += 1
                client.queue.append(line)
        self._wake()

    def _wake(self) -> None:
        try:
            os.write(self._wake_w, b"x")
        except BlockingIOError:
            pass  # a wake-up is already pending

    def _run(self) -> None:
        # the selector is rebuilt per round: a handful of clients, and it keeps the write
        # interest exactly "has something to send"
        while not self._stop:
            with selectors.DefaultSelector() as sel:
                sel.register(self._server, selectors.EVENT_READ)
                sel.register(self._wake_r, selectors.EVENT_READ)
                with self._lock:
                    clients = list(self._clients)
                for client in clients:
                    events = selectors.EVENT_READ
                    if client.pending or client.queue:
                        events |= selectors.EVENT_WRITE
                    sel.register(client.sock, events, client)
                for key, mask in sel.select(timeout=1.0):
                    if key.fileobj is self._server:
                        self._accept()
                    elif key.fileobj == self._wake_r:
                        _drain(self._wake_r)
                    else:
                        self._service(key.data, mask)

    def _accept(self) -> None:
        while True:
            try:
                sock, _ = self._server.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:  # EMFILE and the like: keep serving the others
                log.warning("events socket: accept failed: %s", exc)
                return
            sock.setblocking(False)
            with self._lock:
                self._clients.append(_Client(sock, self._backlog))
                self.served += 1

    def _service(self, client: _Client, mask: int) -> None:
        try:
            if mask & selectors.EVENT_READ:
                data = client.sock.recv(4096)
                if not data:  # the client closed its side
                    raise ConnectionResetError("closed by the client")
                self._take_lines(client, data)
            while True:
                if not client.pending:
                    with self._lock:
                        if not client.queue:
                            return
                        client.pending = memoryview(client.queue.popleft())
                sent = client.sock.send(client.pending, socket.MSG_NOSIGNAL)
                client.pending = client.pending[sent:]
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self._drop(client)

    def _take_lines(self, client: _Client, data: bytes) -> None:
        """Hand the client's complete lines to ``on_line``; queue the answers to refusals."""
        *lines, client.inbox = (client.inbox + data).split(b"\n")
        if len(client.inbox) > MAX_COMMAND_LINE:
            client.inbox = b""
            if not client.skipping:
                client.skipping = True
                self._answer(client, f"line longer than {MAX_COMMAND_LINE} bytes: not a command")
        for raw in lines:
            if client.skipping:  # the end of the over-long line
                client.skipping = False
                continue
            if len(raw) > MAX_COMMAND_LINE:
                self._answer(client, f"line longer than {MAX_COMMAND_LINE} bytes: not a command")
                continue
            try:
                line = raw.decode("utf-8").strip()
            except UnicodeDecodeError:
                self._answer(client, "a command line must be UTF-8 text")
                continue
            if not line:
                continue
            if self._on_line is None:
                reply = f"{line!r} not taken: this daemon takes no commands (no announcer)"
            else:
                reply = self._on_line(line)
            if reply is not None:
                self._answer(client, reply)

    def _answer(self, client: _Client, message: str) -> None:
        """One ``error`` line to this client only, after the lines already queued for it."""
        line = encode(
            {
                "type": "error",
                "t_ns": time.monotonic_ns(),
                "source": "socket command",
                "message": message,
            }
        )
        with self._lock:
            client.queue.append(line)

    def _drop(self, client: _Client) -> None:
        with self._lock:
            if client in self._clients:
                self._clients.remove(client)
        client.sock.close()

    def close(self) -> None:
        self._stop = True
        self._wake()
        self._thread.join(2.0)
        with self._lock:
            clients, self._clients = self._clients, []
        for client in clients:
            client.sock.close()
        self._server.close()
        os.close(self._wake_r)
        os.close(self._wake_w)
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass


def _drain(fd: int) -> None:
    try:
        while os.read(fd, 4096):
            pass
    except BlockingIOError:
        pass


def _remove_stale_socket(path: Path) -> None:
    """Remove a socket file nobody listens on (left by a killed daemon); refuse a live one."""
    if not path.exists() and not path.is_symlink():
        return
    if not path.is_socket():
        raise FileExistsError(f"events socket {path}: exists and is not a socket")
    probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        probe.connect(str(path))
    except OSError:
        path.unlink()
        return
    finally:
        probe.close()
    raise FileExistsError(f"events socket {path}: another daemon is serving it")


class EventBus:
    """Fan each event out to every sink; a failing sink is closed and reported once.

    Parameters
    ----------
    sinks
        The sinks, in order (stdout first, so a person sees events first).
    """

    def __init__(self, sinks: Iterable[Sink]) -> None:
        self.sinks: list[Sink] = list(sinks)
        self.counts: collections.Counter[str] = collections.Counter()
        self.failed: dict[str, str] = {}

    def emit(self, event: dict[str, Any]) -> None:
        """Send ``event`` (a dict with ``type`` and ``t_ns``) to every sink.

        An event that is not valid JSON (a NaN from a stage) is replaced by an ``error`` event
        naming it: never a line that a client cannot parse, never a stopped pipeline.
        """
        try:
            line = encode(event)
        except (TypeError, ValueError) as exc:
            event = {
                "type": "error",
                "t_ns": int(event.get("t_ns", 0)),
                "source": f"event {event.get('type')}",
                "message": f"not valid JSON: {exc}",
            }
            line = encode(event)
        self.counts[event["type"]] += 1
        broken = []
        for sink in self.sinks:
            try:
                sink.emit(event, line)
            except BrokenPipeError:
                raise  # stdout's reader went away: the command line handles it
            except Exception as exc:  # a sink must not stop the pipeline: report, drop it
                log.error("event sink %s failed, closed: %s", sink.name, exc)
                self.failed[sink.name] = str(exc)
                broken.append(sink)
        for sink in broken:
            self.sinks.remove(sink)
            try:
                sink.close()
            except Exception:
                pass
        for sink in broken:
            self.emit(
                {
                    "type": "error",
                    "t_ns": event["t_ns"],
                    "source": f"sink {sink.name}",
                    "message": self.failed[sink.name],
                }
            )

    def close(self) -> None:
        for sink in self.sinks:
            try:
                sink.close()
            except Exception as exc:
                log.warning("closing event sink %s: %s", sink.name, exc)
