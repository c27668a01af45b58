"""docs/foxglove-layout.json is tools/foxglove_layout.py's output, names only recorded topics,
and the recorder draws in Foxglove without importing foxglove-sdk."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from device import recorder as rec
from hal.recording import schemas as sch
from tools import foxglove_layout


def _panels(node):
    content = node.get("content", node)
    if content.get("type") == "panel":
        yield content
    for item in content.get("items", []):
        yield from _panels(item)


def test_the_layout_file_is_the_tool_s_output():
    pytest.importorskip("foxglove.layouts")
    assert foxglove_layout.OUT.read_text(encoding="utf-8") == foxglove_layout.layout_json(), (
        "docs/foxglove-layout.json is stale: run python -m tools.foxglove_layout"
    )


def test_the_layout_shows_image_3d_plot_and_log_of_recorded_topics():
    layout = json.loads(foxglove_layout.OUT.read_text(encoding="utf-8"))
    panels = {p["panelType"]: p["config"] for p in _panels(layout)}
    assert {"Image", "ThreeDee", "Plot", "Log", "DiagnosticsSummary"} <= set(panels)
    recorded = {v for k, v in vars(rec).items() if k.startswith("TOPIC_")}
    recorded |= {v for k, v in vars(sch).items() if k.startswith("TOPIC_")}
    image = panels["Image"]["imageMode"]
    assert image["imageTopic"] == sch.TOPIC_IMAGE and set(image["annotations"]) <= recorded
    assert set(panels["ThreeDee"]["topics"]) <= recorded
    for series in panels["Plot"]["paths"]:
        assert series["value"].split(".")[0] in recorded
    assert panels["Log"]["topicToRender"] == rec.TOPIC_LOG
    assert panels["DiagnosticsSummary"]["topicToRender"] == rec.TOPIC_DIAGNOSTICS


def test_the_recorder_does_not_import_foxglove_sdk():
    code = (
        "import sys, device.recorder, device.runtime, hal.recording; "
        "bad = sorted(m for m in sys.modules if m.split('.')[0] == 'foxglove'); "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
