"""The bus contract (components/contract.py): registry, schemas, key layout, one copy only."""

from __future__ import annotations

import ast
import sys
from collections import defaultdict
from pathlib import Path

import pytest
from support import REPO

from components import contract
from components.core import laws, messages, trajectories
from components.core.tracking import TrackingController

SCANNED = ("components", "firmware_sim", "deploy", "bench")
CONTRACT = "components/contract.py"


def test_contract_is_pure():
    tree = ast.parse((REPO / CONTRACT).read_text(encoding="utf-8"))
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            imported.add((node.module or "").split(".")[0])
    assert imported <= set(sys.stdlib_module_names) | {"__future__"}, imported


def test_law_registry_agrees_with_the_law_classes():
    assert laws.LAW_NAMES == contract.LAW_NAMES
    assert set(laws._LAWS) == set(contract.LAWS)
    circle = trajectories.make_trajectory("circle")
    for name, entry in contract.LAWS.items():
        assert entry.name == name
        assert entry.relative_degree in (1, 2)
        assert entry.command in contract.COMMAND_KINDS
        law = laws.make_law(name)
        assert law.name == name
        assert law.relative_degree == entry.relative_degree, name
        assert TrackingController(law, circle).kind == entry.command, name


def test_relative_degree_decides_the_command_kind():
    for entry in contract.LAWS.values():
        assert entry.command == ("velocity" if entry.relative_degree == 1 else "voltage")


def test_trajectory_names_agree_with_the_factories():
    assert trajectories.TRAJECTORY_NAMES == contract.TRAJECTORY_NAMES
    assert set(trajectories._FACTORIES) == set(contract.TRAJECTORY_NAMES)


def test_every_topic_has_a_schema():
    assert set(contract.SCHEMAS) == (
        set(contract.TOPICS) | set(contract.COMMAND_TOPICS) | set(contract.FLEET_TOPICS)
    )
    assert not set(contract.TOPICS) & set(contract.COMMAND_TOPICS)
    assert not set(contract.FLEET_TOPICS) & (set(contract.TOPICS) | set(contract.COMMAND_TOPICS))
    assert len(set(contract.TOPICS)) == len(contract.TOPICS)
    assert messages.SCHEMAS is contract.SCHEMAS
    assert messages.Field is contract.Field
    kinds = {f.name: f for f in contract.SCHEMAS[contract.CMD_WHEELS]}["kind"].choices
    assert kinds == contract.COMMAND_KINDS


@pytest.mark.parametrize("topic", contract.TOPICS)
@pytest.mark.parametrize("robot", ["ddr1", "r-2"])
def test_key_layout_round_trips(robot, topic):
    k = contract.key(robot, topic)
    assert k == f"ddr/{robot}/{topic}"
    assert contract.topic_of(k, robot) == topic
    assert contract.topic_of(k, robot + "x") is None
    assert contract.parse_key(k) == (robot, topic)


def test_alive_status_and_wildcard_keys():
    assert contract.alive_key("ddr1", "gateway") == "ddr/ddr1/alive/gateway"
    assert contract.status_key("ddr1", "gateway") == "ddr/ddr1/gateway/status"
    assert contract.robot_keys("ddr1") == "ddr/ddr1/**"
    assert contract.topic_of(contract.status_key("ddr1", "gateway"), "ddr1") == "gateway/status"
    for bad in ("ddr/ddr1", "ros/ddr1/estimate", "ddr//estimate", "ddr/ddr1/"):
        assert contract.parse_key(bad) is None, bad


def _python_files():
    for top in SCANNED:
        for path in sorted((REPO / top).rglob("*.py")):
            rel = path.relative_to(REPO).as_posix()
            if rel != CONTRACT and not any(p.startswith(".") for p in path.parts):
                yield rel, path


def _literals(path: Path) -> list[tuple[int, str]]:
    """(line, text) of every string constant and f-string head in ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            out.append((node.lineno, node.value))
        elif isinstance(node, ast.JoinedStr) and node.values:
            head = node.values[0]
            if isinstance(head, ast.Constant) and isinstance(head.value, str):
                out.append((node.lineno, head.value))
    return out


def test_topic_names_and_keys_are_written_only_in_the_contract():
    topics = set(contract.TOPICS)
    where: dict[str, set[str]] = defaultdict(set)
    keys = []
    for rel, path in _python_files():
        for line, text in _literals(path):
            if text in topics:
                where[text].add(rel)
            if text.startswith(f"{contract.ROOT}/") and " " not in text:
                keys.append(f"{rel}:{line}: {text!r}")
    copies = {t: sorted(files) for t, files in where.items()}
    assert not copies, f"topic names written out of components/contract.py: {copies}"
    assert not keys, "keys built by hand instead of with components.contract: " + ", ".join(keys)
