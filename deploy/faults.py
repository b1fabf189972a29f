"""The fault file of ``deploy/launch <profile> --faults FILE.toml``: one schedule, both clocks.

::

    [[link]]                 # faults on a UDP link, for the whole run or a window
    name = "camera"          # "camera" (camera -> bridge) or "wheels" (gateway -> ESPino)
    loss = 0.1               # probabilities 0..1
    duplicate = 0.0
    reorder = 0.1
    delay_ms = 0.0
    jitter_ms = 0.0
    start_s = 0.0            # optional window (seconds after the run is ready)
    stop_s = 1e9
    [[process]]
    at_s = 20.0
    action = "kill"          # kill | term | freeze | thaw
    name = "controller"      # a process name of the profile
    freeze_s = 1.5           # freeze only: thaw after this long
    [[occlusion]]            # the camera loses the fiducial
    at_s = 12.0
    for_s = 1.0
    robot = "r03"            # a fleet: that robot's fiducial only (optional)
    [[disturbance]]          # the emulated world: firmware_sim/disturbance.py
    kind = "drift"           # drift | slope | slip_patch | push | payload | torque
    at_s = 10.0
    for_s = 20.0
    speed_mps = 0.05

:func:`load_faults` parses and checks it into a :class:`FaultPlan` (pure: no sockets, no
threads, no clock); every time counts from the moment the run is ready. A bad file is a
:class:`ConfigError` naming the file, the key and the value, before anything starts.

On the simulated clock the plan is applied inside the run (the links' :class:`FaultSchedule`
from :meth:`FaultPlan.link_schedule` drive :class:`components.core.faults.FaultModel`). On the
wall clock :class:`WallFaults` applies it for the launcher: a :class:`deploy.faultproxy.FaultProxy`
thread per faulted link (the sender's destination port moved to the proxy through the
profile variables ``camera_dest_port`` / ``gateway_dest_port``), the process actions through
:class:`deploy.chaos.ChaosRunner` on the supervisor's pids, and occlusions as the camera
emulator's ``--occlude-at`` / ``--occlude-for`` (profile variables ``occlude_at``,
``occlude_for``); disturbances as the emulated robot's ``--disturbances FILE`` (profile variable
``disturbances``). The format and how each clock applies it: ``deploy/profiles/README.md``,
"Faults".
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import signal
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from components.core.faults import FaultConfigError, FaultParams, FaultSchedule, Phase
from components.settings import ConfigError, read_toml
from firmware_sim import disturbance
from firmware_sim.disturbance import Disturbance

if TYPE_CHECKING:  # only for annotations: the parser itself needs neither
    from deploy.chaos import ChaosAction, ChaosEvent
    from deploy.faultproxy import FaultProxy
    from deploy.profile import Profile
    from deploy.supervisor import Supervisor

log = logging.getLogger("ddr.faults")

#: Link names: "camera" (camera -> vision bridge), "wheels" (gateway -> ESPino).
LINKS = ("camera", "wheels")
#: Process actions: SIGKILL, SIGTERM, SIGSTOP (then SIGCONT after ``freeze_s`` if given), SIGCONT.
ACTIONS = ("kill", "term", "freeze", "thaw")
#: Seed of each link's fault model by default (one file, one sequence of decisions per link).
LINK_SEEDS = {"camera": 1, "wheels": 2}

#: File key of each FaultParams field of a ``[[link]]`` table (the file spells ``dup`` out).
_LINK_PARAMS = {
    "loss": "loss",
    "duplicate": "dup",
    "reorder": "reorder",
    "delay_ms": "delay_ms",
    "jitter_ms": "jitter_ms",
}
_PROBABILITIES = ("loss", "duplicate", "reorder")
_KEYS = {
    "link": ("name", *_LINK_PARAMS, "start_s", "stop_s"),
    "process": ("at_s", "action", "name", "freeze_s"),
    "occlusion": ("at_s", "for_s", "every_s", "robot"),
    "disturbance": (),  # checked by firmware_sim.disturbance.parse
}
_MAX_S = 1e9  # longest time accepted (about 31 years); stop_s may also be inf
_MAX_MS = 999_999.0  # longest delay or jitter (FaultParams: below 1e6 ms)


@dataclass(frozen=True)
class LinkFault:
    """Fault settings on link ``name`` for ``start_s <= t < stop_s`` (seconds after ready)."""

    name: str
    params: FaultParams
    start_s: float = 0.0
    stop_s: float = math.inf


@dataclass(frozen=True)
class ProcessFault:
    """``action`` on process ``name`` at ``at_s`` seconds after ready.

    ``freeze`` with ``freeze_s`` thaws it that long after; without, it stays frozen until a
    ``thaw`` (or the end of the run).
    """

    at_s: float
    action: str
    name: str
    freeze_s: float | None = None


@dataclass(frozen=True)
class Occlusion:
    """The camera loses the fiducial at ``at_s`` for ``for_s`` seconds (and again every
    ``every_s`` seconds after, when set); in a fleet, ``robot``'s only when set."""

    at_s: float
    for_s: float
    every_s: float | None = None
    robot: str | None = None


