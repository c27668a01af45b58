"""The set-up of a fresh clone: the lock files, the Makefile's choice of one, and the summary line
that counts the tests skipped for want of ``../shared``."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
ARCHS = ("x86_64", "aarch64")


def _pins(path: Path) -> dict[str, str]:
    """``name -> version`` of a lock file (names normalised as PEP 503 does)."""
    pins = {}
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, sep, version = line.partition("==")
            assert sep and version, f"{path.name}: not an exact pin: {line!r}"
            pins[re.sub(r"[-_.]+", "-", name).lower()] = version
    return pins


def _requirement_names() -> set[str]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    specs = project["dependencies"] + project["optional-dependencies"]["test"]
    return {re.sub(r"[-_.]+", "-", re.match(r"[A-Za-z0-9_.-]+", s).group()).lower() for s in specs}


@pytest.mark.parametrize("arch", ARCHS)
def test_each_architecture_has_a_lock_of_every_requirement(arch):
    pins = _pins(ROOT / "requirements" / f"lock-{arch}.txt")
    assert _requirement_names() <= set(pins)


def test_the_locks_pin_the_same_versions_on_both_architectures():
    # the helmet runs what CI tested: a package that needed another version on aarch64 would
    # show here (and be said in the lock's comment)
    assert _pins(ROOT / "requirements/lock-x86_64.txt") == _pins(
        ROOT / "requirements/lock-aarch64.txt"
    )


@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
def test_a_machine_of_another_architecture_is_told_so(tmp_path):
    # the lock's rule fails before anything is installed (the venv stamp is never reached)
    out = subprocess.run(
        [
            "make",
            "-C",
            str(ROOT),
            "ARCH=riscv64",
            "VENV=" + str(tmp_path / "venv"),
            str(tmp_path / "venv" / ".installed"),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert out.returncode == 2
    assert "no lock file requirements/lock-riscv64.txt" in out.stdout
    assert "add riscv64 to LOCK_ARCHS and run 'make lock'" in out.stdout
    assert not (tmp_path / "venv").exists()


def test_the_summary_counts_the_tests_skipped_without_shared(tmp_path):
    env = dict(os.environ, OMNIHELM_SHARED=str(tmp_path / "none"))
    test = "tests/integration/test_gps_pty.py::test_pty_closed_mid_stream_is_a_device_io_error"
    out = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", test],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert (
        f"1 test skipped without the real recordings: real data not found at {tmp_path}/none"
        in out.stdout
    )
