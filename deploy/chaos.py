"""Process faults at given times: kill, terminate, freeze (SIGSTOP) and thaw (SIGCONT).

::

    python -m deploy.chaos --pid controller=12345 --at 10:kill:controller
    python -m deploy.chaos --pid gateway=123 --at 5:freeze:gateway:1.5     # stop, cont 1.5 s later
    python -m deploy.chaos --bus --connect tcp/127.0.0.1:7447 --plan plan.toml

A plan file lists actions; times are seconds from the start of the chaos run::

    [[action]]
    at_s = 10.0
    do = "kill"            # kill (SIGKILL) | term (SIGTERM) | stop (SIGSTOP) | cont (SIGCONT)
    target = "controller"  #   | freeze (stop now, cont after for_s)
    # for_s = 1.5          # freeze only

Targets are resolved to pids when their action is due, so a process restarted by the
launcher is hit under its new pid: from ``--pid NAME=PID``, from ``--pidfile NAME=FILE``, or
(``--bus``) from the ``pid`` field of the component's status queryable
``ddr/<robot>/<name>/status`` (same machine only). The scheduling (:class:`ChaosRunner`) takes
its clock, sleep, resolver and signal function as arguments, so it is tested without
processes.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from components.settings import ConfigError, read_toml

SIGNALS = {
    "kill": signal.SIGKILL,
    "term": signal.SIGTERM,
    "stop": signal.SIGSTOP,
    "cont": signal.SIGCONT,
}
ACTIONS = (*SIGNALS, "freeze")


@dataclass(frozen=True)
class ChaosAction:
    """Send ``do`` to ``target`` at ``at_s`` seconds (``freeze``: stop, then cont at +for_s)."""

    at_s: float
    do: str
    target: str
    for_s: float = 0.0

    def __post_init__(self) -> None:
        if self.do not in ACTIONS:
            raise ConfigError(f"do must be one of {ACTIONS}, got {self.do!r}")
        if not isinstance(self.at_s, int | float) or not 0.0 <= self.at_s < 1e7:
            raise ConfigError(f"at_s must be >= 0 s, got {self.at_s!r}")
        if not isinstance(self.target, str) or not self.target:
            raise ConfigError(f"target must be a non-empty name, got {self.target!r}")
        if self.do == "freeze":
            if not isinstance(self.for_s, int | float) or not 0.0 < self.for_s < 1e7:
                raise ConfigError(f"freeze needs for_s > 0, got {self.for_s!r}")
        elif self.for_s:
            raise ConfigError(f"for_s is only for freeze, got for_s={self.for_s!r} with {self.do}")

    @classmethod
    def parse(cls, text: str) -> ChaosAction:
        """``AT:DO:TARGET[:FOR]``, e.g. ``10:kill:controller`` or ``5:freeze:gateway:1.5``."""
        parts = text.split(":")
        if len(parts) not in (3, 4):
            raise ConfigError(f"expected AT:DO:TARGET[:FOR], got {text!r}")
        try:
            at = float(parts[0])
            for_s = float(parts[3]) if len(parts) == 4 else 0.0
        except ValueError as exc:
            raise ConfigError(f"bad number in {text!r}") from exc
        return cls(at, parts[1], parts[2], for_s)


def expand(actions: Sequence[ChaosAction]) -> list[tuple[float, str, str]]:
    """Primitive (time, signal name, target) steps in time order; freeze -> stop + cont."""
    steps = []
    for a in actions:
        if a.do == "freeze":
            steps += [(a.at_s, "stop", a.target), (a.at_s + a.for_s, "cont", a.target)]
        else:
            steps.append((a.at_s, a.do, a.target))
    return sorted(steps, key=lambda s: s[0])


def load_plan(path: str | Path) -> list[ChaosAction]:
    """Read ``[[action]]`` tables from a TOML plan."""
    doc = read_toml(path)
    if set(doc) - {"action"}:
        raise ConfigError(f"unknown key(s) in {path}: {sorted(set(doc) - {'action'})}")
    out = []
    for i, table in enumerate(doc.get("action", [])):
        bad = set(table) - {"at_s", "do", "target", "for_s"}
        if bad:
            raise ConfigError(f"unknown key(s) in action {i} of {path}: {sorted(bad)}")
        missing = {"at_s", "do", "target"} - set(table)
        if missing:
            raise ConfigError(f"action {i} of {path} needs {sorted(missing)}")
        out.append(
            ChaosAction(table["at_s"], table["do"], table["target"], table.get("for_s", 0.0))
        )
    return out


@dataclass(frozen=True)
class ChaosEvent:
    """What one step did: ``t`` seconds after start, ``pid`` None when it could not resolve."""

    t: float
    do: str
    target: str
    pid: int | None
    ok: bool
    detail: str = ""


class ChaosRunner:
    """Runs primitive steps at their times.

    Parameters
    ----------
    actions : sequence of ChaosAction
    resolve : callable(name) -> int or None
        Current pid of a target (None: not running now).
    send : callable(pid, signal), default os.kill
    clock : callable() -> float seconds, default time.monotonic
    sleep : callable(seconds), default time.sleep
    """

    def __init__(
        self,
        actions: Sequence[ChaosAction],
        resolve: Callable[[str], int | None],
        send: Callable[[int, int], None] = os.kill,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.steps = expand(actions)
        self._resolve = resolve
        self._send = send
        self._clock = clock
        self._sleep = sleep
        self._stopped = False
        self.events: list[ChaosEvent] = []

    def stop(self) -> None:
        self._stopped = True

    def run(self, on_event: Callable[[ChaosEvent], None] | None = None) -> list[ChaosEvent]:
        t0 = self._clock()
        for at, do, target in self.steps:
            while not self._stopped and (left := at - (self._clock() - t0)) > 0:
                self._sleep(min(left, 0.05))
            if self._stopped:
                break
            pid = self._resolve(target)
            t = self._clock() - t0
            if pid is None:
                ev = ChaosEvent(t, do, target, None, False, "no such target running")
            else:
                try:
                    self._send(pid, SIGNALS[do])
                    ev = ChaosEvent(t, do, target, pid, True)
                except OSError as exc:
                    ev = ChaosEvent(t, do, target, pid, False, str(exc))
            self.events.append(ev)
            if on_event is not None:
                on_event(ev)
        return self.events


def table_resolver(pids: dict[str, int], pidfiles: dict[str, str]) -> Callable[[str], int | None]:
    """Resolve from fixed pids, else from pid files read when the step is due."""

    def resolve(name: str) -> int | None:
        if name in pids:
            return pids[name]
        if name in pidfiles:
            try:
                return int(Path(pidfiles[name]).read_text().split()[0])
            except (OSError, ValueError, IndexError):
                return None
        return None

    return resolve


def _pairs(items: Sequence[str] | None, what: str) -> dict[str, str]:
    out = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep or not name or not value:
            raise ConfigError(f"{what} must look like NAME=VALUE, got {item!r}")
        out[name] = value
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m deploy.chaos",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "--at", action="append", metavar="AT:DO:TARGET[:FOR]", help="one action (repeatable)"
    )
    ap.add_argument("--plan", metavar="FILE.toml", help="actions from a plan file")
    ap.add_argument("--pid", action="append", metavar="NAME=PID", help="target pid")
    ap.add_argument(
        "--pidfile", action="append", metavar="NAME=FILE", help="target pid read from FILE when due"
    )
    ap.add_argument(
        "--bus", action="store_true", help="resolve other targets from their status queryable's pid"
    )
    ap.add_argument("--robot", default="ddr1")
    ap.add_argument("--connect", action="append", metavar="ENDPOINT")
    ap.add_argument("--zenoh-config", metavar="FILE")
    ap.add_argument("--zenoh-mode", default="peer", choices=("peer", "client"))
    args = ap.parse_args(argv)
    try:
        actions = [ChaosAction.parse(a) for a in args.at or ()]
        if args.plan:
            actions += load_plan(args.plan)
        pids = {k: int(v) for k, v in _pairs(args.pid, "--pid").items()}
        pidfiles = _pairs(args.pidfile, "--pidfile")
    except (ConfigError, ValueError) as exc:
        print(f"chaos: {exc}", file=sys.stderr)
        return 2
    if not actions:
        print("chaos: nothing to do (give --at or --plan)", file=sys.stderr)
        return 2
    local = table_resolver(pids, pidfiles)
    node = None
    if args.bus:
        from components import bus  # only when asked: the bus is the one zenoh module

        node = bus.Node(
            "chaos",
            bus.BusOptions(
                robot=args.robot,
                mode=args.zenoh_mode,
                connect=tuple(args.connect or ()),
                zenoh_config=args.zenoh_config,
            ),
        )

        def resolve(name: str) -> int | None:
            pid = local(name)
            if pid is None:
                status = bus.query_status(node, name, timeout=1.0)
                pid = status.get("pid") if status else None
            return pid
    else:
        resolve = local
    runner = ChaosRunner(actions, resolve)
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: runner.stop())

    def report(ev: ChaosEvent) -> None:
        print(json.dumps({"chaos": ev.__dict__}), flush=True)

    try:
        events = runner.run(report)
    finally:
        if node is not None:
            node.close()
    return 0 if all(ev.ok for ev in events) else 1


if __name__ == "__main__":
    sys.exit(main())