@dataclass(frozen=True)
class FaultPlan:
    """A checked fault file (tables in file order)."""

    links: tuple[LinkFault, ...]
    processes: tuple[ProcessFault, ...]
    occlusions: tuple[Occlusion, ...]
    path: Path
    disturbances: tuple[Disturbance, ...] = ()

    def link_schedule(self, name: str) -> FaultSchedule | None:
        """Link ``name``'s settings over time (seconds after ready), None when unfaulted.

        One phase per ``[[link]]`` table of that link; no faults outside them (and before the
        run is ready: schedule time is negative then).
        """
        if name not in LINKS:
            raise ValueError(f"unknown link {name!r} (links: {', '.join(LINKS)})")
        phases = [Phase(lf.start_s, lf.stop_s, lf.params) for lf in self.links if lf.name == name]
        return FaultSchedule(FaultParams(), phases) if phases else None

    def describe(self) -> list[str]:
        """One line per fault, for logs."""
        out = []
        for lf in self.links:
            p = lf.params
            out.append(
                f"link {lf.name}: loss {p.loss:g}, duplicate {p.dup:g}, reorder {p.reorder:g}, "
                f"delay {p.delay_ms:g} ms, jitter {p.jitter_ms:g} ms, "
                f"from {lf.start_s:g} s to {lf.stop_s:g} s"
            )
        for pf in self.processes:
            extra = f", thaw after {pf.freeze_s:g} s" if pf.freeze_s is not None else ""
            out.append(f"process {pf.name}: {pf.action} at {pf.at_s:g} s{extra}")
        for oc in self.occlusions:
            again = f", again every {oc.every_s:g} s" if oc.every_s is not None else ""
            out.append(f"occlusion at {oc.at_s:g} s for {oc.for_s:g} s{again}")
        out += [d.describe() for d in self.disturbances]
        return out


def link_seed(name: str, seed: int | None = None) -> int:
    """Seed of link ``name``'s fault model: :data:`LINK_SEEDS`, or derived from a run's seed."""
    return LINK_SEEDS[name] if seed is None else 1000 * seed + LINK_SEEDS[name]


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


