"""A new component in one module: a logger of the tracking error (docs/COMPONENTS.md).

It subscribes to the controller's ``reference`` and the emulator's ``sim/truth``, and every
``--period`` seconds appends the run's tracking error so far to a JSON Lines file (``--out``):
``{"t_s", "samples", "e_rms", "e_max"}``, the figures of :mod:`components.core.metrics` (the
run summary's definition: the second half of the reference span). The same figures are in its
status (``ddr/<robot>/error_logger/status``). Its profile entry is ``error_logger.toml``
beside it.

It keeps every message it hears, which is fine for a run of minutes; a logger meant to run
for days would keep a window instead.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from typing import Any

from components import bus
from components.contract import REFERENCE, TRUTH
from components.core.metrics import tracking_error_of
from components.runtime import Context, Spec
from components.shell import shell_main

log = logging.getLogger(__name__)


class ErrorLogger:
    """The component: two subscriptions, one deadline (the next line), last words at close."""

    name = "error_logger"

    def __init__(self, out: str, period_s: float) -> None:
        self.out, self.period_s = out, period_s

    def start(self, ctx: Context) -> None:
        self.clock = ctx.clock
        self.references: list[dict[str, Any]] = []
        self.truths: list[dict[str, Any]] = []
        ctx.subscribe(REFERENCE, self.references.append)
        ctx.subscribe(TRUTH, self.truths.append)
        ctx.add_status(lambda: {"tracking": self.figures()})
        self.file = open(self.out, "a")  # noqa: SIM115 - closed by close()
        self.t0 = ctx.clock.monotonic()
        self.next_line = self.t0 + self.period_s

    def figures(self) -> dict[str, Any]:
        """The tracking error of what has arrived so far."""
        return tracking_error_of(self.references, self.truths).figures()

    def tick(self, mono: float) -> float:
        if mono >= self.next_line:
            self._write(mono)
            self.next_line += self.period_s
        return self.next_line

    def close(self) -> None:
        """The last line: the figures of the whole run."""
        self._write(self.clock.monotonic())
        self.file.close()

    def _write(self, mono: float) -> None:
        line = {"t_s": round(mono - self.t0, 6), **self.figures()}
        self.file.write(json.dumps(line) + "\n")
        self.file.flush()
        log.info("error_logger: %s", line)


def build(argv: Sequence[str] | None) -> Spec:
    """The component from its command line (the shared bus flags and its own two)."""
    p = argparse.ArgumentParser(prog="error-logger", description=__doc__.splitlines()[0])
    bus.add_bus_args(p)
    p.add_argument("--out", required=True, metavar="FILE.jsonl", help="where the lines go")
    p.add_argument("--period", type=float, default=1.0, help="seconds between lines (default 1)")
    args = p.parse_args(argv)
    if not args.period > 0:
        p.error(f"--period must be > 0, got {args.period!r}")
    config = {"out": args.out, "period_s": args.period}
    return Spec(ErrorLogger(args.out, args.period), bus.BusOptions.from_args(args), config)


def main(argv: Sequence[str] | None = None) -> int:
    return shell_main("error-logger", argv, build)


if __name__ == "__main__":
    sys.exit(main())
