"""UDP fault proxy: loss, duplication, reordering and delay on one UDP link.

Sits between a UDP sender and its receiver (camera -> vision bridge, gateway -> ESPino)::

    python -m deploy.faultproxy --listen 127.0.0.1:3334 --forward 127.0.0.1:3333 \\
        --loss 0.1 --reorder 0.1 --seed 1

The sender is pointed at ``--listen``; every datagram received there is forwarded to
``--forward`` after the fault model has decided its fate. Replies from the receiver (if any)
go back, unfaulted, to the last sender. On SIGTERM or SIGINT the proxy stops, prints one JSON
line with its counters on stdout (and writes it to ``--stats FILE`` if given) and exits 0.

Fault model (:class:`FaultModel`, pure: time is an argument, randomness is seeded), per
datagram, in this order:

- ``loss``: dropped with probability ``loss``;
- ``dup``: sent twice with probability ``dup`` (the copy gets its own delay);
- ``delay_ms`` / ``jitter_ms``: each copy leaves ``delay_ms + U(-jitter_ms, +jitter_ms)``
  (clipped at 0) after arrival; a jitter larger than the packet gap also reorders;
- ``reorder``: with probability ``reorder`` the datagram is held back and released right after
  the next datagram that is forwarded (so the two swap), or after ``reorder_hold_ms`` if no
  other datagram comes.

A schedule (``--schedule FILE.toml``) switches fault settings over time, measured from the
proxy's start::

    [[phase]]
    start_s = 5.0       # inclusive
    end_s = 15.0        # exclusive; omit for "until the end"
    loss = 0.5          # any FaultParams field; unset fields take the command-line values

Outside every phase the command-line settings apply.
"""

from __future__ import annotations

import argparse
import dataclasses
import heapq
import json
import random
import selectors
import signal
import socket
import sys
import threading
import time
import tomllib
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path


class FaultConfigError(ValueError):
    """A fault parameter, schedule file or command-line value is invalid."""


