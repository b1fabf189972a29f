"""A zenoh session run inside one host's namespace by the secure tests.

``python probe.py CONFIG ENDPOINT SECONDS SEQ``: opens a client session with the zenoh config
``CONFIG`` (a certificate and its key, or none) to ``ENDPOINT``, subscribes to ``ddr/**`` and
puts a ``cmd/wheels`` asking for -5 rad/s, stamped ``seq = SEQ``, every 50 ms for ``SECONDS``;
then prints one JSON line: whether the session opened and how many messages it received. A
session that cannot join never opens (the client keeps retrying), so it is judged after
``SECONDS`` from a thread.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time
from pathlib import Path

sys.path[:0] = [str(Path(__file__).resolve().parents[1]), str(Path(__file__).resolve().parents[2])]

from support import velocity_command  # noqa: E402

from components import bus  # noqa: E402


def main(config: str, endpoint: str, seconds: float, seq: int) -> None:
    state = {"opened": False, "received": 0, "puts": 0, "error": None}

    def on_message(_key: str, _payload: bytes, _t: int) -> None:
        state["received"] += 1

    def run() -> None:
        opts = bus.BusOptions(mode="client", connect=(endpoint,), zenoh_config=config)
        try:
            with bus.open_node("probe", opts) as node:
                state["opened"] = True
                node.subscribe_raw("ddr/**", on_message)
                pub = node.publisher(bus.CMD_WHEELS)
                while True:
                    pub.put(velocity_command(seq, -5.0))
                    state["puts"] += 1
                    time.sleep(0.05)
        except Exception as exc:  # a refused session: reported, the verdict is the count
            state["error"] = f"{type(exc).__name__}: {exc}"

    threading.Thread(target=run, daemon=True).start()
    time.sleep(seconds)
    print(json.dumps(state), flush=True)
    os._exit(0)  # the session thread may still be retrying the router


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], float(sys.argv[3]), int(sys.argv[4]))
