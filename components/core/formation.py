"""Formations of N robots: the formation file's schema, its checks, named shapes, start poses.

Pure: a formation is read from a mapping (the parsed TOML of a formation file, read by
:mod:`components.formation_file`), checked, and turned into a frozen :class:`Formation`.

Schema (``deploy/formations/README.md``)::

    [formation]
    offsets = [[0.0, 0.7], ...]   # point p of robot i from the formation's centre (m)
    edges = [[0, 1], ...]         # undirected neighbour pairs (robot indices, 0-based)
    leaders = [0]                 # robots that see the centre's reference; [] = leaderless
    trajectory = "static"         # static (arena centre) | circle | line | lemniscate
    [start]                       # optional; else drawn from a seed
    poses = [[x, y, theta], ...]  # point a and heading per robot (m, rad)
    [arena]                       # optional
    width_m = 6.4
    height_m = 4.0

Robot i of a formation is the i-th id of :func:`components.contract.fleet_robot_ids`.

Distances (this project's choices; the thesis has one robot):

* a body is a disc of radius :data:`BODY_RADIUS_M` = 0.17 m around point a (the thesis
  robot's track 0.272 m plus the wheels), so two bodies touch when their points a are
  :data:`CONTACT_M` = 0.34 m apart;
* :data:`D_S` = 0.40 m is the safety distance between points a that the barrier filter
  (:mod:`components.core.safety`) keeps: the contact distance plus the distance two robots
  close at :data:`~components.core.safety.V_MAX` = 0.3 m/s each during the camera's latency
  (one frame at 30 fps, 33 ms, plus about 50 ms of transport and processing):
  0.34 + 2 x 0.3 x 0.083 = 0.39 m, rounded up;
* the named shapes put neighbours :data:`SPACING_M` = 0.7 m apart. Offsets are points p; at
  the formation two points a can be up to 2 h = 0.2 m closer than their points p, so 0.7 m
  leaves 0.5 m >= D_s between bodies in any headings;
* the hexagon's lattice is :data:`HEXAGON_SPACING_M` = 1.0 m (this project's choice): its
  ring is closed, and a robot whose place is across it must pass between two robots already
  at theirs. Between two points a 0.7 m apart a third is at most 0.35 m from both, inside
  D_s, so the filter never lets it through: on the emulated stack seeds 2 and 5 of the
  six-robot hexagon stayed boxed outside the ring for 60 s. A passer needs 2 D_s = 0.8 m
  between the two points a, which 1.0 m between their points p keeps in any headings
  (2 h = 0.2 m);
* drawn start poses keep points a at least :data:`START_GAP_M` = 0.5 m apart, inside the arena
  with the body :data:`WALL_MARGIN_M` = 0.1 m clear of the walls.

The arena is centred on the origin (the camera's centre, as the single robot's frame, thesis
appendix A.3): x in [-width/2, width/2], y in [-height/2, height/2].
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from components.core.trajectories import Trajectory, make_trajectory

__all__ = [
    "ARENA",
    "BODY_RADIUS_M",
    "CONTACT_M",
    "D_S",
    "HEXAGON_SPACING_M",
    "SHAPES",
    "SPACING_M",
    "START_GAP_M",
    "TRAJECTORIES",
    "WALL_MARGIN_M",
    "Formation",
    "FormationError",
    "centre_trajectory",
    "formation_from_mapping",
    "named_formation",
    "start_poses",
]

BODY_RADIUS_M = 0.17
CONTACT_M = 2 * BODY_RADIUS_M
D_S = 0.40
SPACING_M = 0.7
HEXAGON_SPACING_M = 1.0
START_GAP_M = 0.5
WALL_MARGIN_M = 0.1
#: Default arena (width, height) [m].
ARENA = (6.4, 4.0)
#: The centre's reference trajectories of a formation file.
TRAJECTORIES = ("static", "circle", "line", "lemniscate")
#: The named formations generated for any N.
SHAPES = ("line", "wedge", "hexagon", "circle")
#: Draws of one robot's start pose before a seed is declared unable to place the fleet.
_DRAWS = 2000

_TABLES = {
    "formation": {"offsets", "edges", "leaders", "trajectory"},
    "start": {"poses"},
    "arena": {"width_m", "height_m"},
}


class FormationError(ValueError):
    """A formation that cannot be used; ``key`` is the dotted key (``formation.edges``)."""

    def __init__(self, detail: str, key: str | None = None) -> None:
        self.detail, self.key = detail, key
        super().__init__(f"{key} {detail}" if key else detail)


@dataclass(frozen=True)
class Formation:
    """A checked formation of ``n`` robots (see the module doc for the meaning of each part)."""

    offsets: tuple[tuple[float, float], ...]
    edges: tuple[tuple[int, int], ...]
    leaders: tuple[int, ...]
    trajectory: str = "static"
    start: tuple[tuple[float, float, float], ...] | None = None
    arena: tuple[float, float] = ARENA

    def __post_init__(self) -> None:
        _check(self)

    @property
    def n(self) -> int:
        return len(self.offsets)

    @property
    def leaderless(self) -> bool:
        return not self.leaders

    def neighbours(self, i: int) -> tuple[int, ...]:
        """The robots robot ``i`` shares an edge with, in index order."""
        return tuple(sorted({b if a == i else a for a, b in self.edges if i in (a, b)}))

    def adjacency(self) -> np.ndarray:
        """The graph's adjacency matrix a_ij (1 on an edge, symmetric), shape (n, n)."""
        adj = np.zeros((self.n, self.n))
        for a, b in self.edges:
            adj[a, b] = adj[b, a] = 1.0
        return adj

    def pinning(self) -> np.ndarray:
        """b_i: 1 for a leader, else 0, shape (n,)."""
        b = np.zeros(self.n)
        b[list(self.leaders)] = 1.0
        return b

    def with_trajectory(self, trajectory: str) -> Formation:
        """The same formation with another centre trajectory."""
        return Formation(self.offsets, self.edges, self.leaders, trajectory, self.start, self.arena)


