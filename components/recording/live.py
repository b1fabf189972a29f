"""``ddr-foxglove``: the live view of one robot in Foxglove or Lichtblick.

::

    ddr-foxglove [--robot ID] [--connect ENDPOINT]... [--host H] [--port 8765] [--duration S]

Subscribes to the robot's topics and serves the same channels as a recording
(:mod:`components.recording.channels`: one JSON channel per topic with its JSON Schema, and the
Foxglove views) through ``foxglove-sdk``'s WebSocket server (subprotocol ``foxglove.sdk.v1``).
A message's log time is its ``t``. The server binds loopback unless ``--host`` says otherwise;
``--port 0`` takes a free port. It prints ``ws://HOST:PORT`` once it listens. A port in use is
a one-line error and exit status 2.

Without ``--connect``/``--listen`` it connects to ``tcp/127.0.0.1:7447``, where the launcher's
``sim`` profile meets. ``deploy/launch ... --foxglove [PORT]`` runs the same bridge inside the
launcher (either clock).
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
from collections.abc import Sequence
from typing import Any

from components import contract
from components.clock import WallClock
from components.recording.channels import (
    SCHEMA_ENCODING,
    Views,
    channel_defs,
    encode_json,
    json_view,
)

DEFAULT_CONNECT = "tcp/127.0.0.1:7447"
DEFAULT_PORT = 8765


class BridgeError(RuntimeError):
    """The WebSocket server could not start (port in use, bad host)."""


class FoxgloveBridge:
    """A :class:`~components.monitor.collect.Collector` sink serving the channels live.

    Parameters
    ----------
    robot : str
        Robot id (channels ``ddr/<robot>/...``).
    host, port : str, int
        Where the WebSocket server listens (port 0: a free one; :attr:`port` tells which).
    """

    def __init__(self, robot: str, host: str = "127.0.0.1", port: int = DEFAULT_PORT) -> None:
        import foxglove

        self._context = foxglove.Context()
        try:
            self.server = foxglove.start_server(
                name=f"ddr-smc {robot}", host=host, port=port, context=self._context
            )
        except RuntimeError as exc:
            why = str(exc).splitlines()[0]
            if "in use" in why:
                why = "the port is in use"
            raise BridgeError(f"cannot serve on {host}:{port}: {why}") from None
        self.host = host
        self.port: int = self.server.port
        self._channels: dict[str, Any] = {}
        for cd in channel_defs():
            schema = foxglove.Schema(
                name=cd.schema_name,
                encoding=SCHEMA_ENCODING,
                data=json.dumps(cd.schema, sort_keys=True).encode(),
            )
            self._channels[cd.topic] = foxglove.Channel(
                contract.key(robot, cd.topic),
                schema=schema,
                message_encoding="json",
                context=self._context,
            )
        self.views = Views(robot)
        self.logged = 0

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def add(self, t_recv: int, topic: str, msg: dict[str, Any]) -> None:
        """Serve one validated message and the views it gives (log time = its ``t``)."""
        if topic not in contract.SCHEMAS:
            return
        self._channels[topic].log(encode_json(json_view(topic, msg)), log_time=int(msg["t"]))
        for view, log_time, vmsg in self.views.feed(topic, msg):
            self._channels[view].log(encode_json(vmsg), log_time=log_time)
        self.logged += 1

    def close(self) -> None:
        self.server.stop()


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    from components import bus

    p = argparse.ArgumentParser(prog="ddr-foxglove", description=__doc__.splitlines()[0])
    bus.add_bus_args(p)
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (default loopback)")
    p.add_argument(
        "--port", type=int, default=DEFAULT_PORT, help="WebSocket port (default %(default)s)"
    )
    p.add_argument(
        "--duration", type=float, default=0.0, help="stop after S seconds (0 = until Ctrl-C)"
    )
    args = p.parse_args(argv)
    if not 0 <= args.port < 65536:
        p.error(f"--port must be 0..65535, got {args.port}")
    if not (math.isfinite(args.duration) and args.duration >= 0):
        p.error(f"--duration must be a finite number >= 0, got {args.duration}")
    if not args.connect and not args.listen:
        args.connect = [DEFAULT_CONNECT]
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    from components import bus
    from components.monitor.collect import Collector

    try:
        options = bus.BusOptions.from_args(args)
    except bus.BusError as exc:
        print(f"ddr-foxglove: {exc}", file=sys.stderr)
        return 2
    try:
        bridge = FoxgloveBridge(options.robot, args.host, args.port)
    except BridgeError as exc:
        print(f"ddr-foxglove: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    collector = Collector(options.robot, keep=False, sinks=[bridge])
    clock = WallClock()
    try:
        with bus.open_node("foxglove", options, {"url": bridge.url}, clock=clock) as node:
            node.subscribe_raw(contract.robot_keys(options.robot), collector.on_raw)
            print(f"ddr-foxglove: serving {bridge.url} (robot {options.robot})", flush=True)
            clock.wait(stop, args.duration or None)
    except bus.BusError as exc:
        print(f"ddr-foxglove: {exc}", file=sys.stderr)
        return 1
    finally:
        bridge.close()
    rejected = collector.counters["rejected"]
    print(f"ddr-foxglove: served {bridge.logged} messages, rejected {rejected} malformed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
