"""The shipped Foxglove layout (docs/foxglove-layout.json) is what quadsim.live.layout builds, and
every topic its panels read is a channel the live view advertises."""

from __future__ import annotations

import json
from pathlib import Path

from quadsim.live.feed import SCENE_TOPICS
from quadsim.live.layout import layout_json, layout_topics, panels
from quadsim.live.server import contract_channels

DOCS = Path(__file__).resolve().parents[3] / "docs"


def test_the_shipped_layout_is_the_built_one() -> None:
    assert (DOCS / "foxglove-layout.json").read_text() == layout_json(), (
        "regenerate it: .venv/bin/python -m quadsim.live.layout > docs/foxglove-layout.json"
    )


def test_every_topic_of_the_layout_is_served() -> None:
    served = {c.topic for c in contract_channels()} | set(SCENE_TOPICS)
    topics = layout_topics()
    assert topics <= served
    assert {"/quad/ground_truth/odom", "/quad/reference", "/quad/attitude_setpoint", "/foxglove/attitude",
            "/quad/ground_truth/rotor_speeds", "/quad/position_ctrl/adaptation",
            "/quad/attitude_ctrl/adaptation", "/foxglove/scene"} <= topics  # fmt: skip


def test_the_layout_has_the_3d_panel_and_four_plots() -> None:
    kinds = sorted(p["panelType"] for p in panels(json.loads(layout_json())))
    assert kinds == ["Plot", "Plot", "Plot", "Plot", "ThreeDee"]
