"""Where one frame's time goes inside a process: ``bench/bench_latency.py --stages`` runs each
of the stack's processes through this script instead of ``python -m deploy.run``.

    python bench/stage_probe.py OUT.json module:function [args...]

It wraps, in this process only, the few calls a frame passes through and stamps each with the
wall clock (``time.time_ns()``, the bench's own clock, so stamps of several processes and the
bench line up), then runs the entry point as ``deploy.run`` would. At exit it writes one record
per frame to ``OUT.json``: ``{"key": input, "seq": s, "marks": [[stage, t_ns], ...]}``.

The stages, in the order a frame meets them:

* ``recv``: the datagram left ``recvfrom`` (the bridge), or zenoh called the subscription's
  callback (the others);
* ``unpacked``: MessagePack decoded, validation starts; ``decoded``: validated;
* ``handler``: the component's handler starts (after any hand-off to another thread);
* ``put``: the handler publishes its output (what it did before is its logic);
  ``encoded``: the output is validated and packed, the zenoh put starts; ``put_done``;
* ``sendto`` / ``sendto_done``: the gateway's wheel datagram;
* ``handler_done``: the handler returned.

Frames are matched across the stages of one process by ``seq`` (zenoh inputs) or by the
datagram's bytes (the bridge's camera frames, each unique), so a hand-off to another thread
keeps its record. The wrappers cost about a microsecond a stamp; the bench prints the
end-to-end figures of such a run apart from the plain runs.
"""

from __future__ import annotations

import atexit
import json
import socket
import sys
import threading
import time
import types
from typing import Any

#: At most this many records are kept (about 80 s at 500 Hz).
MAX_RECORDS = 40000


class Probe:
    """The records of one process and the wrappers that fill them."""

    def __init__(self) -> None:
        self.records: list[dict[str, Any]] = []
        self.pending: dict[Any, dict[str, Any]] = {}  # (key, seq) or datagram -> record
        self.local = threading.local()
        self.lock = threading.Lock()

    # -- records ---------------------------------------------------------------------------
    def begin(self, key: str) -> dict[str, Any]:
        rec = {"key": key, "seq": None, "marks": [["recv", time.time_ns()]]}
        self.local.rec = rec
        return rec

    def mark(self, stage: str) -> None:
        rec = getattr(self.local, "rec", None)
        if rec is not None:
            rec["marks"].append([stage, time.time_ns()])

    def park(self, match: Any, rec: dict[str, Any]) -> None:
        """Keep ``rec`` until the handler of the input ``match`` picks it up."""
        with self.lock:
            self.pending[match] = rec
            if len(self.pending) > 1000:  # inputs no handler took (status, liveliness)
                self.pending.pop(next(iter(self.pending)))

    def pick(self, match: Any) -> dict[str, Any] | None:
        with self.lock:
            rec = self.pending.pop(match, None)
        if rec is not None and len(self.records) < MAX_RECORDS:
            self.records.append(rec)
        self.local.rec = rec
        return rec

    def dump(self, path: str) -> None:
        with open(path, "w") as f:
            json.dump(self.records, f)

    # -- wrappers --------------------------------------------------------------------------
    def install(self) -> None:
        from components import bus, runtime, zenoh_transport
        from components.core import messages

        probe = self
        subscribe = zenoh_transport.ZenohTransport.subscribe

        def probed_subscribe(transport, keyexpr, callback):
            def on_sample(key, payload):
                probe.begin(key)
                try:
                    callback(key, payload)
                finally:
                    probe.local.rec = None

            subscribe(transport, keyexpr, on_sample)

        zenoh_transport.ZenohTransport.subscribe = probed_subscribe

        decode, validate, encode = messages.decode, messages.validate, messages.encode

        def probed_validate(topic, msg):
            if getattr(probe.local, "decoding", False):
                probe.mark("unpacked")
            return validate(topic, msg)

        def probed_decode(topic, payload):
            probe.local.decoding = True
            try:
                msg = decode(topic, payload)
            finally:
                probe.local.decoding = False
            probe.mark("decoded")
            rec = getattr(probe.local, "rec", None)
            if rec is not None and isinstance(msg.get("seq"), int):
                rec["seq"] = msg["seq"]
                probe.park((topic, msg["seq"]), rec)
            return msg

        def probed_encode(topic, msg):
            data = encode(topic, msg)
            probe.mark("encoded")
            return data

        messages.validate, messages.decode, messages.encode = (
            probed_validate,
            probed_decode,
            probed_encode,
        )

        put = bus.Publisher.put

        def probed_put(publisher, msg):
            rec = getattr(probe.local, "rec", None)
            probe.mark("put")
            if rec is not None and rec["seq"] is None and isinstance(msg.get("seq"), int):
                rec["seq"] = msg["seq"]
            put(publisher, msg)
            probe.mark("put_done")

        bus.Publisher.put = probed_put

        class ProbeSocket(socket.socket):
            def recvfrom(self, *args):
                data, source = super().recvfrom(*args)
                probe.park(data, {"key": "udp", "seq": None, "marks": [["recv", time.time_ns()]]})
                return data, source

            def sendto(self, *args):
                probe.mark("sendto")
                n = super().sendto(*args)
                probe.mark("sendto_done")
                return n

        runtime.socket = types.SimpleNamespace(**{**vars(socket), "socket": ProbeSocket})

        def handled(match_of):
            def wrap(handler):
                def probed(*args):
                    probe.pick(match_of(*args))
                    probe.mark("handler")
                    try:
                        return handler(*args)
                    finally:
                        probe.mark("handler_done")
                        probe.local.rec = None

                return probed

            return wrap

        ctx_subscribe, ctx_udp = runtime._WallContext.subscribe, runtime._WallContext.udp

        def probed_ctx_subscribe(ctx, topic, handler, robot=None):
            wrap = handled(lambda msg: (topic, msg.get("seq")))
            ctx_subscribe(ctx, topic, wrap(handler), robot)

        def probed_ctx_udp(ctx, bind=None, link="", on_receive=None):
            if on_receive is not None:
                on_receive = handled(lambda data, source: data)(on_receive)
            return ctx_udp(ctx, bind, link, on_receive)

        runtime._WallContext.subscribe = probed_ctx_subscribe
        runtime._WallContext.udp = probed_ctx_udp


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print("usage: stage_probe.py OUT.json module:function [args...]", file=sys.stderr)
        return 2
    out, entry = argv[0], argv[1:]
    probe = Probe()
    probe.install()
    atexit.register(probe.dump, out)
    from deploy import run

    return run.main(entry)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
