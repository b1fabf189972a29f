"""What the process shells share: the spec of a component from its command line, signals, main.

A shell's flags are generated from its settings' declarations (:mod:`components.settings`):
``--config FILE`` is a TOML file; if it has a table named after the component
(``[gateway]``, ``[controller]``, ...), that table is used, so one file can configure several
processes; otherwise the file's top level is the component's table. Unknown keys and bad values
are errors that name the file or flag, the key and the value (:class:`ConfigError`). Flags
given on the command line override the file; the defaults live in the declarations.
"""

from __future__ import annotations

import dataclasses
import signal
import sys
import threading
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from components import bus, runtime
from components.clock import WallClock
from components.settings import ConfigError, Shell, setup_logging


def install_stop_handlers(stop: threading.Event) -> None:
    """SIGTERM and SIGINT set ``stop``; the shell's loop then halts cleanly and returns."""

    def handler(signum, frame):
        stop.set()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    return obj


def component_spec(
    argv: Sequence[str] | None,
    shell: Shell,
    make_component: Callable[..., runtime.Component],
    offline: Callable[[Any], bool] | None = None,
    settings: Mapping[str, Any] | None = None,
) -> runtime.Spec:
    """A process's ``build(argv)``: flags -> logging -> config -> component and bus.

    ``settings`` is the component's TOML table given as an object, in place of its
    ``--config`` file's (the experiments' gains, on the simulated clock). With run options
    (``shell.options_cls``) the component is ``make_component(config, options)``, the run
    stops after ``options.duration`` and ``offline(options)`` true runs it without a bus;
    otherwise it is ``make_component(config)`` on the bus."""
    args = shell.parse(argv)
    setup_logging(args.log_level)
    config = shell.config(args, settings)
    status = _jsonable(dataclasses.asdict(config))
    if shell.options_cls is None:
        return runtime.Spec(make_component(config), bus.BusOptions.from_args(args), status)
    run = shell.options(args)
    options = None if offline is not None and offline(run) else bus.BusOptions.from_args(args)
    return runtime.Spec(make_component(config, run), options, status, duration=run.duration)


def entry_points(
    shell: Shell,
    make_component: Callable[..., runtime.Component],
    offline: Callable[[Any], bool] | None = None,
) -> tuple[Callable[..., runtime.Spec], Callable[..., int]]:
    """A process module's ``build(argv, settings=None) -> Spec`` (what the simulated clock
    runs) and its console script ``main(argv) -> int``."""

    def build(
        argv: Sequence[str] | None = None, settings: Mapping[str, Any] | None = None
    ) -> runtime.Spec:
        return component_spec(argv, shell, make_component, offline, settings)

    def main(argv: Sequence[str] | None = None) -> int:
        return shell_main(shell.prog, argv, build)

    return build, main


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
