"""``ddr-ros2``: the robot on a ROS 2 graph through rmw_zenoh (odom, tf, reference, errors out;
cmd_vel, goals, plans in), with no ROS installed.

It joins our bus as the component ``ros2`` and the ROS graph as the node
``/<robot>/ddr_bridge``, through one zenoh client session to the ROS side's router
(``--ros-connect``, ``rmw_zenohd``'s default ``tcp/127.0.0.1:7447``). Topics, frames and
types: :mod:`components.ros2.bridge`; the wire format: :mod:`components.ros2.rmw`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from components import bus
from components.ros2 import rmw
from components.ros2.bridge import BridgeConfig, Ros2Bridge
from components.runtime import Spec
from components.shell import ConfigError, component_spec, load_table, shell_main
from components.shell import build as build_config

COMPONENT = "ros2"


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="ddr-ros2", description=__doc__.splitlines()[0])
    bus.add_bus_args(p)
    p.add_argument("--config", metavar="FILE", help="TOML file ([ros2] table or top level)")
    p.add_argument(
        "--ros-connect",
        metavar="ENDPOINT",
        help="the ROS graph's zenoh router (default tcp/127.0.0.1:7447, rmw_zenohd's)",
    )
    p.add_argument("--distro", choices=rmw.DISTROS, help="ROS 2 distro (default jazzy)")
    p.add_argument("--domain", type=int, help="ROS_DOMAIN_ID (default 0)")
    p.add_argument(
        "--twist-unstamped",
        action="store_const",
        const=True,
        help="cmd_vel is geometry_msgs/Twist (default TwistStamped)",
    )
    p.add_argument("--plan-speed", type=float, help="speed a plan is timed at, m/s (default 0.1)")
    p.add_argument(
        "--sim-time",
        action="store_const",
        const=True,
        help="publish /clock (the launcher sets it on --clock sim)",
    )
    p.add_argument("--record-ros2", metavar="DIR", help="write a rosbag2 bag (MCAP) here")
    p.add_argument("--log-level", default="INFO", help="logging level (default INFO)")
    return p.parse_args(argv)


def make_config(args: argparse.Namespace) -> BridgeConfig:
    table = load_table(args.config, COMPONENT)
    endpoint = args.ros_connect or table.get("ros_connect", "tcp/127.0.0.1:7447")
    try:
        bus.BusOptions(connect=(endpoint,))
    except bus.BusError as exc:
        raise ConfigError(f"--ros-connect: {exc}") from None
    return build_config(
        BridgeConfig,
        table,
        "ros2",
        robot=args.robot,
        ros_connect=args.ros_connect,
        distro=args.distro,
        domain=args.domain,
        twist_unstamped=args.twist_unstamped,
        plan_speed=args.plan_speed,
        sim_time=args.sim_time,
        record_ros2=args.record_ros2,
    )


def make_bridge(config: BridgeConfig) -> Ros2Bridge:
    from components.ros2.bag import BagWriter
    from components.ros2.graph import RosGraph

    def open_graph(c: BridgeConfig) -> RosGraph:
        return RosGraph(c.ros_connect, c.namespace, "ddr_bridge", c.distro, c.domain)

    def open_bag() -> BagWriter:
        return BagWriter(config.record_ros2, config.distro)

    return Ros2Bridge(config, open_graph, open_bag if config.record_ros2 else None)


def build(argv: Sequence[str] | None) -> Spec:
    return component_spec(argv, parse_args, make_config, make_bridge)


def main(argv: Sequence[str] | None = None) -> int:
    return shell_main("ddr-ros2", argv, build)


if __name__ == "__main__":
    sys.exit(main())
