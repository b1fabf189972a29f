"""``deploy/launch <profile>`` (``--clock wall``): one process per component, over zenoh, in
real time.

Each process of the profile is started once the one before it is ready (its liveliness token
``ddr/<robot>/alive/<comp>``, seen through the launcher's own bus session, :class:`BusWatch`),
supervised (:mod:`deploy.supervisor`: restarts with backoff by the profile's policy) and
stopped cleanly at the end. A router the launcher's session connects to is checked first
(:func:`router_unusable`). With a collector the run's messages are kept and the summary is
made from them (:func:`deploy.outcome.run_summary`), as on the simulated clock
(:mod:`deploy.simrun`, which this module mirrors).
"""

from __future__ import annotations

import logging
import re
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from components import contract
from components.mission import EpochKeeper
from deploy.faults import WallFaults
from deploy.outcome import Outcome, fleet_run_summary, run_summary
from deploy.profile import Profile, ResolvedProcess, fill
from deploy.supervisor import StartError, Supervisor

log = logging.getLogger("ddr.launch")

#: Period of the supervision loop, in seconds.
_POLL_S = 0.05


class BusWatch:
    """The launcher's own bus session: liveliness of the components, and the collector.

    Opened on first use (so that a router process in the profile can be started first).
    """

    def __init__(
        self,
        robot: str,
        mode: str,
        listen: Sequence[str],
        connect: Sequence[str],
        collector: Any | None = None,
        zenoh_config: str | None = None,
        open_timeout_s: float | None = None,
        robots: Sequence[str] = (),
    ) -> None:
        self.robot = robot
        #: A fleet's robots: liveliness of every robot's components (``<robot>/<component>``),
        #: each robot's keys to the fleet collector.
        self.robots = tuple(robots)
        self.open_timeout_s = open_timeout_s
        self.mode = mode
        self.listen = tuple(listen)
        self.connect = tuple(connect)
        self.collector = collector
        self.zenoh_config = zenoh_config or None
        self.node: Any | None = None
        self._alive: set[str] = set()
        self._lock = threading.Lock()

    def open(self) -> None:
        if self.node is not None:
            return
        from components import bus

        try:
            options = bus.BusOptions(
                robot=self.robot,
                mode=self.mode,
                listen=self.listen,
                connect=self.connect,
                zenoh_config=self.zenoh_config,
                open_timeout_s=self.open_timeout_s,
            )
            self.node = bus.open_node(
                "launcher", options, {"listen": list(self.listen), "connect": list(self.connect)}
            )
        except bus.BusError as exc:
            raise StartError(f"the launcher's bus session: {exc}") from None
        for rid in self.robots or (self.robot,):
            EpochKeeper(self.node, rid)
        if self.robots:
            self.node.transport.watch_tokens(
                contract.alive_key("*", "*"), lambda k, alive: self._on_alive(_fleet_name(k), alive)
            )
        else:
            self.node.watch_alive(self._on_alive)
        if self.collector is not None and self.robots:
            for rid in self.robots:
                self.node.subscribe_raw(contract.robot_keys(rid), self.collector.on_raw_of(rid))
            self.node.subscribe_raw(
                contract.key(contract.FLEET, contract.CONTACT), self.collector.on_contact
            )
        elif self.collector is not None:
            self.node.subscribe_raw(contract.robot_keys(self.robot), self.collector.on_raw)
        log.info(
            "bus: %s session, listen %s, connect %s",
            self.mode,
            list(self.listen),
            list(self.connect),
        )

    def _on_alive(self, component: str, alive: bool) -> None:
        with self._lock:
            (self._alive.add if alive else self._alive.discard)(component)

    def alive(self, component: str) -> bool:
        self.open()
        with self._lock:
            return component in self._alive

    def alive_set(self) -> set[str]:
        with self._lock:
            return set(self._alive)

    def status(
        self, component: str, timeout: float = 2.0, robot: str | None = None
    ) -> dict[str, Any] | None:
        """``component``'s status reply (of the fleet's ``robot`` when given)."""
        if self.node is None or not component:
            return None
        import msgpack

        from components import bus

        if robot is None:
            return bus.query_status(self.node, component, timeout=timeout)
        payload = self.node.transport.get(contract.status_key(robot, component), timeout)
        return None if payload is None else msgpack.unpackb(payload, raw=False)

    def close(self) -> None:
        if self.node is not None:
            self.node.close()
            self.node = None


