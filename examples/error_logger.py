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

import json
import logging
import sys
from dataclasses import dataclass
from typing import Any

from components.contract import REFERENCE, TRUTH
from components.core.metrics import tracking_error_of
from components.runtime import Context
from components.settings import ConfigError, Flag, Shell, check, setting
from components.shell import entry_points

log = logging.getLogger(__name__)


def _a_path(text: str) -> None:
    if not text:
        raise ConfigError("must name the JSON Lines file the lines go to")


@dataclass(frozen=True)
class LoggerSettings:
    """The logger's settings, each declared once: its flag, TOML key, check and --help."""

    out: str = setting("", help="where the lines go", check=_a_path, flag=Flag("", metavar="FILE"))
    period_s: float = setting(
        1.0, help="seconds between lines", unit="s", above=0, flag=Flag("--period", metavar="S")
    )

    def __post_init__(self) -> None:
        check(self)


class ErrorLogger:
    """The component: two subscriptions, one deadline (the next line), last words at close."""

    name = "error_logger"

    def __init__(self, settings: LoggerSettings) -> None:
        self.out, self.period_s = settings.out, settings.period_s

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


#: Its command line: the bus flags every process shares, then its settings' flags.
SHELL = Shell("error-logger", __doc__.splitlines()[0], LoggerSettings, ErrorLogger.name)
build, main = entry_points(SHELL, ErrorLogger)


if __name__ == "__main__":
    sys.exit(main())
