"""Process faults at given times: kill, terminate, freeze (SIGSTOP) and thaw (SIGCONT).

::

    python -m deploy.chaos --pid controller=12345 --at 10:kill:controller
    python -m deploy.chaos --pid gateway=123 --at 5:freeze:gateway:1.5     # thawed 1.5 s later
    python -m deploy.chaos --bus --connect tcp/127.0.0.1:7447 --plan plan.toml

A plan file lists process actions in the words of the fault file (``deploy/faults.py``:
its ``[[process]]`` tables); times are seconds from the start of the chaos run::

    [[process]]
    at_s = 10.0
    action = "kill"        # kill (SIGKILL) | term (SIGTERM) | freeze (SIGSTOP) | thaw (SIGCONT)
    name = "controller"
    # freeze_s = 1.5       # freeze only: thaw this long after

The plan's earlier words (``[[action]]`` tables, ``do``, ``target``, ``for_s``, ``stop``,
``cont``) are still read, for one release, with a warning naming the new word.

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
import logging
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from components.settings import ConfigError, read_toml

log = logging.getLogger("ddr.chaos")

#: The signal of each primitive step.
SIGNALS = {
    "kill": signal.SIGKILL,
    "term": signal.SIGTERM,
    "stop": signal.SIGSTOP,
    "cont": signal.SIGCONT,
}
#: The process actions, as the fault file names them.
ACTIONS = ("kill", "term", "freeze", "thaw")
#: The plan's earlier words, read for one release with a warning: old word -> new word.
OLD_WORDS = {"do": "action", "target": "name", "for_s": "freeze_s"}
OLD_ACTIONS = {"stop": "freeze", "cont": "thaw"}


def _renamed(old: str, new: str, where: str) -> None:
    log.warning("%s: %r is the old word for %r (still read for one release)", where, old, new)


@dataclass(frozen=True)
class ChaosAction:
    """``action`` on process ``name`` at ``at_s`` seconds (``freeze`` with ``freeze_s``: thaw
    that long after; without, it stays frozen until a ``thaw``)."""

    at_s: float
    action: str
    name: str
    freeze_s: float | None = None

    def __post_init__(self) -> None:
        if self.action not in ACTIONS:
            raise ConfigError(f"must be one of {ACTIONS}, got {self.action!r}", key="action")
        if not isinstance(self.at_s, int | float) or not 0.0 <= self.at_s < 1e7:
            raise ConfigError(f"must be >= 0 s, got {self.at_s!r}", key="at_s")
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"must be a non-empty name, got {self.name!r}", key="name")
        if self.freeze_s is None:
            return
        if self.action != "freeze":
            raise ConfigError(f"is for freeze only, not {self.action}", key="freeze_s")
        if not isinstance(self.freeze_s, int | float) or not 0.0 < self.freeze_s < 1e7:
            raise ConfigError(f"must be > 0 s, got {self.freeze_s!r}", key="freeze_s")

    @classmethod
    def parse(cls, text: str) -> ChaosAction:
        """``AT:ACTION:NAME[:FREEZE_S]``, e.g. ``10:kill:controller`` or
        ``5:freeze:gateway:1.5``."""
        parts = text.split(":")
        if len(parts) not in (3, 4):
            raise ConfigError(f"expected AT:ACTION:NAME[:FREEZE_S], got {text!r}")
        try:
            at = float(parts[0])
            freeze_s = float(parts[3]) if len(parts) == 4 else None
        except ValueError as exc:
            raise ConfigError(f"bad number in {text!r}") from exc
        action = parts[1]
        if action in OLD_ACTIONS:
            _renamed(action, OLD_ACTIONS[action], f"--at {text}")
            action = OLD_ACTIONS[action]
        return cls(at, action, parts[2], freeze_s)


def expand(actions: Sequence[ChaosAction]) -> list[tuple[float, str, str]]:
    """Primitive (time, signal name, name) steps in time order; freeze -> stop (+ cont)."""
    steps = []
    for a in actions:
        if a.action == "freeze":
            steps.append((a.at_s, "stop", a.name))
            if a.freeze_s is not None:
                steps.append((a.at_s + a.freeze_s, "cont", a.name))
        else:
            steps.append((a.at_s, "cont" if a.action == "thaw" else a.action, a.name))
    return sorted(steps, key=lambda s: s[0])


def load_plan(path: str | Path) -> list[ChaosAction]:
    """Read the ``[[process]]`` tables of a TOML plan (the fault file's words)."""
    doc = read_toml(path)
    if "action" in doc:
        _renamed("[[action]]", "[[process]]", str(path))
    tables = [*doc.pop("process", []), *doc.pop("action", [])]
    if doc:
        raise ConfigError(f"unknown key(s) {sorted(doc)}; expected [[process]]", where=str(path))
    out = []
    for i, raw in enumerate(tables):
        where = f"{path}: process[{i}]"
        table = dict(raw) if isinstance(raw, dict) else {}
        for old, new in OLD_WORDS.items():
            if old in table:
                _renamed(old, new, where)
                table.setdefault(new, table.pop(old))
        if table.get("action") in OLD_ACTIONS:
            _renamed(table["action"], OLD_ACTIONS[table["action"]], f"{where}.action")
            table["action"] = OLD_ACTIONS[table["action"]]
        if table.get("freeze_s") == 0.0 and table.get("action") != "freeze":
            del table["freeze_s"]  # the old plans wrote for_s = 0 for "none"
        bad = set(table) - {"at_s", "action", "name", "freeze_s"}
        if bad:
            raise ConfigError(f"unknown key(s) {sorted(bad)}", where=where)
        missing = {"at_s", "action", "name"} - set(table)
        if missing:
            raise ConfigError(f"needs {sorted(missing)}", where=where)
        try:
            out.append(ChaosAction(**table))
        except ConfigError as exc:
            raise exc.located(where) from None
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
        "--at",
        action="append",
        metavar="AT:ACTION:NAME[:FREEZE_S]",
        help="one action (repeatable): kill, term, freeze or thaw",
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

        node = bus.open_node(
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
