"""``ddr-firmware-sim``: the emulated robot (ESPino + I2C + MD25 + 2 EMG30 + body) in real time.

One process, three threads: the physics (fixed step, deadline scheduled), the ESPino's UDP
receive loop (port 8888) and zenoh's; ``ddr/<robot>/sim/truth`` is published from the physics
thread every ``physics_hz / truth_hz`` steps. Liveliness ``ddr/<robot>/alive/firmware_sim``,
status queryable ``ddr/<robot>/firmware_sim/status`` (ESPino, MD25, I2C and timing counters).

``--mode 0..3`` sets the MD25 mode (DESIGN.md section 5); the zenoh session mode is
``--zenoh-mode``. ``--allow-from HOST[:PORT]`` (repeatable) obeys only those senders.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import signal
import sys
import threading
from typing import Any

from firmware_sim.body import World
from firmware_sim.config import (
    SimConfig,
    component_table,
    from_mapping,
    load_toml,
    log_level,
    seconds,
)
from firmware_sim.errors import ConfigError
from firmware_sim.espino import EspinoFirmware, EspinoServer, resolve_sources
from firmware_sim.runner import RealTimeRunner

log = logging.getLogger("firmware_sim")
COMPONENT = "firmware_sim"


def _on_off(value: str) -> bool:
    if value not in ("on", "off"):
        raise argparse.ArgumentTypeError(f"expected on or off, got {value!r}")
    return value == "on"


def build_parser() -> argparse.ArgumentParser:
    from components.bus import add_bus_args

    p = argparse.ArgumentParser(
        prog="ddr-firmware-sim",
        description="Emulated DDR hardware: ESPino UDP firmware, I2C, MD25, EMG30s, robot body.",
    )
    add_bus_args(p)
    p.add_argument(
        "--mode", type=int, choices=range(4), metavar="0-3", help="MD25 mode register (default 0)"
    )
    p.add_argument("--config", metavar="FILE", help="TOML file with this process's parameters")
    p.add_argument("--udp-port", type=int, help="ESPino UDP port (default 8888; 0 = free port)")
    p.add_argument("--udp-host", help="address the ESPino binds (default 127.0.0.1)")
    p.add_argument("--accel", type=int, help="MD25 acceleration register 1..10 (default 5)")
    p.add_argument("--regulation", type=_on_off, metavar="on|off", help="MD25 speed regulation")
    p.add_argument("--timeout", type=_on_off, metavar="on|off", help="MD25 2 s timeout")
    p.add_argument(
        "--espino-compat",
        action="store_true",
        default=None,
        help="faithful read(buf,2) handling of datagrams that are not 2 bytes "
        "(default: count and drop them)",
    )
    p.add_argument("--physics-hz", type=float, help="physics step rate (default 1000)")
    p.add_argument("--truth-hz", type=float, help="sim/truth publish rate (default 200)")
    p.add_argument(
        "--spin-us",
        type=float,
        help="yield-poll this long before each step deadline (default 300; 0 = sleep)",
    )
    p.add_argument("--i2c-hz", type=float, help="I2C clock (default 100000)")
    p.add_argument("--x", type=float, help="initial x of point a, m (default 0)")
    p.add_argument("--y", type=float, help="initial y of point a, m (default 0)")
    p.add_argument("--theta", type=float, help="initial heading, rad (default 0)")
    p.add_argument("--h", type=float, help="point p offset for sim/truth p, m (default 0.1)")
    p.add_argument(
        "--battery-sag",
        action="store_true",
        default=None,
        help="12 V lead-acid battery with internal resistance and discharge",
    )
    p.add_argument("--slip", type=float, nargs=2, metavar=("R", "L"), help="wheel slip ratios")
    p.add_argument(
        "--load-torque",
        type=float,
        nargs=2,
        metavar=("R", "L"),
        help="external wheel torques, N m (robot sense)",
    )
    p.add_argument(
        "--duration", type=seconds, help="stop after S seconds (default: run until SIGINT/SIGTERM)"
    )
    p.add_argument(
        "--allow-from",
        action="append",
        metavar="HOST[:PORT]",
        help="accept wheel packets only from this source (repeatable; default: any source); "
        "others are counted under rejected.source and dropped",
    )
    p.add_argument("--no-bus", action="store_true", help="run without zenoh (no truth)")
    p.add_argument("--log-level", type=log_level, default="INFO", help="logging level")
    return p


def build_config(args: argparse.Namespace) -> SimConfig:
    """Defaults <- TOML file <- command line; every value validated."""
    data: dict[str, Any] = component_table(load_toml(args.config), COMPONENT) if args.config else {}

    def put(table: str | None, key: str, value: Any) -> None:
        if value is None:
            return
        target = data if table is None else data.setdefault(table, {})
        if not isinstance(target, dict):
            raise ConfigError(f"config key {table} must be a table")
        target[key] = value

    put("md25", "mode", args.mode)
    put("md25", "accel", args.accel)
    put("md25", "regulation", args.regulation)
    put("md25", "timeout", args.timeout)
    put("espino", "udp_port", args.udp_port)
    put("espino", "host", args.udp_host)
    put("espino", "compat", args.espino_compat)
    put("espino", "i2c_hz", args.i2c_hz)
    put("espino", "allow_from", args.allow_from)
    put(None, "physics_hz", args.physics_hz)
    put(None, "truth_hz", args.truth_hz)
    put(None, "spin_us", args.spin_us)
    put(None, "x", args.x)
    put(None, "y", args.y)
    put(None, "theta", args.theta)
    put("body", "h", args.h)
    put("battery", "sag", args.battery_sag)
    put("disturbance", "slip", args.slip)
    put("disturbance", "load_torque", args.load_torque)
    return from_mapping(SimConfig, data, "firmware_sim")


class FirmwareSim:
    """The assembled emulator: world, firmware + UDP server, real-time runner.

    ``publish`` (optional) receives each truth dict. Used by :func:`run` and by tests.
    """

    def __init__(self, config: SimConfig, publish=None) -> None:
        self.config = config
        self.world = World(config)
        self.firmware = EspinoFirmware(
            self.world.bus,
            config.md25.address,
            config.espino.compat,
            self.world.lock,
            allow=resolve_sources(config.espino.allow_from),
        )
        self.firmware.setup(config.md25)
        self.server = EspinoServer(self.firmware, config.espino.host, config.espino.udp_port)
        self.runner = RealTimeRunner(
            self.world, publish, config.truth_hz, spin_s=config.spin_us * 1e-6
        )

    def start(self) -> FirmwareSim:
        self.runner.start()
        self.server.start()
        return self

    def stop(self) -> None:
        self.server.stop()
        self.runner.stop()

    def status(self) -> dict[str, Any]:
        with self.world.lock:
            return {
                "espino": dict(self.firmware.counters),
                "md25": {
                    **dict(self.world.md25.counters),
                    "address": self.world.md25.address,
                    "timed_out": self.world.md25.timed_out,
                    "registers": self.world.md25.snapshot(),
                },
                "i2c": {**dict(self.world.bus.counters), "busy_s": self.world.bus.busy_s},
                "physics": self.runner.stats(),
                "udp_port": self.server.port,
                "allow_from": list(self.config.espino.allow_from) or "any",
            }


def run(config: SimConfig, options, duration: float | None, stop: threading.Event) -> int:
    """Run the emulator (on the bus unless ``options`` is None) until ``stop`` or duration."""
    if options is None:
        sim = FirmwareSim(config).start()
        try:
            stop.wait(duration)
        finally:
            sim.stop()
        log.info("stopped: %s", sim.status()["physics"])
        return 0
    from components.bus import TRUTH, Node

    with Node(COMPONENT, options, _jsonable(dataclasses.asdict(config))) as node:
        pub = node.publisher(TRUTH)
        sim = FirmwareSim(config, pub.put)
        node.add_status(sim.status)
        sim.start()
        log.info(
            "ESPino listening on udp %s:%d, physics %.0f Hz, truth %.0f Hz",
            config.espino.host,
            sim.server.port,
            config.physics_hz,
            config.truth_hz,
        )
        try:
            stop.wait(duration)
        finally:
            sim.stop()
        log.info("stopped: %s", sim.status()["physics"])
    return 0


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    return obj


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=args.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    from components.bus import BusError, BusOptions

    try:
        config = build_config(args)
        resolve_sources(config.espino.allow_from)  # an unknown host is a config error
        options = None if args.no_bus else BusOptions.from_args(args)
    except (ConfigError, BusError) as exc:
        print(f"ddr-firmware-sim: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()

    def on_signal(signum, _frame) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        return run(config, options, args.duration, stop)
    except (BusError, OSError) as exc:
        print(f"ddr-firmware-sim: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
