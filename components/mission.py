"""The mission's time origin, kept on the bus so that a restarted controller resumes it.

The controller's reference time ``t_ref`` runs with the estimates' camera times
(:mod:`components.controller.logic`), so one number places the mission on that clock: its
epoch, the camera time (ns) at which ``t_ref`` was 0. Every ``reference`` message carries it,
as ``t - t_ref`` (both shifted by the same delay compensation). :class:`EpochKeeper` listens to
the references and answers the queryable ``ddr/<robot>/reference/epoch``; a controller asks it
before its first command (:meth:`components.runtime.Context.ask`) and, when it gets an epoch,
continues the reference from the time it gives instead of from ``p_d(0)``. The launcher holds
the keeper, on both clocks: it outlives the controllers it restarts. (This project's design:
as a ROS 2 trajectory carries its start stamp, the mission carries its epoch.)
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import msgpack

from components.bus import Node
from components.contract import REFERENCE, REFERENCE_EPOCH, key


def epoch_of(reference: Mapping[str, Any]) -> int:
    """The camera time (ns) at which the reference time of ``reference`` was 0."""
    return int(reference["t"]) - round(float(reference["t_ref"]) * 1e9)


class EpochKeeper:
    """Answers ``ddr/<robot>/reference/epoch`` with the epoch of the last reference of
    ``robot`` (default the node's) heard (``{"epoch_ns": None}`` before the first)."""

    def __init__(self, node: Node, robot: str | None = None) -> None:
        self.epoch_ns: int | None = None
        robot = robot or node.robot
        node.subscribe(REFERENCE, self._on_reference, robot=robot)
        node.transport.queryable(key(robot, REFERENCE_EPOCH), self._reply)

    def _on_reference(self, msg: dict[str, Any]) -> None:
        if "t_ref" in msg:
            self.epoch_ns = epoch_of(msg)

    def _reply(self) -> bytes:
        return msgpack.packb({"epoch_ns": self.epoch_ns})