class _Checker:
    """Builds the errors of one file: ``<file>: <key> = <value>: <reason>``."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def error(self, key: str, value: Any, reason: str) -> ConfigError:
        return ConfigError(f"{self.path}: {key} = {_show(value)}: {reason}")

    def number(
        self, key: str, value: Any, *, low: float = 0.0, high: float = _MAX_S, inf: bool = False
    ) -> float:
        """A real number in [low, high] (``inf`` allows +inf too)."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, value, "must be a number")
        v = float(value)
        if math.isnan(v) or (math.isinf(v) and not (inf and v > 0)):
            raise self.error(key, value, "must be a finite number")
        if v < low:
            raise self.error(key, value, f"must be >= {low:g} (a negative time is refused)")
        if v > high and not (inf and math.isinf(v)):
            raise self.error(key, value, f"must be <= {high:g}")
        return v

    def positive(self, key: str, value: Any) -> float:
        v = self.number(key, value)
        if v <= 0.0:
            raise self.error(key, value, "must be > 0 s")
        return v

    def probability(self, key: str, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, value, "must be a probability (a number in 0..1)")
        v = float(value)
        if not 0.0 <= v <= 1.0:  # NaN fails too
            raise self.error(key, value, "must be a probability in 0..1")
        return v

    def name(self, key: str, value: Any, known: Sequence[str], what: str) -> str:
        if not isinstance(value, str) or value not in known:
            raise self.error(key, value, f"unknown {what} (known: {', '.join(known)})")
        return value

    def table(self, kind: str, i: int, raw: Any, required: Sequence[str]) -> str:
        where = f"{kind}[{i}]"
        if not isinstance(raw, dict):
            raise self.error(where, raw, f"must be a table ([[{kind}]])")
        for key in raw:
            if key not in _KEYS[kind]:
                raise self.error(
                    f"{where}.{key}", raw[key], f"unknown key (known: {', '.join(_KEYS[kind])})"
                )
        for key in required:
            if key not in raw:
                raise ConfigError(f"{self.path}: {where}.{key}: missing (required)")
        return where


def _link(c: _Checker, i: int, raw: Any) -> LinkFault:
    where = c.table("link", i, raw, ("name",))
    name = c.name(f"{where}.name", raw["name"], LINKS, "link")
    fields = {}
    for key, field in _LINK_PARAMS.items():
        if key in raw:
            if key in _PROBABILITIES:
                fields[field] = c.probability(f"{where}.{key}", raw[key])
            else:  # the model's delays are below 1e6 ms
                fields[field] = c.number(f"{where}.{key}", raw[key], high=_MAX_MS)
    start = c.number(f"{where}.start_s", raw.get("start_s", 0.0))
    stop = c.number(f"{where}.stop_s", raw.get("stop_s", math.inf), inf=True)
    if not stop > start:
        raise c.error(f"{where}.stop_s", raw.get("stop_s"), f"must be > start_s ({start:g})")
    try:
        params = FaultParams(**fields)
    except FaultConfigError as exc:  # delay_ms/jitter_ms beyond the model's range
        raise ConfigError(f"{c.path}: {where}: {exc}") from None
    return LinkFault(name, params, start, stop)


def _process(c: _Checker, i: int, raw: Any, names: Sequence[str]) -> ProcessFault:
    where = c.table("process", i, raw, ("at_s", "action", "name"))
    at = c.number(f"{where}.at_s", raw["at_s"])
    action = c.name(f"{where}.action", raw["action"], ACTIONS, "action")
    name = c.name(f"{where}.name", raw["name"], names, "process of the profile")
    freeze_s = None
    if "freeze_s" in raw:
        if action != "freeze":
            raise c.error(f"{where}.freeze_s", raw["freeze_s"], f"is for freeze only, not {action}")
        freeze_s = c.positive(f"{where}.freeze_s", raw["freeze_s"])
    return ProcessFault(at, action, name, freeze_s)


def _occlusion(c: _Checker, i: int, raw: Any) -> Occlusion:
    where = c.table("occlusion", i, raw, ("at_s", "for_s"))
    robot = raw.get("robot")
    if robot is not None and not (isinstance(robot, str) and robot):
        raise c.error(f"{where}.robot", robot, "must be a robot id of the fleet (r01..rNN)")
    oc = Occlusion(
        c.number(f"{where}.at_s", raw["at_s"]),
        c.positive(f"{where}.for_s", raw["for_s"]),
        robot=robot,
    )
    if "every_s" not in raw:
        return oc
    every = c.positive(f"{where}.every_s", raw["every_s"])
    if every <= oc.for_s:
        raise c.error(
            f"{where}.every_s", raw["every_s"], f"must be longer than for_s ({oc.for_s:g})"
        )
    return Occlusion(oc.at_s, oc.for_s, every, robot)


