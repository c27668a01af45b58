"""device.notify against a real AF_UNIX datagram socket (path and abstract addresses)."""

from __future__ import annotations

import os
import socket

import pytest

from device.notify import Notifier


@pytest.fixture
def manager(tmp_path):
    """A datagram socket listening where systemd's would."""
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    path = tmp_path / "notify.sock"
    sock.bind(str(path))
    sock.settimeout(2.0)
    yield sock, str(path)
    sock.close()


def _recv(sock) -> dict[str, str]:
    data = sock.recv(4096).decode()
    return dict(line.split("=", 1) for line in data.split("\n"))


def test_ready_watchdog_status_stopping_reach_the_socket(manager):
    sock, path = manager
    notifier = Notifier({"NOTIFY_SOCKET": path})
    assert notifier.enabled
    assert notifier.ready("kernels loaded, sensors open")
    assert _recv(sock) == {"READY": "1", "STATUS": "kernels loaded, sensors open"}
    assert notifier.watchdog()
    assert _recv(sock) == {"WATCHDOG": "1"}
    notifier.status("12.0 frames/s\nsecond line")
    assert _recv(sock) == {"STATUS": "12.0 frames/s second line"}
    notifier.stopping()
    assert _recv(sock) == {"STOPPING": "1"}
    notifier.close()


def test_abstract_address():
    name = f"omnihelm-test-{os.getpid()}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind("\0" + name)
    sock.settimeout(2.0)
    try:
        Notifier({"NOTIFY_SOCKET": "@" + name}).ready()
        assert _recv(sock) == {"READY": "1"}
    finally:
        sock.close()


def test_without_a_manager_everything_is_a_no_op():
    notifier = Notifier({})
    assert not notifier.enabled
    assert notifier.ready() is False and notifier.watchdog() is False


def test_a_gone_manager_does_not_raise(tmp_path, caplog):
    notifier = Notifier({"NOTIFY_SOCKET": str(tmp_path / "gone.sock")})
    assert notifier.watchdog() is False
    assert notifier.watchdog() is False
    assert sum("sd_notify" in r.message for r in caplog.records) == 1  # said once


def test_watchdog_interval_only_for_this_process():
    mine = Notifier({"WATCHDOG_USEC": "10000000", "WATCHDOG_PID": str(os.getpid())})
    assert mine.watchdog_s == 10.0
    assert Notifier({"WATCHDOG_USEC": "10000000"}).watchdog_s == 10.0
    assert Notifier({"WATCHDOG_USEC": "10000000", "WATCHDOG_PID": "1"}).watchdog_s is None