@dataclass(frozen=True)
class FaultParams:
    """Fault settings for one link.

    Parameters
    ----------
    loss, dup, reorder : float
        Probabilities in [0, 1] per datagram.
    delay_ms : float
        Constant one-way delay added by the proxy, milliseconds, >= 0.
    jitter_ms : float
        Half-width of the uniform delay jitter, milliseconds, >= 0.
    reorder_hold_ms : float
        Longest time a held-back datagram waits for a successor, milliseconds, > 0.
    """

    loss: float = 0.0
    dup: float = 0.0
    reorder: float = 0.0
    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    reorder_hold_ms: float = 100.0

    def __post_init__(self) -> None:
        for name in ("loss", "dup", "reorder"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not 0.0 <= value <= 1.0:
                raise FaultConfigError(f"{name} must be a probability in [0, 1], got {value!r}")
        for name in ("delay_ms", "jitter_ms", "reorder_hold_ms"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not 0.0 <= value < 1e6:
                raise FaultConfigError(f"{name} must be >= 0 ms, got {value!r}")
        if self.reorder_hold_ms <= 0.0:
            raise FaultConfigError(f"reorder_hold_ms must be > 0, got {self.reorder_hold_ms!r}")


_FIELDS = {f.name for f in dataclasses.fields(FaultParams)}


@dataclass(frozen=True)
class Phase:
    """Fault settings applied for ``start_s <= t < end_s`` (seconds since the proxy started)."""

    start_s: float
    end_s: float
    params: FaultParams


class FaultSchedule:
    """Piecewise-constant fault settings over time; ``base`` outside every phase."""

    def __init__(self, base: FaultParams, phases: Sequence[Phase] = ()) -> None:
        for ph in phases:
            if not ph.end_s > ph.start_s >= 0.0:
                raise FaultConfigError(
                    f"phase needs 0 <= start_s < end_s, got {ph.start_s!r}..{ph.end_s!r}"
                )
        self.base = base
        self.phases = tuple(sorted(phases, key=lambda ph: ph.start_s))

    def at(self, t: float) -> FaultParams:
        """Settings in force at ``t`` seconds (the first matching phase wins)."""
        for ph in self.phases:
            if ph.start_s <= t < ph.end_s:
                return ph.params
        return self.base

    @classmethod
    def from_toml(cls, path: str | Path, base: FaultParams) -> FaultSchedule:
        """Read ``[[phase]]`` tables from a TOML file; unset fields inherit ``base``."""
        try:
            with open(path, "rb") as fh:
                doc = tomllib.load(fh)
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise FaultConfigError(f"cannot read schedule {path}: {exc}") from exc
        unknown = set(doc) - {"phase"}
        if unknown:
            raise FaultConfigError(f"unknown key(s) in schedule {path}: {sorted(unknown)}")
        phases = []
        for i, table in enumerate(doc.get("phase", [])):
            if not isinstance(table, dict):
                raise FaultConfigError(f"phase {i} in {path} is not a table")
            bad = set(table) - _FIELDS - {"start_s", "end_s"}
            if bad:
                raise FaultConfigError(f"unknown key(s) in phase {i} of {path}: {sorted(bad)}")
            if "start_s" not in table:
                raise FaultConfigError(f"phase {i} of {path} needs start_s")
            fields = {k: v for k, v in table.items() if k in _FIELDS}
            try:
                params = dataclasses.replace(base, **fields)
                start = float(table["start_s"])
                end = float(table.get("end_s", float("inf")))
            except (TypeError, ValueError) as exc:
                raise FaultConfigError(f"phase {i} of {path}: {exc}") from exc
            phases.append(Phase(start, end, params))
        return cls(base, phases)


class FaultModel:
    """Decides the fate of each datagram; pure (time in, seeded randomness).

    Use :meth:`on_packet` when a datagram arrives and :meth:`due` to collect the datagrams
    whose release time has come; :meth:`next_deadline` tells a socket loop how long it may
    sleep. ``counters`` counts ``received``, ``forwarded`` (datagrams sent, copies included),
    ``dropped``, ``duplicated``, ``reordered`` and ``delayed`` (copies released later than
    their arrival).
    """

    def __init__(self, schedule: FaultSchedule | FaultParams, seed: int = 0) -> None:
        if isinstance(schedule, FaultParams):
            schedule = FaultSchedule(schedule)
        self.schedule = schedule
        self._rng = random.Random(seed)
        self._queue: list[tuple[float, int, bytes]] = []
        self._seq = 0
        self._held: tuple[float, list[bytes]] | None = None  # (deadline, copies)
        self.counters: Counter[str] = Counter()

    def _push(self, t_release: float, data: bytes) -> None:
        heapq.heappush(self._queue, (t_release, self._seq, data))
        self._seq += 1

    def on_packet(self, now: float, data: bytes) -> None:
        """Take in a datagram that arrived at ``now`` seconds (schedule time)."""
        p = self.schedule.at(now)
        # Always draw the same number of variates per datagram: a seeded run stays
        # reproducible whatever the settings.
        u_loss, u_dup, u_reorder, j1, j2 = (self._rng.random() for _ in range(5))
        self.counters["received"] += 1
        if u_loss < p.loss:
            self.counters["dropped"] += 1
            return
        copies = 2 if u_dup < p.dup else 1
        if copies == 2:
            self.counters["duplicated"] += 1
        releases = []
        for u in (j1, j2)[:copies]:
            d_ms = max(0.0, p.delay_ms + (2.0 * u - 1.0) * p.jitter_ms)
            if d_ms > 0.0:
                self.counters["delayed"] += 1
            releases.append(now + d_ms / 1000.0)
        if u_reorder < p.reorder and self._held is None:
            self.counters["reordered"] += 1
            self._held = (now + p.reorder_hold_ms / 1000.0, [data] * copies)
            return
        for t_rel in releases:
            self._push(t_rel, data)
        if self._held is not None:
            # The held datagram leaves right after this one (same time, later sequence).
            _, held = self._held
            self._held = None
            for copy in held:
                self._push(max(releases), copy)

    def next_deadline(self) -> float | None:
        """Earliest time something is to be released, or None when nothing is pending."""
        times = []
        if self._queue:
            times.append(self._queue[0][0])
        if self._held is not None:
            times.append(self._held[0])
        return min(times) if times else None

    def due(self, now: float) -> list[bytes]:
        """Datagrams to send at ``now``, in order; removes them from the model."""
        if self._held is not None and self._held[0] <= now:
            deadline, held = self._held
            self._held = None
            for copy in held:
                self._push(deadline, copy)
        out = []
        while self._queue and self._queue[0][0] <= now:
            _, _, data = heapq.heappop(self._queue)
            out.append(data)
            self.counters["forwarded"] += 1
        return out

    def pending(self) -> int:
        """Datagrams still waiting (queued or held)."""
        held = len(self._held[1]) if self._held is not None else 0
        return len(self._queue) + held

    def flush(self) -> list[bytes]:
        """Everything still pending, in release order (used on shutdown)."""
        return self.due(float("inf"))


def parse_hostport(text: str) -> tuple[str, int]:
    """``HOST:PORT`` -> (host, port); raises FaultConfigError."""
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise FaultConfigError(f"expected HOST:PORT, got {text!r}")
    try:
        number = int(port)
    except ValueError as exc:
        raise FaultConfigError(f"bad port in {text!r}") from exc
    if not 0 <= number <= 65535:
        raise FaultConfigError(f"port out of range in {text!r}")
    return host, number


class FaultProxy:
    """Thin socket shell around a :class:`FaultModel`.

    ``clock`` is a monotonic clock in seconds (``time.monotonic`` by default); schedule time
    is measured from the proxy's construction.
    """

    def __init__(
        self,
        listen: tuple[str, int],
        forward: tuple[str, int],
        model: FaultModel,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.model = model
        self.forward = forward
        self._clock = clock
        self._t0 = clock()
        self._stop = threading.Event()
        self.sock_in = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock_in.bind(listen)
        self.sock_out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock_out.bind((listen[0], 0))
        self._peer: tuple[str, int] | None = None

    @property
    def address(self) -> tuple[str, int]:
        return self.sock_in.getsockname()

    def stop(self) -> None:
        self._stop.set()

    def _now(self) -> float:
        return self._clock() - self._t0

    def _send(self, datagrams: list[bytes]) -> None:
        for data in datagrams:
            try:
                self.sock_out.sendto(data, self.forward)
            except OSError:
                self.model.counters["send_error"] += 1

    def run(self) -> Counter[str]:
        """Serve until :meth:`stop`; returns the counters."""
        sel = selectors.DefaultSelector()
        sel.register(self.sock_in, selectors.EVENT_READ, "in")
        sel.register(self.sock_out, selectors.EVENT_READ, "back")
        try:
            while not self._stop.is_set():
                deadline = self.model.next_deadline()
                timeout = 0.05 if deadline is None else min(0.05, deadline - self._now())
                for key, _ in sel.select(max(0.0, timeout)):
                    sock = key.fileobj
                    try:
                        data, addr = sock.recvfrom(65535)
                    except OSError:
                        continue
                    if key.data == "in":
                        self._peer = addr
                        self.model.on_packet(self._now(), data)
                    elif self._peer is not None:
                        self.model.counters["replies"] += 1
                        self.sock_in.sendto(data, self._peer)
                self._send(self.model.due(self._now()))
        finally:
            sel.close()
            self.sock_in.close()
            self.sock_out.close()
        return self.model.counters


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m deploy.faultproxy",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "--listen",
        required=True,
        metavar="HOST:PORT",
        help="address the sender sends to (port 0 picks a free one)",
    )
    ap.add_argument(
        "--forward", required=True, metavar="HOST:PORT", help="address of the real receiver"
    )
    ap.add_argument("--loss", type=float, default=0.0, help="drop probability")
    ap.add_argument("--dup", type=float, default=0.0, help="duplication probability")
    ap.add_argument("--reorder", type=float, default=0.0, help="reordering probability")
    ap.add_argument("--delay-ms", type=float, default=0.0, help="constant delay, ms")
    ap.add_argument("--jitter-ms", type=float, default=0.0, help="uniform jitter half-width, ms")
    ap.add_argument(
        "--reorder-hold-ms",
        type=float,
        default=100.0,
        help="longest hold of a reordered datagram, ms",
    )
    ap.add_argument("--seed", type=int, default=0, help="random seed")
    ap.add_argument("--schedule", metavar="FILE.toml", help="time-varying fault settings")
    ap.add_argument("--stats", metavar="FILE.json", help="write the counters here on exit")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        base = FaultParams(
            loss=args.loss,
            dup=args.dup,
            reorder=args.reorder,
            delay_ms=args.delay_ms,
            jitter_ms=args.jitter_ms,
            reorder_hold_ms=args.reorder_hold_ms,
        )
        schedule = (
            FaultSchedule.from_toml(args.schedule, base) if args.schedule else FaultSchedule(base)
        )
        listen = parse_hostport(args.listen)
        forward = parse_hostport(args.forward)
    except FaultConfigError as exc:
        print(f"faultproxy: {exc}", file=sys.stderr)
        return 2
    proxy = FaultProxy(listen, forward, FaultModel(schedule, seed=args.seed))
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: proxy.stop())
    host, port = proxy.address
    print(f"faultproxy listening {host}:{port} -> {forward[0]}:{forward[1]}", flush=True)
    counters = proxy.run()
    stats = {
        k: counters.get(k, 0)
        for k in (
            "received",
            "forwarded",
            "dropped",
            "duplicated",
            "reordered",
            "delayed",
            "send_error",
            "replies",
        )
    }
    line = json.dumps({"faultproxy": stats})
    print(line, flush=True)
    if args.stats:
        Path(args.stats).write_text(line + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
