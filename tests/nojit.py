"""Run some of a test file's tests again with ``NUMBA_DISABLE_JIT=1``: the numba kernels as the
plain Python they are written in, so that a kernel's logic is tested apart from its compilation."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_without_jit(test_file: str, names: tuple[str, ...], timeout_s: float = 600.0) -> None:
    """Run the tests ``names`` of ``test_file`` in a fresh pytest without JIT; AssertionError
    with its output if one fails (``subprocess.TimeoutExpired`` past ``timeout_s``)."""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1", PYTHONPATH=str(ROOT))
    tests = [f"{test_file}::{name}" for name in names]
    out = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *tests],
        env=env,
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=timeout_s,
    )
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