def load_faults(path: str | Path, process_names: Sequence[str]) -> FaultPlan:
    """Read and check a fault file; ``process_names`` are the profile's process names.

    Raises :class:`ConfigError` (the file, the key and the value) for an unreadable file,
    invalid TOML, an unknown table or key, an unknown link, process or action, a probability
    outside 0..1, a negative (or non-finite) time, a window with ``stop_s <= start_s``, two
    overlapping windows on the same link, or ``freeze_s`` on another action than freeze.
    """

    path = Path(path)
    doc = read_toml(path)
    c = _Checker(path)
    for key, value in doc.items():
        if key not in _KEYS:
            raise c.error(
                key, value, f"unknown table (known: {', '.join(f'[[{k}]]' for k in _KEYS)})"
            )
        if not isinstance(value, list):
            raise c.error(key, value, f"must be an array of tables ([[{key}]])")
    names = tuple(process_names)
    links = tuple(_link(c, i, t) for i, t in enumerate(doc.get("link", [])))
    for i, a in enumerate(links):
        for j, b in enumerate(links[:i]):
            if a.name == b.name and a.start_s < b.stop_s and b.start_s < a.stop_s:
                raise c.error(
                    f"link[{i}].start_s",
                    a.start_s,
                    f"window {a.start_s:g}..{a.stop_s:g} s overlaps link[{j}] "
                    f"({b.start_s:g}..{b.stop_s:g} s) on the same link {a.name!r}",
                )
    # the disturbance tables' errors already name the file, the table, the key and the value
    disturbances = disturbance.parse(doc.get("disturbance", []), str(path))
    return FaultPlan(
        links=links,
        processes=tuple(_process(c, i, t, names) for i, t in enumerate(doc.get("process", []))),
        occlusions=tuple(_occlusion(c, i, t) for i, t in enumerate(doc.get("occlusion", []))),
        path=path,
        disturbances=disturbances,
    )


# -- the wall clock: deploy/launch -------------------------------------------------------------

#: Per link: (variable the sender's destination port comes from, the receiver's port variable,
#: the host variable both use, or 127.0.0.1 without it).
LINK_VARS = {
    "camera": ("camera_dest_port", "tuio_port", "tuio_host"),
    "wheels": ("gateway_dest_port", "espino_port", "espino_host"),
}
#: The camera emulator's occlusion switches, as profile variables.
OCCLUSION_VARS = ("occlude_at", "occlude_for")
#: The emulated robot's disturbance file (``ddr-firmware-sim --disturbances``), a profile variable.
DISTURBANCE_VAR = "disturbances"


def chaos_action(pf: ProcessFault) -> ChaosAction:
    """The :class:`deploy.chaos.ChaosAction` of a process fault (freeze without freeze_s is a
    plain SIGSTOP, thaw a SIGCONT)."""
    from deploy.chaos import ChaosAction

    return ChaosAction(pf.at_s, pf.action, pf.name, pf.freeze_s)


def _int_or_none(text: str | None) -> int | None:
    try:
        return None if text in (None, "") else int(text)
    except ValueError:
        return None


def _users(profile: Profile, var: str, names: Sequence[str] | None = None) -> list[str]:
    """Processes of ``profile`` (of ``names`` if given) whose templates use ``{var}``."""
    from deploy.profile import _template_names, _templates

    return [
        p.name
        for p in profile.processes
        if (names is None or p.name in names)
        and any(var in _template_names(t) for t in _templates(p))
    ]


