"""UDP fault proxy: loss, duplication, reordering and delay on one UDP link.

Sits between a UDP sender and its receiver (camera -> vision bridge, gateway -> ESPino)::

    python -m deploy.faultproxy --listen 127.0.0.1:3334 --forward 127.0.0.1:3333 \\
        --loss 0.1 --reorder 0.1 --seed 1

The sender is pointed at ``--listen``; every datagram received there is forwarded to
``--forward`` after the fault model has decided its fate. Replies from the receiver (if any)
go back, unfaulted, to the last sender. On SIGTERM or SIGINT the proxy stops, prints one JSON
line with its counters on stdout (and writes it to ``--stats FILE`` if given) and exits 0.

Fault model: :class:`components.core.faults.FaultModel` (pure: time is an argument,
randomness is seeded; shared with the simulated links), whose docstring says what ``loss``,
``dup``, ``reorder``, ``delay_ms`` and ``jitter_ms`` do to each datagram.

A schedule (``--schedule FILE.toml``) switches fault settings over time, measured from the
proxy's start::

    [[phase]]
    start_s = 5.0       # inclusive
    stop_s = 15.0       # exclusive; omit for "until the end"
    loss = 0.5          # loss, duplicate, reorder, delay_ms, ...: the fault file's words;
                        # unset fields take the command-line values

The earlier words ``end_s`` and ``dup`` are still read, for one release, with a warning.

Outside every phase the command-line settings apply.
"""

from __future__ import annotations

import argparse
import json
import logging
import selectors
import signal
import socket
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path

from components.core.faults import (
    FaultConfigError,
    FaultModel,
    FaultParams,
    FaultSchedule,
    Phase,
)
from components.settings import ConfigError, parse_hostport, read_toml

__all__ = [
    "FaultConfigError",
    "FaultModel",
    "FaultParams",
    "FaultProxy",
    "FaultSchedule",
    "Phase",
    "load_schedule",
    "main",
]

log = logging.getLogger("ddr.faultproxy")


def load_schedule(path: str | Path, base: FaultParams) -> FaultSchedule:
    """Read ``[[phase]]`` tables from a TOML file; unset fields inherit ``base``."""
    try:
        doc = read_toml(path)
    except ConfigError as exc:
        raise FaultConfigError(f"cannot read schedule {path}: {exc}") from None
    unknown = set(doc) - {"phase"}
    if unknown:
        raise FaultConfigError(f"unknown key(s) in schedule {path}: {sorted(unknown)}")
    phases = doc.get("phase", [])
    if not isinstance(phases, list):
        raise FaultConfigError(f"phase in {path} must be an array of tables ([[phase]])")
    phases = [_new_words(table, f"{path}: phase[{i}]") for i, table in enumerate(phases)]
    return FaultSchedule.from_tables(phases, base, str(path))


#: The schedule's earlier words, read for one release with a warning: old -> new.
OLD_WORDS = {"end_s": "stop_s", "dup": "duplicate"}


def _new_words(table: object, where: str) -> object:
    if not isinstance(table, dict):
        return table
    table = dict(table)
    for old, new in OLD_WORDS.items():
        if old in table:
            log.warning(
                "%s: %r is the old word for %r (still read for one release)", where, old, new
            )
            table.setdefault(new, table.pop(old))
    return table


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

    def start_schedule(self, schedule: FaultSchedule) -> None:
        """Apply ``schedule`` from now on, its time 0 being now (callable from another thread:
        the model reads its schedule once per datagram)."""
        self.model.schedule = schedule.shifted(self._now())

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
    ap.add_argument(
        "--duplicate",
        "--dup",
        dest="dup",
        type=float,
        default=0.0,
        help="duplication probability (--dup: the earlier spelling)",
    )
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
        schedule = load_schedule(args.schedule, base) if args.schedule else FaultSchedule(base)
        listen = parse_hostport(args.listen, need_port=True, port_zero=True)
        forward = parse_hostport(args.forward, need_port=True)
    except (FaultConfigError, ConfigError) as exc:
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