def _key_error(key: str, detail: str) -> FormationError:
    return FormationError(detail, key)


def _components(n: int, edges: Sequence[tuple[int, int]]) -> list[int]:
    """Connected-component label of each robot (union-find)."""
    parent = list(range(n))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b in edges:
        parent[root(a)] = root(b)
    return [root(i) for i in range(n)]


def _closest_pair(points: np.ndarray) -> tuple[float, int, int]:
    diff = points[:, None, :] - points[None, :, :]
    dist = np.hypot(diff[..., 0], diff[..., 1])
    dist[np.diag_indices(len(points))] = np.inf
    i, j = np.unravel_index(np.argmin(dist), dist.shape)
    return float(dist[i, j]), int(min(i, j)), int(max(i, j))


def _check(f: Formation) -> None:
    n = f.n
    if n < 1:
        raise _key_error("formation.offsets", "must hold one offset per robot, at least one")
    width, height = f.arena
    if not (math.isfinite(width) and math.isfinite(height) and width > 0 and height > 0):
        raise _key_error("arena", f"width_m and height_m must be > 0, got {f.arena!r}")
    seen = set()
    for k, (a, b) in enumerate(f.edges):
        for end in (a, b):
            if not 0 <= end < n:
                raise _key_error(
                    f"formation.edges[{k}]",
                    f"names robot {end}, which does not exist (robots 0..{n - 1})",
                )
        if a == b:
            raise _key_error(f"formation.edges[{k}]", f"joins robot {a} to itself")
        pair = (min(a, b), max(a, b))
        if pair in seen:
            raise _key_error(f"formation.edges[{k}]", f"repeats the edge {list(pair)}")
        seen.add(pair)
    for k, leader in enumerate(f.leaders):
        if not 0 <= leader < n:
            raise _key_error(
                f"formation.leaders[{k}]", f"robot {leader} does not exist (robots 0..{n - 1})"
            )
    if len(set(f.leaders)) != len(f.leaders):
        raise _key_error("formation.leaders", f"repeats a robot: {list(f.leaders)}")
    comp = _components(n, f.edges)
    if f.leaders:
        led = {comp[i] for i in f.leaders}
        lost = [i for i in range(n) if comp[i] not in led]
        if lost:
            raise _key_error(
                "formation.edges",
                f"leave robot(s) {lost} with no path to a leader {list(f.leaders)}",
            )
    elif len(set(comp)) > 1:
        lost = [i for i in range(n) if comp[i] != comp[0]]
        raise _key_error(
            "formation.edges",
            f"split a leaderless formation: robot(s) {lost} have no path to robot 0",
        )
    if f.trajectory not in TRAJECTORIES:
        raise _key_error(
            "formation.trajectory", f"must be one of {list(TRAJECTORIES)}, got {f.trajectory!r}"
        )
    if n > 1:
        dist, i, j = _closest_pair(np.asarray(f.offsets))
        if dist < D_S:
            raise _key_error(
                "formation.offsets",
                f"put robots {i} and {j} {dist:.3f} m apart, closer than D_s = {D_S} m",
            )
    if f.start is not None:
        if len(f.start) != n:
            raise _key_error(
                "start.poses", f"must hold {n} poses (one per robot), got {len(f.start)}"
            )
        a = np.asarray([(x, y) for x, y, _ in f.start])
        lim = np.array([width / 2 - BODY_RADIUS_M, height / 2 - BODY_RADIUS_M])
        outside = np.flatnonzero(np.any(np.abs(a) > lim, axis=1))
        if outside.size:
            k = int(outside[0])
            raise _key_error(
                f"start.poses[{k}]",
                f"puts robot {k}'s body (radius {BODY_RADIUS_M} m) outside the "
                f"{width:g} x {height:g} m arena centred on the origin",
            )
        if n > 1:
            dist, i, j = _closest_pair(a)
            if dist < CONTACT_M:
                raise _key_error(
                    "start.poses",
                    f"overlap the bodies of robots {i} and {j}: points a {dist:.3f} m apart "
                    f"< {CONTACT_M:.2f} m",
                )


