"""``ddr-firmware-sim``: the emulated robot (ESPino + I2C + MD25 + 2 EMG30 + body).

One component (:class:`FirmwareSim`): the physics at its fixed step, the ESPino firmware on its
UDP port (8888), ``ddr/<robot>/sim/truth`` every ``physics_hz / truth_hz`` steps; on the wall
clock as its own process, or with the whole stack on the simulated clock. Liveliness
``ddr/<robot>/alive/firmware_sim``, status queryable ``ddr/<robot>/firmware_sim/status``
(ESPino, MD25, I2C and timing counters).

``--disturbances FILE`` reads the ``[[disturbance]]`` tables of a fault file
(:mod:`firmware_sim.disturbance`; the file's other tables are the launcher's).
``--mode 0..3`` sets the MD25 mode (DESIGN.md section 5); the zenoh session mode is
``--zenoh-mode``. ``--allow-from HOST[:PORT]`` (repeatable) obeys only those senders.
"""

from __future__ import annotations

import logging
import sys
from dataclasses import dataclass
from typing import Any

from components.contract import TRUTH
from components.runtime import Context
from components.settings import Flag, Shell, check, read_toml, setting
from components.shell import entry_points
from firmware_sim import disturbance
from firmware_sim.body import World
from firmware_sim.config import SimConfig
from firmware_sim.espino import EspinoFirmware, resolve_sources

log = logging.getLogger("firmware_sim")
COMPONENT = "firmware_sim"
#: A step slot counts as reached this close to it: slot times are float sums of dt.
_SLOT_TOL_S = 1e-9


@dataclass(frozen=True)
class RunOptions:
    """The run's own flags (not TOML keys)."""

    duration: float | None = setting(
        None,
        help="stop after S seconds (default: run until SIGINT/SIGTERM)",
        minimum=0,
        flag=Flag("", metavar="S"),
    )
    no_bus: bool = setting(
        False, help="run without zenoh (no truth)", flag=Flag("", action="store_true")
    )
    disturbances: str = setting(
        "",
        help="fault file whose [[disturbance]] tables act on the body (times from the first step)",
        flag=Flag("", metavar="FILE"),
    )

    def __post_init__(self) -> None:
        check(self)


SHELL = Shell(
    "ddr-firmware-sim",
    "Emulated DDR hardware: ESPino UDP firmware, I2C, MD25, EMG30s, robot body.",
    SimConfig,
    COMPONENT,
    options=RunOptions,
    config_help="TOML file with this process's parameters ([firmware_sim] table or top level)",
)


def load_disturbances(path: str | None) -> tuple[disturbance.Disturbance, ...]:
    """The checked ``[[disturbance]]`` tables of fault file ``path`` (none without a path)."""
    if not path:
        return ()
    return disturbance.parse(read_toml(path).get("disturbance", []), path)


