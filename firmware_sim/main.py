"""``ddr-firmware-sim``: the emulated robot (ESPino + I2C + MD25 + 2 EMG30 + body).

One component (:class:`FirmwareSim`): the physics at its fixed step, the ESPino firmware on its
UDP port (8888), ``ddr/<robot>/sim/truth`` every ``physics_hz / truth_hz`` steps; on the wall
clock as its own process, or with the whole stack on the simulated clock. Liveliness
``ddr/<robot>/alive/firmware_sim``, status queryable ``ddr/<robot>/firmware_sim/status``
(ESPino, MD25, I2C, timing and contact counters).

``--robots N`` makes it an arena of N robots ``r01``..``rNN`` (:mod:`firmware_sim.arena`:
one physics loop, an ESPino per robot on UDP ``--udp-port + i``, each robot's truth on
``ddr/<rid>/sim/truth``, contacts on ``ddr/fleet/sim/contact``); ``--starts``, ``--arena``.
The process's own liveliness and status stay under ``--robot`` (a fleet passes
``--robot fleet``).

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

from components.contract import CONTACT, FLEET, TRUTH, fleet_port, fleet_robot_ids
from components.runtime import Context
from components.settings import Flag, Shell, check, read_toml, setting
from components.shell import entry_points
from firmware_sim import disturbance
from firmware_sim.arena import Arena, Contact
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
    """The emulated robots as one component: the arena, each robot's ESPino on its UDP port.

    ``--robots 1`` (the default) is the single robot of the thesis on the node's robot id;
    ``--robots N`` holds robots ``r01``..``rNN`` (:func:`components.contract.fleet_robot_ids`),
    robot i's ESPino on UDP ``udp_port + i`` (:func:`components.contract.fleet_port`; every
    one on a free port with ``udp_port = 0``), its truth on ``ddr/<rid>/sim/truth``. Contacts
    (:mod:`firmware_sim.arena`) go out on ``ddr/fleet/sim/contact`` and are counted in the
    status (``contacts``).

    The physics runs at its fixed step against the component's clock: step k ends at
    ``t0 + k dt``. Before a datagram is handled and at every truth period the arena is
    stepped up to the present, so a wheel packet acts from the first step after it arrived,
    on the wall clock as on the simulated one. ``sim/truth`` is published every
    ``physics_hz / truth_hz`` steps, stamped with the clock time at the end of its step (not
    of its publication): after a stall of the process the steps that catch up keep the
    robots' true timeline.
    """

    name = COMPONENT

    def __init__(
        self, config: SimConfig, disturbances: tuple[disturbance.Disturbance, ...] = ()
    ) -> None:
        self.config = config
        self._disturbances = disturbances
        ids = fleet_robot_ids(config.robots) if config.robots > 1 else ("",)
        self.arena = Arena(config, ids, disturbances)
        self.firmwares = tuple(
            EspinoFirmware(
                world.bus,
                config.md25.address,
                config.espino.compat,
                world.lock,
                allow=resolve_sources(config.espino.allow_from),
            )
            for world in self.arena.worlds
        )
        for fw in self.firmwares:
            fw.setup(config.md25)
        self.truth_every = max(1, round(config.physics_hz / config.truth_hz))
        self.ports: list[int] = []
        self.truth_published = 0
        self.truth_errors = 0
        self.contact_errors = 0
        self.ticks = 0
        self.late_5ms = 0  # truth periods handled more than 5 ms after their slot
        self.max_late_s = 0.0
        self._md25_timed_out = [False] * len(self.firmwares)  # last seen by tick()

    @property
    def world(self) -> World:
        """Robot 0's world (the single robot's)."""
        return self.arena.worlds[0]

    @property
    def firmware(self) -> EspinoFirmware:
        """Robot 0's ESPino firmware."""
        return self.firmwares[0]

    @property
    def port(self) -> int | None:
        """Robot 0's UDP port once started."""
        return self.ports[0] if self.ports else None

    def start(self, ctx: Context) -> None:
        self.clock = ctx.clock
        e, n = self.config.espino, len(self.firmwares)
        if n == 1:
            self.arena.ids = (ctx.status()["robot"],)
        for i in range(n):
            port = fleet_port(e.udp_port, i) if e.udp_port else 0
            sock = ctx.udp(
                bind=(e.host, port),
                on_receive=lambda data, source, i=i: self.on_datagram(i, data, source),
            )
            self.ports.append(sock.getsockname()[1])
        rids = self.arena.ids
        self.pubs = [ctx.publisher(TRUTH, robot=rid if n > 1 else None) for rid in rids]
        self.contact_pub = ctx.publisher(CONTACT, robot=FLEET)
        ctx.add_status(self.status)
        self._t0 = self.clock.monotonic()
        self._wall0_ns = self.clock.now_ns() - round(self._t0 * 1e9)
        log.info(
            "%s listening on udp %s:%s, physics %.0f Hz, truth %.0f Hz, arena %g x %g m",
            "ESPino" if n == 1 else f"{n} ESPinos ({rids[0]}..{rids[-1]})",
            e.host,
            self.ports[0] if n == 1 else f"{self.ports[0]}..{self.ports[-1]}",
            self.config.physics_hz,
            self.config.truth_hz,
            *self.config.arena_m,
        )
        for d in self._disturbances:
            log.info("%s", d.describe())

    def _next_truth_slot(self) -> float:
        """Clock time at the end of the next step that publishes truth."""
        k, every = self.arena.steps, self.truth_every
        return self._t0 + (k + every - k % every) * self.arena.dt

    def _advance(self, mono: float) -> None:
        # the hot path of the emulator: the slot arithmetic inline, the steps up to the next
        # truth period (or contact) in one call of the arena
        arena, t0, dt, every = self.arena, self._t0, self.arena.dt, self.truth_every
        k = end = arena.steps
        while t0 + (end + 1) * dt <= mono + _SLOT_TOL_S:  # the end of step end + 1 has come
            end += 1
        while k < end:
            done, contacts = arena.advance(min(end, k + every - k % every) - k)
            for contact in contacts:
                self._contact(contact)
            k += done
            if k % every == 0:
                self._publish(self._wall0_ns + round((t0 + k * dt) * 1e9))

    def _publish(self, t_ns: int) -> None:
        for i, pub in enumerate(self.pubs):
            try:
                pub.put(self.arena.truth(i, t_ns))
                self.truth_published += 1
            except (ValueError, RuntimeError, OSError) as exc:  # must not stop physics
                self.truth_errors += 1
                if self.truth_errors <= 5:
                    log.warning("truth publish failed: %s: %s", type(exc).__name__, exc)

    def _contact(self, c: Contact) -> None:
        log.warning(
            "contact #%d at %.3f s: %s - %s, %.3f m", len(self.arena.contacts), c.t, c.a, c.b,
            c.distance,
        )  # fmt: skip
        t_ns = self._wall0_ns + round((self._t0 + self.arena.steps * self.arena.dt) * 1e9)
        msg = {"t": t_ns, "a": c.a, "b": c.b, "distance": c.distance, "sim_time": c.t}
        try:
            self.contact_pub.put(msg)
        except (ValueError, RuntimeError, OSError) as exc:
            self.contact_errors += 1
            log.warning("contact publish failed: %s: %s", type(exc).__name__, exc)

    def on_datagram(self, i: int, data: bytes, source: tuple[str, int]) -> None:
        """Robot ``i``'s wheel datagram, after its world is stepped to the present."""
        self._advance(self.clock.monotonic())
        self.arena.observe(i)  # its latest state, for the MD25's I2C transactions
        try:
            self.firmwares[i].handle_datagram(data, source)
        finally:
            self.arena.board_changed(i)

    def tick(self, mono: float) -> float:
        due = self._next_truth_slot()
        if mono + _SLOT_TOL_S >= due:
            self.ticks += 1
            late = mono - due
            self.max_late_s = max(self.max_late_s, late)
            if late > 0.005:
                self.late_5ms += 1
        self._advance(mono)
        for i, md25 in enumerate(self.arena.boards()):
            timed_out = md25.timed_out
            if timed_out != self._md25_timed_out[i]:
                self._md25_timed_out[i] = timed_out
                who = f"{self.arena.ids[i]} " if len(self.firmwares) > 1 else ""
                if timed_out:
                    log.warning(
                        "%sMD25 timeout: no I2C traffic for %.1f s, motors stopped",
                        who,
                        self.config.md25.timeout_s,
                    )
                else:
                    log.info("%sMD25: traffic again after its timeout", who)
        return self._next_truth_slot()

    def close(self) -> None:
        log.info("stopped: %s", self.stats())

    def stats(self) -> dict[str, Any]:
        boards = self.arena.boards()
        return {
            "steps": self.arena.steps,
            "sim_time_s": self.arena.steps * self.arena.dt,
            "truth_published": self.truth_published,
            "truth_errors": self.truth_errors,
            "late_5ms": self.late_5ms,
            "max_late_ms": 1e3 * self.max_late_s,
            "md25_timeouts": sum(md25.counters["timeouts"] for md25 in boards),
            "contacts": len(self.arena.contacts),
        }

    def _robot_status(self, i: int) -> dict[str, Any]:
        world, fw = self.arena.worlds[i], self.firmwares[i]
        with world.lock:
            return {
                "espino": dict(fw.counters),
                "md25": {
                    **dict(world.md25.counters),
                    "address": world.md25.address,
                    "timed_out": world.md25.timed_out,
                    "registers": world.md25.snapshot(),
                },
                "i2c": {**dict(world.bus.counters), "busy_s": world.bus.busy_s},
                "udp_port": self.ports[i] if i < len(self.ports) else None,
            }

    def status(self) -> dict[str, Any]:
        """Robot 0's counters at the top level (the single robot's status), the physics and
        contacts, and with several robots each one's under ``robots``."""
        out = {
            **self._robot_status(0),
            "physics": self.stats(),
            "allow_from": list(self.config.espino.allow_from) or "any",
            "contacts": len(self.arena.contacts),
            "arena_m": list(self.config.arena_m),
        }
        if len(self.arena.worlds) > 1:
            out["robots"] = {rid: self._robot_status(i) for i, rid in enumerate(self.arena.ids)}
            out["contact_log"] = [
                {"t": c.t, "a": c.a, "b": c.b, "distance": c.distance}
                for c in self.arena.contacts[-20:]
            ]
        return out


def _make(config: SimConfig, run: RunOptions) -> FirmwareSim:
    declared = disturbance.parse(list(config.disturbances), f"{COMPONENT}.disturbances")
    return FirmwareSim(config, load_disturbances(run.disturbances) + declared)


build, main = entry_points(SHELL, _make, lambda run: run.no_bus)


if __name__ == "__main__":
    sys.exit(main())
