"""How components run: event-driven steps, on the wall clock or on the simulated clock.

A component (the bridge, estimator, controller, gateway, and the emulators) is written as
steps: handlers for what arrives (a bus message, a datagram, a liveliness change) and
:meth:`Component.tick`, called after every handler and at the deadline it returns. It gets
everything from its :class:`Context`: the clock, its settings, publishers, subscriptions
through its runtime's queue, UDP sockets, counters and status. It never sees the bus node
(so it cannot subscribe on a transport's own thread), never sleeps, never starts a thread and
never reads :mod:`time`.

Two runtimes drive the same component code:

* :func:`run_wall`: one process, real time. A handler runs as a step on the thread its input
  arrived on (zenoh's, or the socket's reader thread) when no other step is running, else
  right after the running one (a bounded queue: past ``maxsize`` the oldest event is dropped
  and counted as ``dropped``): steps never overlap. The loop thread sleeps until the next
  deadline and runs it as a step.
* :class:`SimRuntime`: every component of a profile in one process on a
  :class:`~components.clock.SimClock`, with the in-memory bus and links of
  :mod:`components.simbus`. It also plays the supervisor's part for faults: ``kill`` discards
  a component's state and rebuilds it after the restart backoff, ``term`` lets it stop
  cleanly, ``freeze`` holds what arrives until ``thaw``.
"""

from __future__ import annotations

import functools
import logging
import socket
import threading
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Protocol

from components.bus import Node, Publisher, query
from components.bus_options import BusOptions
from components.clock import Clock, SimClock, WallClock, cpu_seconds
from components.contract import key
from components.restart import RestartPolicy
from components.simbus import MemoryBus, SimNetwork, SimSocket

log = logging.getLogger(__name__)

Address = tuple[str, int]


class Component(Protocol):
    """A component's steps (see the module docstring)."""

    #: Bus component name: liveliness ``ddr/<robot>/alive/<name>``, status queryable.
    name: str

    def start(self, ctx: Context) -> None:
        """Declare publishers, subscriptions and sockets; nothing has arrived yet."""

    def tick(self, mono: float) -> float | None:
        """Do what is due at ``mono``; return the monotonic time of the next deadline."""

    def close(self) -> None:
        """A clean stop (SIGTERM, end of run): last words such as a stop packet."""


class Reactive:
    """Base of a component that only reacts to what arrives: no deadlines, no last words.

    ``class C(Reactive, name="c", logic=CLogic)``: ``C(config)`` keeps ``config`` and its pure
    logic, ``CLogic(config)``, as ``self.config`` and ``self.logic``; ``start(ctx)`` keeps the
    context and its clock (``self.ctx``, ``self.clock``), then calls ``on_start(ctx)``, where
    ``C`` declares what it hears and sends.
    """

    name: str = ""
    logic_type: Callable[[Any], Any] | None = None

    def __init_subclass__(
        cls, name: str = "", logic: Callable[[Any], Any] | None = None, **kw: Any
    ) -> None:
        super().__init_subclass__(**kw)
        cls.name = name or cls.name
        cls.logic_type = logic or cls.logic_type

    def __init__(self, config: Any = None) -> None:
        self.config = config
        self.logic: Any = None if self.logic_type is None else self.logic_type(config)

    def start(self, ctx: Context) -> None:
        self.ctx, self.clock = ctx, ctx.clock
        self.on_start(ctx)

    def on_start(self, ctx: Context) -> None:
        """Declares the component's subscriptions, publishers, sockets and status."""

    def send(self, pub: Publisher, body: dict[str, Any]) -> None:
        """``body`` stamped with its send time (``t``, ns of the clock), put on ``pub``."""
        body["t"] = self.clock.now_ns()
        pub.put(body)

    def tick(self, mono: float) -> float | None:
        return None

    def close(self) -> None:
        return None


class Socket(Protocol):
    def sendto(self, data: bytes, address: Address) -> Any: ...

    def getsockname(self) -> Any: ...


