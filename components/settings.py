"""Settings declared once: a frozen dataclass field with its default, bounds, help and unit.

A component's parameters are a frozen dataclass whose fields are made with :func:`setting`.
Everything else is derived from those declarations (in the manner of ros2_controllers'
``generate_parameter_library``, with dataclass field metadata instead of a code generator):

* the TOML keys: the field names (a nested dataclass is a sub-table), read by :func:`build`,
  which rejects unknown keys;
* the validation: :func:`check`, called from the dataclass's ``__post_init__``, checks each
  field against its type hint, bounds, choices or check function (so a config built in code
  is checked as one read from a file);
* the command-line flags and their ``--help`` text: :class:`Shell` generates one flag for each
  field that declares one (``flag=``), with the unit and the default in its help;
* the ``status`` configuration: ``dataclasses.asdict`` of the checked config.

Every bad value is a :class:`ConfigError` whose one-line message names where the value came
from (the file or the flag), the key and what was expected. The one TOML reader
(:func:`read_toml`), the one ``HOST:PORT`` parser (:func:`parse_hostport`) and the one list of
log levels (:data:`LOG_LEVELS`) live here too.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import logging
import math
import sys
import tomllib
import types
import typing
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import MISSING, dataclass
from numbers import Real
from pathlib import Path
from typing import Any

LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL")


class ConfigError(ValueError):
    """A config file, key, flag or value that cannot be used.

    ``where`` is the dotted table (``controller``, ``firmware_sim.md25``), ``key`` the key in
    it (None when the error concerns the table as a whole), ``detail`` what was expected and
    what came, ``source`` the file or the flag the value came from. The message is one line:
    ``[source: ][where.]key detail`` or ``[source: ]where: detail``.
    """

    def __init__(
        self,
        detail: str,
        *,
        key: str | None = None,
        where: str = "",
        source: str | None = None,
    ) -> None:
        self.detail, self.key, self.where, self.source = detail, key, where, source
        super().__init__(self._text())

    def _text(self) -> str:
        if self.key is not None:
            text = (
                f"{self.where}.{self.key} {self.detail}"
                if self.where
                else f"{self.key} {self.detail}"
            )
        else:
            text = f"{self.where}: {self.detail}" if self.where else self.detail
        return f"{self.source}: {text}" if self.source else text

    def located(self, where: str, source: str | None = None) -> ConfigError:
        """The same error under the table ``where`` (a full dotted path), from ``source``."""
        return ConfigError(self.detail, key=self.key, where=where, source=self.source or source)


# ---------------------------------------------------------------- declarations


@dataclass(frozen=True)
class Flag:
    """A command-line flag of a setting.

    ``keys``: for a table-valued setting (a dict), the keys the flag's value fills (one key,
    or several filled from a list value); empty with ``action="append"`` of ``(key, value)``
    pairs, it fills the pairs. ``parse`` turns the text into the value (default: from the
    field's type). ``action``: ``"store_true"``/``"store_false"`` (the flag sets the value
    True/False), ``"append"`` (repeatable, a list).
    """

    name: str
    keys: tuple[str, ...] = ()
    parse: Callable[[str], Any] | None = None
    nargs: int | None = None
    action: str | None = None
    metavar: str | tuple[str, ...] | None = None
    help: str | None = None


@dataclass(frozen=True)
class Setting:
    """The declaration of one setting (kept in its field's metadata)."""

    help: str
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    above: float | None = None
    below: float | None = None
    choices: tuple[Any, ...] | None = None
    check: Callable[[Any], Any] | None = None
    flags: tuple[Flag, ...] = ()


def setting(
    default: Any = MISSING,
    *,
    help: str,
    unit: str = "",
    minimum: float | None = None,
    maximum: float | None = None,
    above: float | None = None,
    below: float | None = None,
    choices: Sequence[Any] | None = None,
    check: Callable[[Any], Any] | None = None,
    flag: bool | str | Flag | Sequence[Flag] = False,
    default_factory: Callable[[], Any] | Any = MISSING,
) -> Any:
    """A dataclass field declaring a setting.

    ``minimum``/``maximum`` are inclusive bounds, ``above``/``below`` exclusive ones (of a
    number, or of each element of a list); ``choices`` the allowed values (of each element of a
    list); ``check(value)`` a further test that raises :class:`ConfigError` with a ``detail``
    (no key: :func:`check` adds it). ``flag``: ``True`` for ``--name-with-dashes``, a flag
    name, or :class:`Flag` objects; ``False`` (default): a TOML key only.
    """
    if flag is True:
        flags: tuple[Flag, ...] = (Flag(""),)
    elif flag is False:
        flags = ()
    elif isinstance(flag, str):
        flags = (Flag(flag),)
    elif isinstance(flag, Flag):
        flags = (flag,)
    else:
        flags = tuple(flag)
    meta = Setting(
        help=help,
        unit=unit,
        minimum=minimum,
        maximum=maximum,
        above=above,
        below=below,
        choices=None if choices is None else tuple(choices),
        check=check,
        flags=flags,
    )
    if default_factory is not MISSING:
        return dataclasses.field(default_factory=default_factory, metadata={"setting": meta})
    return dataclasses.field(default=default, metadata={"setting": meta})


def span_ms(default: float, help: str, flag: bool | str | Flag = False) -> float:
    """A setting that is a time span in ms (a timeout, a staleness bound): > 0."""
    return setting(default, help=help, unit="ms", above=0, flag=flag)


def delay_ms(default: float, help: str, flag: bool | str | Flag = False) -> float:
    """A setting that is a latency in ms, measured or compensated: 0 (none) to 1000."""
    return setting(default, help=help, unit="ms", minimum=0, maximum=1000, flag=flag)


def rate_hz(default: float, help: str, flag: bool | str | Flag = False) -> float:
    """A setting that is a rate in Hz: > 0."""
    return setting(default, help=help, unit="Hz", above=0, flag=flag)


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _declared(cls: type) -> Iterator[tuple[dataclasses.Field, Any, Setting | None]]:
    hints = _hints(cls)
    for f in dataclasses.fields(cls):
        yield f, hints[f.name], f.metadata.get("setting")


def _nested(hint: Any) -> type | None:
    return hint if isinstance(hint, type) and dataclasses.is_dataclass(hint) else None


# ---------------------------------------------------------------- checking


def _num(x: float) -> str:
    return f"{x:g}"


def _range_text(s: Setting) -> str | None:
    lo = "[" if s.minimum is not None else "(" if s.above is not None else None
    hi = "]" if s.maximum is not None else ")" if s.below is not None else None
    low = s.minimum if s.minimum is not None else s.above
    high = s.maximum if s.maximum is not None else s.below
    if lo and hi:
        return f"must be in {lo}{_num(low)}, {_num(high)}{hi}"
    if lo:
        return f"must be {'>=' if lo == '[' else '>'} {_num(low)}"
    if hi:
        return f"must be {'<=' if hi == ']' else '<'} {_num(high)}"
    return None


def _in_range(s: Setting, v: float) -> bool:
    return not (
        (s.minimum is not None and v < s.minimum)
        or (s.above is not None and v <= s.above)
        or (s.maximum is not None and v > s.maximum)
        or (s.below is not None and v >= s.below)
    )


def _check_value(hint: Any, value: Any, s: Setting, key: str) -> Any:
    """``value`` checked against ``hint`` and ``s`` (coerced: int -> float, list -> tuple)."""
    origin = typing.get_origin(hint)
    if origin in (types.UnionType, typing.Union):
        if value is None and type(None) in typing.get_args(hint):
            return None
        (hint,) = [a for a in typing.get_args(hint) if a is not type(None)]
        origin = typing.get_origin(hint)
    if origin is tuple:
        args = typing.get_args(hint)
        variadic = len(args) == 2 and args[1] is Ellipsis
        if not isinstance(value, list | tuple) or (not variadic and len(value) != len(args)):
            expected = "a list" if variadic else f"a list of {len(args)}"
            raise ConfigError(f"must be {expected}, got {value!r}", key=key)
        items = [args[0]] * len(value) if variadic else list(args)
        return tuple(
            _check_value(h, v, s, f"{key}[{i}]")
            for i, (h, v) in enumerate(zip(items, value, strict=True))
        )
    if origin is dict or hint is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"must be a table, got {value!r}", key=key)
    elif hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"must be true or false, got {value!r}", key=key)
    elif hint is int or hint is float:
        if isinstance(value, bool) or not isinstance(value, Real):
            raise ConfigError(f"must be a number, got {value!r}", key=key)
        if hint is int and not isinstance(value, int):
            raise ConfigError(f"must be an integer, got {value!r}", key=key)
        if not math.isfinite(value):
            raise ConfigError(f"must be finite, got {value!r}", key=key)
        if not _in_range(s, value):
            raise ConfigError(f"{_range_text(s)}, got {value!r}", key=key)
        value = float(value) if hint is float else value
    elif hint is str and not isinstance(value, str):
        raise ConfigError(f"must be a string, got {value!r}", key=key)
    if s.choices is not None and value not in s.choices:
        raise ConfigError(f"must be one of {s.choices!r}, got {value!r}", key=key)
    if s.check is not None:
        try:
            s.check(value)
        except ConfigError as exc:
            raise ConfigError(exc.detail, key=key) from None
    return value


