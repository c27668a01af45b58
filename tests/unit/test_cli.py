"""The command line as a whole: every subcommand has --help in plain text, --help and --version
import no command module, and importing hal pulls in no SDK."""

from __future__ import annotations

import argparse
import importlib.metadata
import pkgutil
import re
import subprocess
import sys

import pytest

import device.commands
from device.cli import build_parser, main, plain
from device.commands import COMMANDS

#: what must not be imported to print the top-level help: the heavy modules of the commands
HEAVY = ("numpy", "numba", "cv2", "scipy", "matplotlib", "depthai", "mcap", "pipeline", "sim")


def _subcommands() -> list[str]:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    return sorted(sub.choices)


def _parsers(parser: argparse.ArgumentParser):
    """``parser`` and every parser below it (``calib show``, ``eval place``)."""
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                yield from _parsers(child)


def test_every_command_module_has_a_row_in_the_table_and_back():
    modules = {
        m.name.replace("_", "-")
        for m in pkgutil.iter_modules(device.commands.__path__)
        if not m.name.startswith("_")
    }
    assert modules == set(COMMANDS)


@pytest.mark.parametrize("argv", [["--help"], ["--version"]])
def test_help_and_version_import_no_command_module(argv):
    code = (
        "import sys\n"
        "from device.cli import main\n"
        "try:\n"
        f"    main({argv!r})\n"
        "except SystemExit as exc:\n"
        "    assert exc.code == 0, exc.code\n"
        f"heavy = {HEAVY!r}\n"
        "loaded = sorted(m for m in sys.modules if m.split('.')[0] in heavy\n"
        "                or m.startswith('device.commands.'))\n"
        "print('LOADED', ','.join(loaded))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.splitlines()[-1] == "LOADED ", out.stdout
    assert out.stdout.startswith("usage: omnihelm" if argv == ["--help"] else "omnihelm ")


def test_version_is_the_package_metadata(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out == f"omnihelm {importlib.metadata.version('omnihelm')}\n"


def test_top_level_help_lists_every_command_with_its_help(capsys):
    with pytest.raises(SystemExit):
        main(["-v", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    for name, text in COMMANDS.items():
        assert f"{name} {' '.join(text.split())}" in out


def test_plain_drops_the_docstrings_rest():
    assert plain("``omnihelm run``, :func:`f` and :mod:`~a.b`; e.g.::") == (
        "omnihelm run, f and a.b; e.g.:"
    )


def test_the_issue_commands_are_all_there():
    expected = {"calib", "sim", "probe", "record", "gps", "imu"}
    assert expected <= set(_subcommands())


@pytest.mark.parametrize("name", _subcommands())
def test_every_subcommand_has_help(name, capsys):
    with pytest.raises(SystemExit) as exc:
        main([name, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: omnihelm " + name)
    # and so have the subcommands below it, all in plain text (no reST of the docstrings)
    for parser in _parsers(build_parser(name)):
        text = parser.format_help()
        assert not re.search(r"``|::$|:[a-z]+:`", text, re.MULTILINE), (parser.prog, text)


def test_unknown_subcommand_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["no-such-command"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def test_importing_hal_loads_no_vendor_sdk():
    code = (
        "import sys, hal, hal.camera, hal.imu, hal.gps, hal.types, hal.errors, hal.uri\n"
        "loaded = [m for m in ('depthai', 'smbus2', 'serial', 'mcap') if m in sys.modules]\n"
        "print(','.join(loaded))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def _gga(second: int) -> str:
    body = f"GPGGA,{12 + second // 3600:02d}{second // 60 % 60:02d}{second % 60:02d},4807.038,N,"
    body += "01131.000,E,1,08,0.9,545.4,M,46.9,M,,"
    cs = 0
    for ch in body.encode():
        cs ^= ch
    return f"${body}*{cs:02X}\r\n"


def test_a_closed_pipe_is_not_an_error(tmp_path):
    # 2000 epochs (one GGA per second): about 300 KB of JSON lines, far more than a pipe buffers
    # (64 KB), so the writer is still writing when `head` exits and must meet EPIPE
    log = tmp_path / "log.nmea"
    log.write_text("".join(_gga(s) for s in range(2000)))
    code = (
        "import sys\n"
        "from device.cli import main\n"
        f"sys.exit(main(['gps', '--source', 'file://{log}?rate=0', '--json']))\n"
    )
    proc = subprocess.run(
        f'set -o pipefail; {sys.executable} -c "{code}" | head -n 1',
        shell=True,
        capture_output=True,
        text=True,
        check=False,
        executable="/bin/bash",
    )
    assert proc.stdout.count("\n") == 1 and '"lat": 48.1173' in proc.stdout
    assert "Broken pipe" not in proc.stderr and "Traceback" not in proc.stderr
    assert proc.returncode == 0, proc.stderr  # pipefail: the omnihelm side exited 0 too
