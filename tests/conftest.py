"""Fixtures shared by the whole suite."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("OMNIHELM_SHARED", ROOT.parent / "shared"))
SHARED_DATA = SHARED / "data"
#: the start of the skip reason of a test that needs ../shared (counted in the summary)
NO_SHARED = "real data not found at"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` (real recordings); tests that need it are skipped if it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"{NO_SHARED} {SHARED_DATA}")
    return SHARED_DATA


def shared_skip_line(skipped) -> str | None:
    """The summary line of the skip reports in ``skipped`` that lacked ``../shared``, or None."""
    n = sum(1 for rep in skipped if NO_SHARED in str(getattr(rep, "longrepr", "")))
    if not n:
        return None
    return (
        f"{n} test{'' if n == 1 else 's'} skipped without the real recordings: "
        f"{NO_SHARED} {SHARED_DATA} (put shared/ beside the clone as CI has it, or set "
        "OMNIHELM_SHARED)"
    )


def pytest_terminal_summary(terminalreporter):
    line = shared_skip_line(terminalreporter.stats.get("skipped", []))
    if line:
        terminalreporter.write_line(line, yellow=True, bold=True)


def pytest_collection_modifyitems(config, items):
    if os.environ.get("OMNIHELM_HW") == "1":
        return
    skip = pytest.mark.skip(reason="needs real hardware: set OMNIHELM_HW=1")
    for item in items:
        if "hardware" in item.keywords:
            item.add_marker(skip)
