"""The Foxglove layout of a session: ``python -m tools.foxglove_layout [--out FILE]``.

Writes ``docs/foxglove-layout.json`` (the default) with ``foxglove.layouts`` of foxglove-sdk
(the ``[live]`` extra; the recorder itself never imports it): the image with the pipeline's
lines and floor drawn over it, the 3-D view (``/tf``, the floor's ``SceneUpdate``, the pose)
following the camera in the world frame, a plot of the place's confidence and category and the
gyro, the log of place, layout and speech lines, and the health's diagnostics. The topic names
are the recorder's, so a change there shows as a diff here
(``tests/unit/test_foxglove_layout.py`` checks the file is this tool's output).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from device import recorder as rec
from hal.recording import schemas as sch

OUT = Path(__file__).resolve().parents[1] / "docs" / "foxglove-layout.json"


def layout_json() -> str:
    """The layout as indented JSON text (ends with a newline)."""
    import foxglove.layouts as fl

    image = fl.ImagePanel(
        title="camera + lines + floor",
        config=fl.ImageConfig(
            image_mode=fl.ImageModeConfig(
                image_topic=sch.TOPIC_IMAGE,
                annotations={
                    rec.TOPIC_LINES: fl.ImageAnnotationSettings(visible=True),
                    rec.TOPIC_FLOOR_IMAGE: fl.ImageAnnotationSettings(visible=True),
                },
                synchronize=True,
            )
        ),
    )
    three_d = fl.ThreeDeePanel(
        title="world: pose, floor",
        config=fl.ThreeDeeConfig(
            follow_tf=sch.FRAME_CAMERA,
            fixed_frame=sch.FRAME_WORLD,
            follow_mode="follow-position",
            topics={
                rec.TOPIC_FLOOR: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                rec.TOPIC_POSE: fl.BaseRendererPoseTopicSettings(visible=True),
            },
        ),
    )
    plot = fl.PlotPanel(
        title="place and gyro",
        config=fl.PlotConfig(
            paths=[
                fl.PlotSeries(value=f"{rec.TOPIC_PLACE}.confidence", label="place confidence"),
                fl.PlotSeries(
                    value=f"{rec.TOPIC_PLACE}.category_index",
                    label="place (0 corridor, 1 room, 2 door, 3 stairs, 4 elevator)",
                    line_interpolation="step",
                ),
                fl.PlotSeries(
                    value=f"{sch.TOPIC_IMU}.angular_velocity.z",
                    label="gyro z (rad/s)",
                    timestamp_method="headerStamp",
                ),
            ],
            show_legend=True,
            is_synced=True,
            x_axis_val="timestamp",
        ),
    )
    log = fl.LogPanel(
        title="place, layout, speech", config=fl.LogConfig(topic_to_render=rec.TOPIC_LOG)
    )
    health = fl.DiagnosticsSummaryPanel(
        title="health",
        config=fl.DiagnosticsSummaryConfig(topic_to_render=rec.TOPIC_DIAGNOSTICS),
    )
    layout = fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(
                    proportion=3,
                    content=fl.SplitContainer(
                        direction="column",
                        items=[fl.SplitItem(content=image), fl.SplitItem(content=three_d)],
                    ),
                ),
                fl.SplitItem(
                    proportion=2,
                    content=fl.SplitContainer(
                        direction="column",
                        items=[
                            fl.SplitItem(proportion=2, content=plot),
                            fl.SplitItem(proportion=2, content=log),
                            fl.SplitItem(proportion=1, content=health),
                        ],
                    ),
                ),
            ],
        )
    )
    return json.dumps(json.loads(layout.to_json()), indent=2) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n", 1)[0])
    parser.add_argument("--out", type=Path, default=OUT, help=f"layout file ({OUT.name})")
    args = parser.parse_args(argv)
    args.out.write_text(layout_json(), encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
