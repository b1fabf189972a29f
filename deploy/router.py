"""``python -m deploy.router``: a zenoh router as a Python process (no zenohd needed).

The ``multihost`` profile starts it on one machine; the other processes connect to it as
clients. It declares the liveliness token ``ddr/<robot>/alive/router`` and answers its status
queryable like every process; SIGTERM or Ctrl-C stops it.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence

from components import bus


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m deploy.router", description=__doc__.splitlines()[0])
    bus.add_bus_args(p)
    p.set_defaults(zenoh_mode="router")
    args = p.parse_args(argv)
    if not args.listen and not args.zenoh_config:
        p.error("a router needs --listen ENDPOINT (e.g. tcp/0.0.0.0:7447) or --zenoh-config")
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        options = bus.BusOptions.from_args(args)
        with bus.open_node("router", options, {"listen": list(options.listen)}):
            print(f"router: listening on {list(options.listen)}", flush=True)
            while not stop.wait(0.5):
                pass
    except bus.BusError as exc:
        print(f"router: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
