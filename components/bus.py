"""The node: one component's presence on the bus, whatever transport carries it.

A :class:`Node` publishes and subscribes validated messages, holds the liveliness token and
answers the status queryable, over a :class:`Transport`: a zenoh session
(:mod:`components.zenoh_transport`, opened by :func:`open_node` from
:class:`~components.bus_options.BusOptions`) or the in-memory bus of a simulated run
(:mod:`components.simbus`). This module does not import zenoh, so a simulated run never does.

A process that hears nothing on a topic it subscribes to, or on another input it watches
(:meth:`Node.watch`: the bridge's camera datagrams), for :data:`SILENCE_S` says so in its log
and its status (``silent``).

Messages are MessagePack maps validated by :mod:`components.core.messages`. A message that fails
validation is counted under ``rejected`` and ``rejected.<reason>``, logged, and dropped: it never
reaches the handler.
"""

from __future__ import annotations

import logging
import os
import queue
import threading
from collections import Counter
from collections.abc import Callable, Iterable
from typing import Any, Protocol

import msgpack

# The options and their flags, for the process shells: bus.BusOptions, bus.add_bus_args, ...
from components.bus_options import MODES, BusError, BusOptions, add_bus_args  # noqa: F401
from components.clock import Clock, WallClock

# The topics and the key layout are the contract's; re-exported as bus.POSE, bus.key, ...
from components.contract import (  # noqa: F401
    CMD_WHEELS,
    DEFAULT_ROBOT,
    ESTIMATE,
    GATEWAY_SENT,
    POSE,
    REFERENCE,
    TOPICS,
    TRUTH,
    alive_key,
    key,
    robot_keys,
    status_key,
    topic_of,
)
from components.core import messages

log = logging.getLogger(__name__)

#: Topics whose publishers block rather than drop under congestion (commands must not vanish
#: silently inside the transport); everything else is state where the latest value wins.
_BLOCKING_TOPICS = frozenset({CMD_WHEELS, GATEWAY_SENT})


#: Seconds without a sample on a subscribed topic before a process says it hears nothing.
SILENCE_S = 3.0


class Transport(Protocol):
    """What a :class:`Node` needs from a transport: bytes on keys, tokens, one query kind.

    Two implement it: :class:`components.zenoh_transport.ZenohTransport` (processes, over the
    network) and :class:`components.simbus.MemoryTransport` (one process, simulated time).
    Components see only their runtime's context, so they cannot tell which one carries their
    messages.
    """

    def publisher(self, key: str, blocking: bool) -> Callable[[bytes], None]: ...

    def subscribe(self, keyexpr: str, callback: Callable[[str, bytes], None]) -> Callable[[], None]:
        """Deliver every sample on ``keyexpr``; returns the call that undeclares it."""

    def matched(self, key: str) -> bool: ...

    def declare_token(self, key: str) -> None: ...

    def watch_tokens(self, keyexpr: str, callback: Callable[[str, bool], None]) -> None: ...

    def tokens(self, keyexpr: str, timeout: float) -> list[str]: ...

    def queryable(self, key: str, reply: Callable[[], bytes]) -> None: ...

    def get(self, key: str, timeout: float) -> bytes | None: ...

    def close(self) -> None: ...


class Publisher:
    """Validates, encodes and puts messages of one topic."""

    def __init__(self, node: Node, topic: str, put: Callable[[bytes], None]) -> None:
        self._node = node
        self.topic = topic
        self._put = put
        #: How the transport wants its payloads (the memory bus: with their decoded map)
        self._encode = getattr(node.transport, "encode", messages.encode)

    def put(self, msg: dict[str, Any]) -> None:
        """Publish ``msg``; raises :class:`messages.MessageError` if it breaks the schema."""
        self._put(self._encode(self.topic, msg))
        node = self._node
        with node._lock:  # Node.count inlined: a call less per message
            node.counters["published"] += 1


