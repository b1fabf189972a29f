"""In-memory transports on the simulated clock: the bus, and the UDP wire links.

:class:`MemoryBus` carries the bus in one process. A :class:`MemoryTransport` per component
implements :class:`components.bus.Transport`, so a :class:`components.bus.Node` on it encodes,
validates and counts exactly as over zenoh; each sample reaches each subscriber one hop later
(``hop_s`` -+ ``jitter_s`` / 2, seeded; samples of one key keep their order), our stand-in
for a zenoh hop on loopback plus the receiving process's wake-up and work. A sample with
several subscribers reaches them as one :class:`~components.core.messages.SharedPayload`:
the first to decode it unpacks and validates it, the others get a copy of that map.
Liveliness tokens and the status query work as zenoh's do (a watcher hears a token one hop
after it appears or vanishes; a query is answered at once).

:class:`SimNetwork` carries datagrams: the camera's TUIO or 'M' frames and the gateway's
2-byte wheel packets pass as bytes, so the same parsers run. Each named link (``camera``,
``wheels``) has a base delay and a :class:`~components.core.faults.FaultModel` (loss,
duplication, reordering, delay, jitter) drawn from a seeded generator.

Delivery order is deterministic: events at the same instant run in the order they were sent.
"""

from __future__ import annotations

import random
import zlib
from collections.abc import Callable
from dataclasses import dataclass

from components.clock import SimClock, Timer
from components.core.faults import FaultModel, FaultParams, FaultSchedule
from components.core.messages import SharedPayload, encode_shared

#: One bus hop as the live loop sees it: zenoh on loopback plus the receiving process's
#: wake-up and work, which the simulated clock does not charge. Our calibration: on the wall
#: clock the bridge -> estimator -> controller -> gateway chain (three hops, four stages) adds
#: 3.8 ms to the camera's 30 ms (``gateway/sent`` t - t_capture, p50, bench/bench_faithful.py).
DEFAULT_HOP_S = 0.0012
#: Spread of a hop (our choice): each sample's hop is uniform in hop_s -+ jitter_s / 2.
DEFAULT_JITTER_S = 0.0004


def matches(keyexpr: str, key: str) -> bool:
    """Zenoh key-expression matching for the forms the stack uses: literal chunks, ``*`` (one
    chunk) and a trailing ``**`` (any number of chunks, none included)."""
    if "*" not in keyexpr:
        return keyexpr == key
    pat, parts = keyexpr.split("/"), key.split("/")
    for i, chunk in enumerate(pat):
        if chunk == "**":
            return i == len(pat) - 1 and len(parts) >= i
        if i >= len(parts) or (chunk != "*" and chunk != parts[i]):
            return False
    return len(parts) == len(pat)


class MemoryBus:
    """The bus of one simulated run; :meth:`transport` gives each component its own end."""

    def __init__(
        self,
        clock: SimClock,
        hop_s: float = DEFAULT_HOP_S,
        jitter_s: float = DEFAULT_JITTER_S,
        seed: int = 0,
    ) -> None:
        if not 0 <= jitter_s / 2 <= hop_s:
            raise ValueError(f"need 0 <= jitter_s / 2 <= hop_s, got {hop_s!r}, {jitter_s!r}")
        self.clock = clock
        self.hop_s = hop_s
        self.jitter_s = jitter_s
        self._rng = random.Random(zlib.crc32(f"{seed}/bus".encode()))
        self._last: dict[str, float] = {}  # key -> delivery time of its last sample (FIFO)
        self._subs: list[tuple[str, MemoryTransport, Callable[[str, bytes], None]]] = []
        self._watchers: list[tuple[str, MemoryTransport, Callable[[str, bool], None]]] = []
        self._tokens: dict[str, int] = {}
        self._queryables: dict[str, Callable[[], bytes]] = {}
        self._routes: dict[str, list] = {}  # key -> matching subscriptions (cache)

    def transport(self) -> MemoryTransport:
        return MemoryTransport(self)

    # -- used by MemoryTransport --------------------------------------------------------------
    def put(self, key: str, payload: bytes) -> None:
        route = self._routes.get(key)
        if route is None:
            route = self._routes[key] = [s for s in self._subs if matches(s[0], key)]
        if route:  # one event delivers to every subscriber, in subscription order
            hop = self.hop_s + (self._rng.random() - 0.5) * self.jitter_s
            at = max(self.clock.monotonic() + hop, self._last.get(key, 0.0))  # in order
            self._last[key] = at
            if len(route) > 1 and type(payload) is not SharedPayload:  # decoded once for all
                payload = SharedPayload(payload)
            self.clock.call_at(at, self._deliver, route, key, payload)

    @staticmethod
    def _deliver(route: list, key: str, payload: bytes) -> None:
        for _, owner, callback in route:
            owner.deliver(callback, key, payload)

    def _subscribed(self, entry: tuple) -> None:
        """A new subscription (the last of ``_subs``) joins the cached routes it matches: a
        formation controller subscribes and unsubscribes as robots come near, and rebuilding
        every key's route each time scanned every subscription of the fleet (this project's
        choice, measured by bench/bench_fleet.py). A route is replaced, not changed in place,
        so a sample already on its way goes to the subscribers of its put."""
        routes = self._routes
        for key, route in routes.items():
            if matches(entry[0], key):
                routes[key] = [*route, entry]

    def _unsubscribed(self, gone: Callable[[tuple], bool]) -> None:
        """Subscriptions for which ``gone(entry)`` leave ``_subs`` and the cached routes."""
        self._subs = [s for s in self._subs if not gone(s)]
        routes = self._routes
        for key, route in routes.items():
            if any(gone(s) for s in route):
                routes[key] = [s for s in route if not gone(s)]

    def _token(self, key: str, alive: bool) -> None:
        n = self._tokens.get(key, 0) + (1 if alive else -1)
        if n:
            self._tokens[key] = n
        else:
            self._tokens.pop(key, None)
        if n == (1 if alive else 0):  # the first token appeared, or the last one vanished
            for keyexpr, owner, callback in self._watchers:
                if matches(keyexpr, key):
                    self.clock.call_later(self.hop_s, owner.deliver, callback, key, alive)

    def tokens(self, keyexpr: str) -> list[str]:
        return [k for k in self._tokens if matches(keyexpr, k)]


