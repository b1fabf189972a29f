"""Deploy profiles: one TOML file per deployment (schema in ``deploy/profiles/README.md``).

A profile lists the processes of one deployment (``sim``, ``real``, ``multihost``, ...), the
bus keys each produces and consumes, their start order, readiness, restart policy and
arguments. Arguments are templates: ``{robot}``, ``{port}``, ``{law}`` ... are filled from the
profile's ``[vars]``, overridden by the launcher's command line, plus the derived variables of
:func:`derived_vars` (``{regulation}``, ``{kind}``, ``{relative_degree}``).

Everything is checked on load (unknown keys, wrong types, unknown topics, a consumed key that
no process produces, an unknown template variable): a bad profile is a :class:`ConfigError`
naming the file, the key and the value, before anything starts.
"""

from __future__ import annotations

import math
import re
import string
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from components import contract
from components.settings import ConfigError, read_toml
from deploy.data import PROFILE_DIR, ROLES_PATH, ROOT, data_path

#: Bus topics of DESIGN.md section 3 a process may produce or consume.
TOPICS = frozenset(contract.TOPICS)

READY_KINDS = ("alive", "started", "tcp")
RESTART_POLICIES = ("no", "on-failure", "always")
BUS_MODES = ("peer", "client", "router")

#: Law names (the contract's registry, :data:`components.contract.LAWS`).
LAWS = frozenset(contract.LAW_NAMES)
#: Laws of relative degree 2 (thesis ch. 4): they drive motor voltages, with the MD25's speed
#: regulation off. The others (STA, SGN, LIN) command wheel speeds with regulation on.
RELATIVE_DEGREE_2 = frozenset(n for n, law in contract.LAWS.items() if law.relative_degree == 2)


@dataclass(frozen=True)
class ProcessSpec:
    """One process of a profile (a ``[[process]]`` table).

    Parameters
    ----------
    name : str
        Unique name in the profile; also the log file name (``<name>.log``).
    component : str
        Bus component name: readiness waits for ``ddr/<robot>/alive/<component>``.
    entry : str or None
        ``module:function`` run as ``python -m deploy.run <entry> <args>`` with the launcher's
        interpreter (the console scripts' ``main(argv) -> int``).
    command : tuple of str
        A plain command line instead of ``entry`` (templates allowed in every word).
    args : tuple of str
        Arguments (templates).
    produces, consumes : tuple of str
        Bus topics of DESIGN.md section 3.
    ready : str
        ``alive`` (liveliness token), ``started`` (ready once spawned) or ``tcp`` (a TCP
        connect to ``ready_endpoint`` succeeds, for a router).
    ready_endpoint : str
        Template ``tcp/<host>:<port>`` for ``ready = "tcp"``.
    ready_timeout_s : float
        Seconds to wait for readiness before the start counts as failed.
    restart : str
        ``no``, ``on-failure`` (a non-zero exit or a signal) or ``always``.
    max_restarts : int
        Restarts allowed before the process counts as failed for good.
    backoff_s, backoff_max_s : float
        First restart delay; it doubles per restart up to ``backoff_max_s``.
    critical : bool
        When it fails for good, the launcher stops everything with an error.
    host_group : str
        Machine this process runs on (``--host-group`` starts only that group).
    rate_hz : float or None
        Expected publishing rate (documentation, shown by the monitor).
    env : dict
        Extra environment variables (templates allowed in values).
    per_robot : bool
        A fleet profile runs this process once per robot (:func:`expand_fleet`).
    robot_index : int or None
        Set by :func:`expand_fleet` on each robot's instance: the robot (0-based) whose
        variables (:func:`robot_overrides`) fill its templates; not a TOML key.
    """

    name: str
    component: str
    entry: str | None = None
    command: tuple[str, ...] = ()
    args: tuple[str, ...] = ()
    produces: tuple[str, ...] = ()
    consumes: tuple[str, ...] = ()
    ready: str = "alive"
    ready_endpoint: str = ""
    ready_timeout_s: float = 30.0
    restart: str = "on-failure"
    max_restarts: int = 3
    backoff_s: float = 0.5
    backoff_max_s: float = 8.0
    critical: bool = True
    host_group: str = "local"
    rate_hz: float | None = None
    env: Mapping[str, str] = field(default_factory=dict)
    per_robot: bool = False
    robot_index: int | None = None


