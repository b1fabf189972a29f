"""``deploy/launch <profile> --ros2 [ENDPOINT] [--record-ros2 DIR]``: the ROS 2 bridge in a run.

The bridge (``ddr-ros2``, :mod:`components.ros2`) joins the profile's bus with the
controller's bus flags, and the ROS graph through the router at ENDPOINT (default
``tcp/127.0.0.1:7447``, where ``rmw_zenohd`` listens). On ``--clock sim`` it runs in the
simulated run like every component and publishes ``/clock``.

``rmw_zenohd``'s default port is also the ``sim`` profile's: when ``--port`` is not given and
the profile would listen on the ROS router's port on this machine, the profile moves to the
next port (said in the log); a ``--port`` equal to it is refused (exit 2).
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Sequence
from typing import Any

from components import contract
from components.settings import ConfigError
from deploy.profile import ProcessSpec, Profile, ResolvedProcess

log = logging.getLogger("ddr.launch")

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
ENTRY = "components.ros2.main:main"
_BUS_FLAGS = ("--connect", "--listen", "--zenoh-mode", "--zenoh-config")
_LOCAL = ("localhost", "0.0.0.0", "::1", "[::1]", "[::]")


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--ros2",
        nargs="?",
        const=DEFAULT_ENDPOINT,
        metavar="ENDPOINT",
        help="bridge the robot to a ROS 2 graph through rmw_zenoh: the ROS side's zenoh router "
        f"(default {DEFAULT_ENDPOINT}, rmw_zenohd's)",
    )
    p.add_argument(
        "--record-ros2",
        metavar="DIR",
        help="with --ros2: write the bridge's ROS topics as a rosbag2 bag (MCAP) in DIR",
    )


def check_args(p: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    if args.record_ros2 and args.ros2 is None:
        p.error("--record-ros2 needs --ros2 [ENDPOINT]")
    if args.ros2 is not None:
        from components import bus

        try:
            bus.BusOptions(connect=(args.ros2,))
        except bus.BusError as exc:
            p.error(f"--ros2: {exc}")


def _host_port(endpoint: str) -> tuple[str, str]:
    address = endpoint.partition("/")[2].partition("?")[0].partition("#")[0]
    host, _, port = address.rpartition(":")
    return host, port


def _local(host: str) -> bool:
    return host.startswith("127.") or host in _LOCAL


def settle_port(args: argparse.Namespace, profile: Profile, given: dict[str, Any]) -> None:
    """Keep the profile's port off the ROS router's (see the module docstring)."""
    if args.ros2 is None or "port" not in profile.vars:
        return
    host, ros_port = _host_port(args.ros2)
    if not _local(host):
        return
    ours = str(given["port"] if given.get("port") is not None else profile.vars["port"])
    if ours != ros_port:
        return
    if given.get("port") is not None:
        raise ConfigError(
            f"--ros2 {args.ros2}: the ROS router's port is the profile's own (--port {ours}); "
            "give the profile another --port"
        )
    given["port"] = int(ros_port) + 1
    log.info("--ros2: the ROS router has port %s; the profile meets on %s", ros_port, given["port"])


def reachable_or_error(args: argparse.Namespace) -> str | None:
    """Why the ROS router cannot be used (None when it answers)."""
    if args.ros2 is None:
        return None
    from components import zenoh_transport

    why = zenoh_transport.unresolved(args.ros2) or zenoh_transport.unreachable(args.ros2)
    return None if why is None else f"--ros2 {args.ros2}: {why}; is rmw_zenohd running there?"


def extend(
    args: argparse.Namespace,
    values: dict[str, str],
    procs: Sequence[ResolvedProcess],
    python: str,
) -> tuple[ResolvedProcess, ...]:
    """The profile's processes and, with ``--ros2``, the bridge after them."""
    if args.ros2 is None:
        return tuple(procs)
    controller = next((p for p in procs if p.spec.component == "controller"), None)
    if controller is None:
        raise ConfigError("--ros2: this profile (or host group) has no controller to bridge")
    argv = list(controller.argv)
    bus_args: list[str] = []
    for i, word in enumerate(argv[:-1]):
        if word in _BUS_FLAGS:
            bus_args += [word, argv[i + 1]]
    own = ["--robot", values["robot"], *bus_args, "--ros-connect", args.ros2]
    if args.clock == "sim":
        own.append("--sim-time")
    if args.record_ros2:
        own += ["--record-ros2", args.record_ros2]
    spec = ProcessSpec(
        name="ros2-bridge",
        component="ros2",
        entry=ENTRY,
        args=tuple(own),
        consumes=(contract.ESTIMATE, contract.REFERENCE, contract.CMD_WHEELS),
        critical=False,  # the robot goes on without ROS; teleop stops when cmd_vel does
        host_group=controller.spec.host_group,
    )
    bridge = ResolvedProcess(spec, (python, "-m", "deploy.run", ENTRY, *own), {})
    return (*procs, bridge)