class Context(Protocol):
    """What a running component may use: no more (DESIGN.md section 7)."""

    clock: Clock
    #: The component's configuration, as its status answers it.
    settings: Mapping[str, Any]

    def publisher(self, topic: str, robot: str | None = None) -> Publisher:
        """A publisher of ``topic`` (``put(msg)`` validates and sends), of this robot or of
        ``robot`` (a fleet's emulators and bridge speak for every robot)."""

    def subscribe(
        self, topic: str, handler: Callable[[dict[str, Any]], None], robot: str | None = None
    ) -> Callable[[], None]:
        """``handler(msg)`` for every valid message of ``topic`` (of this robot, or of
        ``robot``), run as one of the component's steps; returns the call that ends it (a
        message already on its way may still arrive)."""

    def watch_alive(self, handler: Callable[[str, bool], None]) -> None:
        """``handler(component, alive)`` as the robot's components appear and vanish."""

    def udp(
        self,
        bind: Address | None = None,
        link: str = "",
        on_receive: Callable[[bytes, Address], None] | None = None,
    ) -> Socket:
        """A UDP socket (bound when ``bind`` is given); ``link`` names the wire it sends on
        (``camera``, ``wheels``: the simulated links' faults), ``on_receive(data, source)``
        gets its datagrams."""

    def count(self, name: str, n: int = 1) -> None:
        """Add ``n`` to the status counter ``name``."""

    def reject(self, reason: str, detail: str = "") -> None:
        """Count (``rejected``, ``rejected.<reason>``) and log a rejected input."""

    def add_status(self, provider: Callable[[], dict[str, Any]]) -> None:
        """Merge ``provider()`` into every status reply."""

    def status(self) -> dict[str, Any]:
        """This component's own status reply (its counters, as a status query gets them)."""

    def ask(self, name: str, timeout: float) -> dict[str, Any] | None:
        """The answer of this robot's queryable ``name`` (``ddr/<robot>/<name>``, for example
        :data:`~components.contract.REFERENCE_EPOCH`); None when no one answers."""

    def watch(self, name: str, label: str, hint: str) -> None:
        """Watch an input other than a topic for silence; call :meth:`heard` on each."""

    def heard(self, name: str) -> None:
        """Input ``name`` has just been heard."""


class _NodeContext:
    """The part of a context both runtimes share: what a component may ask of its node."""

    def __init__(self, node: Node, clock: Clock) -> None:
        self.clock = clock
        self.settings: Mapping[str, Any] = MappingProxyType(node.config)
        self._node = node

    def publisher(self, topic: str, robot: str | None = None) -> Publisher:
        return self._node.publisher(topic, robot=robot)

    def count(self, name: str, n: int = 1) -> None:
        self._node.count(name, n)

    def reject(self, reason: str, detail: str = "") -> None:
        self._node.reject(reason, detail)

    def add_status(self, provider: Callable[[], dict[str, Any]]) -> None:
        self._node.add_status(provider)

    def status(self) -> dict[str, Any]:
        return self._node.status()

    def ask(self, name: str, timeout: float) -> dict[str, Any] | None:
        return query(self._node, key(self._node.robot, name), timeout)

    def watch(self, name: str, label: str, hint: str) -> None:
        self._node.watch(name, label, hint)

    def heard(self, name: str) -> None:
        self._node.heard(name)


@dataclass
class Spec:
    """What a process shell builds from its command line: the component and its bus."""

    component: Component
    options: BusOptions | None  # None: no bus (the emulators' standalone modes)
    config: dict[str, Any] = field(default_factory=dict)  # answered by the status queryable
    duration: float | None = None  # stop after this long (the emulators' --duration)


# ------------------------------------------------------------------------------ wall clock
_POLL_S = 0.05  # longest wait of the loop, so a stop request is seen promptly
_MAX_DGRAM = 65535