class FirmwareSim:
    """The emulated robot as a component: the world, the ESPino firmware on its UDP port.

    The physics runs at its fixed step against the component's clock: step k ends at
    ``t0 + k dt``. Before a datagram is handled and at every truth period the world is
    stepped up to the present, so a wheel packet acts from the first step after it arrived,
    on the wall clock as on the simulated one. ``sim/truth`` is published every
    ``physics_hz / truth_hz`` steps, stamped with the clock time at the end of its step (not
    of its publication): after a stall of the process the steps that catch up keep the
    robot's true timeline.
    """

    name = COMPONENT

    def __init__(
        self, config: SimConfig, disturbances: tuple[disturbance.Disturbance, ...] = ()
    ) -> None:
        self.config = config
        self.world = World(config, disturbances)
        self.firmware = EspinoFirmware(
            self.world.bus,
            config.md25.address,
            config.espino.compat,
            self.world.lock,
            allow=resolve_sources(config.espino.allow_from),
        )
        self.firmware.setup(config.md25)
        self.truth_every = max(1, round(config.physics_hz / config.truth_hz))
        self.port: int | None = None
        self.truth_published = 0
        self.truth_errors = 0
        self.ticks = 0
        self.late_5ms = 0  # truth periods handled more than 5 ms after their slot
        self.max_late_s = 0.0
        self._md25_timed_out = False  # last seen by tick(), to log the change once

    def start(self, ctx: Context) -> None:
        self.clock = ctx.clock
        e = self.config.espino
        sock = ctx.udp(bind=(e.host, e.udp_port), on_receive=self.on_datagram)
        self.port = sock.getsockname()[1]
        self.pub = ctx.publisher(TRUTH)
        ctx.add_status(self.status)
        self._t0 = self.clock.monotonic()
        self._wall0_ns = self.clock.now_ns() - round(self._t0 * 1e9)
        log.info(
            "ESPino listening on udp %s:%d, physics %.0f Hz, truth %.0f Hz",
            e.host,
            self.port,
            self.config.physics_hz,
            self.config.truth_hz,
        )
        for d in self.world.disturb.items if self.world.disturb else ():
            log.info("%s", d.describe())

    def _next_truth_slot(self) -> float:
        """Clock time at the end of the next step that publishes truth."""
        k, every = self.world.steps, self.truth_every
        return self._t0 + (k + every - k % every) * self.world.dt

    def _advance(self, mono: float) -> None:
        # the hot path of the emulator: the slot arithmetic inline
        world, t0, dt, every = self.world, self._t0, self.world.dt, self.truth_every
        k = world.steps
        while t0 + (k + 1) * dt <= mono + _SLOT_TOL_S:  # the end of step k + 1 has come
            world.step()
            k += 1
            if k % every == 0:
                self._publish(self._wall0_ns + round((t0 + k * dt) * 1e9))

    def _publish(self, t_ns: int) -> None:
        try:
            self.pub.put(self.world.truth(t_ns))
            self.truth_published += 1
        except (ValueError, RuntimeError, OSError) as exc:  # a failed put must not stop physics
            self.truth_errors += 1
            if self.truth_errors <= 5:
                log.warning("truth publish failed: %s: %s", type(exc).__name__, exc)

    def on_datagram(self, data: bytes, source: tuple[str, int]) -> None:
        self._advance(self.clock.monotonic())
        self.firmware.handle_datagram(data, source)

    def tick(self, mono: float) -> float:
        due = self._next_truth_slot()
        if mono + _SLOT_TOL_S >= due:
            self.ticks += 1
            late = mono - due
            self.max_late_s = max(self.max_late_s, late)
            if late > 0.005:
                self.late_5ms += 1
        self._advance(mono)
        md25 = self.world.md25
        if md25.timed_out != self._md25_timed_out:
            self._md25_timed_out = md25.timed_out
            if md25.timed_out:
                log.warning(
                    "MD25 timeout: no I2C traffic for %.1f s, motors stopped",
                    self.config.md25.timeout_s,
                )
            else:
                log.info("MD25: traffic again after its timeout")
        return self._next_truth_slot()

    def close(self) -> None:
        log.info("stopped: %s", self.stats())

    def stats(self) -> dict[str, Any]:
        return {
            "steps": self.world.steps,
            "sim_time_s": self.world.steps * self.world.dt,
            "truth_published": self.truth_published,
            "truth_errors": self.truth_errors,
            "late_5ms": self.late_5ms,
            "max_late_ms": 1e3 * self.max_late_s,
            "md25_timeouts": self.world.md25.counters["timeouts"],
        }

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
                "physics": self.stats(),
                "udp_port": self.port,
                "allow_from": list(self.config.espino.allow_from) or "any",
            }


def _make(config: SimConfig, run: RunOptions) -> FirmwareSim:
    return FirmwareSim(config, load_disturbances(run.disturbances))


build, main = entry_points(SHELL, _make, lambda run: run.no_bus)


if __name__ == "__main__":
    sys.exit(main())
