"""``deploy/launch <profile> --clock sim``: the profile's components in one process, simulated time.

Every process of the profile is built from its resolved command line by its entry module's
``build(argv)`` (the same function its console script runs), so the simulated run uses the
profile's own arguments, config files and tuning. The components then run on a
:class:`~components.clock.SimClock` with the in-memory bus and UDP links of
:mod:`components.simbus` (:class:`~components.runtime.SimRuntime`): as fast as the CPU allows
(``--speed max``, the default) or paced (``--speed 1`` is real time). A zenoh router of the
profile is not needed (the in-memory bus replaces it); a profile without the emulators (no
process produces ``sim/truth``) cannot run on the simulated clock.

Randomness comes from ``--seed`` only (camera noise and losses, link faults), so the same
code, profile, arguments and seed give the same summary and recording, bit for bit.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import logging
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from components import contract
from components.bus import Node
from components.clock import SimClock, stopwatch
from components.mission import EpochKeeper
from components.restart import RestartPolicy
from components.runtime import SimRuntime, Spec
from components.settings import ConfigError
from components.simbus import MemoryBus, SimNetwork
from deploy.faults import FaultPlan
from deploy.outcome import Outcome, fleet_run_summary, run_summary
from deploy.profile import Profile, ResolvedProcess, with_settings

log = logging.getLogger("ddr.launch")

#: Period of the live status line, in simulated seconds.
_LIVE_PERIOD_S = 0.5


def builder(proc: ResolvedProcess) -> Callable[[], Spec] | None:
    """``build()`` for one process, or None for a zenoh router (the in-memory bus replaces it).

    Raises :class:`ConfigError` for a process the simulated clock cannot run.
    """
    spec = proc.spec
    if spec.entry is None:
        raise ConfigError(
            f"process {spec.name!r} is a plain command ({spec.command[0]!r}): "
            "it cannot run on the simulated clock"
        )
    module_name, _ = spec.entry.split(":", 1)
    if module_name == "deploy.router":
        return None
    build = getattr(importlib.import_module(module_name), "build", None)
    if build is None:
        raise ConfigError(
            f"process {spec.name!r} ({spec.entry}) has no build(argv): "
            "it cannot run on the simulated clock"
        )
    argv = list(proc.argv[4:])  # after: python -m deploy.run <entry>

    settings = proc.settings

    def make() -> Spec:
        try:
            return build(argv) if settings is None else build(argv, settings=settings)
        except SystemExit as exc:  # argparse's usage error
            raise ConfigError(f"process {spec.name!r}: bad arguments {argv}") from exc

    return make


def check_simulable(profile: Profile, procs: Sequence[ResolvedProcess]) -> None:
    """A one-line :class:`ConfigError` when ``profile`` cannot run on the simulated clock."""
    if not any(contract.TRUTH in p.spec.produces for p in procs):
        raise ConfigError(
            f"profile {profile.name!r} has no emulators (no process produces "
            f"{contract.TRUTH}): --clock sim needs firmware_sim and the camera emulator"
        )


class SimRun:
    """One simulated run of a profile (built, not yet run)."""

    def __init__(
        self,
        procs: Sequence[ResolvedProcess],
        robot: str,
        seed: int,
        speed: float | None,
        faults: FaultPlan | None = None,
        collector: Any | None = None,
        meter: bool = False,
    ) -> None:
        self.clock = SimClock(speed=speed)
        self.bus = MemoryBus(self.clock, seed=seed)
        self.net = SimNetwork(self.clock, seed=seed)
        self.rt = SimRuntime(self.clock, self.bus, self.net, meter=meter)
        self.robot = robot
        self.seed = seed
        self.collector = collector
        self.order: list[str] = []
        self.critical: set[str] = set()
        for proc in procs:
            make = builder(proc)
            if make is None:
                continue
            s = proc.spec
            self.rt.add(s.name, make, RestartPolicy.of(s))
            self.order.append(s.name)
            if s.critical:
                self.critical.add(s.name)
        self.observer = Node("launcher", self.bus.transport(), clock=self.clock, robot=robot)
        #: A fleet's observers, one per robot (its keys, its components' status).
        self.observers: dict[str, Node] = {}
        robots = getattr(collector, "robots", ())
        for rid in robots:
            node = Node("launcher", self.bus.transport(), clock=self.clock, robot=rid)
            node.subscribe_raw(contract.robot_keys(rid), collector.on_raw_of(rid))
            self.observers[rid] = node
        if robots:
            self.observer.subscribe_raw(
                contract.key(contract.FLEET, contract.CONTACT), collector.on_contact
            )
        for rid in robots or (robot,):
            EpochKeeper(self.observer, rid)
        if collector is not None and not robots:
            self.observer.subscribe_raw(contract.robot_keys(robot), collector.on_raw)
        if faults is not None:
            self._schedule(faults)

    def _schedule(self, plan: FaultPlan) -> None:
        for name in sorted({f.name for f in plan.links}):
            self.net.link(name, plan.link_schedule(name))
        rt, clock = self.rt, self.clock
        actions = {"kill": rt.kill, "term": rt.term, "freeze": rt.freeze, "thaw": rt.thaw}
        for fault in plan.processes:
            clock.call_at(fault.at_s, actions[fault.action], fault.name)
            if fault.action == "freeze" and fault.freeze_s is not None:
                clock.call_at(fault.at_s + fault.freeze_s, rt.thaw, fault.name)
            log.info("fault: %s %s at %g s", fault.action, fault.name, fault.at_s)

    def start(self) -> None:
        """Build and start every component at simulated time 0, in profile order."""
        for name in self.order:
            self.rt.start(name)
        log.info("all %d components started on the simulated clock", len(self.order))

    def failed_critical(self) -> list[str]:
        """Critical processes down for good (failed, or exited and not restarted): the run
        stops with an error, as on the wall clock."""
        return [n for n in self.rt.down() if n in self.critical]

    def run(
        self,
        duration: float,
        should_stop: Callable[[], bool],
        on_live: Callable[[float], None] | None = None,
    ) -> float:
        """Run for ``duration`` simulated seconds (0: until ``should_stop()``); returns the
        wall seconds it took."""
        elapsed = stopwatch()
        if on_live is not None:

            def live() -> None:
                on_live(self.clock.monotonic())
                self.clock.call_later(_LIVE_PERIOD_S, live)

            self.clock.call_later(_LIVE_PERIOD_S, live)

        def stop() -> bool:
            return (self.rt.any_down and bool(self.failed_critical())) or should_stop()

        # The run makes millions of short-lived objects: the cyclic collector's default pace
        # (gen0 every 700 allocations) costs ~10 % of the run (bench/bench_simclock.py). What
        # exists at the start (modules, configs) is frozen out of its scans and gen0 waits for
        # 20 000 allocations (our tuning).
        threshold = gc.get_threshold()
        gc.freeze()
        gc.set_threshold(20_000, threshold[1], threshold[2])
        try:
            self.clock.run(until=duration or None, stop=stop)
        finally:
            gc.set_threshold(*threshold)
            gc.unfreeze()
        return elapsed()

    def status(self, component: str, robot: str | None = None) -> dict[str, Any] | None:
        """``component``'s status reply (of the fleet's ``robot`` when given)."""
        from components.bus import query_status

        node = self.observers.get(robot or self.robot, self.observer)
        return query_status(node, component) if component else None

    def restarts_of(self, robot: str) -> int:
        """Restarts of the fleet's ``robot``'s processes (``<name>@<robot>``)."""
        return sum(p.restarts for n, p in self.rt.processes.items() if n.endswith(f"@{robot}"))

    def stop(self) -> None:
        self.rt.stop_all()
        # what the last components sent on their way out still arrives
        self.clock.run(until=self.clock.monotonic() + 0.01)
        self.observer.close()
        for node in self.observers.values():
            node.close()


def parse_speed(text: str) -> float | None:
    """``max`` -> None (as fast as possible); a positive number -> that factor."""
    if text == "max":
        return None
    bad = argparse.ArgumentTypeError(f"must be 'max' or a positive number, got {text!r}")
    try:
        value = float(text)
    except ValueError:
        raise bad from None
    if not (value > 0 and value < float("inf")):
        raise bad
    return value


def log_components_to(path: Path) -> None:
    """On the simulated clock the components log to one file (``<run-dir>/logs/sim.log``);
    the terminal shows the launcher's lines only, as on the wall clock."""
    handler = logging.FileHandler(path)
    handler.setFormatter(logging.Formatter("%(name)s %(levelname)s %(message)s"))
    root = logging.getLogger()
    for h in root.handlers:
        if isinstance(h, logging.StreamHandler) and not isinstance(h, logging.FileHandler):
            h.addFilter(lambda record: record.name.startswith("ddr.launch"))
    root.addHandler(handler)


