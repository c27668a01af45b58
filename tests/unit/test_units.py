"""systemd/check-units: the shipped units and the live view's drop-in (no IP unless it is on)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

SYSTEMD = Path(__file__).resolve().parents[2] / "systemd"

pytestmark = pytest.mark.skipif(
    shutil.which("systemd-analyze") is None, reason="needs systemd-analyze (Debian's systemd)"
)


def _check(folder: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        ["bash", str(folder / "check-units")], capture_output=True, text=True, timeout=300
    )


def test_the_shipped_units_pass_with_the_live_drop_in():
    proc = _check(SYSTEMD)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "+ live.conf (AF_INET, loopback only): verify ok" in proc.stdout


@pytest.mark.parametrize(
    ("file", "old", "new", "says"),
    [
        (
            "omnihelm.service",
            "RestrictAddressFamilies=AF_UNIX AF_NETLINK",
            "RestrictAddressFamilies=AF_UNIX AF_NETLINK AF_INET",
            "without AF_INET",
        ),
        ("omnihelm.service", "IPAddressDeny=any", "IPAddressDeny=", "no IPAddressDeny=any"),
        (
            "omnihelm.service.d/live.conf",
            "IPAddressAllow=localhost",
            "IPAddressAllow=any",
            "IPAddressAllow=localhost and nothing wider",
        ),
        (
            "omnihelm.service.d/live.conf",
            "OMNIHELM_LIVE_LISTEN=127.0.0.1:8765",
            "OMNIHELM_LIVE_LISTEN=0.0.0.0:8765",
            "OMNIHELM_LIVE_LISTEN=127.0.0.1:PORT",
        ),
    ],
)
def test_check_units_refuses_ip_in_the_unit_or_a_wider_drop_in(tmp_path, file, old, new, says):
    folder = tmp_path / "systemd"
    shutil.copytree(SYSTEMD, folder)
    path = folder / file
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new))
    proc = _check(folder)
    assert proc.returncode == 1 and says in proc.stdout, proc.stdout + proc.stderr