# ---------------------------------------------------------------- from a mapping


def _number(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _key_error(key, f"must be a finite number, got {value!r}")
    return float(value)


def _rows(value: Any, key: str, width: int) -> list[tuple[float, ...]]:
    if not isinstance(value, list | tuple):
        raise _key_error(key, f"must be a list of [{', '.join('x' * width)}] rows, got {value!r}")
    rows = []
    for k, row in enumerate(value):
        if not isinstance(row, list | tuple) or len(row) != width:
            raise _key_error(f"{key}[{k}]", f"must be a list of {width} numbers, got {row!r}")
        rows.append(tuple(_number(v, f"{key}[{k}]") for v in row))
    return rows


def _indices(value: Any, key: str) -> list[int]:
    if not isinstance(value, list | tuple):
        raise _key_error(key, f"must be a list of robot indices, got {value!r}")
    for k, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, int):
            raise _key_error(f"{key}[{k}]", f"must be a robot index (an integer), got {v!r}")
    return list(value)


def formation_from_mapping(data: Mapping[str, Any], n: int | None = None) -> Formation:
    """The formation a parsed formation file describes (:class:`FormationError` if bad).

    ``n``: the fleet's size; the file's offsets (and start poses) must number ``n``. None
    takes the size from the offsets.
    """
    if n is not None and n < 1:
        raise FormationError(f"must be >= 1 (a fleet needs a robot), got {n}", "robots")
    for table, value in data.items():
        if table not in _TABLES:
            raise _key_error(table, f"is not a table of a formation file ({', '.join(_TABLES)})")
        if not isinstance(value, Mapping):
            raise _key_error(table, f"must be a table, got {value!r}")
        unknown = sorted(set(value) - _TABLES[table])
        if unknown:
            raise _key_error(
                f"{table}.{unknown[0]}", f"is not a key of [{table}] ({', '.join(_TABLES[table])})"
            )
    form = data.get("formation")
    if form is None:
        raise _key_error("formation", "table is missing")
    for required in ("offsets", "edges", "leaders"):
        if required not in form:
            raise _key_error(f"formation.{required}", "is missing")
    offsets = _rows(form["offsets"], "formation.offsets", 2)
    if n is not None and len(offsets) != n:
        raise _key_error(
            "formation.offsets", f"must hold {n} offsets (one per robot), got {len(offsets)}"
        )
    edges = [tuple(_indices(e, f"formation.edges[{k}]")) for k, e in enumerate(form["edges"])]
    for k, e in enumerate(edges):
        if len(e) != 2:
            raise _key_error(f"formation.edges[{k}]", f"must be a pair [i, j], got {list(e)}")
    leaders = _indices(form["leaders"], "formation.leaders")
    trajectory = form.get("trajectory", "static")
    if not isinstance(trajectory, str):
        raise _key_error("formation.trajectory", f"must be a string, got {trajectory!r}")
    start = None
    if "start" in data:
        if "poses" not in data["start"]:
            raise _key_error("start.poses", "is missing")
        start = tuple(_rows(data["start"]["poses"], "start.poses", 3))
    arena_table = data.get("arena", {})
    arena = (
        _number(arena_table.get("width_m", ARENA[0]), "arena.width_m"),
        _number(arena_table.get("height_m", ARENA[1]), "arena.height_m"),
    )
    return Formation(
        tuple(offsets),  # type: ignore[arg-type]
        tuple(edges),  # type: ignore[arg-type]
        tuple(leaders),
        trajectory,
        start,  # type: ignore[arg-type]
        arena,
    )


