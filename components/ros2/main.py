"""``ddr-ros2``: the robot on a ROS 2 graph through rmw_zenoh (odom, tf, reference, errors out;
cmd_vel, goals, plans in), with no ROS installed.

It joins our bus as the component ``ros2`` and the ROS graph as the node
``/<robot>/ddr_bridge``, through one zenoh client session to the ROS side's router
(``--ros-connect``, ``rmw_zenohd``'s default ``tcp/127.0.0.1:7447``). Topics, frames and
types: :mod:`components.ros2.bridge`; the wire format: :mod:`components.ros2.rmw`.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Sequence

from components import bus
from components.ros2.bridge import BridgeConfig, Ros2Bridge
from components.runtime import Spec
from components.settings import Shell
from components.shell import component_spec, shell_main

COMPONENT = "ros2"

SHELL = Shell("ddr-ros2", __doc__.splitlines()[0], BridgeConfig, COMPONENT)


def make_bridge(config: BridgeConfig) -> Ros2Bridge:
    from components.ros2.bag import BagWriter
    from components.ros2.graph import RosGraph

    def open_graph(c: BridgeConfig) -> RosGraph:
        return RosGraph(c.ros_connect, c.namespace, "ddr_bridge", c.distro, c.domain)

    def open_bag() -> BagWriter:
        return BagWriter(config.record_ros2, config.distro)

    return Ros2Bridge(config, open_graph, open_bag if config.record_ros2 else None)


def build(argv: Sequence[str] | None) -> Spec:
    def make(config: BridgeConfig) -> Ros2Bridge:
        return make_bridge(dataclasses.replace(config, robot=robot))

    robot = bus.BusOptions.from_args(SHELL.parse(argv)).robot
    return component_spec(argv, SHELL, make)


def main(argv: Sequence[str] | None = None) -> int:
    return shell_main("ddr-ros2", argv, build)


if __name__ == "__main__":
    sys.exit(main())
