"""The Foxglove / Lichtblick layout of a fleet's run: every robot's body and paths in one 3D
view over the arena, the formation graph, and each robot's share of the formation error.

``python -m components.recording.layout --robots N > layout.json`` writes it for N robots
(``r01``..``rNN``, :func:`components.contract.fleet_robot_ids`); the shipped
``deploy/foxglove/ddr-smc-fleet.json`` is the six-robot one (``tests/recording/test_layout.py``
keeps it equal to this output). The 3D view looks down on the whole 6.4 x 4 m arena from a
fixed camera (no robot to follow), each robot's ``view/scene`` (its body, reference and paths,
to scale) and truth pose on, and the formation graph's edges (``ddr/fleet/view/graph``). The
plot draws each controller's ``e1``: in formation mode, its error e_i over the graph divided
by its weight (``docs/DESIGN.md`` section 10).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

from components import contract

#: One colour per robot, cycled (this project's choice; readable on the dark background).
COLOURS = ("#4080ff", "#ff9900", "#40c040", "#e04040", "#c060ff", "#40d0d0", "#e0e040")


def fleet_layout(n: int) -> dict[str, Any]:
    """The layout for ``n`` robots."""
    ids = contract.fleet_robot_ids(n)
    topics: dict[str, Any] = {}
    transforms: dict[str, Any] = {}
    paths = []
    for i, rid in enumerate(ids):
        colour = COLOURS[i % len(COLOURS)]
        topics[contract.key(rid, contract.VIEW_SCENE)] = {"visible": True}
        topics[contract.key(rid, contract.VIEW_TRUTH_POSE)] = {
            "visible": True,
            "type": "arrow",
            "color": f"{colour}ff",
            "arrowScale": [0.12, 0.02, 0.02],
        }
        for frame in ("follow", "truth", "estimated"):
            transforms[f"frame:{rid}/{frame}"] = {"visible": False}
        for axis, name in ((0, "x"), (1, "y")):
            paths.append(
                {
                    "value": f"{contract.key(rid, contract.CMD_WHEELS)}.e1[{axis}]",
                    "enabled": True,
                    "timestampMethod": "receiveTime",
                    "label": f"{rid} e {name}",
                    "color": colour,
                }
            )
    topics[contract.key(contract.FLEET, contract.VIEW_GRAPH)] = {"visible": True}
    title = f"Fleet of {n}: every body, its reference and paths, the graph (arena 6.4 x 4 m)"
    three = {
        "foxglovePanelTitle": title,
        "lichtblickPanelTitle": title,
        "followTf": "world",
        "followMode": "follow-none",
        "scene": {
            "enableStats": False,
            "backgroundColor": "#202020",
            "labelScaleFactor": 1,
            "transforms": {"showLabel": False, "axisScale": 0.5, "lineWidth": 0},
        },
        "cameraState": {
            "distance": 7.5,
            "perspective": False,
            "phi": 0,
            "thetaOffset": 0,
            "target": [0, 0, 0],
            "targetOffset": [0, 0, 0],
            "targetOrientation": [0, 0, 0, 1],
            "fovy": 45,
            "near": 0.01,
            "far": 1000,
        },
        "transforms": transforms,
        "topics": topics,
        "layers": {
            "grid": {
                "visible": True,
                "layerId": "foxglove.Grid",
                "frameId": "world",
                "size": 7,
                "divisions": 14,
                "lineWidth": 1,
                "color": "#248eff40",
                "position": [0, 0, -0.01],
                "rotation": [0, 0, 0],
                "order": 1,
            }
        },
        "imageMode": {},
    }
    plot_title = "Each controller's formation error e_i / weight (m)"
    plot = {
        "foxglovePanelTitle": plot_title,
        "lichtblickPanelTitle": plot_title,
        "paths": paths,
        "minYValue": -0.1,
        "maxYValue": 0.1,
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "showLegend": True,
        "legendDisplay": "floating",
        "showPlotValuesInLegend": True,
        "isSynced": True,
        "xAxisVal": "timestamp",
        "sidebarDimension": 240,
    }
    return {
        "configById": {"3D!fleet": three, "Plot!formation": plot},
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": {
            "direction": "row",
            "first": "3D!fleet",
            "second": "Plot!formation",
            "splitPercentage": 65,
        },
    }


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m components.recording.layout", description=__doc__.splitlines()[0]
    )
    p.add_argument("--robots", type=int, default=6, help="robots in the fleet (default 6)")
    args = p.parse_args(argv)
    if args.robots < 1:
        p.error(f"--robots must be >= 1, got {args.robots}")
    json.dump(fleet_layout(args.robots), sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
