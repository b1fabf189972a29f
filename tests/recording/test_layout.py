"""The shipped Foxglove layout names only channels the recorder and the bridge serve, and plots
only fields their schemas have."""

from __future__ import annotations

import json
import re
from pathlib import Path

from components import contract
from components.recording.channels import channel_defs

LAYOUT = Path(__file__).resolve().parents[2] / "deploy" / "foxglove" / "ddr-smc.json"


def test_layout_topics_and_plotted_fields_exist():
    layout = json.loads(LAYOUT.read_text())
    channels = {contract.key(contract.DEFAULT_ROBOT, cd.topic): cd for cd in channel_defs()}
    panels = layout["configById"]
    three = panels["3D!ddr"]
    assert set(three["topics"]) <= set(channels)
    assert three["followTf"] == "world"
    plotted = [p["value"] for k, v in panels.items() if k.startswith("Plot!") for p in v["paths"]]
    assert len(plotted) >= 7
    for path in plotted:
        topic, field = re.fullmatch(r"([a-z0-9_/]+)\.([a-z_0-9]+)(\[\d\])?", path).groups()[:2]
        assert field in channels[topic].schema["properties"], path
    for key in ("cmd/wheels.e1", "cmd/wheels.e2", "cmd/wheels.right", "view/latency.latency_ms"):
        assert any(p.startswith(contract.key(contract.DEFAULT_ROBOT, key)) for p in plotted), key
