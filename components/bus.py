"""The one module that imports zenoh: sessions, key expressions, messages, presence, status.

Three deployments are supported (README, "Profiles"):

* one machine: peer sessions with explicit loopback endpoints and multicast scouting off (the
  default: ``--listen``/``--connect tcp/127.0.0.1:<port>``, no router to install);
* several machines: ``--zenoh-mode client`` sessions connecting to a router, which can be a
  Python process (``--zenoh-mode router --listen ...``, started by the launcher);
* a zenoh JSON5 file passed through with ``--zenoh-config FILE`` (TLS, access control, ...);
  ``--connect``/``--listen``/``--zenoh-mode`` given on the command line override it.

A peer given ``--connect`` but no ``--listen`` also listens on a free port of the interface
that reaches its first TCP connect endpoint (:func:`listen_beside`): zenoh peers do not route
between other peers, so two peers that only connect to a third could never reach each other
(a process started by hand against a running profile). A process that hears nothing on a topic
it subscribes to, or on another input it watches (:meth:`Node.watch`: the bridge's camera
datagrams), for :data:`SILENCE_S` says so in its log and its status (``silent``).

The session-mode flag is ``--zenoh-mode`` (not zenoh's usual ``--mode``) because DESIGN.md gives
``--mode 0-3`` to the emulated firmware for the MD25's mode register.

Messages are MessagePack maps validated by :mod:`components.core.messages`. A message that fails
validation is counted under ``rejected`` and ``rejected.<reason>``, logged, and dropped: it never
reaches the handler.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import queue
import socket
import threading
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, Protocol

import msgpack
import zenoh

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

MODES = ("peer", "client", "router")

#: Topics whose publishers block rather than drop under congestion (commands must not vanish
#: silently inside the transport); everything else is state where the latest value wins.
_BLOCKING_TOPICS = frozenset({CMD_WHEELS, GATEWAY_SENT})


#: Seconds without a sample on a subscribed topic before a process says it hears nothing.
SILENCE_S = 3.0
#: Seconds of one attempt of a client session to reach its router (then it retries).
CLIENT_RETRY_S = 2.0


class BusError(RuntimeError):
    """The bus could not be configured or opened."""


#: Protocols whose locator is ``<host>:<port>`` (zenoh endpoint ``<proto>/<host>:<port>``).
_HOSTPORT_PROTOCOLS = ("tcp", "udp", "tls", "quic")


def _check_endpoint(ep: str) -> None:
    """``<proto>/<address>[?metadata][#config]``; for tcp/udp/tls/quic the address is
    ``<host>:<port>`` (IPv6 in brackets) with an integer port 0..65535."""
    bad = f"endpoint must look like tcp/127.0.0.1:7447, got {ep!r}"
    if not isinstance(ep, str):
        raise BusError(bad)
    proto, sep, address = ep.partition("/")
    address = address.partition("?")[0].partition("#")[0]
    if not sep or not proto or not address:
        raise BusError(bad)
    if proto not in _HOSTPORT_PROTOCOLS:
        return
    host, colon, port = address.rpartition(":")
    if not colon or not host or host in ("[", "[]") or any(c.isspace() for c in host):
        raise BusError(bad)
    if not (port.isascii() and port.isdigit() and int(port) <= 65535):
        raise BusError(f"endpoint {ep!r}: port must be an integer 0..65535, got {port!r}")


@dataclass(frozen=True)
class BusOptions:
    """How a process joins the bus.

    Parameters
    ----------
    robot : str
        Robot id, the second segment of every key.
    mode : str or None
        Zenoh session mode: ``peer``, ``client`` or ``router``; ``None`` keeps the mode of the
        config file, or ``peer`` without one.
    connect, listen : tuple of str
        Zenoh endpoints, e.g. ``tcp/127.0.0.1:7447``.
    zenoh_config : str or None
        Path of a zenoh JSON5 config file to start from.
    open_timeout_s : float or None
        A client session whose router cannot be reached keeps trying, saying so in the log
        every :data:`CLIENT_RETRY_S`; with this set it gives up after that many seconds
        (:class:`BusError`). None: it tries until the process is stopped.
    """

    robot: str = DEFAULT_ROBOT
    mode: str | None = None
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    zenoh_config: str | None = None
    open_timeout_s: float | None = None

    def __post_init__(self) -> None:
        if self.mode is not None and self.mode not in MODES:
            raise BusError(f"mode must be one of {MODES}, got {self.mode!r}")
        if not self.robot or "/" in self.robot or any(c in self.robot for c in "*?$#"):
            raise BusError(f"robot id must be a plain key segment, got {self.robot!r}")
        for ep in self.connect + self.listen:
            _check_endpoint(ep)
        if self.zenoh_config is not None:
            # Found here (exit 2), not when the session opens (exit 1).
            if not os.path.isfile(self.zenoh_config):
                raise BusError(f"zenoh config {self.zenoh_config!r} is not a file")
            if not os.access(self.zenoh_config, os.R_OK):
                raise BusError(f"zenoh config {self.zenoh_config!r} is not readable")

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> BusOptions:
        """Build options from the flags added by :func:`add_bus_args`."""
        return cls(
            robot=args.robot,
            mode=args.zenoh_mode,
            connect=tuple(args.connect or ()),
            listen=tuple(args.listen or ()),
            zenoh_config=args.zenoh_config,
        )


def add_bus_args(parser: argparse.ArgumentParser) -> None:
    """Add the bus flags every process shares (like zenoh-python's examples)."""
    g = parser.add_argument_group("bus")
    g.add_argument("--robot", default=DEFAULT_ROBOT, help="robot id (default %(default)s)")
    g.add_argument(
        "--zenoh-mode",
        choices=MODES,
        default=None,
        help="zenoh session mode (default: the config file's, else peer)",
    )
    g.add_argument(
        "--connect",
        "-e",
        action="append",
        metavar="ENDPOINT",
        help="zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable); a peer "
        "without --listen then also listens on a free port of the interface that reaches it",
    )
    g.add_argument(
        "--listen",
        "-l",
        action="append",
        metavar="ENDPOINT",
        help="zenoh endpoint to listen on (repeatable)",
    )
    g.add_argument(
        "--zenoh-config", metavar="FILE", help="zenoh JSON5 config file (TLS, access control, ...)"
    )


def listen_beside(connect: Iterable[str]) -> str | None:
    """``tcp/<local address>:0``: a free port on the interface that reaches the first TCP
    endpoint of ``connect`` (found with a UDP ``connect``, which sends nothing); None when
    there is no TCP endpoint or none can be routed to."""
    for ep in connect:
        if not ep.startswith("tcp/"):
            continue
        family = socket.AF_INET6 if ep.startswith("tcp/[") else socket.AF_INET
        try:
            host, port = _host_port(ep)
            with socket.socket(family, socket.SOCK_DGRAM) as probe:
                probe.connect((host, port or 9))
                local = probe.getsockname()[0]
        except (OSError, UnicodeError, ValueError):
            continue
        return f"tcp/[{local}]:0" if ":" in local else f"tcp/{local}:0"
    return None


def zenoh_config(options: BusOptions) -> zenoh.Config:
    """The zenoh configuration for ``options``.

    Without a config file the session listens only where told (nowhere by default, never on
    all interfaces), multicast scouting is off and shared memory is off (no /dev/shm files).
    """
    if options.zenoh_config:
        try:
            cfg = zenoh.Config.from_file(options.zenoh_config)
        except zenoh.ZError as exc:
            raise BusError(f"cannot load zenoh config {options.zenoh_config!r}: {exc}") from None
    else:
        cfg = zenoh.Config()
        listen = list(options.listen)
        if not listen and options.connect and options.mode in (None, "peer"):
            beside = listen_beside(options.connect)  # module doc: peers must be reachable
            listen = [beside] if beside else []
        cfg.insert_json5("listen/endpoints", json.dumps(listen))
        cfg.insert_json5("scouting/multicast/enabled", "false")
        cfg.insert_json5("transport/shared_memory/enabled", "false")
    if options.mode is not None:
        cfg.insert_json5("mode", json.dumps(options.mode))
    if options.listen:
        cfg.insert_json5("listen/endpoints", json.dumps(list(options.listen)))
    if options.connect:
        cfg.insert_json5("connect/endpoints", json.dumps(list(options.connect)))
    if _is_client(options, cfg):
        # One attempt of CLIENT_RETRY_S; ZenohTransport retries and says so in the log.
        cfg.insert_json5("connect/timeout_ms", str(int(CLIENT_RETRY_S * 1000)))
        cfg.insert_json5("connect/exit_on_failure", "true")
    return cfg


def _is_client(options: BusOptions, cfg: zenoh.Config) -> bool:
    return options.mode == "client" or (options.mode is None and _mode_of(cfg) == "client")


def unreachable(endpoint: str) -> str | None:
    """Why nothing can be reached at a ``tcp/`` or ``tls/`` ``endpoint``: its host does not
    resolve, or a TCP connect fails (refused, unreachable, timed out); None when it accepts
    a connection (or for other protocols, which cannot be probed this way)."""
    why = unresolved(endpoint)
    if why is not None:
        return why
    try:
        host, port = _host_port(endpoint)
    except ValueError:  # not a tcp/tls endpoint
        return None
    try:
        with socket.create_connection((host, port), timeout=1.0):
            return None
    except OSError as exc:
        return f"nothing accepts connections there ({exc.strerror or exc})"


def unresolved(endpoint: str) -> str | None:
    """``"host ... does not resolve (...)"`` for a ``tcp/`` or ``tls/`` endpoint whose host
    name does not resolve, else None."""
    try:
        host, port = _host_port(endpoint)
    except ValueError:
        return None
    try:
        socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (OSError, UnicodeError) as exc:
        return f"host {host!r} does not resolve ({exc})"
    return None


def _host_port(endpoint: str) -> tuple[str, int]:
    proto, _, address = endpoint.partition("/")
    if proto not in ("tcp", "tls"):
        raise ValueError(f"not a tcp/tls endpoint: {endpoint!r}")
    host, _, port = address.partition("?")[0].partition("#")[0].rpartition(":")
    return host.strip("[]"), int(port)


def _mode_of(cfg: zenoh.Config) -> str:
    """The session mode a config asks for (zenoh's own default is peer)."""
    mode = json.loads(cfg.get_json("mode"))
    return mode if isinstance(mode, str) else "peer"


class Transport(Protocol):
    """What a :class:`Node` needs from a transport: bytes on keys, tokens, one query kind.

    Two implement it: :class:`ZenohTransport` (processes, over the network) and
    :class:`components.simbus.MemoryTransport` (one process, simulated time). Components see
    only :class:`Node`, so they cannot tell which one carries their messages.
    """

    def publisher(self, key: str, blocking: bool) -> Callable[[bytes], None]: ...

    def subscribe(self, keyexpr: str, callback: Callable[[str, bytes], None]) -> None: ...

    def matched(self, key: str) -> bool: ...

    def declare_token(self, key: str) -> None: ...

    def watch_tokens(self, keyexpr: str, callback: Callable[[str, bool], None]) -> None: ...

    def tokens(self, keyexpr: str, timeout: float) -> list[str]: ...

    def queryable(self, key: str, reply: Callable[[], bytes]) -> None: ...

    def get(self, key: str, timeout: float) -> bytes | None: ...

    def close(self) -> None: ...


class ZenohTransport:
    """A zenoh session (:func:`zenoh_config` of ``options``)."""

    def __init__(self, options: BusOptions) -> None:
        cfg = zenoh_config(options)
        client = _is_client(options, cfg)
        clock = WallClock()
        start = clock.monotonic()
        attempts = 0
        while True:
            try:
                self.session = zenoh.open(cfg)
                break
            except zenoh.ZError as exc:
                attempts += 1
                if not client:
                    raise BusError(f"cannot open zenoh session: {exc}") from None
                waited = clock.monotonic() - start
                why = "; ".join(filter(None, map(unreachable, options.connect))) or str(exc)
                if options.open_timeout_s is not None and waited >= options.open_timeout_s:
                    raise BusError(
                        f"router {list(options.connect)} not reachable after {waited:.0f} s: {why}"
                    ) from None
                if attempts == 1 or attempts % 10 == 0:
                    log.warning(
                        "router %s not reachable yet (%s); retrying every %g s",
                        list(options.connect),
                        why,
                        CLIENT_RETRY_S,
                    )
        if attempts:
            log.info("router %s reached after %d attempts", list(options.connect), attempts + 1)
        self._tokens: list[Any] = []
        self._declared: list[Any] = []
        self._publishers: dict[str, Any] = {}

    def publisher(self, key: str, blocking: bool) -> Callable[[bytes], None]:
        zpub = self.session.declare_publisher(
            key,
            encoding=zenoh.Encoding("application/msgpack"),
            congestion_control=(
                zenoh.CongestionControl.BLOCK if blocking else zenoh.CongestionControl.DROP
            ),
            priority=zenoh.Priority.REAL_TIME,
            express=True,
        )
        self._declared.append(zpub)
        self._publishers[key] = zpub
        return zpub.put

    def matched(self, key: str) -> bool:
        """Whether a subscriber matches this session's publisher of ``key``."""
        zpub = self._publishers.get(key)
        return zpub is not None and zpub.matching_status.matching

    def subscribe(self, keyexpr: str, callback: Callable[[str, bytes], None]) -> None:
        def on_sample(sample: zenoh.Sample) -> None:
            callback(str(sample.key_expr), sample.payload.to_bytes())

        self._declared.append(self.session.declare_subscriber(keyexpr, on_sample))

    def declare_token(self, key: str) -> None:
        self._tokens.append(self.session.liveliness().declare_token(key))

    def watch_tokens(self, keyexpr: str, callback: Callable[[str, bool], None]) -> None:
        def on_sample(sample: zenoh.Sample) -> None:
            callback(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

        self._declared.append(
            self.session.liveliness().declare_subscriber(keyexpr, on_sample, history=True)
        )

    def tokens(self, keyexpr: str, timeout: float) -> list[str]:
        replies = self.session.liveliness().get(keyexpr, timeout=timeout)
        return [str(r.ok.key_expr) for r in replies if r.ok is not None]

    def queryable(self, key: str, reply: Callable[[], bytes]) -> None:
        def on_query(query: zenoh.Query) -> None:
            query.reply(query.key_expr, reply(), encoding=zenoh.Encoding("application/msgpack"))

        self._declared.append(self.session.declare_queryable(key, on_query))

    def get(self, key: str, timeout: float) -> bytes | None:
        try:
            for reply in self.session.get(key, timeout=timeout):
                if reply.ok is not None:
                    return reply.ok.payload.to_bytes()
        except zenoh.ZError as exc:
            raise BusError(f"query {key!r} failed: {exc}") from None
        return None

    def close(self) -> None:
        if self.session.is_closed():
            return
        for token in self._tokens:
            token.undeclare()
        self.session.close()


class Publisher:
    """Validates, encodes and puts messages of one topic."""

    def __init__(self, node: Node, topic: str, put: Callable[[bytes], None]) -> None:
        self._node = node
        self.topic = topic
        self._put = put

    def put(self, msg: dict[str, Any]) -> None:
        """Publish ``msg``; raises :class:`messages.MessageError` if it breaks the schema."""
        self._put(messages.encode(self.topic, msg))
        self._node.count("published")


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
    transport : BusOptions or Transport
        How to join the bus: options open a zenoh session; or a transport made elsewhere
        (:meth:`components.simbus.MemoryBus.transport`).
    config : dict, optional
        The component's configuration, answered by the status queryable.
    clock : Clock, optional
        Where receive stamps and the status's ``started`` come from (default the wall clock).
    robot : str, optional
        Robot id when ``transport`` is not :class:`BusOptions` (default ``ddr1``).
    """

    def __init__(
        self,
        component: str,
        transport: BusOptions | Transport,
        config: dict[str, Any] | None = None,
        clock: Clock | None = None,
        robot: str | None = None,
    ) -> None:
        if isinstance(transport, BusOptions):
            self.options: BusOptions | None = transport
            robot = transport.robot
            transport = ZenohTransport(transport)
        else:
            self.options = None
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
    def publisher(self, topic: str, blocking: bool | None = None) -> Publisher:
        """A publisher for ``topic`` of this robot (commands block, state drops; ``blocking``
        decides for every topic, e.g. a replay that must not lose a message)."""
        if blocking is None:
            blocking = topic in _BLOCKING_TOPICS
        put = self.transport.publisher(key(self.robot, topic), blocking)
        return Publisher(self, topic, put)

    def matched(self, topic: str) -> bool:
        """Whether some subscriber matches this node's publisher of ``topic``."""
        return self.transport.matched(key(self.robot, topic))

    def subscribe(self, topic: str, callback: Callable[[dict[str, Any]], None]) -> None:
        """Call ``callback(msg)`` for every valid message on ``topic``; count and drop the rest.

        On zenoh the callback runs on a zenoh-owned thread, one per subscription: keep it short
        (:func:`components.runtime.run_wall` hands it to the component's loop).
        """

        def on_sample(_key: str, payload: bytes) -> None:
            self.heard(topic)
            self.count(f"received.{topic}")
            try:
                msg = messages.decode(topic, payload)
            except messages.MessageError as exc:
                self.reject(exc.reason, str(exc))
                return
            self.count("received")
            callback(msg)

        self.watch(
            topic,
            key(self.robot, topic),
            "is its publisher running, and can it reach this process (same --robot, --connect "
            "to the profile's endpoint)?",
        )
        self.transport.subscribe(key(self.robot, topic), on_sample)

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
    payload = node.transport.get(status_key(node.robot, component), timeout)
    return None if payload is None else msgpack.unpackb(payload, raw=False)


def wait_alive(node: Node, components: Iterable[str], timeout: float) -> bool:
    """Wait until every one of ``components`` holds its liveliness token, or ``timeout``."""
    wanted = set(components)
    deadline = node.clock.monotonic() + timeout
    while True:
        if wanted <= node.alive(timeout=0.5):
            return True
        if node.clock.monotonic() >= deadline:
            return False
        node.clock.sleep(0.05)