class MemoryTransport:
    """One component's end of a :class:`MemoryBus` (see :class:`components.bus.Transport`).

    After :meth:`close` nothing more reaches this end's callbacks, and its tokens vanish.
    Its node's publishers encode with :func:`~components.core.messages.encode_shared`: the
    receivers, in this process, get the checked map with the bytes.
    """

    encode = staticmethod(encode_shared)

    def __init__(self, bus: MemoryBus) -> None:
        self.bus = bus
        self.closed = False
        #: Runs each delivery instead of a plain call (the runtime's CPU meter), if set.
        self.run: Callable[..., None] | None = None
        self._tokens: list[str] = []
        self._queryables: list[str] = []

    def deliver(self, callback: Callable, *args: object) -> None:
        if self.closed:
            return
        if self.run is None:
            callback(*args)
        else:
            self.run(callback, *args)

    def publisher(self, key: str, blocking: bool) -> Callable[[bytes], None]:
        def put(payload: bytes) -> None:
            if not self.closed:
                self.bus.put(key, payload)

        return put

    def matched(self, key: str) -> bool:
        return any(matches(s[0], key) for s in self.bus._subs)

    def subscribe(self, keyexpr: str, callback: Callable[[str, bytes], None]) -> Callable[[], None]:
        entry = (keyexpr, self, callback)
        self.bus._subs.append(entry)
        self.bus._subscribed(entry)

        def cancel() -> None:
            # a sample already on its way still arrives, as on zenoh
            self.bus._unsubscribed(lambda s: s is entry)

        return cancel

    def declare_token(self, key: str) -> None:
        self._tokens.append(key)
        self.bus._token(key, True)

    def watch_tokens(self, keyexpr: str, callback: Callable[[str, bool], None]) -> None:
        self.bus._watchers.append((keyexpr, self, callback))
        for key in self.bus.tokens(keyexpr):  # history, as zenoh's history=True
            self.bus.clock.call_later(self.bus.hop_s, self.deliver, callback, key, True)

    def tokens(self, keyexpr: str, timeout: float) -> list[str]:
        return self.bus.tokens(keyexpr)

    def queryable(self, key: str, reply: Callable[[], bytes]) -> None:
        self.bus._queryables[key] = reply
        self._queryables.append(key)

    def get(self, key: str, timeout: float) -> bytes | None:
        reply = self.bus._queryables.get(key)
        return None if reply is None else reply()

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        bus = self.bus
        bus._unsubscribed(lambda s: s[1] is self)
        bus._watchers = [w for w in bus._watchers if w[1] is not self]
        for key in self._queryables:
            bus._queryables.pop(key, None)
        for key in self._tokens:
            bus._token(key, False)


# ---------------------------------------------------------------------------------- UDP links
Address = tuple[str, int]


@dataclass
class Link:
    """A one-way datagram link: a delay (base plus a seeded uniform jitter, in order) and a
    fault model (:class:`FaultModel`) for the faults a schedule asks for."""

    name: str
    delay_s: float
    jitter_s: float
    model: FaultModel
    rng: random.Random
    wake: Timer | None = None  # the pending release of held or delayed datagrams
    last: float = 0.0  # arrival time of the last datagram released (kept in order)
    #: No fault can happen on it (no loss, duplication, reordering, delay or jitter, and no
    #: phase): each datagram is released at once, counted as the model counts it.
    faultless: bool = False