def check(obj: Any, where: str = "") -> None:
    """Check every declared field of the dataclass instance ``obj`` (from its
    ``__post_init__``); numbers given as integers become floats where declared float, lists
    become tuples. A nested dataclass was checked when it was made."""
    for f, hint, s in _declared(type(obj)):
        if s is None or _nested(hint):
            continue
        value = getattr(obj, f.name)
        try:
            checked = _check_value(hint, value, s, f.name)
        except ConfigError as exc:
            raise exc.located(where) from None
        if checked is not value:
            object.__setattr__(obj, f.name, checked)


# ---------------------------------------------------------------- files


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """The TOML document ``text`` (read from ``source``, named in the error)."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML: {exc}", where=source) from None


def read_toml(path: str | Path | Any) -> dict[str, Any]:
    """Read a TOML file (a path or an ``importlib.resources`` file); a missing file, bad
    syntax or bytes that are not UTF-8 are a :class:`ConfigError` naming the file."""
    try:
        data = path.read_bytes() if hasattr(path, "read_bytes") else Path(path).read_bytes()
    except OSError as exc:
        raise ConfigError(f"cannot read config file {str(path)!r}: {exc}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"not valid TOML (not UTF-8: {exc})", where=str(path)) from None
    return parse_toml(text, str(path))


def component_table(data: Mapping[str, Any], component: str) -> dict[str, Any]:
    """The ``[component]`` table of a shared TOML file, or the whole file without one."""
    table = data.get(component)
    return dict(table) if isinstance(table, dict) else dict(data)


def build(
    cls: type,
    data: Mapping[str, Any],
    where: str,
    *,
    source: str | None = None,
    origins: Mapping[tuple[str, ...], str] | None = None,
    _path: tuple[str, ...] = (),
) -> Any:
    """``cls`` from the (TOML) mapping ``data``: sub-tables make nested dataclasses, unknown
    keys are errors. ``source`` names the file; ``origins`` the flag each key path came from
    (a value given on the command line), so that an error names the flag instead."""
    origins = origins or {}
    full = ".".join((where, *_path)) if where else ".".join(_path)
    if not isinstance(data, Mapping):
        raise ConfigError(f"must be a table, got {data!r}", key=full, source=source)
    known = {f.name: hint for f, hint, _s in _declared(cls)}
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key not in known:
            raise ConfigError(
                f"unknown key {key!r}; known: {', '.join(sorted(known))}",
                where=full,
                source=origins.get((*_path, key), source),
            )
        sub = _nested(known[key])
        if sub is not None and not isinstance(value, sub):
            value = build(sub, value, where, source=source, origins=origins, _path=(*_path, key))
        kwargs[key] = value
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        origin = origins.get((*_path, exc.key.split("[")[0])) if exc.key else None
        raise ConfigError(
            exc.detail, key=exc.key, where=full, source=origin or exc.source or source
        ) from None


# ---------------------------------------------------------------- command line


def log_level(text: str) -> str:
    """argparse type of ``--log-level``: a level name of :data:`LOG_LEVELS`, any case."""
    if text.upper() not in LOG_LEVELS:
        raise argparse.ArgumentTypeError(f"expected one of {', '.join(LOG_LEVELS)}, got {text!r}")
    return text.upper()


def parse_number(text: str, kind: type = float, ok: Callable[[Any], bool] = bool) -> Any:
    """``text`` as a ``kind`` (int or float) that is finite and for which ``ok(value)`` holds;
    None otherwise (the caller raises its own error, naming its flag)."""
    try:
        value = kind(text)
    except ValueError:
        return None
    return value if math.isfinite(value) and ok(value) else None


def number_type(kind: type, ok: Callable[[Any], bool], expected: str) -> Callable[[str], Any]:
    """An argparse ``type=``: :func:`parse_number` of ``kind`` and ``ok``, and otherwise an
    ``argparse.ArgumentTypeError`` "EXPECTED, got TEXT"."""

    def parse(text: str) -> Any:
        value = parse_number(text, kind, ok)
        if value is None:
            raise argparse.ArgumentTypeError(f"{expected}, got {text!r}")
        return value

    return parse


def number_list(
    text: str, counts: Sequence[int], expected: str, shown: str | None = None
) -> list[float]:
    """``A,B,...`` of a flag -> floats, of one of the lengths ``counts``; otherwise an
    ``argparse.ArgumentTypeError`` "expected EXPECTED, got SHOWN" (``shown``: ``text``)."""
    bad = argparse.ArgumentTypeError(f"expected {expected}, got {shown or text!r}")
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise bad from None
    if len(values) not in counts:
        raise bad
    return values


def setup_logging(level: str) -> None:
    """Log to stderr with a timestamp (the launcher keeps one log file per process)."""
    logging.basicConfig(
        level=log_level(level),
        stream=sys.stderr,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )


def _flag_name(flag: Flag, field: str) -> str:
    return flag.name or "--" + field.replace("_", "-")


def _element_hint(hint: Any) -> Any:
    origin = typing.get_origin(hint)
    if origin in (types.UnionType, typing.Union):
        (hint,) = [a for a in typing.get_args(hint) if a is not type(None)]
    return hint


def _default_text(f: dataclasses.Field, flag: Flag) -> str:
    if f.default is MISSING or f.default is None or flag.keys:
        return ""
    value = f.default
    if isinstance(value, bool):
        return "" if flag.action else f" (default {'on' if value else 'off'})"
    if isinstance(value, tuple):
        value = " ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in value)
    elif isinstance(value, float):
        value = f"{value:g}"
    return f" (default {value})" if value != "" else ""


def _argparse_kwargs(flag: Flag, f: dataclasses.Field, hint: Any, s: Setting) -> dict[str, Any]:
    hint = _element_hint(hint)
    unit = f" [{s.unit}]" if s.unit else ""
    help_text = flag.help or f"{s.help}{unit}{_default_text(f, flag)}"
    kw: dict[str, Any] = {"help": help_text.replace("%", "%%"), "default": None}
    if flag.action in ("store_true", "store_false"):
        kw["action"] = "store_const"
        kw["const"] = flag.action == "store_true"
        return kw
    if flag.action == "append":
        kw["action"] = "append"
    args = typing.get_args(hint)
    element = args[0] if typing.get_origin(hint) is tuple else hint
    kw["type"] = flag.parse or (element if element in (int, float, str) else str)
    if flag.nargs is not None:
        kw["nargs"] = flag.nargs
    if s.choices is not None and flag.parse is None and not flag.keys:
        kw["choices"] = s.choices
    if flag.metavar is not None:
        kw["metavar"] = flag.metavar
    elif s.choices is not None and all(isinstance(c, int) for c in s.choices):
        kw["metavar"] = f"{min(s.choices)}-{max(s.choices)}"
    elif s.choices is None:
        kw["metavar"] = {int: "N", float: "X"}.get(element, "TEXT")
    return kw


def _flags(cls: type, path: tuple[str, ...] = ()) -> Iterator[tuple[tuple[str, ...], Flag, Any]]:
    for f, hint, s in _declared(cls):
        sub = _nested(hint)
        if sub is not None:
            yield from _flags(sub, (*path, f.name))
        elif s is not None:
            for flag in s.flags:
                yield (*path, f.name), flag, (f, hint, s)


def add_flags(parser: argparse.ArgumentParser, cls: type, group: str | None = None) -> None:
    """One flag for each declared flag of ``cls`` and its nested dataclasses."""
    target = parser.add_argument_group(group) if group else parser
    for path, flag, (f, hint, s) in _flags(cls):
        dest = "setting:" + ".".join(path) + ":" + ",".join(flag.keys)
        target.add_argument(
            _flag_name(flag, f.name), dest=dest, **_argparse_kwargs(flag, f, hint, s)
        )


def overrides(
    args: argparse.Namespace, cls: type, data: dict[str, Any]
) -> dict[tuple[str, ...], str]:
    """Put the flags given in ``args`` into the mapping ``data`` (in place: nested tables for
    nested dataclasses, keys of table settings); returns the flag of each key path set."""
    origins: dict[tuple[str, ...], str] = {}
    for path, flag, (f, hint, _s) in _flags(cls):
        value = getattr(args, "setting:" + ".".join(path) + ":" + ",".join(flag.keys))
        if value is None:
            continue
        table = data
        for part in path[:-1]:
            nested = table.setdefault(part, {})
            if not isinstance(nested, dict):
                raise ConfigError(f"must be a table, got {nested!r}", key=part)
            table = nested
        name = _flag_name(flag, f.name)
        leaf = path[-1]
        element = _element_hint(hint)
        if element is dict or typing.get_origin(element) is dict:
            sub = table.setdefault(leaf, {})
            if not isinstance(sub, dict):
                raise ConfigError(f"must be a table, got {sub!r}", key=leaf)
            if not flag.keys:
                sub.update(dict(value))
            elif len(flag.keys) == 1:
                sub[flag.keys[0]] = value
            else:
                sub.update(zip(flag.keys, value, strict=True))
        else:
            table[leaf] = value
        origins[path] = name
    return origins


class Shell:
    """The command line of a process, generated from its settings' declarations.

    ``config``: the component's parameters (a TOML table named ``table`` of ``--config FILE``,
    or the file's top level without one; flags override the file). ``options``: a dataclass of
    the run's own flags (not TOML keys), such as ``--duration``. ``make(data, where, source,
    origins)`` builds the config from the merged mapping (default :func:`build`).
    """

    def __init__(
        self,
        prog: str,
        description: str,
        config: type,
        table: str,
        *,
        options: type | None = None,
        config_help: str | None = None,
        make: Callable[..., Any] | None = None,
    ) -> None:
        self.prog, self.description = prog, description
        self.config_cls, self.table, self.options_cls = config, table, options
        self.config_help = config_help or f"TOML file ([{table}] table or top level)"
        self.make = make or functools.partial(build, config)

    def parser(self) -> argparse.ArgumentParser:
        from components.bus import add_bus_args

        p = argparse.ArgumentParser(prog=self.prog, description=self.description)
        add_bus_args(p)
        p.add_argument("--config", metavar="FILE", help=self.config_help)
        add_flags(p, self.config_cls, f"{self.table} parameters (also TOML keys)")
        if self.options_cls is not None:
            add_flags(p, self.options_cls, "run")
        p.add_argument(
            "--log-level",
            type=log_level,
            default="INFO",
            metavar="LEVEL",
            help=f"logging level, one of {', '.join(LOG_LEVELS)} (default INFO)",
        )
        return p

    def parse(self, argv: Sequence[str] | None) -> argparse.Namespace:
        return self.parser().parse_args(argv)

    def config(self, args: argparse.Namespace, settings: Mapping[str, Any] | None = None) -> Any:
        """Defaults <- the ``--config`` file's table (or ``settings``, the same table given as
        an object, in its place) <- the flags; every value checked."""
        path = args.config
        if settings is not None:
            data, path = dict(settings), f"{self.table} settings given as an object"
        else:
            data = component_table(read_toml(path), self.table) if path is not None else {}
        try:
            origins = overrides(args, self.config_cls, data)
        except ConfigError as exc:
            raise exc.located(self.table, path) from None
        return self.make(data, self.table, source=path, origins=origins)

    def options(self, args: argparse.Namespace) -> Any:
        data: dict[str, Any] = {}
        origins = overrides(args, self.options_cls, data)
        return build(self.options_cls, data, "", origins=origins)


# ---------------------------------------------------------------- addresses


def check_host(host: Any) -> str:
    """A host name or address: printable, no spaces, at most 253 characters."""
    if (
        not isinstance(host, str)
        or not host
        or len(host) > 253
        or not host.isprintable()
        or any(c.isspace() for c in host)
    ):
        raise ConfigError(f"must be a host name or address, got {host!r}")
    return host


def parse_hostport(
    text: Any,
    default_port: int | None = None,
    *,
    need_port: bool = False,
    port_zero: bool = False,
) -> tuple[str, int | None]:
    """``"HOST:PORT"``, ``"HOST"`` (-> ``default_port``) or ``"[IPv6]:PORT"`` -> (host, port).

    A port is 1..65535 (0 too with ``port_zero``: a free port to listen on); ``need_port``: a
    bare ``HOST`` is refused. A bad text is a :class:`ConfigError` (no key) quoting it."""
    low = 0 if port_zero else 1
    expected = f"must be 'HOST:PORT' with {low} <= PORT <= 65535, got {text!r}"
    if not isinstance(text, str) or not text:
        raise ConfigError(expected)
    host, port_s = text, ""
    if text.startswith("["):
        end = text.find("]")
        if end < 0 or (end + 1 < len(text) and text[end + 1] != ":"):
            raise ConfigError(expected)
        host, port_s = text[1:end], text[end + 2 :]
    elif text.count(":") == 1:  # more than one: an IPv6 address without a port
        host, port_s = text.split(":")
        if not port_s:
            raise ConfigError(expected)
    try:
        check_host(host)
    except ConfigError:
        raise ConfigError(f"has host {host!r}, not a host name or address, in {text!r}") from None
    if port_s == "":
        if need_port:
            raise ConfigError(expected)
        return host, default_port
    if not (port_s.isascii() and port_s.isdigit() and low <= int(port_s) <= 65535):
        raise ConfigError(expected)
    return host, int(port_s)
