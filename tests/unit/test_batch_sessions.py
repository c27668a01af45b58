"""``omnihelm batch replay``'s SESSIONS: files, folders, lists; output names (no Dask needed)."""

from __future__ import annotations

from pathlib import Path

import pytest

from device.batch import expand_sessions, format_table, output_names


def test_files_folders_and_lists_in_order_without_duplicates(tmp_path):
    fleet = tmp_path / "fleet"
    (fleet / "helmet2").mkdir(parents=True)
    for p in (fleet / "b.mcap", fleet / "a.mcap", fleet / "helmet2" / "a.mcap"):
        p.write_bytes(b"")
    (fleet / "notes.txt").write_text("not a session")
    listing = tmp_path / "list.txt"
    listing.write_text("# the fleet\n\nfleet/b.mcap\nmissing.mcap\n")
    got = expand_sessions([str(listing), str(fleet)])
    assert got == [
        fleet / "b.mcap",
        tmp_path / "missing.mcap",  # its own row's error, the others go on
        fleet / "a.mcap",
        fleet / "helmet2" / "a.mcap",
    ]
    names = output_names(got)
    assert names[:2] == ["b", "missing"]
    assert names[2].startswith("a-") and names[3].startswith("a-") and names[2] != names[3]


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda p: p / "nothing", "no such file or folder"),
        (lambda p: p, "has no .mcap session"),
        (lambda p: _write(p / "empty.txt", "# none\n"), "no sessions in it"),
        (lambda p: _write(p / "l.txt", "other.txt\n"), "is not a .mcap session"),
    ],
)
def test_bad_sessions_are_one_line(tmp_path, make, message):
    with pytest.raises(ValueError, match=message):
        expand_sessions([str(make(tmp_path))])


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    if text.strip() == "other.txt":
        (path.parent / "other.txt").write_text("x")
    return path


def test_the_table_has_a_line_per_session_and_the_totals():
    rows = [
        {"session": "/d/a.mcap", "status": "replayed", "frames": 8, "places": 2, "layouts": 1}
        | {"dropped": 0, "ms_per_frame": 31.4, "error": ""},
        {"session": "/d/b.mcap", "status": "failed", "frames": None, "places": None}
        | {"layouts": None, "dropped": None, "ms_per_frame": None, "error": "session x: bad"},
    ]
    lines = format_table(rows).splitlines()
    assert len(lines) == 4 and "31.4" in lines[1] and lines[2].endswith("session x: bad")
    assert lines[3] == "2 sessions (1 failed, 1 replayed), 8 frames"