@dataclass(frozen=True)
class FleetSpec:
    """A fleet profile's ``[fleet]`` table (deploy/profiles/README.md, "Fleet").

    ``robots``: N when the launcher's ``--robots`` is not given. ``host_groups``: the machines
    the robots are split over, round-robin (robot i runs on ``host_groups[i % len]``, this
    project's choice); empty: each per-robot process keeps its table's ``host_group``.
    ``spacing_m``: the default start grid's spacing (:func:`grid_starts`). ``duration_s``: a
    run's length when the launcher's ``--duration`` is not given (0: until stopped).
    """

    robots: int = 3
    host_groups: tuple[str, ...] = ()
    spacing_m: float = 0.6
    duration_s: float = 0.0


@dataclass(frozen=True)
class BusSpec:
    """The launcher's own bus session (readiness, summary, live line): ``[bus]``."""

    mode: str = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    zenoh_config: str = ""


@dataclass(frozen=True)
class Profile:
    """A loaded, checked profile (templates not yet filled)."""

    name: str
    path: Path
    description: str
    bus: BusSpec
    vars: Mapping[str, str]
    processes: tuple[ProcessSpec, ...]
    frames_component: str = ""
    #: Bound (m) on the summary's ``e_max`` for the run to count as converged; None: the run
    #: is not judged (:func:`components.monitor.summary.convergence`).
    converge_bound_m: float | None = None
    #: The ``[fleet]`` table (None: a single-robot profile).
    fleet: FleetSpec | None = None
    #: The robot ids once :func:`expand_fleet` has instantiated the per-robot processes.
    robots: tuple[str, ...] = ()

    def process(self, name: str) -> ProcessSpec:
        """The process called ``name``."""
        for p in self.processes:
            if p.name == name:
                return p
        raise KeyError(name)

    @property
    def host_groups(self) -> tuple[str, ...]:
        """Host groups in order of first appearance."""
        return tuple(dict.fromkeys(p.host_group for p in self.processes))

    def select(self, host_group: str | None) -> tuple[ProcessSpec, ...]:
        """The processes of one host group (all when ``host_group`` is None)."""
        if host_group is None:
            return self.processes
        if host_group not in self.host_groups:
            groups = ", ".join(self.host_groups)
            if self.host_groups == (ProcessSpec.host_group,):
                raise ConfigError(
                    f"{self.path}: no host group {host_group!r}: every process of this profile "
                    f"is in the default group {ProcessSpec.host_group!r} (valid: {groups}); "
                    "--host-group selects one machine's processes of a profile that groups "
                    "them (multihost, secure)"
                )
            raise ConfigError(f"{self.path}: no host group {host_group!r}; valid groups: {groups}")
        return tuple(p for p in self.processes if p.host_group == host_group)


_PROFILE_KEYS = {"name", "description", "frames_component", "converge_bound_m", "vars_from"}
_BUS_KEYS = {"mode", "listen", "connect", "zenoh_config"}
_PROCESS_KEYS = {f for f in ProcessSpec.__dataclass_fields__} - {"robot_index"}
_FLEET_KEYS = {"robots", "host_groups", "spacing_m", "duration_s"}
_ROLE_KEYS = _PROCESS_KEYS - {"name"}


def load_roles(path: Path = ROLES_PATH) -> dict[str, dict[str, Any]]:
    """The ``[role.<name>]`` tables of the roles file, each checked as a process of that name."""
    roles = read_toml(path).get("role", {})
    if not isinstance(roles, dict):
        raise _err(path, "[role]", f"must be a table of roles, got {roles!r}")
    for name, table in roles.items():
        if not isinstance(table, dict) or set(table) - _ROLE_KEYS:
            raise _err(path, f"[role.{name}]", f"must be a table of {sorted(_ROLE_KEYS)}")
        _process(path, 0, {"name": name, **table})
    return roles


def _with_role(path: Path, i: int, raw: Any, roles: dict[str, dict[str, Any]]) -> Any:
    """A ``[[process]]`` table that names a ``role``: the role's keys, the table's own keys
    over them, and its ``args`` before the role's."""
    if not isinstance(raw, dict) or "role" not in raw:
        return raw
    raw = dict(raw)
    role = raw.pop("role")
    if not isinstance(role, str) or role not in roles:
        raise _err(path, f"process[{i}].role", f"unknown role {role!r} (known: {sorted(roles)})")
    own = _str_list(path, f"process[{i}].args", raw.get("args", []))
    return {"name": role, **roles[role], **raw, "args": [*own, *roles[role].get("args", [])]}


_NAME_RE = re.compile(r"^[a-z][a-z0-9_-]*$")


def _err(path: Path, where: str, msg: str) -> ConfigError:
    return ConfigError(f"{path}: {where}: {msg}")


def _str_list(path: Path, where: str, value: Any) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise _err(path, where, f"must be a list of strings, got {value!r}")
    return tuple(value)


