"""device.events: the sinks (stdout, JSON-lines file, Unix socket) and the bus (speech:
test_speech.py, test_speaker.py)."""

from __future__ import annotations

import io
import json
import os
import socket
import time

import pytest

from device.events import (
    EventBus,
    JsonlFileSink,
    SocketSink,
    StdoutSink,
    encode,
)

PLACE = {
    "type": "place",
    "t_ns": 2_000_000_000,
    "category": "stairs",
    "confidence": 0.8,
    "previous": "corridor",
}
POSE = {
    "type": "pose",
    "t_ns": 1_000_000_000,
    "seq": 3,
    "position": [1.0, 2.0, 0.0],
    "orientation": [1.0, 0.0, 0.0, 0.0],
    "ok": True,
}
HEALTH = {
    "type": "health",
    "t_ns": 3_000_000_000,
    "fps": 29.5,
    "frames": 90,
    "dropped": 2,
    "latency_ms": {"median": 12.0, "p99": 30.0},
    "sensors": {"camera": {"state": "ok", "fps": 29.5}, "gps": {"state": "reopening"}},
    "stages": {},
    "sinks": [],
}


def _wait(predicate, timeout=5.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.01)
    return False


def test_stdout_human_lines():
    out = io.StringIO()
    sink = StdoutSink(out)
    for e in (POSE, PLACE, HEALTH):
        sink.emit(e, encode(e))
    lines = out.getvalue().splitlines()
    assert len(lines) == 2  # poses only move the status line
    assert "place: stairs, confidence 0.80 (was corridor)" in lines[0]
    assert "29.5 frames/s, 2 dropped, latency 12.0 ms (p99 30.0)" in lines[1]
    assert "at (1.0, 2.0, 0.0) m, in stairs" in lines[1]
    assert "gps reopening" in lines[1]


def test_stdout_json_lines_round_trip():
    out = io.StringIO()
    StdoutSink(out, json_lines=True).emit(POSE, encode(POSE))
    assert json.loads(out.getvalue()) == POSE


def test_encode_refuses_nan():
    with pytest.raises(ValueError):
        encode({"type": "pose", "t_ns": 0, "x": float("nan")})


def test_jsonl_file_appends(tmp_path):
    path = tmp_path / "events.jsonl"
    sink = JsonlFileSink(path)
    sink.emit(POSE, encode(POSE))
    sink.emit(PLACE, encode(PLACE))
    # on disk before close (a SIGKILL loses nothing already emitted)
    assert [json.loads(x) for x in path.read_text().splitlines()] == [POSE, PLACE]
    sink.close()


def _connect(path):
    client = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    client.connect(str(path))
    return client


def _read_lines(client, n, timeout=5.0):
    client.settimeout(timeout)
    buf = b""
    while buf.count(b"\n") < n:
        chunk = client.recv(65536)
        if not chunk:
            break
        buf += chunk
    return [json.loads(x) for x in buf.splitlines()]


def test_socket_serves_many_clients_with_mode(tmp_path):
    path = tmp_path / "events.sock"
    sink = SocketSink(path, mode=0o600)
    try:
        assert oct(os.stat(path).st_mode & 0o777) == oct(0o600)
        clients = [_connect(path) for _ in range(3)]
        assert _wait(lambda: sink.clients == 3)
        sink.emit(POSE, encode(POSE))
        sink.emit(PLACE, encode(PLACE))
        for c in clients:
            assert _read_lines(c, 2) == [POSE, PLACE]
            c.close()
    finally:
        sink.close()
    assert not path.exists()


def test_stalled_client_never_blocks_and_a_reader_still_gets_everything(tmp_path):
    path = tmp_path / "events.sock"
    sink = SocketSink(path, backlog=100)
    try:
        stalled = _connect(path)  # connects, never reads
        reader = _connect(path)
        reader.settimeout(10.0)
        assert _wait(lambda: sink.clients == 2)
        big = {"type": "layout", "t_ns": 0, "summary": "x" * 2000}
        n, batch = 2000, 20  # ~4 MB: far more than the stalled client's socket buffers hold
        buf = b""
        for start in range(0, n, batch):
            t0 = time.perf_counter()
            for i in range(start, start + batch):
                event = big | {"t_ns": i}
                sink.emit(event, encode(event))
            assert time.perf_counter() - t0 < 5.0  # emit only queues (generous: loaded machine)
            while buf.count(b"\n") < start + batch:  # the reader keeps up, as a client should
                chunk = reader.recv(1 << 20)
                assert chunk
                buf += chunk
        received = [json.loads(x)["t_ns"] for x in buf.splitlines()]
        # the reading client got every event, in order, whole lines only
        assert received == list(range(n))
        # the stalled one lost its oldest events (counted), and held nobody up
        assert sink.dropped > 0
        # what it gets when it finally reads: whole lines, the newest last
        stalled.settimeout(2.0)
        got = b""
        try:
            while True:
                chunk = stalled.recv(1 << 20)
                if not chunk:
                    break
                got += chunk
        except TimeoutError:
            pass
        tail = [json.loads(x)["t_ns"] for x in got.splitlines()]
        assert tail[-1] == n - 1 and tail == sorted(tail) and len(tail) < n
        stalled.close()
    finally:
        sink.close()