def _fleet_name(key: str) -> str:
    """``ddr/<robot>/alive/<component>`` -> ``<robot>/<component>``."""
    parts = key.split("/")
    return f"{parts[1]}/{parts[-1]}"


def _variable(template: str) -> str:
    """The profile variable a ``[bus] connect`` entry is, ``"{router}"`` -> ``router`` ("" when
    the entry is not one variable)."""
    return template[1:-1] if re.fullmatch(r"\{\w+\}", template) else ""


def router_unusable(
    connect: Sequence[tuple[str, str]], procs: Sequence[ResolvedProcess], kind: str = "router"
) -> str | None:
    """Why the endpoints the launcher's session connects to (a router, or a peer: ``kind``)
    cannot be used, or None. ``connect`` holds (endpoint, the profile variable it comes from,
    "" when none), so the message names what to ``--set``.

    A host that does not resolve is refused at once. A router this launch does not start
    itself (another machine's host group) must accept connections within the readiness
    timeout of the first process; a router it starts (a ``ready = "tcp"`` process on the same
    port, whatever the protocol or the host's spelling) is judged by that process's readiness.
    Nothing has been started when this refuses, so nothing is left retrying.
    """
    from components import zenoh_transport

    def port(ep: str) -> str:
        return ep.partition("?")[0].partition("#")[0].rpartition(":")[2]

    served = {port(p.ready_endpoint) for p in procs if p.spec.ready == "tcp"}
    timeout = procs[0].spec.ready_timeout_s if procs else 0.0
    for ep, var in connect:
        fix = f"--set {var or 'VAR'}=tcp/<host>:<port>"
        why = zenoh_transport.unresolved(ep)
        if why is not None:
            return f"{kind} {ep}: {why}; set its address with {fix}"
        if port(ep) in served:
            continue
        deadline = time.monotonic() + timeout
        why = zenoh_transport.unreachable(ep)
        if why is not None:
            log.info("waiting up to %g s for the %s at %s: %s", timeout, kind, ep, why)
        while why is not None and time.monotonic() < deadline:
            time.sleep(0.2)
            why = zenoh_transport.unreachable(ep)
        if why is not None:
            return (
                f"{kind} {ep} not reachable after {timeout:g} s: {why}; is the host group "
                f"that listens there running, and is {fix} its address?"
            )
    return None


def _fleet_status(watch: BusWatch, procs: Sequence[ResolvedProcess]) -> dict[tuple[str, str], Any]:
    """Every fleet process's status reply, ``(robot, component)`` -> reply (None when it does
    not answer), asked before the processes stop."""
    from components.monitor.summary import LINK_COMPONENTS

    out: dict[tuple[str, str], Any] = {}
    for proc in procs:
        if proc.spec.component in LINK_COMPONENTS:
            try:
                out[proc.robot, proc.spec.component] = watch.status(
                    proc.spec.component, robot=proc.robot
                )
            except (ValueError, RuntimeError) as exc:  # a bus error: judged without it
                log.warning("no status from %s: %s", proc.name, exc)
    return out