class _WallContext(_NodeContext):
    """The wall clock's context: it runs the component's steps one at a time.

    A step (a handler and the tick after it) runs on the thread its input arrived on (zenoh's
    callback thread, a socket's reader thread) when no other step is running: no hand-off to
    another thread, whose wake-up was most of a process's latency at 500 Hz
    (``bench/bench_latency.py --stages``). When a step is running, what arrives waits in a
    bounded queue (past ``maxsize`` the oldest is dropped and counted as ``dropped``) and the
    thread that holds the step runs it next, so no thread ever waits for a component. The
    loop thread of :func:`run_wall` runs the deadlines (``tick``) the same way. This project's
    choice, after the executors that run a task on the submitting thread when they can.
    """

    def __init__(self, node: Node, clock: WallClock, component: Component, maxsize: int) -> None:
        super().__init__(node, clock)
        self._wall = clock
        self._component = component
        self._events: deque[tuple[Callable, tuple]] = deque()
        self._queue_lock = threading.Lock()  # guards _events
        self._step_lock = threading.Lock()  # held while a step runs
        self._maxsize = maxsize
        self._running = False  # steps run only between start and close
        self.deadline: float | None = None  # the component's next deadline
        self.error: BaseException | None = None  # what escaped a step on another thread
        self.wake = threading.Event()  # the loop's deadline moved earlier, or a step failed
        self._sockets: list[socket.socket] = []
        self._readers: list[threading.Thread] = []
        self._stop = threading.Event()

    def post(self, fn: Callable, *args: Any) -> None:
        """Run ``fn(*args)`` as a step: now on this thread, or after the running step."""
        with self._queue_lock:
            if len(self._events) >= self._maxsize:
                self._events.popleft()
                self._node.count("dropped")
            self._events.append((fn, args))
        self.drain()

    def drain(self) -> None:
        """Run the queued steps unless another thread is running one (it runs them)."""
        while self._step_lock.acquire(blocking=False):
            try:
                self._run_queued()
            finally:
                self._step_lock.release()
            # An event queued between the last look and the release: its thread found the
            # step taken, so it is this thread's to run.
            with self._queue_lock:
                if not self._events:
                    return

    def _run_queued(self) -> None:
        while True:
            with self._queue_lock:
                if not self._events:
                    return
                fn, args = self._events.popleft()
            if not self._running:
                continue  # before start or after close: nothing to deliver to
            try:
                fn(*args)
                self.tick()
            except Exception as exc:  # the process dies of it, on the loop thread
                self._running = False
                self.error = exc
                self.wake.set()
                return

    def tick(self) -> None:
        """The component's tick (a step holds the step lock); wakes the loop if the deadline
        moved earlier."""
        before = self.deadline
        self.deadline = self._component.tick(self._wall.monotonic())
        if self.deadline is not None and (before is None or self.deadline < before):
            self.wake.set()

    def step(self, fn: Callable[..., Any], *args: Any) -> None:
        """``fn(*args)`` as a step of this thread (start, the deadlines, close: what escapes
        it is raised here), then what queued meanwhile."""
        with self._step_lock:
            fn(*args)
        self.drain()

    def open(self) -> None:
        self._running = True

    def shut(self) -> None:
        self._running = False

    def subscribe(
        self, topic: str, handler: Callable[[dict[str, Any]], None], robot: str | None = None
    ) -> Callable[[], None]:
        return self._node.subscribe(topic, lambda msg: self.post(handler, msg), robot)

    def watch_alive(self, handler: Callable[[str, bool], None]) -> None:
        self._node.watch_alive(lambda comp, alive: self.post(handler, comp, alive))

    def udp(
        self,
        bind: Address | None = None,
        link: str = "",
        on_receive: Callable[[bytes, Address], None] | None = None,
    ) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sockets.append(sock)
        if bind is not None:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            try:
                sock.bind(bind)
            except OSError as exc:
                raise OSError(f"cannot listen on udp {bind[0]}:{bind[1]}: {exc}") from None
        if on_receive is not None:
            sock.settimeout(0.1)
            reader = threading.Thread(
                target=self._read, args=(sock, on_receive), name="udp-reader", daemon=True
            )
            self._readers.append(reader)
            reader.start()
        return sock

    def _read(self, sock: socket.socket, on_receive: Callable[[bytes, Address], None]) -> None:
        while not self._stop.is_set():
            try:
                data, source = sock.recvfrom(_MAX_DGRAM)
            except TimeoutError:
                continue
            except OSError:
                if self._stop.is_set():
                    return
                self._node.count("socket_errors")
                continue
            self.post(on_receive, data, source)

    def close(self) -> None:
        self._stop.set()
        for reader in self._readers:
            reader.join(timeout=1.0)
        for sock in self._sockets:
            sock.close()