def run_resolved(
    profile: Profile,
    values: dict[str, str],
    procs: Sequence[ResolvedProcess],
    *,
    duration: float,
    speed: float | None = None,
    faults: FaultPlan | None = None,
    keep: bool = True,
    record: Any | None = None,
    sinks: Sequence[Any] = (),
    should_stop: Callable[[], bool] = lambda: False,
    on_live: Callable[[SimRun, float], None] | None = None,
    meter: bool = False,
    keep_messages: bool = False,
    formation: Any = None,
    plots: bool = False,
) -> Outcome:
    """Run resolved processes on the simulated clock for ``duration`` simulated seconds (0:
    until ``should_stop()``); the seed is ``values["seed"]``. The caller has checked them
    (:func:`check_simulable`). ``keep``: the summary's figures, in bounded memory, and with
    ``plots`` the plots' series (``collector.plots``: ``--plots``; a run without them skips
    their cost per message); ``keep_messages``: also every message (``collector.snapshot()``).
    A fleet profile's run (:func:`_run_fleet`) measures ``formation``'s error (a
    :class:`~components.core.formation.Formation`, or None)."""
    from components.monitor.collect import Collector
    from components.monitor.summary import ask_status, frames_from_status

    seed = int(values.get("seed") or 0)
    if profile.robots:
        return _run_fleet(
            profile,
            values,
            procs,
            duration,
            speed,
            faults,
            keep,
            record,
            seed,
            should_stop,
            meter,
            formation,
            sinks,
        )
    collector = Collector(
        values["robot"],
        keep=keep,
        record=record,
        sinks=sinks,
        messages=keep_messages,
        expect_s=duration,
        plots=plots,
    )
    sim = SimRun(
        procs, values["robot"], seed, speed, faults=faults, collector=collector, meter=meter
    )
    sim.start()
    live = None if on_live is None else (lambda t: on_live(sim, t))
    wall_s = sim.run(duration, should_stop, live)
    t_end = sim.clock.monotonic()
    status = ask_status(sim.status, {p.spec.component for p in procs})
    frames = frames_from_status(status.get(profile.frames_component))
    # what the fault file's links did and what was published, as the components counted
    faults_seen = {
        n: dict(sorted(k.model.counters.items())) for n, k in sorted(sim.net.links.items())
    }
    published = {} if collector.stream is None else dict(sorted(collector.stream.counts.items()))
    sim.stop()
    summary = run_summary(
        profile,
        values,
        collector.stream,
        clock="sim",
        seed=seed,
        duration=t_end,
        restarts=sim.rt.restarts,
        frames=frames,
        status=status,
        down=sim.rt.down(),
    )
    if collector.stream is not None:
        for name, counters in faults_seen.items():
            summary["links"].setdefault(name, {})["faults"] = counters
        summary["links"]["published"] = published
    return Outcome(summary, collector, wall_s, sim.failed_critical(), sim=sim)