class WallFaults:
    """A fault plan applied on the wall clock by ``deploy/launch``.

    :meth:`load` parses the file (no side effects). :meth:`bind` (before anything starts)
    checks it against the profile, starts one proxy per faulted link and returns the template
    variables that point the senders at the proxies and give the camera emulator its
    occlusion; the proxies forward unfaulted until :meth:`start` (the run is ready), from when
    every time of the file counts. :meth:`close` stops the process actions, thaws what they
    froze, stops the proxies and writes ``<run_dir>/faults.json`` (the proxies' counters and
    every action taken).
    """

    def __init__(
        self,
        plan: FaultPlan,
        profile: Profile,
        values: Mapping[str, str],
        host_group: str | None = None,
    ) -> None:
        self.plan = plan
        self.profile = profile
        self.values = dict(values)
        self.here = [p.name for p in profile.select(host_group)]
        self.run_dir = Path(self.values.get("run_dir", "out"))
        self.proxies: dict[str, tuple[FaultProxy, threading.Thread]] = {}
        self.events: list[ChaosEvent] = []
        self._runner: Any = None
        self._thread: threading.Thread | None = None
        self._sup: Supervisor | None = None
        self._lock = threading.Lock()
        self._notes: list[str] = []
        self._ready_ns: int | None = None
        self._at_ready: dict[str, dict[str, int]] = {}

    @classmethod
    def load(
        cls,
        path: str | Path,
        profile: Profile,
        values: Mapping[str, str],
        host_group: str | None = None,
    ) -> WallFaults:
        """Parse ``path`` for ``profile``, whose ``host_group`` (None: all) starts here;
        ``values`` are the resolved template variables. Raises :class:`ConfigError`."""
        names = [p.name for p in profile.processes]
        return cls(load_faults(path, names), profile, values, host_group)

    def _where(self, kind: str, i: int, key: str, value: Any) -> str:
        return f"{self.plan.path}: {kind}[{i}].{key} = {_show(value)}"

    def occlusion_vars(self) -> dict[str, str]:
        """The camera emulator's occlusion variables (both clocks); raises ConfigError."""
        plan, profile = self.plan, self.profile
        if not plan.occlusions:
            return {}
        first = self._where("occlusion", 0, "at_s", plan.occlusions[0].at_s)
        cams = [p.name for p in profile.processes if p.component == "camera_sim"]
        if not cams:
            raise ConfigError(
                f"{first}: profile {profile.path} has no camera-sim process (camera emulator) "
                f"to occlude"
            )
        if not all(_users(profile, v, cams) for v in OCCLUSION_VARS):
            raise ConfigError(
                f"{first}: the camera-sim process of {profile.path} does not pass "
                f"{{occlude_at}} and {{occlude_for}} on to the camera emulator"
            )
        if len(plan.occlusions) > 1:
            raise ConfigError(
                f"{self._where('occlusion', 1, 'at_s', plan.occlusions[1].at_s)}: the camera "
                f"emulator takes one occlusion per run"
            )
        if not self._started_here(cams, "occlusion: the camera emulator"):
            return {}
        oc = plan.occlusions[0]
        out = {"occlude_at": repr(oc.at_s), "occlude_for": repr(oc.for_s)}
        if oc.every_s is not None:
            if not _users(profile, "occlude_every", cams):
                raise ConfigError(
                    f"{self._where('occlusion', 0, 'every_s', oc.every_s)}: the camera-sim "
                    f"process of {profile.path} does not pass {{occlude_every}} on to the "
                    "camera emulator"
                )
            out["occlude_every"] = repr(oc.every_s)
        if oc.robot is not None:
            where = self._where("occlusion", 0, "robot", oc.robot)
            ids = profile.robots
            if not _users(profile, "occlude_robot", cams):
                raise ConfigError(
                    f"{where}: the camera-sim process of {profile.path} films one robot and "
                    "does not pass {occlude_robot} on (a fleet profile does)"
                )
            if oc.robot not in ids:
                raise ConfigError(f"{where}: must be a robot of the fleet ({ids[0]}..{ids[-1]})")
            out["occlude_robot"] = oc.robot
        return out

    def _started_here(self, names: Sequence[str], what: str) -> bool:
        """Whether one of the processes ``names`` runs on this host; if none does, the fault
        is noted as "WHAT is not started here; not applied"."""
        if any(p in self.here for p in names):
            return True
        self._notes.append(f"{what} is not started here; not applied")
        return False

    def disturbance_vars(self) -> dict[str, str]:
        """The emulated robot's disturbance variable (both clocks); raises ConfigError on a
        profile without an emulated robot (``real``: the real world brings its own)."""
        plan, profile = self.plan, self.profile
        if not plan.disturbances:
            return {}
        first = f"{plan.path}: disturbance[0].kind = {plan.disturbances[0].kind!r}"
        robots = [p.name for p in profile.processes if p.component == "firmware_sim"]
        if not robots or not _users(profile, DISTURBANCE_VAR, robots):
            raise ConfigError(
                f"{first}: profile {profile.path} has no emulated robot (a firmware-sim process "
                f"passing {{{DISTURBANCE_VAR}}}) to disturb; a real robot's world brings its own"
            )
        if not self._started_here(robots, "disturbances: the emulated robot"):
            return {}
        return {DISTURBANCE_VAR: str(Path(plan.path).resolve())}

    def bind(self) -> dict[str, str]:
        """Check the plan against the profile and start the link proxies (unfaulted until
        :meth:`start`); the template variables to add. Raises :class:`ConfigError`."""
        from deploy.faultproxy import FaultModel, FaultProxy

        for i, lf in enumerate(self.plan.links):
            var = LINK_VARS[lf.name][0]
            if not _users(self.profile, var):
                raise ConfigError(
                    f"{self._where('link', i, 'name', lf.name)}: profile {self.profile.path} "
                    f"has no process sending to {{{var}}}, so no fault proxy can be put on this "
                    f"link (define the variable and use it as the sender's destination port)"
                )
        out = {**self.occlusion_vars(), **self.disturbance_vars()}
        try:
            for name in LINKS:
                schedule = self.plan.link_schedule(name)
                if schedule is None:
                    continue
                dest_var, port_var, host_var = LINK_VARS[name]
                senders = _users(self.profile, dest_var, self.here)
                if not self._started_here(senders, f"link {name}: its sender"):
                    continue
                host = self.values.get(host_var, "127.0.0.1")
                seed = link_seed(name, _int_or_none(self.values.get("seed")))
                try:
                    forward = (host, int(self.values[port_var]))
                    model = FaultModel(FaultParams(), seed=seed)
                    proxy = FaultProxy((host, 0), forward, model)
                except (KeyError, ValueError, OSError) as exc:
                    j = next(k for k, lf in enumerate(self.plan.links) if lf.name == name)
                    raise ConfigError(
                        f"{self._where('link', j, 'name', name)}: cannot start its fault proxy "
                        f"on {host} (forwarding to {{{port_var}}}): {exc}"
                    ) from None
                thread = threading.Thread(target=proxy.run, name=f"faultproxy-{name}", daemon=True)
                thread.start()
                self.proxies[name] = (proxy, thread)
                out[dest_var] = str(proxy.address[1])
                self._notes.append(
                    f"link {name}: fault proxy {proxy.address[0]}:{proxy.address[1]} -> "
                    f"{forward[0]}:{forward[1]} for {', '.join(senders)} "
                    f"(seed {seed})"
                )
        except BaseException:
            self.close()
            raise
        return out

    # -- the run -------------------------------------------------------------------------------
    def _pid(self, name: str) -> int | None:
        """Current pid of a supervised process, None when it is not running now."""
        if self._sup is None:
            return None
        try:
            child = self._sup.child(name)
        except KeyError:  # another host group's process
            return None
        return child.pid if child.state in ("starting", "ready") else None

    def start(self, supervisor: Supervisor) -> None:
        """The run is ready: the link schedules and the process actions count from now."""
        from deploy.chaos import ChaosRunner

        self._sup = supervisor
        self._ready_ns = time.time_ns()
        log.info("faults from %s (times from now, the run being ready):", self.plan.path)
        for line in [*self.plan.describe(), *self._notes]:
            log.info("fault: %s", line)
        if self.plan.occlusions:
            log.info(
                "fault: the occlusion's time counts from the camera emulator's first frame, "
                "which came before the run was ready: it happens that much earlier"
            )
        for name, (proxy, _) in self.proxies.items():
            schedule = self.plan.link_schedule(name)
            assert schedule is not None
            self._at_ready[name] = dict(proxy.model.counters)  # the unfaulted start-up
            proxy.start_schedule(schedule)
        actions = [chaos_action(pf) for pf in self.plan.processes]
        if actions:
            self._runner = ChaosRunner(actions, self._pid)
            self._thread = threading.Thread(
                target=self._runner.run, args=(self._on_event,), name="faults", daemon=True
            )
            self._thread.start()

    def _on_event(self, ev: ChaosEvent) -> None:
        with self._lock:
            self.events.append(ev)
        sig = {"kill": "SIGKILL", "term": "SIGTERM", "stop": "SIGSTOP", "cont": "SIGCONT"}[ev.do]
        if ev.ok:
            log.info("fault at %.2f s: %s to %s (pid %s)", ev.t, sig, ev.target, ev.pid)
        else:
            log.warning("fault at %.2f s: %s to %s not sent: %s", ev.t, sig, ev.target, ev.detail)

    def close(self) -> None:
        """Stop everything started here; write ``faults.json``. Idempotent; logs instead of
        raising (the launcher calls it just before stopping the processes)."""
        try:
            self._close()
        except Exception:  # never keep the launcher from stopping its processes
            log.exception("fault: error while stopping the faults")

    def _close(self) -> None:
        if self._runner is not None:
            self._runner.stop()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        with self._lock:
            events = list(self.events)
        if self._runner is not None and len(events) < len(self._runner.steps):
            log.info(
                "fault: %d process action(s) not reached before the stop",
                len(self._runner.steps) - len(events),
            )
        self._runner = None
        frozen: dict[str, int] = {}
        for ev in events:
            if ev.ok and ev.do == "stop" and ev.pid is not None:
                frozen[ev.target] = ev.pid
            elif ev.ok and ev.do == "cont":
                frozen.pop(ev.target, None)
        for name, pid in frozen.items():  # so that the stop's SIGTERM is handled
            if self._pid(name) == pid:
                with contextlib.suppress(OSError):
                    os.kill(pid, signal.SIGCONT)
                    log.info("fault: SIGCONT to %s (pid %d), still frozen at the stop", name, pid)
        counters: dict[str, dict[str, int]] = {}
        for name, (proxy, thread) in self.proxies.items():
            proxy.stop()
            thread.join(timeout=2.0)
            counters[name] = dict(proxy.model.counters)
            log.info("fault proxy %s: %s", name, json.dumps(counters[name], sort_keys=True))
        self.proxies.clear()
        if self._sup is None:
            return  # never started (a dry run, or a failure before the run was ready)
        report = {
            "file": str(self.plan.path),
            "ready_ns": self._ready_ns,  # wall time (time_ns) from which the file's times count
            "links": counters,  # the whole run, start-up included
            "links_at_ready": self._at_ready,  # the counters when the faults began
            "processes": [ev.__dict__ for ev in events],
            "occlusions": [oc.__dict__ for oc in self.plan.occlusions],
            "written": time.time(),
        }
        self.run_dir.mkdir(parents=True, exist_ok=True)
        (self.run_dir / "faults.json").write_text(json.dumps(report, indent=2) + "\n")