def run_wall(
    component: Component,
    node: Node,
    stop: threading.Event,
    clock: WallClock | None = None,
    duration: float | None = None,
    maxsize: int = 256,
    started: threading.Event | None = None,
) -> int:
    """Run ``component`` in real time until ``stop`` is set (or ``duration`` seconds).

    Its handlers run as steps where their input arrives (:class:`_WallContext`); this thread
    starts it, runs its deadlines and stops it. ``started`` is set once the component has
    started (its sockets are bound)."""
    clock = clock or WallClock()
    ctx = _WallContext(node, clock, component, maxsize)
    try:
        ctx.step(_start, component, ctx)
        if started is not None:
            started.set()
        end = None if duration is None else clock.monotonic() + duration
        while not stop.is_set():
            now = clock.monotonic()
            if end is not None and now >= end:
                break
            deadline = ctx.deadline
            timeout = _POLL_S if deadline is None else min(max(deadline - now, 0.0), _POLL_S)
            clock.wait(ctx.wake, timeout)
            ctx.wake.clear()
            if ctx.error is not None:
                raise ctx.error
            ctx.step(ctx.tick)
            node.check_silence(clock.monotonic())
    finally:
        try:
            ctx.step(_close, component, ctx)
        finally:
            ctx.close()
    return 0


def _start(component: Component, ctx: _WallContext) -> None:
    component.start(ctx)
    ctx.open()
    ctx.tick()


def _close(component: Component, ctx: _WallContext) -> None:
    ctx.shut()
    component.close()


def offline_node(component: str, config: dict[str, Any] | None = None) -> Node:
    """A node on a bus of its own (an emulator run without the bus: nothing is heard)."""
    return Node(component, MemoryBus(SimClock()).transport(), config)


class WallThread:
    """:func:`run_wall` on a thread of this process: hosts a component for a test, a bench or
    a tool. :meth:`start` returns once the component has started; :meth:`stop` stops it
    cleanly (its :meth:`Component.close` runs) and joins."""

    def __init__(self, component: Component, node: Node | None = None) -> None:
        self.component = component
        self.node = node or offline_node(component.name)
        self._stop = threading.Event()
        self._started = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name=component.name, daemon=True)

    def _run(self) -> None:
        try:
            run_wall(self.component, self.node, self._stop, started=self._started)
        except BaseException as exc:  # reported by start() or stop()
            self._error = exc
            self._started.set()

    def start(self) -> WallThread:
        self._thread.start()
        WallClock().wait(self._started, 10.0)
        if self._error is not None:
            raise self._error
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        if self._error is not None:
            raise self._error

    def __enter__(self) -> WallThread:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


# ------------------------------------------------------------------------- simulated clock
#: A deadline at or before the present is retried this much later (a tick that was due but
#: found nothing to do must not spin at one instant).
_MIN_STEP_S = 1e-6


class _Incarnation:
    """One life of a component: from a start to its kill or stop."""

    def __init__(self, name: str, component: Component, node: Node) -> None:
        self.name = name
        self.component = component
        self.node = node
        self.timer = None
        self.dead = False
        self.frozen = False
        self.held: list[tuple[Callable, tuple]] = []
        self.sockets: list[SimSocket] = []


