"""The zenoh transport: the one module that imports zenoh.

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
(a process started by hand against a running profile).

Only the wall clock's processes import it, through :func:`components.bus.open_node`; a
simulated run never does.
"""

from __future__ import annotations

import json
import logging
import socket
from collections.abc import Callable, Iterable
from typing import Any

import zenoh

from components.bus_options import BusError, BusOptions
from components.clock import WallClock

log = logging.getLogger(__name__)

#: Seconds of one attempt of a client session to reach its router (then it retries).
CLIENT_RETRY_S = 2.0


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

    def subscribe(self, keyexpr: str, callback: Callable[[str, bytes], None]) -> Callable[[], None]:
        def on_sample(sample: zenoh.Sample) -> None:
            callback(str(sample.key_expr), sample.payload.to_bytes())

        sub = self.session.declare_subscriber(keyexpr, on_sample)
        self._declared.append(sub)

        def cancel() -> None:
            kept = [d for d in self._declared if d is not sub]
            if len(kept) < len(self._declared) and not self.session.is_closed():
                self._declared = kept
                sub.undeclare()

        return cancel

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