def run_resolved(
    profile: Profile,
    values: dict[str, str],
    procs: Sequence[ResolvedProcess],
    *,
    duration: float,
    log_dir: Any,
    faults: WallFaults | None = None,
    observe: bool = False,
    keep: bool = False,
    summary: bool = False,
    record: Any | None = None,
    sinks: Sequence[Any] = (),
    should_stop: Callable[[], bool] = lambda: False,
    on_live: Callable[[str, float], None] | None = None,
    grace: float = 5.0,
    seed: Any = None,
    formation: Any = None,
) -> Outcome:
    """Start, supervise and stop resolved processes on the wall clock, for ``duration``
    seconds once all are ready (0: until ``should_stop()``).

    ``observe`` opens the collector (the summary's figures and the plots' series with
    ``keep``, computed as the messages arrive; the recording ``record``; the live ``sinks``);
    ``summary`` makes the run summary from them and the components' status replies.
    ``on_live(line, now)`` is shown the live status line. Logs go to ``log_dir``. A fleet
    profile's run watches and collects every robot (:class:`BusWatch` ``robots``) and
    measures ``formation``'s error (:func:`deploy.outcome.fleet_run_summary`).
    """
    # An entry that resolves to "" is dropped: a variable that leaves the session one side
    # (the fleet's bus_connect on the arena's machine, bus_listen on the other).
    named = [(fill(e, values), _variable(e)) for e in profile.bus.connect]
    named = [(e, var) for e, var in named if e]
    connect = [e for e, _ in named]
    why = router_unusable(named, procs, "router" if profile.bus.mode == "client" else "peer")
    if why:
        log.error("%s", why)
        return Outcome(None, None, 0.0, error=why)
    collector = None
    if observe and profile.robots:
        from components.monitor.fleet import FleetCollector

        collector = FleetCollector(
            profile.robots, keep=keep, record=record, formation=formation, sinks=sinks
        )
    elif observe:
        from components.monitor.collect import Collector

        collector = Collector(
            values["robot"], keep=keep, record=record, sinks=list(sinks), expect_s=duration
        )
    watch = BusWatch(
        values["robot"],
        profile.bus.mode,
        [e for e in (fill(e, values) for e in profile.bus.listen) if e],
        connect,
        collector,
        zenoh_config=fill(profile.bus.zenoh_config, values),
        open_timeout_s=procs[0].spec.ready_timeout_s if procs else None,
        robots=profile.robots,
    )
    sup = Supervisor(procs, log_dir, alive=watch.alive)
    expected = [p.spec.component for p in procs]
    failed: list[str] = []
    error = ""
    started = time.monotonic()
    t_ready: float | None = None
    frames = status = None
    log.info(
        "profile %s (%s), %d processes, logs in %s", profile.name, profile.path, len(procs), log_dir
    )
    fleet_status: dict[tuple[str, str], Any] = {}
    try:
        if sup.start_all(should_stop=should_stop):
            t_ready = time.monotonic()
            log.info("all %d processes ready in %.1f s", len(procs), t_ready - started)
            if faults is not None:
                faults.start(sup)  # the fault file's times count from here
            if observe:
                watch.open()
            while not should_stop():
                now = time.monotonic()
                if duration and now - t_ready >= duration:
                    log.info("duration %.1f s reached", duration)
                    break
                sup.poll()
                failed = sup.failed_critical()
                if failed:
                    log.error("critical process(es) down for good: %s", failed)
                    break
                if on_live is not None and collector is not None and not profile.robots:
                    line = collector.status_line(
                        time.time_ns(), watch.alive_set(), expected, now - t_ready
                    )
                    on_live(line, now)
                time.sleep(_POLL_S)
    except StartError as exc:
        log.error("%s", exc)
        error = str(exc)
    finally:
        elapsed = 0.0 if t_ready is None else time.monotonic() - t_ready
        try:
            if summary and watch.node is not None and profile.robots:
                fleet_status = _fleet_status(watch, procs)
            elif summary and watch.node is not None:
                from components.monitor.summary import ask_status, frames_from_status

                status = ask_status(watch.status, expected)
                frames = frames_from_status(status.get(profile.frames_component))
        finally:
            if faults is not None:
                faults.close()  # proxies, pending actions; thaws what it froze
            codes = sup.stop_all(grace_s=grace)
            log.info("stopped; exit codes %s; restarts %d", codes, sup.restarts)
            watch.close()
    if collector is None:
        return Outcome(None, None, elapsed, failed, error)
    out_summary = None
    if summary and profile.robots:
        restarts = {
            rid: sum(c.restarts for c in sup.children if c.proc.robot == rid)
            for rid in profile.robots
        }
        restarts[profile.robots[0]] -= sum(  # one robot: the arena runs as that robot
            c.restarts
            for c in sup.children
            if c.proc.robot == profile.robots[0] and c.proc.spec.robot_index is None
        )
        out_summary = fleet_run_summary(
            profile,
            values,
            collector,
            lambda rid, comp: fleet_status.get((rid, comp)),
            restarts,
            clock="wall",
            seed=seed,
            duration=elapsed,
            exit_codes=codes,
        )
    elif summary:
        out_summary = run_summary(
            profile,
            values,
            collector.stream,
            clock="wall",
            seed=seed,
            duration=elapsed,
            restarts=sup.restarts,
            frames=frames,
            status=status,
            exit_codes=codes,
        )
    return Outcome(out_summary, collector, elapsed, failed, error)
