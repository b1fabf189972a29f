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
import logging
import sys
from collections.abc import Sequence

from components import bus
from components.runtime import Context, Reactive, Spec
from components.shell import build as build_config
from components.shell import component_spec, load_table, shell_main
from components.vision_bridge.config import FORMATS, BridgeConfig
from components.vision_bridge.logic import BridgeLogic, FrameError

log = logging.getLogger("ddr.vision_bridge")

COMPONENT = "vision_bridge"
#: The name of the camera's datagrams among the inputs watched for silence (``status`` ``silent``).
CAMERA_INPUT = "camera"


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
    return build_config(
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


class VisionBridge(Reactive):
    """The bridge's steps: each datagram -> at most one ``vision/pose``."""

    name = COMPONENT

    def __init__(self, config: BridgeConfig) -> None:
        self.config = config
        self.logic = BridgeLogic(config)
        self._latency_ns = int(config.latency_ms * 1e6)
        self._valid: bool | None = None

    def start(self, ctx: Context) -> None:
        self.clock, self.ctx = ctx.clock, ctx
        c = self.config
        sock = ctx.udp(bind=(c.udp_host, c.port), on_receive=self.on_datagram)
        self.pub = ctx.publisher(bus.POSE)
        self._handle = self.logic.on_tuio if c.format == "tuio" else self.logic.on_m_frame
        host, port = sock.getsockname()[:2]
        ctx.add_status(lambda: {"udp": f"{host}:{port}", "format": c.format})
        ctx.watch(
            CAMERA_INPUT,
            f"{c.format} datagrams on udp {host}:{port}",
            "is the camera (reacTIVision or ddr-camera-sim) running and sending to this address?",
        )
        log.info(
            "vision_bridge: %s on udp %s:%d, fiducial %d -> vision/pose",
            c.format,
            host,
            port,
            c.fiducial,
        )

    def on_datagram(self, data: bytes, _source: tuple) -> None:
        ctx = self.ctx
        t_capture = self.clock.now_ns() - self._latency_ns
        ctx.count("received")
        ctx.heard(CAMERA_INPUT)
        try:
            body = self._handle(data, t_capture)
        except FrameError as exc:
            ctx.reject(exc.reason, str(exc))
            return
        if body is None:
            ctx.count("ignored")
            return
        if body["valid"] != self._valid:
            self._valid = body["valid"]
            log.info("vision_bridge: marker %s", "found" if self._valid else "lost")
        if body["held"]:
            ctx.count("held")
        if not body["valid"]:
            ctx.count("lost")
        ctx.count("warned.nonfinite_unused", body.get("nonfinite_unused", 0))
        body["t"] = self.clock.now_ns()
        self.pub.put(body)


def build(argv: Sequence[str] | None) -> Spec:
    return component_spec(argv, parse_args, make_config, VisionBridge)


def main(argv: Sequence[str] | None = None) -> int:
    return shell_main("ddr-vision-bridge", argv, build)


if __name__ == "__main__":
    sys.exit(main())
