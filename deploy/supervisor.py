"""Process supervision: start in order with readiness, restart with backoff, stop cleanly.

Every child runs in its own process group (``start_new_session``), with its output in
``<run_dir>/<name>.log``; on Linux it also gets ``PR_SET_PDEATHSIG`` = SIGTERM, so that it is
told to stop even if the launcher itself is killed with SIGKILL. Because the death signal
follows the *thread* that spawned the child, every spawn happens on the thread that calls
:meth:`Supervisor.start_all` and :meth:`Supervisor.poll` (the launcher's main thread).

Stopping sends SIGTERM to every group (reverse start order), waits up to a grace period, then
sends SIGKILL to whatever is left of each group, grandchildren included.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from components.restart import RestartPolicy
from deploy.profile import ResolvedProcess

log = logging.getLogger(__name__)

_PR_SET_PDEATHSIG = 1


class StartError(RuntimeError):
    """A process could not be started or did not become ready."""


def _set_pdeathsig() -> None:  # pragma: no cover - runs in the child between fork and exec
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


def tcp_ready(endpoint: str, timeout: float = 0.2) -> bool:
    """True when a TCP connect to ``tcp/<host>:<port>`` succeeds."""
    addr = endpoint.split("/", 1)[-1]
    host, _, port = addr.rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
            return True
    except OSError:
        return False


@dataclass
class Child:
    """Run-time state of one supervised process."""

    proc: ResolvedProcess
    log_path: Path
    popen: subprocess.Popen[bytes] | None = None
    state: str = "pending"  # pending|starting|ready|backoff|exited|failed|stopped
    restarts: int = 0
    next_start: float = 0.0
    exits: list[int] = field(default_factory=list)
    pids: list[int] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.proc.name

    @property
    def pid(self) -> int | None:
        return None if self.popen is None else self.popen.pid


class Supervisor:
    """Supervise the processes of one launch.

    Parameters
    ----------
    procs : sequence of ResolvedProcess
        In start order.
    run_dir : Path
        Directory for the per-process log files.
    alive : callable(component) -> bool, optional
        Readiness for ``ready = "alive"`` (the launcher's liveliness watch), asked with each
        process's ``alive_name`` (``<robot>/<component>`` in a fleet).
    env : dict, optional
        Base environment of the children (default: this process's).
    clock : callable() -> float
        Monotonic seconds.
    """

    def __init__(
        self,
        procs: Sequence[ResolvedProcess],
        run_dir: Path,
        alive: Callable[[str], bool] | None = None,
        env: dict[str, str] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        names = [p.name for p in procs]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate process names in {names}")
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.children = [Child(p, self.run_dir / f"{p.name}.log") for p in procs]
        self._alive = alive
        self._env = dict(os.environ if env is None else env)
        self._clock = clock
        self._logs: dict[str, IO[bytes]] = {}
        self.events: list[str] = []

    # -- queries -------------------------------------------------------------------------------
    def child(self, name: str) -> Child:
        for c in self.children:
            if c.name == name:
                return c
        raise KeyError(name)

    @property
    def restarts(self) -> int:
        """Restarts performed so far, all processes together."""
        return sum(c.restarts for c in self.children)

    def failed_critical(self) -> list[str]:
        """Critical processes that are down for good (failed, or exited and not restarted)."""
        return [
            c.name
            for c in self.children
            if c.proc.spec.critical and c.state in ("failed", "exited")
        ]

    def running_pids(self) -> list[int]:
        return [c.pid for c in self.children if c.popen is not None and c.popen.poll() is None]

    def all_pids(self) -> list[int]:
        """Every pid ever spawned (for tests that check nothing survives)."""
        return [pid for c in self.children for pid in c.pids]

    def is_ready(self, child: Child) -> bool:
        kind = child.proc.spec.ready
        if kind == "started":
            return True
        if kind == "tcp":
            return tcp_ready(child.proc.ready_endpoint)
        if self._alive is None:
            raise StartError(f"{child.name}: ready = 'alive' but no bus to watch liveliness")
        return self._alive(child.proc.alive_name)

    def _event(self, text: str) -> None:
        log.info("%s", text)
        self.events.append(text)

    # -- spawning --------------------------------------------------------------------------------
    def _spawn(self, child: Child) -> None:
        logf = self._logs.get(child.name)
        if logf is None:
            logf = open(child.log_path, "ab")  # noqa: SIM115 - kept open for the run
            self._logs[child.name] = logf
        env = {**self._env, "PYTHONUNBUFFERED": "1", **child.proc.env}
        header = (
            f"=== {time.strftime('%Y-%m-%d %H:%M:%S')} start #{len(child.pids) + 1}: "
            f"{' '.join(child.proc.argv)}\n"
        )
        logf.write(header.encode())
        logf.flush()
        try:
            child.popen = subprocess.Popen(
                list(child.proc.argv),
                stdin=subprocess.DEVNULL,
                stdout=logf,
                stderr=subprocess.STDOUT,
                env=env,
                start_new_session=True,
                preexec_fn=_set_pdeathsig if sys.platform.startswith("linux") else None,
            )
        except OSError as exc:
            raise StartError(f"{child.name}: cannot run {child.proc.argv[0]!r}: {exc}") from None
        child.pids.append(child.popen.pid)
        child.state = "starting"
        self._event(f"{child.name}: started pid {child.popen.pid}")

    def start_all(
        self, should_stop: Callable[[], bool] = lambda: False, interval: float = 0.05
    ) -> bool:
        """Start every process in order, each waiting for readiness of the one before.

        A process that exits while starting is restarted by its policy (with backoff).
        Returns False if ``should_stop()`` became true; raises :class:`StartError` when a
        process fails for good or is not ready in time.
        """
        for child in self.children:
            self._spawn(child)
            deadline = self._clock() + child.proc.spec.ready_timeout_s
            while True:
                if should_stop():
                    return False
                self.poll()
                if child.state == "starting" and self.is_ready(child):
                    child.state = "ready"
                    self._event(f"{child.name}: ready")
                    break
                if child.state in ("failed", "exited"):
                    raise StartError(
                        f"{child.name}: exited during start (codes {child.exits}); "
                        f"see {child.log_path}"
                    )
                if self._clock() > deadline:
                    what = child.proc.spec.ready
                    if what == "tcp":
                        what += f": nothing accepts connections at {child.proc.ready_endpoint}"
                    raise StartError(
                        f"{child.name}: not ready after {child.proc.spec.ready_timeout_s} s "
                        f"(ready = {what!r}); see {child.log_path}"
                    )
                time.sleep(interval)
        return True

    def poll(self) -> None:
        """Reap exited processes, schedule restarts, perform those that are due."""
        now = self._clock()
        for child in self.children:
            if child.state in ("starting", "ready") and child.popen is not None:
                rc = child.popen.poll()
                if rc is None:
                    continue
                child.exits.append(rc)
                _kill_group(child.popen.pid, signal.SIGKILL)  # leftovers of its group
                policy = RestartPolicy.of(child.proc.spec)
                child.state, delay = policy.after_exit(child.restarts, failure=rc != 0)
                if child.state == "backoff":
                    child.next_start = now + delay
                    self._event(f"{child.name}: exited with {rc}; restart in {delay:.2f} s")
                elif child.state == "failed" and child.restarts >= policy.max_restarts:
                    self._event(
                        f"{child.name}: exited with {rc}; restart limit {policy.max_restarts} "
                        "reached"
                    )
                else:
                    self._event(f"{child.name}: exited with {rc}")
            elif child.state == "backoff" and now >= child.next_start:
                child.restarts += 1
                self._spawn(child)

    # -- stopping --------------------------------------------------------------------------------
    def stop_all(self, grace_s: float = 5.0) -> dict[str, int | None]:
        """SIGTERM every group (reverse order), SIGKILL what is left after ``grace_s``.

        Returns the last exit code of each process (None if it never ran).
        """
        live = [
            c for c in reversed(self.children) if c.popen is not None and c.popen.poll() is None
        ]
        for c in live:
            _kill_group(c.popen.pid, signal.SIGTERM)  # type: ignore[union-attr]
        deadline = time.monotonic() + grace_s
        for c in live:
            assert c.popen is not None
            try:
                c.popen.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self._event(f"{c.name}: no exit {grace_s} s after SIGTERM; SIGKILL")
        for c in self.children:
            if c.popen is None:
                continue
            _kill_group(c.popen.pid, signal.SIGKILL)
            if c.popen.poll() is None:
                c.popen.wait()
            if c.state in ("starting", "ready", "backoff"):
                if c.state != "backoff":
                    c.exits.append(c.popen.returncode)
                c.state = "stopped"
        for f in self._logs.values():
            f.close()
        self._logs.clear()
        return {
            c.name: (c.popen.returncode if c.popen is not None else None) for c in self.children
        }


def _kill_group(pgid: int, sig: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pgid, sig)
