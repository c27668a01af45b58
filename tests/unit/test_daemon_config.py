"""device.config: layers, types, one-line errors naming the source, key and what was expected."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from device.config import SIM_DEFAULT, Config, ConfigError, load_config

ROOT = Path(__file__).resolve().parents[2]


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "omnihelm.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_defaults_are_the_simulated_helmet():
    config = load_config(env={"OMNIHELM_CONFIG": "/nonexistent/omnihelm.toml"})
    assert config == Config()
    assert config.devices.camera == SIM_DEFAULT
    assert config.sinks.socket is None and config.record.path is None


def test_layers_cli_over_env_over_file_over_defaults(tmp_path):
    path = _write(
        tmp_path,
        '[devices]\ncamera = "file:///a.mcap"\nimu = "file:///b.csv"\n'
        '[sinks]\nsocket_mode = "0640"\nsocket = "/run/x.sock"\n[daemon]\nhealth_interval_s = 2\n',
    )
    env = {
        "OMNIHELM_IMU": "i2c:///dev/i2c-1",
        "OMNIHELM_DAEMON_HEALTH_INTERVAL_S": "3.5",
        "OMNIHELM_SHARED": "/elsewhere",
        "HOME": "/root",
    }
    config = load_config(
        {("devices", "camera"): "sim:?building=2", ("devices", "gps"): None},
        config_file=path,
        env=env,
    )
    assert config.devices.camera == "sim:?building=2"  # cli over file
    assert config.devices.imu == "i2c:///dev/i2c-1"  # env (short alias) over file
    assert config.devices.gps == SIM_DEFAULT  # None on the command line = not given
    assert config.daemon.health_interval_s == 3.5  # env over file
    assert config.sinks.socket == Path("/run/x.sock")
    assert config.sinks.socket_mode == 0o640


def test_system_file_is_read_when_no_config_is_given(tmp_path):
    path = _write(tmp_path, "[pipeline]\ncamera_height = 1.6\n")
    config = load_config(env={"OMNIHELM_CONFIG": str(path)})
    assert config.pipeline.camera_height == 1.6


def test_empty_uri_means_no_sensor():
    config = load_config({("devices", "gps"): ""}, env={"OMNIHELM_CONFIG": "/nonexistent"})
    assert config.devices.gps is None


def test_objects_are_frozen():
    config = load_config(env={"OMNIHELM_CONFIG": "/nonexistent"})
    with pytest.raises(AttributeError):
        config.daemon.queue_size = 9  # type: ignore[misc]


@pytest.mark.parametrize(
    "text, expected",
    [
        (
            "[daemon]\nhealth_interval_s = -1\n",
            "[daemon] health_interval_s = -1: expected a positive number",
        ),
        ('[sinks]\nsocket_mode = "rw-"\n', "[sinks] socket_mode = 'rw-': expected permission bits"),
        ("[sinks]\nstdout = 3\n", "[sinks] stdout = 3: expected true or false"),
        (
            "[pipeline]\ncamera_height = 12.0\n",
            "camera_height = 12.0: expected a number from 0.3 to 3 m",
        ),
        ("[daemon]\nqueue_sise = 3\n", "[daemon] unknown key 'queue_sise'; expected one of"),
        ("[demon]\nx = 1\n", "unknown section [demon]"),
        ("[daemon\n", "not valid TOML"),
        (
            "[supervisor]\nbackoff_max_s = 0.1\n",
            "backoff_max_s = 0.1: expected >= backoff_initial_s",
        ),
    ],
)
def test_bad_file_values_name_file_key_and_expectation(tmp_path, text, expected):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as exc:
        load_config(config_file=path, env={})
    message = str(exc.value)
    assert "\n" not in message
    assert expected in message
    if "backoff" not in expected:
        assert str(path) in message


def test_bad_env_value_names_the_variable():
    with pytest.raises(
        ConfigError,
        match=r"environment OMNIHELM_DAEMON_QUEUE_SIZE: \[daemon\] "
        r"queue_size = 'many': expected a positive integer",
    ):
        load_config(env={"OMNIHELM_DAEMON_QUEUE_SIZE": "many", "OMNIHELM_CONFIG": "/nonexistent"})


def test_bad_cli_value_names_the_option():
    with pytest.raises(ConfigError, match=r"--max-frames: \[daemon\] max_frames = '0': expected"):
        load_config({("daemon", "max_frames"): "0"}, env={"OMNIHELM_CONFIG": "/nonexistent"})


def test_missing_config_file_is_an_error(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_config(config_file=tmp_path / "absent.toml", env={})


def test_bad_config_is_exit_2_with_one_line_and_no_traceback(tmp_path):
    path = _write(tmp_path, '[sinks]\nsocket_mode = "999"\n')
    proc = subprocess.run(
        [sys.executable, "-m", "device", "run", "--config", str(path)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert str(path) in lines[0] and "socket_mode" in lines[0] and "expected" in lines[0]
    assert "Traceback" not in proc.stderr