class _SimContext(_NodeContext):
    def __init__(self, rt: SimRuntime, inc: _Incarnation) -> None:
        super().__init__(inc.node, rt.clock)
        self._rt = rt
        self._inc = inc

    def subscribe(
        self, topic: str, handler: Callable[[dict[str, Any]], None], robot: str | None = None
    ) -> Callable[[], None]:
        return self._node.subscribe(
            topic, lambda msg: self._rt.dispatch(self._inc, handler, msg), robot
        )

    def watch_alive(self, handler: Callable[[str, bool], None]) -> None:
        self._node.watch_alive(lambda c, alive: self._rt.dispatch(self._inc, handler, c, alive))

    def udp(
        self,
        bind: Address | None = None,
        link: str = "",
        on_receive: Callable[[bytes, Address], None] | None = None,
    ) -> SimSocket:
        sock = self._rt.net.socket(bind, link)
        self._inc.sockets.append(sock)
        if on_receive is not None:
            rt, inc = self._rt, self._inc
            sock.on_receive = functools.partial(rt.metered, inc.name, rt.dispatch, inc, on_receive)
        return sock


@dataclass
class _Process:
    name: str
    build: Callable[[], Spec]
    policy: RestartPolicy
    restarts: int = 0
    current: _Incarnation | None = None
    down: str = ""  # "failed" or "exited": down for good (the supervisor's states)


