"""Helpers the four process shells share: TOML config tables, validation, signals, logging.

A shell's ``--config FILE`` is a TOML file. If it has a table named after the component
(``[gateway]``, ``[controller]``, ...), that table is used, so one file can configure several
processes; otherwise the file's top level is the component's table. Unknown keys and bad values
are errors that name the key and the value (:class:`ConfigError`). Flags given on the command
line override the file; the defaults live in each component's frozen dataclass.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import signal
import sys
import threading
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import fields
from numbers import Real
from typing import Any

from components import bus, runtime
from components.clock import WallClock


class ConfigError(ValueError):
    """A configuration file, key or value that cannot be used."""


def load_table(path: str | None, component: str) -> dict[str, Any]:
    """The component's table of the TOML file at ``path`` (``{}`` when ``path`` is None)."""
    if path is None:
        return {}
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except OSError as exc:
        raise ConfigError(f"cannot read config file {path!r}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file {path!r} is not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"config file {path!r} is not valid TOML (not UTF-8: {exc})") from None
    table = data.get(component)
    if isinstance(table, dict):
        return dict(table)
    return data


def build(cls: type, table: dict[str, Any], where: str, **overrides: Any) -> Any:
    """``cls(**table, **overrides)``: unknown keys are errors; ``None`` overrides are ignored."""
    names = {f.name for f in fields(cls)}
    for k in table:
        if k not in names:
            raise ConfigError(f"{where}: unknown key {k!r} (known: {', '.join(sorted(names))})")
    kwargs = dict(table)
    kwargs.update({k: v for k, v in overrides.items() if v is not None})
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None


def check_number(
    where: str,
    name: str,
    value: Any,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    positive: bool = False,
    allow_zero: bool = False,
) -> float:
    """Return ``value`` as float if it is a finite real within the bounds, else ConfigError."""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ConfigError(f"{where}.{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(f"{where}.{name} must be finite, got {value!r}")
    if positive and not (v > 0 or (allow_zero and v == 0)):
        raise ConfigError(f"{where}.{name} must be > 0, got {value!r}")
    if minimum is not None and v < minimum:
        raise ConfigError(f"{where}.{name} must be >= {minimum}, got {value!r}")
    if maximum is not None and v > maximum:
        raise ConfigError(f"{where}.{name} must be <= {maximum:g}, got {value!r}")
    return v


def parse_hostport(text: str, default_port: int) -> tuple[str, int]:
    """``"host:port"`` or ``"host"`` -> (host, port)."""
    if not isinstance(text, str) or not text:
        raise ConfigError(f"address must be 'HOST:PORT', got {text!r}")
    host, sep, port_s = text.rpartition(":")
    if not sep:
        host, port_s = text, str(default_port)
    if not port_s.isascii() or not port_s.isdigit():
        raise ConfigError(f"port must be an integer in {text!r}")
    port = int(port_s)
    if not host or not 0 < port < 65536:
        raise ConfigError(f"address must be 'HOST:PORT' with 0 < PORT < 65536, got {text!r}")
    check_host("address", host)
    return host, port


def check_host(name: str, host: Any) -> str:
    """A host name or address: printable, no spaces, at most 253 characters."""
    if (
        not isinstance(host, str)
        or not host
        or len(host) > 253
        or not host.isprintable()
        or any(c.isspace() for c in host)
    ):
        raise ConfigError(f"{name} must be a host name or address, got {host!r}")
    return host


def install_stop_handlers(stop: threading.Event) -> None:
    """SIGTERM and SIGINT set ``stop``; the shell's loop then halts cleanly and returns."""

    def handler(signum, frame):
        stop.set()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)


LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL")


def setup_logging(level: str) -> None:
    """Log to stderr with a timestamp (the launcher keeps one log file per process).

    An unknown level name is a usage error: message on stderr and exit status 2 (as argparse)."""
    if not isinstance(level, str) or level.upper() not in LOG_LEVELS:
        prog = sys.argv[0].rsplit("/", 1)[-1] or "ddr"
        print(
            f"{prog}: --log-level must be one of {', '.join(LOG_LEVELS)}, got {level!r}",
            file=sys.stderr,
        )
        raise SystemExit(2)
    logging.basicConfig(
        level=level.upper(),
        stream=sys.stderr,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )


def component_spec(
    argv: Sequence[str] | None,
    parse_args: Callable[[Sequence[str] | None], argparse.Namespace],
    make_config: Callable[[argparse.Namespace], Any],
    make_component: Callable[[Any], runtime.Component],
) -> runtime.Spec:
    """A stack process's ``build(argv)``: flags -> logging -> config -> component and bus."""
    args = parse_args(argv)
    setup_logging(args.log_level)
    config = make_config(args)
    return runtime.Spec(
        make_component(config), bus.BusOptions.from_args(args), dataclasses.asdict(config)
    )


def shell_main(
    prog: str,
    argv: Sequence[str] | None,
    build: Callable[[Sequence[str] | None], runtime.Spec],
    usage_errors: tuple[type[Exception], ...] = (),
) -> int:
    """The ``main`` every process shares: command line -> component -> bus node -> run.

    ``build(argv)`` parses the flags and builds the component (:class:`runtime.Spec`); a bad
    flag, config value or bus option (:class:`ConfigError`, :class:`bus.BusError` or one of
    ``usage_errors``) prints one line naming it and returns 2, before anything opens. The
    component then runs on the wall clock (:func:`runtime.run_wall`) until SIGTERM or SIGINT;
    a bus or socket that cannot open returns 1. The simulated clock builds the same
    components from the same command lines (``deploy/launch --clock sim``).
    """
    try:
        spec = build(argv)
    except (ConfigError, bus.BusError, *usage_errors) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    clock = WallClock()
    try:
        if spec.options is None:
            install_stop_handlers(stop)
            return runtime.run_wall(
                spec.component,
                runtime.offline_node(spec.component.name, spec.config),
                stop,
                clock,
                spec.duration,
            )
        # Until the session is open (a client waiting for its router) SIGTERM ends the
        # process at once: it has started nothing that needs last words.
        with bus.open_node(spec.component.name, spec.options, spec.config, clock=clock) as node:
            install_stop_handlers(stop)
            return runtime.run_wall(spec.component, node, stop, clock, spec.duration)
    except (bus.BusError, OSError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 1
