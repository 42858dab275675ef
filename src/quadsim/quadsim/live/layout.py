"""The Foxglove layout shipped as ``docs/foxglove-layout.json`` (built with ``foxglove.layouts``).

    .venv/bin/python -m quadsim.live.layout > docs/foxglove-layout.json

Left, the 3D panel (fixed frame ``world``, following ``base_link``'s position, a 1 m grid on the
ground); right, four plots stacked top to bottom: x, y, z of the true position
against the reference; phi, theta, psi against the setpoint (rad); the four true rotor speeds
(rad/s); the adaptive bound estimates of both loops. ``test_live`` checks that the file is what
:func:`layout` builds and that every topic it reads is one the live view advertises.
"""

from __future__ import annotations

import json
import re
import sys
from collections.abc import Iterator
from typing import Any

from quad_common.topics import by_key, resolve
from quadsim.live.feed import ATTITUDE_TOPIC, SCENE_TOPIC, TRANSFORMS_TOPIC

__all__ = ["layout", "layout_json", "layout_topics", "panels"]

_AXES = ("x", "y", "z")
_COLOURS = ("#e6194b", "#3cb44b", "#4363d8", "#f58231")


def _name(key: str, namespace: str) -> str:
    return resolve(by_key(key).name, namespace)


def layout(namespace: str = "/quad"):
    """The layout as a ``foxglove.layouts.Layout``."""
    import foxglove.layouts as fl

    def series(path: str, label: str, colour: str, dashed: bool = False) -> fl.PlotSeries:
        return fl.PlotSeries(
            value=path,
            label=label,
            color=colour,
            enabled=True,
            timestamp_method="headerStamp",
            line_style="dashed" if dashed else "solid",
        )

    def plot(title: str, paths: list[fl.PlotSeries], unit: str) -> fl.PlotPanel:
        return fl.PlotPanel(
            title=title,
            config=fl.PlotConfig(
                paths=paths,
                show_legend=True,
                legend_display="floating",
                show_x_axis_labels=True,
                show_y_axis_labels=True,
                is_synced=True,
                x_axis_val="timestamp",
                y_axis_label=unit,
                time_window_mode="automatic",
            ),
        )

    odom = _name("gt_odom", namespace)
    ref = _name("reference", namespace)
    setpoint = _name("attitude_sp", namespace)
    rotors = _name("gt_rotors", namespace)
    pos_adapt, att_adapt = _name("pos_adapt", namespace), _name("att_adapt", namespace)
    position = plot(
        "position against the reference",
        [series(f"{odom}.pose.pose.position.{a}", a, c) for a, c in zip(_AXES, _COLOURS, strict=False)]
        + [
            series(f"{ref}.points[0].transforms[0].translation.{a}", f"{a} ref", c, dashed=True)
            for a, c in zip(_AXES, _COLOURS, strict=False)
        ],
        "m",
    )
    angles = ("phi", "theta", "psi")
    attitude = plot(
        "attitude against the setpoint",
        [
            series(f"{ATTITUDE_TOPIC}.vector.{a}", n, c)
            for a, n, c in zip(_AXES, angles, _COLOURS, strict=False)
        ]
        + [
            series(f"{setpoint}.vector.{a}", f"{n}_d", c, dashed=True)
            for a, n, c in zip(_AXES, angles, _COLOURS, strict=False)
        ],
        "rad",
    )
    speeds = plot(
        "rotor speeds",
        [series(f"{rotors}.velocity[{i}]", f"rotor {i + 1}", _COLOURS[i]) for i in range(4)],
        "rad/s",
    )
    adaptive = plot(
        "adaptive bound estimates",
        [series(f"{pos_adapt}.vector.{a}", f"theta_L {a}", c) for a, c in zip(_AXES, _COLOURS, strict=False)]
        + [
            series(f"{att_adapt}.vector.{a}", f"theta_A {a}", c, dashed=True)
            for a, c in zip(_AXES, _COLOURS, strict=False)
        ],
        "m/s^2, rad/s^2",
    )
    scene = fl.ThreeDeePanel(
        title="vehicle",
        config=fl.ThreeDeeConfig(
            fixed_frame="world",
            follow_tf="base_link",
            follow_mode="follow-position",
            camera_state=fl.ThreeDeeCameraState(distance=4.0, perspective=True, phi=60.0, theta_offset=45.0),
            topics={SCENE_TOPIC: fl.BaseRendererSceneUpdateTopicSettings(visible=True)},
            layers={
                "grid": fl.BaseRendererGridLayerSettings(
                    visible=True, frame_id="world", size=20.0, divisions=20, line_width=1.0
                )
            },
        ),
    )
    plots = fl.SplitContainer(
        direction="column",
        items=[fl.SplitItem(proportion=1, content=p) for p in (position, attitude, speeds, adaptive)],
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[fl.SplitItem(proportion=3, content=scene), fl.SplitItem(proportion=2, content=plots)],
        )
    )


def layout_json(namespace: str = "/quad") -> str:
    """The layout file's text (indented JSON, newline at the end)."""
    return json.dumps(json.loads(layout(namespace).to_json()), indent=2) + "\n"


_TOPIC_RE = re.compile(r"^(/[A-Za-z0-9_/]+?)\.")


def panels(node: Any) -> Iterator[dict[str, Any]]:
    """Every panel of a layout document (its JSON, parsed), depth first."""
    if isinstance(node, dict):
        if node.get("type") == "panel":
            yield node
        for v in node.values():
            yield from panels(v)
    elif isinstance(node, list):
        for v in node:
            yield from panels(v)


def layout_topics(namespace: str = "/quad") -> set[str]:
    """The topics the layout's panels read (what the Foxglove app subscribes to with it): the
    plots' topics, the 3D panel's scene, and the transforms it needs."""
    topics = {SCENE_TOPIC, TRANSFORMS_TOPIC}
    for panel in panels(json.loads(layout(namespace).to_json())):
        if panel["panelType"] == "Plot":
            topics |= {_TOPIC_RE.match(p["value"]).group(1) for p in panel["config"]["paths"]}
    return topics


if __name__ == "__main__":
    sys.stdout.write(layout_json())