def test_dead_client_is_dropped(tmp_path):
    path = tmp_path / "events.sock"
    sink = SocketSink(path)
    try:
        c = _connect(path)
        assert _wait(lambda: sink.clients == 1)
        c.close()
        sink.emit(POSE, encode(POSE))
        assert _wait(lambda: sink.clients == 0)
    finally:
        sink.close()


def test_stale_socket_file_is_replaced_live_one_refused(tmp_path):
    path = tmp_path / "events.sock"
    stale = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    stale.bind(str(path))
    stale.close()  # the file stays, nobody listens: a killed daemon's
    sink = SocketSink(path)
    try:
        with pytest.raises(FileExistsError, match="another daemon"):
            SocketSink(path)
    finally:
        sink.close()
    (tmp_path / "plain").write_text("x")
    with pytest.raises(FileExistsError, match="not a socket"):
        SocketSink(tmp_path / "plain")


def test_unknown_group_is_a_value_error(tmp_path):
    with pytest.raises(ValueError, match="no such group"):
        SocketSink(tmp_path / "s.sock", group="no-such-group-omnihelm")


class Exploding:
    name = "exploding"

    def __init__(self):
        self.closed = False

    def emit(self, event, line):
        raise OSError(28, "No space left on device")

    def close(self):
        self.closed = True


def test_bus_closes_a_failing_sink_reports_it_and_goes_on():
    out = io.StringIO()
    bad = Exploding()
    bus = EventBus([bad, StdoutSink(out, json_lines=True)])
    bus.emit(POSE)
    bus.emit(PLACE)
    lines = [json.loads(x) for x in out.getvalue().splitlines()]
    assert [e["type"] for e in lines] == ["pose", "error", "place"]
    assert lines[1]["source"] == "sink exploding" and "No space" in lines[1]["message"]
    assert bad.closed and bus.sinks[0].name == "stdout"


def test_bus_turns_an_invalid_event_into_an_error_event():
    out = io.StringIO()
    bus = EventBus([StdoutSink(out, json_lines=True)])
    bus.emit({"type": "pose", "t_ns": 5, "position": [float("nan"), 0.0, 0.0]})
    (event,) = [json.loads(x) for x in out.getvalue().splitlines()]
    assert event["type"] == "error" and event["source"] == "event pose" and event["t_ns"] == 5


def _error_lines(client, n):
    lines = _read_lines(client, n)
    assert all(x["type"] == "error" and x["source"] == "socket command" for x in lines)
    return [x["message"] for x in lines]


def test_socket_lines_go_to_the_handler_and_refusals_are_answered_to_that_client(tmp_path):
    path = tmp_path / "events.sock"
    taken = []

    def on_line(line):
        taken.append(line)
        return None if line == "repeat" else f"unknown command {line!r}"

    sink = SocketSink(path, on_line=on_line)
    try:
        sender, other = _connect(path), _connect(path)
        assert _wait(lambda: sink.clients == 2)
        sender.sendall(b"repeat\r\n\nrep")  # a blank line is skipped, a cut one waits
        sender.sendall(b"eat\nshout\n")
        assert _error_lines(sender, 1) == ["unknown command 'shout'"]
        assert taken == ["repeat", "repeat", "shout"]
        sink.emit(POSE, encode(POSE))
        assert _read_lines(other, 1) == [POSE]  # the other client got no answer of the sender's
        assert _read_lines(sender, 1) == [POSE]  # events go to every client, senders too
        sender.sendall(b"x" * 300 + b"\n" + b"\xff\xfe\n" + b"y" * 5000)
        sender.sendall(b"y\nrepeat\nlast\n")
        assert _error_lines(sender, 4)[1:] == [
            "a command line must be UTF-8 text",
            "line longer than 256 bytes: not a command",
            "unknown command 'last'",
        ]
        assert taken[-2:] == ["repeat", "last"]
        sender.close()
        other.close()
    finally:
        sink.close()


def test_a_socket_without_a_handler_answers_that_it_takes_no_commands(tmp_path):
    path = tmp_path / "events.sock"
    sink = SocketSink(path)
    try:
        client = _connect(path)
        client.sendall(b"where\n")
        (message,) = _error_lines(client, 1)
        assert "takes no commands" in message
        client.close()
    finally:
        sink.close()


def test_stdout_shows_the_wearers_commands():
    out = io.StringIO()
    sink = StdoutSink(out)
    for event in (
        {"type": "command", "t_ns": 0, "command": "where", "source": "button KEY_PLAYPAUSE (long)"},
        {"type": "command", "t_ns": 10**9, "command": "mute", "source": "socket", "error": "E: x"},
    ):
        sink.emit(event, encode(event))
    assert out.getvalue().splitlines() == [
        "   0.0 s  command: where (button KEY_PLAYPAUSE (long))",
        "   1.0 s  command: mute (socket), failed: E: x",
    ]


def test_stdout_says_what_was_said():
    sink = StdoutSink(io.StringIO())
    base = {"type": "speech", "t_ns": 0, "text": "stairs", "priority": "urgent", "id": 1}
    assert sink.format(dict(base, state="started")) == "   0.0 s  said (urgent): stairs"
    assert sink.format(dict(base, state="finished")) is None
    assert sink.format(dict(base, state="cut")) == "   0.0 s  speech cut: stairs"