def _ask(ask: Callable[[str], Any], component: str) -> Any:
    """One component's status (None when it does not answer), as ``ask_status`` asks it."""
    from components.monitor.summary import ask_status

    return ask_status(ask, {component}).get(component)


def _run_fleet(
    profile: Profile,
    values: dict[str, str],
    procs: Sequence[ResolvedProcess],
    duration: float,
    speed: float | None,
    faults: FaultPlan | None,
    keep: bool,
    record: Any | None,
    seed: int,
    should_stop: Callable[[], bool] = lambda: False,
    meter: bool = False,
    formation: Any = None,
    sinks: Sequence[Any] = (),
) -> Outcome:
    """A fleet profile's run: each robot observed on its own keys, its summary made as a
    single robot's, and the fleet's figures around them
    (:func:`components.monitor.fleet.fleet_summary`)."""
    from components.monitor.fleet import FleetCollector

    collector = FleetCollector(
        profile.robots, keep=keep, record=record, formation=formation, sinks=sinks
    )
    sim = SimRun(
        procs, values["robot"], seed, speed, faults=faults, collector=collector, meter=meter
    )
    sim.start()
    wall_s = sim.run(duration, should_stop)
    t_end = sim.clock.monotonic()
    restarts = {rid: sim.restarts_of(rid) for rid in profile.robots}
    summary = fleet_run_summary(
        profile,
        values,
        collector,
        lambda rid, comp: _ask(lambda c: sim.status(c, rid), comp),
        restarts,
        clock="sim",
        seed=seed,
        duration=t_end,
        down=sim.rt.down(),
    )
    sim.stop()
    return Outcome(summary, collector, wall_s, sim.failed_critical(), sim=sim)


def run_profile(
    profile: Profile | str,
    overrides: dict[str, Any] | None = None,
    *,
    duration: float,
    seed: int = 0,
    faults: str | Path | None = None,
    settings: Mapping[str, Mapping[str, Any]] | None = None,
    **kwargs: Any,
) -> Outcome:
    """``deploy/launch <profile> --clock sim [--set VAR=VALUE]... --seed N --faults FILE`` as a
    function, for the tests, benches and experiments: ``overrides`` are the profile variables
    to set, ``settings`` process name -> its component's TOML table given as an object (in
    place of its ``--config`` file); the collector keeps every message unless
    ``keep_messages=False``."""
    from deploy.faults import WallFaults
    from deploy.profile import load_profile, resolve, resolve_vars

    if isinstance(profile, str):
        profile = load_profile(profile)
    values = resolve_vars(profile, {**(overrides or {}), "seed": seed})
    plan = None
    if faults is not None:
        loaded = WallFaults.load(faults, profile, values)
        values.update(loaded.occlusion_vars())
        values.update(loaded.disturbance_vars())
        plan = loaded.plan
    procs = resolve(profile, values, sys.executable)
    check_simulable(profile, procs)
    for name, table in (settings or {}).items():
        procs = with_settings(procs, name, table)
    kwargs.setdefault("keep_messages", kwargs.get("keep", True))
    return run_resolved(profile, values, procs, duration=duration, faults=plan, **kwargs)
