"""``ddr-vision-bridge``: camera datagrams (TUIO 1.1 or 'M' frames) -> ``vision/pose``.

Listens on UDP (``--udp-port``, default 3333 for ``--format tuio``, 666 for ``--format m``),
selects the robot's marker (``--fiducial``), maps pixels or normalised coordinates to metres
(centring h_a, k_a and scale of appendix A.3.3), unwraps theta (fig. A.7), holds outliers with
the threshold gate (fig. A.8) and publishes one pose per frame, ``valid: false`` when the
marker is lost. ``t_capture`` is the time the datagram was received minus the camera's latency
(``--latency-ms``, default 0), in ns of the wall clock.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import socket
import sys
import threading
from collections.abc import Sequence

from components import bus
from components.clock import WallClock
from components.shell import build, load_table, shell_main
from components.vision_bridge.config import FORMATS, BridgeConfig
from components.vision_bridge.logic import BridgeLogic, FrameError

log = logging.getLogger("ddr.vision_bridge")

COMPONENT = "vision_bridge"
_POLL_S = 0.1
_MAX_DGRAM = 65535


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="ddr-vision-bridge", description=__doc__.splitlines()[0])
    bus.add_bus_args(p)
    p.add_argument(
        "--config", metavar="FILE", help="TOML file ([vision_bridge] table or top level)"
    )
    p.add_argument("--format", choices=FORMATS, help="tuio (default) or m ('M' frames)")
    p.add_argument("--udp-host", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--udp-port", type=int, help="UDP port (default 3333 tuio, 666 m)")
    p.add_argument("--fiducial", type=int, help="fiducial id of the robot's marker (default 0)")
    p.add_argument("--h-a", type=float, help="centring h_a [px] (default 318)")
    p.add_argument("--k-a", type=float, help="centring k_a [px] (default 225)")
    p.add_argument("--px-per-m", type=float, help="scale [px/m] (default 300)")
    p.add_argument(
        "--latency-ms",
        type=float,
        help="camera latency, capture to datagram [ms]: t_capture = receive time - it (default 0)",
    )
    p.add_argument("--log-level", default="INFO", help="logging level (default INFO)")
    return p.parse_args(argv)


def make_config(args: argparse.Namespace) -> BridgeConfig:
    return build(
        BridgeConfig,
        load_table(args.config, COMPONENT),
        "vision_bridge",
        format=args.format,
        udp_host=args.udp_host,
        udp_port=args.udp_port,
        fiducial=args.fiducial,
        h_a=args.h_a,
        k_a=args.k_a,
        px_per_m=args.px_per_m,
        latency_ms=args.latency_ms,
    )


def open_socket(config: BridgeConfig) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    sock.bind((config.udp_host, config.port))
    return sock


def run(
    node: bus.Node,
    config: BridgeConfig,
    stop: threading.Event,
    clock: WallClock | None = None,
    sock: socket.socket | None = None,
) -> int:
    """Receive and publish until ``stop`` is set."""
    clock = clock or WallClock()
    logic = BridgeLogic(config)
    own_sock = sock is None
    sock = sock or open_socket(config)
    sock.settimeout(_POLL_S)
    pub = node.publisher(bus.POSE)
    handle = logic.on_tuio if config.format == "tuio" else logic.on_m_frame
    host, port = sock.getsockname()[:2]
    node.add_status(lambda: {"udp": f"{host}:{port}", "format": config.format})
    log.info(
        "vision_bridge: %s on udp %s:%d, fiducial %d -> vision/pose",
        config.format,
        host,
        port,
        config.fiducial,
    )
    latency_ns = int(config.latency_ms * 1e6)
    valid = None
    try:
        while not stop.is_set():
            try:
                data, _ = sock.recvfrom(_MAX_DGRAM)
            except TimeoutError:
                continue
            t_capture = clock.now_ns() - latency_ns
            node.count("received")
            try:
                body = handle(data, t_capture)
            except FrameError as exc:
                node.reject(exc.reason, str(exc))
                continue
            if body is None:
                node.count("ignored")
                continue
            if body["valid"] != valid:
                valid = body["valid"]
                log.info("vision_bridge: marker %s", "found" if valid else "lost")
            if body["held"]:
                node.count("held")
            if not body["valid"]:
                node.count("lost")
            body["t"] = clock.now_ns()
            pub.put(body)
    finally:
        if own_sock:
            sock.close()
    return 0


def _prepare(config: BridgeConfig, stack: contextlib.ExitStack) -> dict:
    try:
        return {"sock": stack.enter_context(open_socket(config))}
    except OSError as exc:
        raise OSError(f"cannot listen on udp {config.udp_host}:{config.port}: {exc}") from None


def main(argv: Sequence[str] | None = None) -> int:
    return shell_main(
        "ddr-vision-bridge", COMPONENT, argv, parse_args, make_config, run, prepare=_prepare
    )


if __name__ == "__main__":
    sys.exit(main())