class SimSocket:
    """A UDP socket on a :class:`SimNetwork`: ``sendto`` and a receive callback.

    ``link`` names the link its datagrams travel (``camera``, ``wheels``); an unnamed link
    has no delay and no faults.
    """

    def __init__(self, net: SimNetwork, address: Address, link: str) -> None:
        self.net = net
        self.address = address
        self.link = link
        self.closed = False
        self.on_receive: Callable[[bytes, Address], None] | None = None

    def sendto(self, data: bytes, address: Address) -> None:
        if self.closed:
            raise OSError("socket is closed")
        self.net.send(self, bytes(data), (address[0], int(address[1])))

    def getsockname(self) -> Address:
        return self.address

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self.net.unbind(self)


class SimNetwork:
    """Datagrams between :class:`SimSocket` s, in simulated time, through named links.

    Parameters
    ----------
    clock : SimClock
    seed : int
        Seeds each link's fault model (with the link's name, so links draw independently).
    delay_s, jitter_s : float
        One-way delay of every named link: ``delay_s`` plus a uniform draw in
        [0, ``jitter_s``) per datagram (our model of loopback plus the receiver's wake-up,
        which stamps the camera's frames: 0.1 ms + up to 0.4 ms by default).
    """

    DEFAULT_DELAY_S = 0.0001
    DEFAULT_JITTER_S = 0.0004

    def __init__(
        self,
        clock: SimClock,
        seed: int = 0,
        delay_s: float = DEFAULT_DELAY_S,
        jitter_s: float = DEFAULT_JITTER_S,
    ) -> None:
        self.clock = clock
        self.seed = seed
        self.delay_s = delay_s
        self.jitter_s = jitter_s
        self._bound: dict[Address, SimSocket] = {}
        self.links: dict[str, Link] = {}
        self._next_port = 40000
        self.counters = {"sent": 0, "delivered": 0, "unreachable": 0}

    def link(self, name: str, schedule: FaultSchedule | FaultParams | None = None) -> Link:
        """The link called ``name`` (created on first use); ``schedule`` sets its faults."""
        link = self.links.get(name)
        if link is None or schedule is not None:
            seed = zlib.crc32(f"{self.seed}/{name}".encode())
            model = FaultModel(schedule or FaultParams(), seed=seed)
            rng = random.Random(seed + 1)
            base, phases = model.schedule.base, model.schedule.phases
            faultless = not phases and not (
                base.loss or base.dup or base.reorder or base.delay_ms or base.jitter_ms
            )
            link = Link(name, self.delay_s, self.jitter_s, model, rng, faultless=faultless)
            self.links[name] = link
        return link

    def socket(self, bind: Address | None = None, link: str = "") -> SimSocket:
        """A socket bound to ``bind`` (a free port when None or port 0)."""
        host, port = bind or ("127.0.0.1", 0)
        if not port:
            while (host, self._next_port) in self._bound:
                self._next_port += 1
            port = self._next_port
            self._next_port += 1
        if (host, port) in self._bound:
            raise OSError(f"udp {host}:{port} is already bound")
        sock = SimSocket(self, (host, port), link)
        self._bound[(host, port)] = sock
        return sock

    def unbind(self, sock: SimSocket) -> None:
        if self._bound.get(sock.address) is sock:
            del self._bound[sock.address]

    def send(self, sender: SimSocket, data: bytes, address: Address) -> None:
        self.counters["sent"] += 1
        if not sender.link:
            self.clock.call_later(self.DEFAULT_DELAY_S, self._arrive, address, data, sender.address)
            return
        link = self.link(sender.link)
        if link.faultless:  # what the model and _release would do, without their calls
            counters = link.model.counters
            counters["received"] += 1
            counters["forwarded"] += 1
            at = self.clock.monotonic() + link.delay_s + link.rng.random() * link.jitter_s
            link.last = max(at, link.last)
            self.clock.call_at(link.last, self._arrive, address, data, sender.address)
            return
        # The fault model treats a datagram as an opaque item: it carries its addresses along.
        link.model.on_packet(self.clock.monotonic(), (address, data, sender.address))
        self._release(link)

    def _release(self, link: Link, at: float = 0.0) -> None:
        # ``at``: the release time a wake-up was set for (the clock's ns may round below it)
        now = max(at, self.clock.monotonic())
        for address, data, source in link.model.due(now):
            link.last = max(now + link.delay_s + link.rng.random() * link.jitter_s, link.last)
            self.clock.call_at(link.last, self._arrive, address, data, source)
        wake = link.model.next_deadline()
        if link.wake is not None and (wake is None or link.wake.t_ns > round(wake * 1e9)):
            link.wake.cancel()  # one wake-up per link: the earliest release
            link.wake = None
        if wake is not None and link.wake is None:
            link.wake = self.clock.call_at(wake, self._woken, link, wake)

    def _woken(self, link: Link, at: float) -> None:
        link.wake = None
        self._release(link, at)

    def _arrive(self, address: Address, data: bytes, source: Address) -> None:
        sock = self._bound.get(address) or self._bound.get(("0.0.0.0", address[1]))
        if sock is None or sock.on_receive is None:
            self.counters["unreachable"] += 1
            return
        self.counters["delivered"] += 1
        sock.on_receive(data, source)