# ---------------------------------------------------------------- named shapes


def _centred(points: np.ndarray) -> np.ndarray:
    return points - points.mean(axis=0)


def _near_edges(points: np.ndarray, spacing: float) -> list[tuple[int, int]]:
    """Pairs no farther apart than the spacing (1 % tolerance): a lattice's neighbours."""
    n = len(points)
    return [
        (i, j)
        for i in range(n)
        for j in range(i + 1, n)
        if math.dist(points[i], points[j]) <= 1.01 * spacing
    ]


def _hex_rings(n: int, s: float) -> np.ndarray:
    """Points of the hexagonal rings k = 1, 2, ... of a triangular lattice of spacing s,
    ring by ring, counter-clockwise from the +x corner: ring 1 is the regular hexagon."""
    points: list[np.ndarray] = []
    k = 1
    while len(points) < n:
        corners = [
            k * s * np.array([math.cos(m * math.pi / 3), math.sin(m * math.pi / 3)])
            for m in range(7)
        ]
        for m in range(6):
            for step in range(k):
                points.append(corners[m] + (corners[m + 1] - corners[m]) * step / k)
        k += 1
    return np.asarray(points[:n])


def named_formation(
    name: str,
    n: int,
    *,
    spacing: float | None = None,
    trajectory: str = "static",
    leaders: Sequence[int] = (0,),
    arena: tuple[float, float] = ARENA,
) -> Formation:
    """One of :data:`SHAPES` for ``n`` robots, neighbours ``spacing`` apart, centred
    (default: :data:`HEXAGON_SPACING_M` for the hexagon, :data:`SPACING_M` for the others).

    * ``line``: robots along the x axis (the arena's long side), a chain of edges;
    * ``wedge``: robot 0 at the apex (+x), then the others alternately on the left and the
      right arm, 120 degrees from the heading (a V opening backwards); edges along each arm;
    * ``hexagon``: the rings of a triangular lattice (ring 1, six robots: the regular hexagon
      of side ``spacing``; the centre left empty); edges between lattice neighbours, and for
      N = 6 also the three diagonals (as the Robotarium's formation example ties opposite
      corners);
    * ``circle``: a regular N-gon of side ``spacing`` (N = 2: a pair), a ring of edges.
    """
    if n < 1:
        raise FormationError(f"must be >= 1 (a fleet needs a robot), got {n}", "robots")
    if spacing is None:
        spacing = HEXAGON_SPACING_M if name == "hexagon" else SPACING_M
    s = float(spacing)
    if name == "line":
        pts = np.column_stack([s * np.arange(n), np.zeros(n)])
        edges = [(i, i + 1) for i in range(n - 1)]
    elif name == "wedge":
        pts = np.zeros((n, 2))
        back, side = -s * math.cos(math.pi / 6), s * math.sin(math.pi / 6)
        edges = []
        for i in range(1, n):
            k, left = (i + 1) // 2, i % 2 == 1
            pts[i] = (k * back, k * side if left else -k * side)
            edges.append((0 if k == 1 else i - 2, i))
    elif name == "hexagon":
        pts = _hex_rings(n, s)
        edges = _near_edges(pts, s)
        if n == 6:
            edges += [(0, 3), (1, 4), (2, 5)]
    elif name == "circle":
        if n == 1:
            pts = np.zeros((1, 2))
        else:
            radius = s / (2 * math.sin(math.pi / n))
            phi = 2 * math.pi * np.arange(n) / n
            pts = radius * np.column_stack([np.cos(phi), np.sin(phi)])
        edges = [(i, (i + 1) % n) for i in range(n)] if n > 2 else [(0, 1)] if n == 2 else []
    else:
        raise FormationError(
            f"must be a formation file or one of {list(SHAPES)}, got {name!r}", "formation"
        )
    pts = _centred(pts)
    offsets = tuple((round(float(x), 9) + 0.0, round(float(y), 9) + 0.0) for x, y in pts)
    return Formation(offsets, tuple(edges), tuple(leaders), trajectory, None, arena)


