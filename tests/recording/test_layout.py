"""The shipped Foxglove layout names only channels the recorder and the bridge serve, plots
only fields their schemas have, and titles every panel for both apps."""

from __future__ import annotations

import json
import re
from pathlib import Path

from components import contract
from components.recording.channels import FOLLOW, channel_defs

LAYOUT = Path(__file__).resolve().parents[2] / "deploy" / "foxglove" / "ddr-smc.json"


def test_layout_topics_and_plotted_fields_exist():
    layout = json.loads(LAYOUT.read_text())
    channels = {contract.key(contract.DEFAULT_ROBOT, cd.topic): cd for cd in channel_defs()}
    panels = layout["configById"]
    three = panels["3D!ddr"]
    assert set(three["topics"]) <= set(channels)
    # the camera follows the robot's world-aligned frame, turning with the world
    assert (three["followTf"], three["followMode"]) == (f"ddr1/{FOLLOW}", "follow-pose")
    plotted = [p["value"] for k, v in panels.items() if k.startswith("Plot!") for p in v["paths"]]
    assert len(plotted) >= 9
    for path in plotted:
        topic, field = re.fullmatch(r"([a-z0-9_/]+)\.([a-z_0-9]+)(\[\d\])?", path).groups()[:2]
        assert field in channels[topic].schema["properties"], path
    for key in ("cmd/wheels.e1", "cmd/wheels.e2", "cmd/wheels.right", "view/latency.latency_ms"):
        assert any(p.startswith(contract.key(contract.DEFAULT_ROBOT, key)) for p in plotted), key
    # the 200 Hz truth is plotted only through its 25 Hz view
    assert not any(p.startswith(contract.key("ddr1", contract.TRUTH)) for p in plotted)


def test_every_panel_has_a_title_both_apps_read_and_plots_have_ranges():
    panels = json.loads(LAYOUT.read_text())["configById"]
    for pid, cfg in panels.items():
        # Foxglove reads foxglovePanelTitle, Lichtblick lichtblickPanelTitle
        assert cfg["foxglovePanelTitle"] == cfg["lichtblickPanelTitle"] != "", pid
        if pid.startswith("Plot!"):
            assert cfg["minYValue"] < cfg["maxYValue"], pid
            assert cfg["showPlotValuesInLegend"] is True, pid


FLEET_LAYOUT = LAYOUT.with_name("ddr-smc-fleet.json")


def test_the_fleet_layout_is_the_generators_and_names_every_robots_channels():
    from components.recording.layout import fleet_layout

    shipped = json.loads(FLEET_LAYOUT.read_text())
    assert shipped == fleet_layout(6)  # python -m components.recording.layout --robots 6
    ids = contract.fleet_robot_ids(6)
    channels = {contract.key(r, cd.topic): cd for r in ids for cd in channel_defs()}
    graph = contract.key(contract.FLEET, contract.VIEW_GRAPH)  # the fleet's own view
    panels = shipped["configById"]
    three = panels["3D!fleet"]
    assert set(three["topics"]) <= {*channels, graph} and three["topics"][graph]["visible"]
    for rid in ids:  # every body and its paths drawn, no robot followed
        assert three["topics"][contract.key(rid, contract.VIEW_SCENE)]["visible"] is True
    assert three["followMode"] == "follow-none"
    for path in (p["value"] for p in panels["Plot!formation"]["paths"]):
        topic, field = re.fullmatch(r"([a-z0-9_/]+)\.([a-z_0-9]+)(\[\d\])?", path).groups()[:2]
        assert field in channels[topic].schema["properties"], path
    for pid, cfg in panels.items():
        assert cfg["foxglovePanelTitle"] == cfg["lichtblickPanelTitle"] != "", pid
