"""device.config's sources: where each value of the effective configuration came from (default,
file PATH, environment VAR, command line --option), the winning layer's; and [record]'s keys."""

from __future__ import annotations

from pathlib import Path

import pytest

from device.config import (
    DEFAULT_SOURCE,
    ConfigError,
    RecordConfig,
    effective_values,
    load_config,
    load_config_sources,
)

NOENV = {"OMNIHELM_CONFIG": "/nonexistent/omnihelm.toml"}


def _file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "omnihelm.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_each_value_names_the_layer_it_came_from(tmp_path):
    path = _file(
        tmp_path,
        '[devices]\ncamera = "sim:?building=2"\ngps = ""\n[record]\nkeep_days = 7\n'
        "[place.lis]\nn = 32\n",
    )
    env = {"OMNIHELM_CAMERA": "sim:?building=3", "OMNIHELM_SINKS_JSON": "true", "HOME": "/x"}
    cli = {("devices", "camera"): "sim:?building=4", ("record", "images"): None}
    config, sources = load_config_sources(cli, config_file=path, env=env)
    assert config.devices.camera == "sim:?building=4"
    assert sources["devices", "camera"] == "command line --camera"  # cli over env over file
    assert sources["devices", "gps"] == f"file {path}"
    assert sources["record", "keep_days"] == f"file {path}"
    assert sources["place.lis", "n"] == f"file {path}"
    assert sources["sinks", "json"] == "environment OMNIHELM_SINKS_JSON"
    assert ("record", "images") not in sources  # None on the command line: not given
    values = {(v["section"], v["key"]): v for v in effective_values(config, sources)}
    assert values["devices", "camera"]["value"] == '"sim:?building=4"'
    assert values["devices", "imu"]["source"] == DEFAULT_SOURCE
    assert values["record", "keep_days"]["value"] == "7.0"
    assert values["place.lis", "n"] == {
        "section": "place.lis",
        "key": "n",
        "value": "32",
        "source": f"file {path}",
    }
    # every key of every section is listed once
    assert len(values) == len(effective_values(load_config(env=NOENV), {}))


def test_the_environment_alias_and_the_system_file_are_named(tmp_path):
    system = _file(tmp_path, "[sinks]\nstdout = false\n")
    env = {"OMNIHELM_CONFIG": str(system), "OMNIHELM_IMU": ""}
    _, sources = load_config_sources(env=env)
    assert sources == {
        ("sinks", "stdout"): f"file {system}",
        ("devices", "imu"): "environment OMNIHELM_IMU",
    }


def test_record_settings_defaults_and_ranges(tmp_path):
    assert load_config(env=NOENV).record == RecordConfig(
        path=None, images=True, keep_days=30.0, max_gb=20.0, prune_interval_min=10.0
    )
    config = load_config(
        config_file=_file(tmp_path, "[record]\nimages = false\nmax_gb = 0\n"), env={}
    )
    assert (config.record.images, config.record.max_gb) == (False, 0.0)
    with pytest.raises(ConfigError, match=r"\[record\] keep_days = -1: expected"):
        load_config(config_file=_file(tmp_path, "[record]\nkeep_days = -1\n"), env={})
    with pytest.raises(ConfigError, match="environment OMNIHELM_RECORD_IMAGES"):
        load_config(env={"OMNIHELM_RECORD_IMAGES": "maybe"})