# ---------------------------------------------------------------- start poses and reference


def start_poses(formation: Formation, seed: int) -> np.ndarray:
    """Start poses (x_a, y_a, theta) per robot, shape (n, 3): the file's [start], else drawn
    from ``seed`` (numpy's default generator) uniformly in the arena, the body
    :data:`WALL_MARGIN_M` clear of the walls, points a :data:`START_GAP_M` apart."""
    if formation.start is not None:
        return np.asarray(formation.start, dtype=float)
    rng = np.random.default_rng(seed)
    width, height = formation.arena
    lim = np.array([width / 2, height / 2]) - BODY_RADIUS_M - WALL_MARGIN_M
    if np.any(lim <= 0):
        raise FormationError(f"is too small for a body: {width:g} x {height:g} m", "arena")
    poses: list[np.ndarray] = []
    for i in range(formation.n):
        for _ in range(_DRAWS):
            a = rng.uniform(-lim, lim)
            if all(math.dist(a, q[:2]) >= START_GAP_M for q in poses):
                poses.append(np.array([a[0], a[1], rng.uniform(-math.pi, math.pi)]))
                break
        else:
            raise FormationError(
                f"has no room for robot {i} {START_GAP_M} m from the others after {_DRAWS} "
                f"draws (seed {seed}, {width:g} x {height:g} m); give [start] poses",
                "arena",
            )
    return np.asarray(poses)


#: The centre's moving references, centred on the arena (this project's choice of sizes: a
#: circle and a figure-eight of radius 0.8 m in 60 s, and the thesis line's 0.01 m/s along x
#: from x = -1 m; each keeps a 0.7 m-spaced hexagon's bodies inside the default arena).
CENTRE_TRAJECTORIES: dict[str, tuple[str, dict[str, Any]]] = {
    "static": ("regulation", {"bx": 0.0, "by": 0.0}),
    "circle": ("circle", {"radius": 0.8, "period": 60.0, "center": (0.0, 0.0)}),
    "line": ("line", {"mx": 0.01, "my": 0.0, "bx": -1.0, "by": 0.0}),
    "lemniscate": ("lemniscate", {"radius": 0.8, "period": 60.0, "center": (0.0, 0.0)}),
}


def centre_trajectory(name: str) -> Trajectory:
    """The formation centre's reference p_d(t) for a formation's ``trajectory``."""
    try:
        kind, params = CENTRE_TRAJECTORIES[name]
    except KeyError:
        raise FormationError(
            f"must be one of {list(TRAJECTORIES)}, got {name!r}", "formation.trajectory"
        ) from None
    return make_trajectory(kind, **dict(params))
