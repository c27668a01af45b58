"""The wearer's commands under the running daemon: a button (a file of kernel events, read by the
real parser in its own thread) and a socket client, both reaching the announcer in the loop."""

from __future__ import annotations

import json
import socket
import threading

from device.daemon import FRAME, StageSlot
from device.runtime import run
from hal.input.codes import EV_KEY, EV_SYN, KEYS, SYN_REPORT
from hal.input.evdev import pack_event
from tests.integration.test_daemon_run import ListSink, MeanStage, _config
from tests.unit.test_wearer_input import FakeAnnouncer

LIVE = "sim:?building=1&walk=route&frames=300&fps=10&size=160x120&rate=1"


def test_button_and_socket_commands_reach_the_announcer_under_the_daemon(tmp_path):
    button = tmp_path / "button.events"
    up = KEYS["KEY_VOLUMEUP"]
    button.write_bytes(
        b"".join(
            pack_event(t, c, v, ns)
            for t, c, v, ns in (
                (EV_KEY, up, 1, 10**9),
                (EV_SYN, SYN_REPORT, 0, 10**9),
                (EV_KEY, up, 0, 11 * 10**8),
                (EV_SYN, SYN_REPORT, 0, 11 * 10**8),
            )
        )
    )
    path = tmp_path / "events.sock"
    stop = threading.Event()
    client = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    commands = []

    def on_event(event):
        if event["type"] == "pose" and event["seq"] == 1:
            client.connect(str(path))
            client.sendall(b"where\nshout\n")
        if event["type"] == "command":
            commands.append(event)
            if len(commands) == 2:
                stop.set()

    fake = FakeAnnouncer()
    session = run(
        _config(
            devices__camera=LIVE,
            devices__imu="",
            devices__gps="",
            sinks__socket=str(path),
            input__device=str(button),
        ),
        stop=stop,
        extra_sinks=[ListSink(on_event)],
        slots=[StageSlot("odometry", MeanStage(), FRAME)],
        controls=fake,
    )
    try:
        client.settimeout(5.0)
        answers = b""
        while b'"socket command"' not in answers:
            chunk = client.recv(65536)
            assert chunk
            answers += chunk
    finally:
        client.close()
    assert session.stats.reason == "stopped by a signal"
    assert sorted(fake.calls) == [("volume", 1), ("where_am_i",)]
    assert sorted(e["source"] for e in commands) == ["button KEY_VOLUMEUP", "socket"]
    (refusal,) = [json.loads(x) for x in answers.splitlines() if b'"socket command"' in x]
    assert refusal["message"].startswith("unknown command 'shout'")