class Node:
    """One component's presence on the bus, whatever carries it.

    Declares the liveliness token ``ddr/<robot>/alive/<component>`` and the status queryable
    ``ddr/<robot>/<component>/status``. Messages are MessagePack maps validated on both sides
    (:mod:`components.core.messages`); an invalid one is counted under ``rejected`` and
    ``rejected.<reason>`` and never reaches a handler. Use it as a context manager, or call
    :meth:`close`: a zenoh session left open with callback subscribers keeps the interpreter
    from exiting.

    Parameters
    ----------
    component : str
        Component name (``gateway``, ``controller``, ...).
    transport : Transport
        What carries the messages: a zenoh session (:func:`open_node`) or the in-memory bus
        (:meth:`components.simbus.MemoryBus.transport`).
    config : dict, optional
        The component's configuration, answered by the status queryable.
    clock : Clock, optional
        Where receive stamps and the status's ``started`` come from (default the wall clock).
    robot : str, optional
        Robot id (default ``ddr1``).
    """

    def __init__(
        self,
        component: str,
        transport: Transport,
        config: dict[str, Any] | None = None,
        clock: Clock | None = None,
        robot: str | None = None,
    ) -> None:
        self.transport: Transport = transport
        self.component = component
        self.robot = robot or DEFAULT_ROBOT
        self.clock: Clock = clock or WallClock()
        self.config = dict(config or {})
        self.counters: Counter[str] = Counter()
        self._lock = threading.Lock()
        self._status_extra: list[Callable[[], dict[str, Any]]] = []
        self._heard: dict[str, float] = {}  # watched input -> monotonic time of its last sample
        self._watched: dict[str, tuple[str, str]] = {}  # watched input -> (label, hint)
        self._silent: set[str] = set()  # topics reported silent in the log
        self._next_silence_check = 0.0
        self._started = self.clock.now_ns()
        self._closed = False
        transport.queryable(status_key(self.robot, component), self._status_payload)
        transport.declare_token(alive_key(self.robot, component))

    # -- counters and status ---------------------------------------------------------------
    def count(self, name: str, n: int = 1) -> None:
        """Add ``n`` to counter ``name`` (thread-safe)."""
        with self._lock:
            self.counters[name] += n

    def reject(self, reason: str, detail: str = "") -> None:
        """Count a rejected input under ``rejected`` and ``rejected.<reason>`` and log it."""
        with self._lock:
            self.counters["rejected"] += 1
            self.counters[f"rejected.{reason}"] += 1
            n = self.counters[f"rejected.{reason}"]
        # Log the first few of each reason, then every 100th, so a flood cannot fill the disk.
        if n <= 5 or n % 100 == 0:
            log.warning("%s rejected input (%s, #%d): %s", self.component, reason, n, detail)

    def add_status(self, provider: Callable[[], dict[str, Any]]) -> None:
        """Merge ``provider()`` into every status reply (e.g. a watchdog's state)."""
        self._status_extra.append(provider)

    def status(self) -> dict[str, Any]:
        """The status answered by the queryable: counters, config and extra fields."""
        with self._lock:
            counters = dict(self.counters)
        out: dict[str, Any] = {
            "component": self.component,
            "robot": self.robot,
            "pid": os.getpid(),
            "started": self._started,
            "counters": counters,
            "config": self.config,
        }
        now = self.clock.monotonic()
        with self._lock:
            heard = dict(self._heard)
        out["silent"] = {
            t: round(now - last, 1) for t, last in heard.items() if now - last > SILENCE_S
        }
        for provider in self._status_extra:
            out.update(provider())
        return out

    def check_silence(self, mono: float) -> None:
        """Log (once per silence, checked twice a second) each subscribed topic that has had no
        sample for :data:`SILENCE_S`, and when it is heard again (:func:`runtime.run_wall`)."""
        if mono < self._next_silence_check:
            return
        self._next_silence_check = mono + 0.5
        with self._lock:
            heard = dict(self._heard)
        for topic, last in heard.items():
            quiet = mono - last > SILENCE_S
            label, hint = self._watched[topic]
            if quiet and topic not in self._silent:
                self._silent.add(topic)
                self.count(f"silent.{topic}")
                log.warning(
                    "%s: nothing heard on %s for %.0f s: %s",
                    self.component,
                    label,
                    mono - last,
                    hint,
                )
            elif not quiet and topic in self._silent:
                self._silent.discard(topic)
                log.info("%s: hearing %s again", self.component, label)

    def _status_payload(self) -> bytes:
        return msgpack.packb(self.status(), use_bin_type=True, default=str)

    # -- pub/sub ---------------------------------------------------------------------------
    def publisher(
        self, topic: str, blocking: bool | None = None, robot: str | None = None
    ) -> Publisher:
        """A publisher for ``topic`` of this robot, or of ``robot`` (a fleet's emulators
        publish for every robot they hold); commands block, state drops; ``blocking``
        decides for every topic, e.g. a replay that must not lose a message."""
        if blocking is None:
            blocking = topic in _BLOCKING_TOPICS
        put = self.transport.publisher(key(robot or self.robot, topic), blocking)
        return Publisher(self, topic, put)

    def matched(self, topic: str) -> bool:
        """Whether some subscriber matches this node's publisher of ``topic``."""
        return self.transport.matched(key(self.robot, topic))

    def subscribe(
        self, topic: str, callback: Callable[[dict[str, Any]], None], robot: str | None = None
    ) -> Callable[[], None]:
        """Call ``callback(msg)`` for every valid message on ``topic`` of this robot (or of
        ``robot``: the fleet's camera films every robot's truth); count and drop the rest.
        The silence watch and the counters name ``topic``, or ``<robot>/<topic>`` for another
        robot's. Returns the call that ends the subscription and its silence watch (a formation
        controller hears the robots near it, which change as they move).

        On zenoh the callback runs on a zenoh-owned thread, one per subscription: keep it short
        (:func:`components.runtime.run_wall` hands it to the component's loop).
        """
        source = robot or self.robot
        name = topic if source == self.robot else f"{source}/{topic}"
        received = f"received.{name}"
        lock, counters, heard, clock = self._lock, self.counters, self._heard, self.clock
        ended: list[bool] = []  # non-empty once the subscription ended (under the lock)

        def on_sample(_key: str, payload: bytes) -> None:
            # heard() and count() inlined, one lock for both: the bus's cost per delivery
            now = clock.monotonic()
            with lock:
                if ended:  # on its way when the subscription ended: not heard
                    return
                heard[name] = now
                counters[received] += 1
            try:
                msg = messages.decode(topic, payload)
            except messages.MessageError as exc:
                self.reject(exc.reason, str(exc))
                return
            with lock:
                counters["received"] += 1
            callback(msg)

        self.watch(
            name,
            key(source, topic),
            "is its publisher running, and can it reach this process (same --robot, --connect "
            "to the profile's endpoint)?",
        )
        cancel = self.transport.subscribe(key(source, topic), on_sample)

        def unsubscribe() -> None:
            with lock:
                ended.append(True)
                self._watched.pop(name, None)
                self._heard.pop(name, None)
                self._silent.discard(name)
            cancel()

        return unsubscribe

    def watch(self, name: str, label: str, hint: str) -> None:
        """Watch input ``name`` for silence (:meth:`check_silence`): :meth:`subscribe` does it
        for every topic; a shell does it for its other inputs (the bridge's camera datagrams)
        and calls :meth:`heard` on each. ``label`` names it in the log, ``hint`` says what to
        check."""
        with self._lock:
            self._heard.setdefault(name, self.clock.monotonic())
            self._watched[name] = (label, hint)

    def heard(self, name: str) -> None:
        """Input ``name`` (a topic, or a name given to :meth:`watch`) has just been heard."""
        with self._lock:
            self._heard[name] = self.clock.monotonic()

    def inbox(self, *topics: str, maxsize: int = 64) -> queue.Queue[tuple[str, dict[str, Any]]]:
        """A queue of ``(topic, msg)`` for the valid messages of ``topics`` (for tests and tools
        that poll; components get their messages from their runtime instead).

        When the queue is full the oldest entry is dropped (counted as ``dropped``).
        """
        q: queue.Queue[tuple[str, dict[str, Any]]] = queue.Queue(maxsize=maxsize)

        def enqueue(topic: str, msg: dict[str, Any]) -> None:
            while True:
                try:
                    q.put_nowait((topic, msg))
                    return
                except queue.Full:
                    try:
                        q.get_nowait()
                        self.count("dropped")
                    except queue.Empty:
                        pass

        for topic in topics:
            self.subscribe(topic, lambda msg, topic=topic: enqueue(topic, msg))
        return q

    def subscribe_raw(self, keyexpr: str, callback: Callable[[str, bytes, int], None]) -> None:
        """Call ``callback(key, payload, t_receive_ns)`` for every sample on ``keyexpr``."""
        self.transport.subscribe(
            keyexpr, lambda k, payload: callback(k, payload, self.clock.now_ns())
        )

    def watch_alive(self, callback: Callable[[str, bool], None]) -> None:
        """Call ``callback(component, alive)`` as components of this robot appear and vanish."""
        prefix = alive_key(self.robot, "")
        self.transport.watch_tokens(
            alive_key(self.robot, "*"), lambda k, alive: callback(k[len(prefix) :], alive)
        )

    def alive(self, timeout: float = 1.0) -> set[str]:
        """The components of this robot alive now."""
        prefix = alive_key(self.robot, "")
        return {
            k[len(prefix) :] for k in self.transport.tokens(alive_key(self.robot, "*"), timeout)
        }

    def close(self) -> None:
        """Undeclare everything and close the transport (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self.transport.close()

    def __enter__(self) -> Node:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def query_status(node: Node, component: str, timeout: float = 2.0) -> dict[str, Any] | None:
    """Ask ``component``'s status queryable; ``None`` if it does not answer.

    Raises :class:`BusError` if the transport cannot query (closed, or access denied).
    """
    return query(node, status_key(node.robot, component), timeout)


def query(node: Node, key_expr: str, timeout: float) -> dict[str, Any] | None:
    """The MessagePack map that the queryable ``key_expr`` answers; ``None`` without one."""
    payload = node.transport.get(key_expr, timeout)
    return None if payload is None else msgpack.unpackb(payload, raw=False)


def wait_alive(node: Node, components: Iterable[str], timeout: float) -> bool:
    """Wait (on the wall clock) until every one of ``components`` holds its liveliness token,
    or ``timeout``."""
    wanted = set(components)
    clock = WallClock()
    deadline = clock.monotonic() + timeout
    while True:
        if wanted <= node.alive(timeout=0.5):
            return True
        if clock.monotonic() >= deadline:
            return False
        clock.sleep(0.05)


def open_node(
    component: str,
    options: BusOptions,
    config: dict[str, Any] | None = None,
    clock: Clock | None = None,
) -> Node:
    """A node on a zenoh session opened from ``options`` (the wall clock's processes).

    Raises :class:`BusError` when the session cannot be opened.
    """
    from components.zenoh_transport import ZenohTransport  # zenoh only where a session opens

    return Node(component, ZenohTransport(options), config, clock=clock, robot=options.robot)