class SimRuntime:
    """Components in one process on a :class:`SimClock`, with an in-memory bus and network.

    ``add(name, build, policy)`` registers a process (``build()`` gives a fresh
    :class:`Spec`, also after a kill), :meth:`start` starts it, :meth:`SimClock.run` runs.
    With ``meter=True`` the CPU time of each process's steps (its deliveries, decoding
    included, its datagrams and its deadlines) is summed in :attr:`cpu_s`.
    """

    def __init__(
        self, clock: SimClock, bus: MemoryBus, net: SimNetwork, meter: bool = False
    ) -> None:
        self.clock = clock
        self.bus = bus
        self.net = net
        self.processes: dict[str, _Process] = {}
        self.restarts = 0
        self.any_down = False  # some process is down for good
        self.cpu_s: dict[str, float] | None = {} if meter else None

    def metered(self, name: str, fn: Callable, *args: Any) -> None:
        """``fn(*args)``, its CPU time charged to ``name`` when metering."""
        cpu_s = self.cpu_s
        if cpu_s is None:
            fn(*args)
            return
        t0 = cpu_seconds()
        try:
            fn(*args)
        finally:
            cpu_s[name] = cpu_s.get(name, 0.0) + cpu_seconds() - t0

    def add(self, name: str, build: Callable[[], Spec], policy: RestartPolicy) -> None:
        if name in self.processes:
            raise ValueError(f"process {name!r} added twice")
        self.processes[name] = _Process(name, build, policy)

    def start(self, name: str) -> Component:
        proc = self.processes[name]
        spec = proc.build()
        robot = spec.options.robot if spec.options is not None else None
        transport = self.bus.transport()
        if self.cpu_s is not None:
            transport.run = functools.partial(self.metered, name)
        node = Node(spec.component.name, transport, spec.config, clock=self.clock, robot=robot)
        inc = _Incarnation(name, spec.component, node)
        proc.current = inc
        spec.component.start(_SimContext(self, inc))
        self._reschedule(inc)
        return spec.component

    def component(self, name: str) -> Component | None:
        inc = self.processes[name].current
        return None if inc is None or inc.dead else inc.component

    # -- event delivery -----------------------------------------------------------------------
    def dispatch(self, inc: _Incarnation, fn: Callable, *args: Any) -> None:
        if inc.dead:
            return
        if inc.frozen:  # a stopped process: the kernel and zenoh keep what arrives
            inc.held.append((fn, args))
            return
        try:
            fn(*args)
            self._reschedule(inc)
        except Exception:  # the process would die of it: a crash, as on the wall clock
            self._crash(inc)

    def _reschedule(self, inc: _Incarnation) -> None:
        clock = self.clock
        now = clock.monotonic()
        deadline = inc.component.tick(now)
        timer = inc.timer
        if deadline is None:
            if timer is not None:
                timer.cancel()
                inc.timer = None
            return
        deadline = max(deadline, now + _MIN_STEP_S)
        if timer is not None:
            if timer.t_ns == round(deadline * 1e9):
                return  # already due then
            timer.cancel()
        inc.timer = clock.call_at(deadline, self._due, inc)

    def _due(self, inc: _Incarnation) -> None:
        inc.timer = None
        if not inc.dead and not inc.frozen:
            try:
                self.metered(inc.name, self._reschedule, inc)
            except Exception:
                self._crash(inc)

    def _crash(self, inc: _Incarnation) -> None:
        """An exception escaped a step: the process dies of it (non-zero exit) and the restart
        policy decides, as the supervisor would for a crashed process."""
        log.exception("sim: %s crashed", inc.name)
        self._die(self.processes[inc.name])

    def _die(self, proc: _Process) -> None:
        """The process is gone without last words (killed, crashed): a failed exit."""
        inc = proc.current
        if inc is not None and not inc.dead:
            self._end(inc)
        self._exited(proc, failure=True)

    # -- process faults and stop --------------------------------------------------------------
    def _end(self, inc: _Incarnation) -> None:
        inc.dead = True
        if inc.timer is not None:
            inc.timer.cancel()
        inc.node.close()
        for sock in inc.sockets:
            sock.close()

    def kill(self, name: str) -> None:
        """SIGKILL: the component's state is gone; the policy restarts it after its backoff."""
        proc = self.processes[name]
        if proc.current is None or proc.current.dead:
            return
        log.info("sim: %s killed", name)
        self._die(proc)

    def term(self, name: str) -> None:
        """SIGTERM: the component stops cleanly (exit status 0)."""
        proc = self.processes[name]
        inc = proc.current
        if inc is None or inc.dead:
            return
        inc.component.close()
        self._end(inc)
        log.info("sim: %s terminated", name)
        self._exited(proc, failure=False)

    def freeze(self, name: str) -> None:
        inc = self.processes[name].current
        if inc is not None and not inc.dead and not inc.frozen:
            inc.frozen = True
            if inc.timer is not None:
                inc.timer.cancel()
                inc.timer = None
            log.info("sim: %s frozen", name)

    def thaw(self, name: str) -> None:
        inc = self.processes[name].current
        if inc is None or inc.dead or not inc.frozen:
            return
        inc.frozen = False
        held, inc.held = inc.held, []
        log.info("sim: %s thawed (%d events held)", name, len(held))
        for fn, args in held:
            self.dispatch(inc, fn, *args)
        self._reschedule(inc)

    def _exited(self, proc: _Process, failure: bool) -> None:
        state, delay = proc.policy.after_exit(proc.restarts, failure)
        if state != "backoff":
            proc.down = state
            self.any_down = True
            return
        proc.restarts += 1
        self.restarts += 1
        self.clock.call_later(delay, self._restart, proc.name)

    def _restart(self, name: str) -> None:
        log.info("sim: %s restarted", name)
        try:
            self.start(name)
        except Exception:  # it dies while starting: another failed exit
            log.exception("sim: %s crashed while starting", name)
            self._die(self.processes[name])

    def down(self) -> dict[str, str]:
        """Processes down for good: ``failed`` (killed past the restart limit) or ``exited``
        (stopped cleanly and not restarted), as the supervisor counts them."""
        return {p.name: p.down for p in self.processes.values() if p.down}

    def stop_all(self) -> None:
        """The end of the run: every live component stops cleanly, in reverse start order."""
        for proc in reversed(list(self.processes.values())):
            inc = proc.current
            if inc is not None and not inc.dead:
                inc.component.close()
                self._end(inc)