def _typed(path: Path, where: str, value: Any, kind: type | tuple[type, ...]) -> Any:
    if isinstance(value, bool) and kind is not bool:
        raise _err(path, where, f"must be {kind}, got {value!r}")
    if not isinstance(value, kind):
        raise _err(path, where, f"must be {kind}, got {value!r}")
    return value


def _process(path: Path, i: int, raw: Any) -> ProcessSpec:
    where = f"process[{i}]"
    if not isinstance(raw, dict):
        raise _err(path, where, f"must be a table, got {raw!r}")
    unknown = set(raw) - _PROCESS_KEYS
    if unknown:
        raise _err(path, where, f"unknown keys {sorted(unknown)} (known: {sorted(_PROCESS_KEYS)})")
    if "name" not in raw:
        raise _err(path, where, "missing 'name'")
    name = _typed(path, f"{where}.name", raw["name"], str)
    if not _NAME_RE.match(name):
        raise _err(path, f"{where}.name", f"must match {_NAME_RE.pattern}, got {name!r}")
    where = f"process {name!r}"
    kw: dict[str, Any] = {"name": name, "component": raw.get("component", name)}
    _typed(path, f"{where}.component", kw["component"], str)
    if ("entry" in raw) == ("command" in raw):
        raise _err(path, where, "needs exactly one of 'entry' (module:function) or 'command'")
    if "entry" in raw:
        entry = _typed(path, f"{where}.entry", raw["entry"], str)
        if not re.match(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$", entry):
            raise _err(path, f"{where}.entry", f"must be module:function, got {entry!r}")
        kw["entry"] = entry
    else:
        kw["command"] = _str_list(path, f"{where}.command", raw["command"])
        if not kw["command"]:
            raise _err(path, f"{where}.command", "must not be empty")
    for key in ("args", "produces", "consumes"):
        if key in raw:
            kw[key] = _str_list(path, f"{where}.{key}", raw[key])
    for key in ("produces", "consumes"):
        for topic in kw.get(key, ()):
            if topic not in TOPICS:
                raise _err(path, f"{where}.{key}", f"unknown topic {topic!r} ({sorted(TOPICS)})")
    for key in ("ready", "restart", "ready_endpoint", "host_group"):
        if key in raw:
            kw[key] = _typed(path, f"{where}.{key}", raw[key], str)
    if kw.get("ready", "alive") not in READY_KINDS:
        raise _err(path, f"{where}.ready", f"must be one of {READY_KINDS}, got {kw['ready']!r}")
    if kw.get("ready") == "tcp" and not kw.get("ready_endpoint"):
        raise _err(path, where, "ready = 'tcp' needs ready_endpoint = 'tcp/<host>:<port>'")
    if kw.get("restart", "on-failure") not in RESTART_POLICIES:
        raise _err(
            path, f"{where}.restart", f"must be one of {RESTART_POLICIES}, got {kw['restart']!r}"
        )
    for key in ("ready_timeout_s", "backoff_s", "backoff_max_s", "rate_hz"):
        if key in raw:
            v = float(_typed(path, f"{where}.{key}", raw[key], (int, float)))
            if not math.isfinite(v) or not v > 0:
                raise _err(path, f"{where}.{key}", f"must be > 0 and finite, got {raw[key]!r}")
            kw[key] = v
    if "max_restarts" in raw:
        v = _typed(path, f"{where}.max_restarts", raw["max_restarts"], int)
        if v < 0:
            raise _err(path, f"{where}.max_restarts", f"must be >= 0, got {v!r}")
        kw["max_restarts"] = v
    for key in ("critical", "per_robot"):
        if key in raw:
            kw[key] = _typed(path, f"{where}.{key}", raw[key], bool)
    if "env" in raw:
        env = _typed(path, f"{where}.env", raw["env"], dict)
        if not all(isinstance(v, str) for v in env.values()):
            raise _err(path, f"{where}.env", f"values must be strings, got {env!r}")
        kw["env"] = dict(env)
    return ProcessSpec(**kw)


def _template_names(text: str, path: Path | None = None) -> set[str]:
    at = f"{path}: " if path is not None else ""
    names = set()
    try:
        fields = [fname for _, fname, _, _ in string.Formatter().parse(text)]
    except ValueError as exc:  # a lone '{' or '}': write '{{' / '}}' for a literal brace
        raise ConfigError(
            f"{at}bad template {text!r}: {exc} (write a literal brace as '{{{{' or '}}}}')"
        ) from None
    for fname in fields:
        if fname is not None:
            if not fname.isidentifier():
                raise ConfigError(f"{at}bad template field {{{fname}}} in {text!r}")
            names.add(fname)
    return names


def _templates(spec: ProcessSpec) -> list[str]:
    return [*spec.command, *spec.args, spec.ready_endpoint, *spec.env.values()]


def _vars(path: Path, raw: dict[str, Any]) -> dict[str, str]:
    variables: dict[str, str] = {}
    for k, v in raw.items():
        if isinstance(v, bool) or not isinstance(v, str | int | float):
            raise _err(path, f"[vars].{k}", f"must be a string or number, got {v!r}")
        if isinstance(v, float) and not math.isfinite(v):
            raise _err(path, f"[vars].{k}", f"must be a finite number, got {v!r}")
        variables[k] = str(v)
    return variables


def _shared_vars(path: Path, files: Any) -> dict[str, str]:
    """The ``[vars]`` of the ``[profile].vars_from`` files (relative paths: to the folder that
    holds the ``deploy`` package, :func:`deploy.data.data_path`).

    Profiles that run the same robot share their tuning this way (``deploy/config/emulated.toml``
    for ``sim``, ``multihost`` and ``secure``); a variable set twice is refused.
    """
    variables: dict[str, str] = {}
    for name in _str_list(path, "[profile].vars_from", files):
        shared = data_path(name)
        raw = read_toml(shared)
        if set(raw) - {"vars"} or not isinstance(raw.get("vars", {}), dict):
            raise _err(shared, "top level", "a vars_from file holds only a [vars] table")
        for k, v in _vars(shared, raw.get("vars", {})).items():
            if k in variables:
                raise _err(shared, f"[vars].{k}", "is already set by another vars_from file")
            variables[k] = v
    return variables


def load_profile(name_or_path: str | Path, robots: int | None = None) -> Profile:
    """Load and check a profile: a name in ``deploy/profiles`` or a path to a TOML file.

    A fleet profile (one with a ``[fleet]`` table) comes back expanded for ``robots`` robots
    (its ``[fleet].robots`` when None, :func:`expand_fleet`); ``robots`` on any other profile
    is a :class:`ConfigError`.
    """
    path = Path(name_or_path)
    if not path.suffix and not path.exists():
        path = PROFILE_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        known = sorted(p.stem for p in PROFILE_DIR.glob("*.toml"))
        raise ConfigError(f"no profile {str(name_or_path)!r} (known: {known})")
    raw = read_toml(path)
    unknown = set(raw) - {"profile", "bus", "vars", "process", "fleet"}
    if unknown:
        raise _err(path, "top level", f"unknown tables {sorted(unknown)}")
    for section in ("profile", "bus", "vars", "fleet"):
        if not isinstance(raw.get(section, {}), dict):
            raise _err(path, f"[{section}]", f"must be a table, got {raw[section]!r}")
    head = raw.get("profile", {})
    if set(head) - _PROFILE_KEYS:
        raise _err(path, "[profile]", f"unknown keys {sorted(set(head) - _PROFILE_KEYS)}")
    bus_raw = raw.get("bus", {})
    if set(bus_raw) - _BUS_KEYS:
        raise _err(path, "[bus]", f"unknown keys {sorted(set(bus_raw) - _BUS_KEYS)}")
    mode = bus_raw.get("mode", "peer")
    if mode not in BUS_MODES:
        raise _err(path, "[bus].mode", f"must be one of {BUS_MODES}, got {mode!r}")
    bus = BusSpec(
        mode=mode,
        listen=_str_list(path, "[bus].listen", bus_raw.get("listen", [])),
        connect=_str_list(path, "[bus].connect", bus_raw.get("connect", [])),
        zenoh_config=_typed(path, "[bus].zenoh_config", bus_raw.get("zenoh_config", ""), str),
    )
    variables = _shared_vars(path, head.get("vars_from", []))
    for k, v in _vars(path, raw.get("vars", {})).items():
        if k in variables:
            raise _err(
                path, f"[vars].{k}", "is already set by [profile].vars_from (set it in one place)"
            )
        variables[k] = v
    procs_raw = raw.get("process", [])
    if not isinstance(procs_raw, list) or not procs_raw:
        raise _err(path, "[[process]]", "a profile needs at least one [[process]]")
    roles = load_roles() if any(isinstance(p, dict) and "role" in p for p in procs_raw) else {}
    processes = tuple(
        _process(path, i, _with_role(path, i, p, roles)) for i, p in enumerate(procs_raw)
    )
    names = [p.name for p in processes]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise _err(path, "[[process]]", f"duplicate names {sorted(dup)}")
    frames_component = _typed(
        path, "[profile].frames_component", head.get("frames_component", ""), str
    )
    bound = head.get("converge_bound_m")
    if bound is not None:
        bound = float(_typed(path, "[profile].converge_bound_m", bound, (int, float)))
        if not math.isfinite(bound) or not bound > 0:
            raise _err(
                path,
                "[profile].converge_bound_m",
                f"must be > 0 and finite, got {head['converge_bound_m']!r}",
            )
    profile = Profile(
        name=_typed(path, "[profile].name", head.get("name", path.stem), str),
        path=path,
        description=_typed(path, "[profile].description", head.get("description", ""), str),
        bus=bus,
        vars=variables,
        processes=processes,
        frames_component=frames_component,
        converge_bound_m=bound,
        fleet=_fleet(path, raw["fleet"]) if "fleet" in raw else None,
    )
    if profile.fleet is None and any(p.per_robot for p in processes):
        raise _err(path, "[[process]].per_robot", "needs a [fleet] table in the profile")
    check_wiring(profile)
    check_templates(profile)
    return expand_fleet(profile, robots)


def _fleet(path: Path, raw: Any) -> FleetSpec:
    if set(raw) - _FLEET_KEYS:
        raise _err(path, "[fleet]", f"unknown keys {sorted(set(raw) - _FLEET_KEYS)}")
    robots = _typed(path, "[fleet].robots", raw.get("robots", FleetSpec.robots), int)
    if robots < 1:
        raise _err(path, "[fleet].robots", f"must be >= 1, got {robots!r}")
    groups = _str_list(path, "[fleet].host_groups", raw.get("host_groups", []))
    spacing = float(_typed(path, "[fleet].spacing_m", raw.get("spacing_m", 0.6), (int, float)))
    if not math.isfinite(spacing) or not spacing > 0:
        raise _err(path, "[fleet].spacing_m", f"must be > 0 and finite, got {spacing!r}")
    duration = float(_typed(path, "[fleet].duration_s", raw.get("duration_s", 0.0), (int, float)))
    if not math.isfinite(duration) or duration < 0:
        raise _err(path, "[fleet].duration_s", f"must be >= 0 and finite, got {duration!r}")
    return FleetSpec(robots=robots, host_groups=groups, spacing_m=spacing, duration_s=duration)


def expand_fleet(profile: Profile, robots: int | None) -> Profile:
    """The profile with each ``per_robot`` process instantiated once per robot.

    Robot i (0-based) of N is ``contract.fleet_robot_ids(N)[i]`` (``r01``..``rNN``); its
    instance of process ``controller`` is ``controller@r03`` (robot index 2), in the place of
    the table, robots in order. With ``[fleet].host_groups`` robot i's processes run on
    ``host_groups[i % len]`` (round-robin, this project's choice). A profile without
    ``[fleet]`` is returned as it is, and refuses ``robots``.
    """
    fleet = profile.fleet
    if fleet is None:
        if robots is not None:
            raise ConfigError(
                f"{profile.path}: --robots {robots}: profile {profile.name!r} runs one robot "
                "(no [fleet] table); --robots needs a fleet profile such as 'fleet'"
            )
        return profile
    n = fleet.robots if robots is None else robots
    if n < 1:
        raise ConfigError(f"{profile.path}: --robots must be >= 1, got {n}")
    ids = contract.fleet_robot_ids(n)
    groups = fleet.host_groups
    processes: list[ProcessSpec] = []
    for spec in profile.processes:
        if not spec.per_robot:
            processes.append(spec)
            continue
        for i, rid in enumerate(ids):
            host = groups[i % len(groups)] if groups else spec.host_group
            processes.append(
                replace(spec, name=f"{spec.name}@{rid}", robot_index=i, host_group=host)
            )
    return replace(profile, processes=tuple(processes), robots=ids)


def grid_starts(n: int, spacing: float, x0: float, y0: float, theta0: float) -> list[Pose]:
    """Default start poses (point a, heading) of N robots: a grid of ``ceil(sqrt(N))``
    columns, ``spacing`` apart, centred on ``(x0, y0)``, all heading ``theta0``, robot 0 at
    the bottom left, rows filled left to right (this project's choice)."""
    cols = math.ceil(math.sqrt(n))
    rows = math.ceil(n / cols)
    return [
        (
            x0 + (i % cols - (cols - 1) / 2) * spacing,
            y0 + (i // cols - (rows - 1) / 2) * spacing,
            theta0,
        )
        for i in range(n)
    ]


Pose = tuple[float, float, float]


def parse_starts(text: str, n: int) -> list[Pose]:
    """``"x,y,theta;x,y,theta;..."`` (m, m, rad; point a), exactly N of them."""
    poses: list[Pose] = []
    for item in text.split(";"):
        try:
            x, y, th = (float(v) for v in item.split(","))
        except ValueError:
            raise ConfigError(f"variable starts: expected 'x,y,theta;...', got {item!r}") from None
        if not all(math.isfinite(v) for v in (x, y, th)):
            raise ConfigError(f"variable starts: must be finite numbers, got {item!r}")
        poses.append((x, y, th))
    if len(poses) != n:
        raise ConfigError(f"variable starts: {len(poses)} poses for {n} robots")
    return poses


def _num(v: float) -> str:
    """A coordinate as a word of a command line: 6 significant digits, rounded to 1 nm so that
    sums such as -0.3 + 0.1 + 0.2 read 0 (and never -0)."""
    return f"{round(v, 9) + 0.0:.6g}"


def _points(text: str, n: int) -> list[tuple[float, float]]:
    """``"x,y;x,y;..."`` (the variable ``anchors``), exactly N finite points."""
    points: list[tuple[float, float]] = []
    for item in text.split(";"):
        try:
            x, y = (float(v) for v in item.split(","))
        except ValueError:
            raise ConfigError(f"variable anchors: expected 'x,y;...', got {item!r}") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ConfigError(f"variable anchors: must be finite numbers, got {item!r}")
        points.append((x, y))
    if len(points) != n:
        raise ConfigError(f"variable anchors: {len(points)} points for {n} robots")
    return points


def _number(values: Mapping[str, str], name: str) -> float:
    try:
        v = float(values[name])
    except KeyError:
        raise ConfigError(f"a fleet profile needs the variable {name!r}") from None
    except ValueError:
        raise ConfigError(f"variable {name} = {values[name]!r}: expected a number") from None
    if not math.isfinite(v):
        raise ConfigError(f"variable {name} = {values[name]!r}: expected a finite number")
    return v


def fleet_vars(profile: Profile, values: Mapping[str, str]) -> dict[str, str]:
    """The fleet-level variables (:data:`FLEET_VARS`) of an expanded fleet profile: ``robot``
    (the fleet-level processes' node, whose liveliness and status the launcher reads:
    ``fleet``, :data:`components.contract.FLEET`; for one robot its own id, since the arena
    and the camera of one robot are that robot's), ``robots``
    (N), ``robot_ids`` (``r01,r02,...``), ``fiducials`` (``1=r01,2=r02,...``) and ``starts``
    (the ``starts`` variable when set, else :func:`grid_starts` around ``x0, y0``)."""
    assert profile.fleet is not None and profile.robots
    ids = profile.robots
    if values.get("starts"):
        starts = parse_starts(values["starts"], len(ids))
    else:
        starts = grid_starts(
            len(ids),
            profile.fleet.spacing_m,
            _number(values, "x0"),
            _number(values, "y0"),
            _number(values, "theta0"),
        )
    return {
        "robot": contract.FLEET if len(ids) > 1 else ids[0],
        "robots": str(len(ids)),
        "robot_ids": ",".join(ids),
        "fiducials": ",".join(f"{contract.fleet_fiducial(i)}={r}" for i, r in enumerate(ids)),
        "starts": ";".join(",".join(_num(v) for v in pose) for pose in starts),
    }


def robot_overrides(profile: Profile, values: Mapping[str, str], index: int) -> dict[str, str]:
    """The variables of robot ``index`` (:data:`ROBOT_VARS`), laid over the run's ``values``
    (already filled: a ``[vars]`` value that names ``{espino_port}`` sees the base port).

    ``robot`` is its id; ``fiducial`` its fiducial id; ``espino_port`` the base port +
    index (:func:`components.contract.fleet_port`); ``x0, y0, theta0`` its start
    pose (point a) from ``starts``. Its reference's anchor, ``x,y``, is its row of
    ``anchors`` (``x,y;x,y;...``) when set, else its point p at the start moved by ``goal_dx,
    goal_dy`` (0 when unset; p = a + h (cos theta, sin theta), thesis eq. 3.1, with the
    variable ``h``); it is the ``goal`` of a ``regulation``, the ``center`` of a ``circle``
    or ``lemniscate``, the ``line_start`` of a ``line`` (the others empty, so that
    ``"--goal={goal}"`` is dropped, :func:`drop_empty`). A ``[vars]`` value built from one of these
    (``camera_dest_port = "{tuio_port}"``) is filled again with the robot's."""
    x, y, th = parse_starts(values["starts"], len(profile.robots))[index]
    if values.get("anchors"):
        anchor = _points(values["anchors"], len(profile.robots))[index]
    else:
        h = _number(values, "h")
        dx = _number(values, "goal_dx") if values.get("goal_dx") else 0.0
        dy = _number(values, "goal_dy") if values.get("goal_dy") else 0.0
        anchor = (x + h * math.cos(th) + dx, y + h * math.sin(th) + dy)
    point = f"{_num(anchor[0])},{_num(anchor[1])}"
    kind = values.get("trajectory", "")
    out = {
        "robot": profile.robots[index],
        "index": str(index),
        "fiducial": str(contract.fleet_fiducial(index)),
        "x0": _num(x),
        "y0": _num(y),
        "theta0": _num(th),
        "goal": point if kind == "regulation" else "",
        "center": point if kind in ("circle", "lemniscate") else "",
        "line_start": point if kind == "line" else "",
    }
    out["espino_port"] = str(contract.fleet_port(int(_number(values, "espino_port")), index))
    # A [vars] value built from a robot's variable (camera_dest_port = "{tuio_port}") is
    # filled again with the robot's, unless the command line set it (it then differs).
    own = {**values, **out}
    for name, raw in profile.vars.items():
        mine = name not in out and _template_names(raw) & set(out)
        if mine and values[name] == fill(raw, values):
            out[name] = fill(raw, own)
    return out


def check_wiring(profile: Profile) -> None:
    """Every topic a process consumes is produced by some process of the profile."""
    produced = {t for p in profile.processes for t in p.produces}
    for p in profile.processes:
        missing = [t for t in p.consumes if t not in produced]
        if missing:
            raise ConfigError(
                f"{profile.path}: process {p.name!r} consumes {missing} that no process produces"
            )


def known_vars(profile: Profile) -> set[str]:
    """Template variables available to ``profile`` (its vars, CLI options, derived ones)."""
    fleet = set(FLEET_VARS) | set(ROBOT_VARS) if profile.fleet is not None else set()
    return set(profile.vars) | set(CLI_VARS) | set(DERIVED_VARS) | set(LAUNCH_VARS) | fleet


def check_overrides(profile: Profile, names: Iterable[str]) -> None:
    """Every ``--set NAME=VALUE`` names a variable ``profile`` knows (:func:`known_vars`)."""
    known = known_vars(profile)
    unknown = sorted(set(names) - known)
    if unknown:
        raise ConfigError(
            f"{profile.path}: --set of unknown variable(s) {unknown} "
            f"(known: {', '.join(sorted(known))})"
        )


def check_templates(profile: Profile) -> None:
    """Every ``{name}`` used in a profile is a known variable."""
    known = known_vars(profile)
    texts = [
        *profile.bus.listen,
        *profile.bus.connect,
        profile.bus.zenoh_config,
        *profile.vars.values(),
    ]
    for p in profile.processes:
        texts.extend(_templates(p))
    for text in texts:
        unknown = _template_names(text, profile.path) - known
        if unknown:
            raise ConfigError(
                f"{profile.path}: unknown template variable(s) {sorted(unknown)} in {text!r}"
                f" (known: {sorted(known)})"
            )


#: Variables the launcher's command line sets (``--robot`` -> ``{robot}`` ...).
CLI_VARS = ("robot", "port", "law", "trajectory", "camera", "fps", "duration", "seed")
#: Variables the launcher always sets: the run directory and the repository root (absolute).
LAUNCH_VARS = ("run_dir", "root")
#: Variables of a fleet profile (:func:`fleet_vars`), and of each robot's instance of a
#: per-robot process (:func:`robot_overrides`).
FLEET_VARS = ("robots", "robot_ids", "fiducials", "starts")
ROBOT_VARS = ("index", "fiducial", "goal", "center", "line_start")
#: Variables computed from the others by :func:`derived_vars`.
DERIVED_VARS = ("regulation", "kind", "relative_degree", "gains_file")
#: ``--set gains=...``: which tuning files ``{gains_file}`` names, ``controller-<tag>-<law>.toml``.
GAINS_FILES = {"nominal": "sim", "robust": "robust"}


def derived_vars(variables: Mapping[str, str]) -> dict[str, str]:
    """Variables derived from the law: MD25 regulation, command kind, relative degree.

    Relative-degree-2 laws (CTA, TWA, BER) command voltages, and the emulated MD25 then boots
    with its speed regulation off so that the duty follows the voltage (this project's
    inference: the thesis, section 4.4 and appendix A.2.1, only says the voltages go through
    eq. A.1 after a rescaling); the others command wheel speeds with regulation on.
    ``gains_file`` is the tuning file tag of ``gains`` (:data:`GAINS_FILES`).
    """
    name = variables.get("law", "sta")
    law = contract.CONTROLLER_LAWS.get(name)
    if law is None:
        raise ConfigError(f"unknown law {name!r} (known: {sorted(contract.CONTROLLER_LAWS)})")
    gains = variables.get("gains", "nominal")
    if gains not in GAINS_FILES:
        raise ConfigError(f"variable gains = {gains!r}: expected one of {', '.join(GAINS_FILES)}")
    return {
        "gains_file": GAINS_FILES[gains],
        "regulation": "on" if law.command == "velocity" else "off",
        "kind": law.command,
        "relative_degree": str(law.relative_degree),
    }


def resolve_vars(profile: Profile, overrides: Mapping[str, Any]) -> dict[str, str]:
    """The profile's vars with ``overrides`` (None values ignored) and derived vars applied.

    Vars may refer to other vars (``endpoint = "tcp/127.0.0.1:{port}"``); they are filled
    until nothing changes.
    """
    values = {
        "robot": contract.DEFAULT_ROBOT,
        "seed": "",
        "root": str(ROOT),
        "run_dir": str(Path("out").resolve()),
        **profile.vars,
    }
    values.update({k: str(v) for k, v in overrides.items() if v is not None})
    values.update(derived_vars(values))
    for _ in range(10):
        before = dict(values)
        values = {k: fill(v, before) for k, v in before.items()}
        if values == before:
            if profile.robots:
                values.update(fleet_vars(profile, values))
            return values
    raise ConfigError(f"{profile.path}: [vars] refer to each other in a cycle")


def fill(text: str, values: Mapping[str, str]) -> str:
    """Fill the ``{name}`` templates of ``text``; an unknown name is a :class:`ConfigError`."""
    try:
        return text.format_map(values)
    except KeyError as exc:
        raise ConfigError(f"template {text!r} uses unset variable {exc.args[0]!r}") from None
    except (ValueError, IndexError) as exc:
        raise ConfigError(f"bad template {text!r}: {exc}") from None


def drop_empty(args: list[str]) -> list[str]:
    """Drop arguments that resolved to ``""``, with the ``--option`` word just before each,
    and ``--option=`` words whose value resolved to ``""``.

    So ``["--fps", "{fps}"]`` with ``fps = ""`` leaves the process its own default, and so
    does ``"--goal={goal}"`` (the form for values that may start with ``-``).
    """
    out: list[str] = []
    for a in args:
        if a.startswith("--") and a.endswith("=") and a.count("=") == 1:
            continue
        if a == "":
            if out and out[-1].startswith("-"):
                out.pop()
            continue
        out.append(a)
    return out


@dataclass(frozen=True)
class ResolvedProcess:
    """A process with its templates filled: what the supervisor runs."""

    spec: ProcessSpec
    argv: tuple[str, ...]
    env: Mapping[str, str]
    ready_endpoint: str = ""
    #: A fleet's process: the robot whose node it runs (its liveliness token
    #: ``ddr/<robot>/alive/<component>``); "" in a single-robot profile.
    robot: str = ""
    #: The component's TOML table given as an object, in place of its ``--config`` file's
    #: (the simulated clock only: the experiments' gains and robots; None: the file's).
    settings: Mapping[str, Any] | None = None

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def alive_name(self) -> str:
        """What readiness waits for: ``component``, or in a fleet ``<robot>/<component>``."""
        return f"{self.robot}/{self.spec.component}" if self.robot else self.spec.component


def resolve(
    profile: Profile, values: Mapping[str, str], python: str, host_group: str | None = None
) -> tuple[ResolvedProcess, ...]:
    """Fill every process's templates; ``python`` runs ``entry`` processes. A fleet's
    per-robot instance fills its own with its robot's variables (:func:`robot_overrides`)."""
    out = []
    for spec in profile.select(host_group):
        own = values
        if spec.robot_index is not None:
            own = {**values, **robot_overrides(profile, values, spec.robot_index)}
        if spec.entry is not None:
            head: list[str] = [python, "-m", "deploy.run", spec.entry]
        else:
            head = [fill(w, own) for w in spec.command]
        argv = (*head, *drop_empty([fill(a, own) for a in spec.args]))
        env = {k: fill(v, own) for k, v in spec.env.items()}
        out.append(
            ResolvedProcess(
                spec=spec,
                argv=tuple(argv),
                env=env,
                ready_endpoint=fill(spec.ready_endpoint, own),
                robot=own["robot"] if profile.robots else "",
            )
        )
    return tuple(out)


def with_settings(
    procs: Iterable[ResolvedProcess], name: str, settings: Mapping[str, Any]
) -> list[ResolvedProcess]:
    """``procs`` with ``settings`` as the TOML table of ``name``'s component, given as an
    object in place of its ``--config`` file's (:func:`components.shell.component_spec`)."""
    procs = list(procs)
    if not any(p.spec.name == name for p in procs):
        raise ValueError(f"no process {name!r} in the profile")
    return [replace(p, settings=dict(settings)) if p.spec.name == name else p for p in procs]
