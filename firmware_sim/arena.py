"""The arena: N thesis robots on one floor, their contacts with each other and with the wall.

Each robot is a whole :class:`firmware_sim.body.World` (its own MD25, two EMG30s, battery and
body), stepped by the arena's one physics loop. Bodies are discs of radius ``body_radius``
(0.17 m around point a: half the 0.275 m track plus the wheels' width and a margin; this
project's estimate, the thesis gives no outline). The arena is the rectangle ``arena_m`` =
(W, H) with its origin at the centre (walls at x = +-W/2, y = +-H/2; this project's choice,
so the single robot of the thesis, at the origin, stands in its middle and the camera's
centring h_a, k_a maps its centre).

Contacts (after every physics step):

* two bodies touch when the distance between their points a is below ``2 body_radius``, a
  body touches the wall when point a is nearer to it than ``body_radius``;
* a contact is counted once per start of an overlap: it ends when the bodies are
  :data:`RELEASE_M` farther apart than touching (a hysteresis, this project's choice, so
  that two robots that keep pushing into each other count one contact);
* physics on contact (this project's choice): the bodies do not penetrate. Each of two
  overlapping bodies is moved back by half the overlap along the line between their points
  a, a body in the wall back inside it; the wheels keep turning (they slip on the floor, and
  the encoders count their turns). Momentum is not exchanged and nothing rotates: a contact
  is a failure of the fleet's control, counted and reported, not a scene to reproduce.

Pair detection is vectorised (numpy) for N > 1, and skipped while it cannot find anything:
after a check that finds no overlap, the bodies' nearest approach and the nearest wall leave a
margin, and a distance between two points a shrinks by at most the sum of their moves (each
bounded by |dx| + |dy| of its step). Until twice the largest move per step, summed, reaches
the pairs' margin or once that sum reaches the walls' margin, no check could begin a contact
or move a body, so the result is the same as checking every step (this project's choice: the
check's fixed cost per step was more than a small fleet's physics; bench/bench_fleet.py).

The physics step of all the robots is one call of the compiled kernel
(:mod:`firmware_sim.batch`, :mod:`firmware_sim.compiled`): the robots' states in rows of one
array, the MD25's ramp and regulator included; in Python only the MD25's register logic in
the step where its timeout fires, and the reference :meth:`World.step` of a robot with
disturbances or battery sag; the same floats.
:meth:`Arena.advance` takes the steps up to the next one that needs Python (or a contact
check) in one call. Where numba cannot be imported every robot runs the reference step (said
once in the log). :meth:`Arena.world`, :attr:`Arena.worlds` and :meth:`Arena.observe` hand
out the worlds with their latest state.
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from components.contract import WALL
from components.settings import ConfigError
from firmware_sim.batch import Rows
from firmware_sim.body import World
from firmware_sim.config import SimConfig
from firmware_sim.disturbance import Disturbance
from firmware_sim.md25 import MD25

log = logging.getLogger("firmware_sim")

#: Bodies this much farther apart than touching (m) end a contact (hysteresis, our choice).
RELEASE_M = 0.001


@dataclass(frozen=True)
class Contact:
    """The start of one overlap: at sim time ``t`` (s), robots ``a`` and ``b`` (``b`` is
    ``"wall"`` for the arena's wall), ``distance`` between the points a (for the wall: from
    point a to the wall), m, before the bodies were moved apart."""

    t: float
    a: str
    b: str
    distance: float


def start_poses(config: SimConfig) -> tuple[tuple[float, float, float], ...]:
    """Point a and heading of each robot: ``starts``, or robot 0 at ``x, y, theta`` and the
    others in a row along +x, ``3 body_radius`` apart (this project's default; a fleet run
    gives ``starts``). Raises :class:`ConfigError` for a row that leaves the arena."""
    if config.starts:
        return config.starts
    gap = 3 * config.body_radius
    poses = tuple((config.x + gap * i, config.y, config.theta) for i in range(config.robots))
    half_w = config.arena_m[0] / 2 - config.body_radius
    if config.robots > 1 and poses[-1][0] > half_w:
        raise ConfigError(
            f"= {config.robots} robots in a row from x = {config.x:g} m leave the arena "
            f"(|x| <= {half_w:g} m): give their poses (--starts)",
            key="robots",
            where="firmware_sim",
        )
    return poses


def robot_disturbances(
    items: Sequence[Disturbance], robot: str, ids: Sequence[str]
) -> tuple[Disturbance, ...]:
    """The disturbances acting on ``robot``: those that name no robot, and those naming it.

    Raises :class:`ConfigError` for a table naming a robot the arena does not hold."""
    for d in items:
        if d.robot and d.robot not in ids:
            raise ConfigError(
                f"names robot {d.robot!r}, which this arena does not hold ({', '.join(ids)})",
                key="robot",
                where=f"disturbance {d.kind} at {d.at_s:g} s",
            )
    return tuple(d for d in items if not d.robot or d.robot == robot)


@functools.cache
def compiled_kernels() -> tuple[Callable, Callable, Callable] | None:
    """The compiled physics (:mod:`firmware_sim.compiled`: ``step_rows``, ``step_listed``,
    ``advance_rows``), loaded; None (said once) where numba cannot be imported."""
    try:
        from firmware_sim import compiled
    except ImportError as exc:
        log.warning(
            "numba is not importable (%s): each robot runs the plain Python physics step "
            "(the same floats, slower)",
            exc,
        )
        return None
    compiled.load()
    return compiled.step_rows, compiled.step_listed, compiled.advance_rows


class Arena:
    """The robots ``ids`` and their contacts, stepped with one dt (no clock inside).

    ``compiled`` False steps each world with the reference :meth:`World.step` (as where
    numba cannot be imported)."""

    def __init__(
        self,
        config: SimConfig,
        ids: Sequence[str],
        disturbances: Sequence[Disturbance] = (),
        compiled: bool = True,
    ) -> None:
        self.config = config
        self.ids = tuple(ids)
        poses = start_poses(config)
        self._worlds = tuple(
            World(
                replace(config, x=x, y=y, theta=theta, starts=(), robots=1),
                robot_disturbances(disturbances, rid, self.ids),
            )
            for rid, (x, y, theta) in zip(self.ids, poses, strict=True)
        )
        self.radius = config.body_radius
        self.half = (config.arena_m[0] / 2, config.arena_m[1] / 2)
        self._boards = tuple(w.md25 for w in self._worlds)
        self.dt = self._worlds[0].dt
        kernels = compiled_kernels() if compiled else None
        self._rows = Rows(self._worlds, kernels) if kernels is not None else None
        self.steps = 0
        self.contacts: list[Contact] = []  # every contact so far, in order
        self._touching: set[tuple[int, int]] = set()  # pairs (i < j) in contact now
        self._at_wall: set[int] = set()
        n = len(self._worlds)
        self._pairs = np.triu_indices(n, 1) if n > 1 else None
        # a single robot farther than this from every wall has nothing to resolve
        self._clear = (
            self.half[0] - self.radius - RELEASE_M,
            self.half[1] - self.radius - RELEASE_M,
        )
        # N > 1: margins left by the last check (m) and the largest moves summed since
        self._pair_margin = self._wall_margin = self._moved = 0.0

    @property
    def worlds(self) -> tuple[World, ...]:
        """Every robot's world with its latest state (:meth:`world`)."""
        if self._rows is None:
            return self._worlds
        return tuple(self._rows.world(i) for i in range(len(self._worlds)))

    def world(self, i: int) -> World:
        """Robot ``i``'s world with its latest state, to read or change until the next step."""
        return self._worlds[i] if self._rows is None else self._rows.world(i)

    def observe(self, i: int) -> World:
        """Robot ``i``'s world with its latest state, to read, or for I2C transactions with its
        MD25 followed by :meth:`board_changed` (cheaper than :meth:`world`: nothing to copy
        back at the next step)."""
        return self._worlds[i] if self._rows is None else self._rows.observe(i)

    def truth(self, i: int, t_ns: int) -> dict:
        """Robot ``i``'s ``sim/truth`` message now, stamped ``t_ns`` (:meth:`World.truth`)."""
        if self._rows is None:
            return self._worlds[i].truth(t_ns)
        return self._rows.observe(i, board=False).truth(t_ns)

    def board_changed(self, i: int) -> None:
        """Robot ``i``'s MD25 took I2C transactions since :meth:`observe`."""
        if self._rows is not None:
            self._rows.board_changed(i)

    def boards(self) -> tuple[MD25, ...]:
        """The robots' MD25s, for their own flags and counters (``timed_out``, ``counters``;
        their analogue registers are those of :meth:`observe`)."""
        return self._boards

    def _positions(self) -> tuple[np.ndarray, np.ndarray]:
        if self._rows is None:
            worlds = self._worlds
            xs = np.fromiter((w.x for w in worlds), float, len(worlds))
            return xs, np.fromiter((w.y for w in worlds), float, len(worlds))
        return self._rows.positions()

    def _xy(self, i: int) -> tuple[float, float]:
        if self._rows is None:
            w = self._worlds[i]
            return w.x, w.y
        return self._rows.xy(i)

    @property
    def t(self) -> float:
        return self._worlds[0].t if self._rows is None else self._rows.time(0)

    def step(self) -> Sequence[Contact]:
        """One physics step of every robot, then the contacts; the contacts that began."""
        moved = self._physics()
        self.steps += 1
        if self._pairs is None:
            if not self._at_wall:  # the single robot's fast path
                cx, cy = self._clear
                x, y = self._xy(0)
                if -cx < x < cx and -cy < y < cy:
                    return ()
            return self.resolve()
        self._moved += moved
        total = self._moved + 1e-9  # rounding slack
        if (
            not self._touching
            and not self._at_wall
            and 2 * total < self._pair_margin
            and total < self._wall_margin
        ):
            return ()
        return self.resolve()

    def advance(self, n: int) -> tuple[int, list[Contact]]:
        """Up to ``n`` calls of :meth:`step`, stopping after one where contacts began: the
        steps done and those contacts. The compiled kernel takes the steps where no robot needs
        Python in one call (:func:`firmware_sim.batch.advance_rows`), with the same test of
        the contacts after each of them; :meth:`step` takes the others."""
        done = 0
        while done < n:
            if self._rows is not None:
                one = self._pairs is None
                flagged = bool(self._at_wall) if one else bool(self._touching or self._at_wall)
                margins = self._clear if one else (self._pair_margin, self._wall_margin)
                k, moved, why = self._rows.advance(n - done, self._moved, flagged, margins)
                self.steps += k
                done += k
                if not one:
                    self._moved = moved
                if why == 2:
                    new = self.resolve()
                    if new:
                        return done, new
                    continue
                if why == 0:
                    break
            new = list(self.step())
            done += 1
            if new:
                return done, new
        return done, []

    def _physics(self) -> float:
        """One physics step of every world; the largest move of a point a (|dx| + |dy|)."""
        if self._rows is not None:
            return self._rows.step()
        moved = 0.0
        for world in self._worlds:
            x, y = world.x, world.y
            world.step()
            d = abs(world.x - x) + abs(world.y - y)
            if d > moved:
                moved = d
        return moved

    def resolve(self) -> list[Contact]:
        """Detect the overlaps, push the bodies apart; the contacts that began now."""
        if self._pairs is None:
            new = self._wall(0, self.world(0))
        else:
            xs, ys = self._positions()
            new = self._bodies(xs, ys)
            if new or self._touching:  # bodies moved: the walls see where they are now
                xs, ys = self._positions()
            hw, hh = self.half
            gap = np.minimum(np.minimum(hw - xs, xs + hw), np.minimum(hh - ys, ys + hh))
            near = np.flatnonzero(gap < self.radius + RELEASE_M)
            self._wall_margin = float(gap.min()) - self.radius - RELEASE_M
            self._moved = 0.0
            for i in (*near.tolist(), *(self._at_wall - set(near.tolist()))):
                new += self._wall(i, self.world(i))
        self.contacts += new
        return new

    def _bodies(self, xs: np.ndarray, ys: np.ndarray) -> list[Contact]:
        touch = 2 * self.radius
        ii, jj = self._pairs
        d2 = (xs[ii] - xs[jj]) ** 2 + (ys[ii] - ys[jj]) ** 2
        release = (touch + RELEASE_M) ** 2
        self._pair_margin = math.sqrt(float(d2.min())) - touch - RELEASE_M
        near = np.flatnonzero(d2 < release)
        if not near.size and not self._touching:
            return []
        new: list[Contact] = []
        still: set[tuple[int, int]] = set()
        for k in near.tolist():
            i, j = int(ii[k]), int(jj[k])
            a, b = self.world(i), self.world(j)
            dx, dy = b.x - a.x, b.y - a.y
            dist = math.hypot(dx, dy)
            if dist < touch:
                if (i, j) not in self._touching:
                    new.append(Contact(a.t, self.ids[i], self.ids[j], dist))
                ux, uy = (dx / dist, dy / dist) if dist > 0 else (1.0, 0.0)
                push = (touch - dist) / 2
                a.x -= push * ux
                a.y -= push * uy
                b.x += push * ux
                b.y += push * uy
            if dist < touch or (i, j) in self._touching:
                still.add((i, j))  # in contact until RELEASE_M apart
        self._touching = still
        return new

    def _wall(self, i: int, w: World) -> list[Contact]:
        """Robot ``i`` against the wall: its contact if one began, the body kept inside."""
        r, (hw, hh) = self.radius, self.half
        gap = min(hw - w.x, w.x + hw, hh - w.y, w.y + hh)  # point a to the nearest wall
        if gap < r:
            w.x = min(max(w.x, r - hw), hw - r)
            w.y = min(max(w.y, r - hh), hh - r)
            if i not in self._at_wall:
                self._at_wall.add(i)
                return [Contact(w.t, self.ids[i], WALL, gap)]
        elif gap >= r + RELEASE_M:
            self._at_wall.discard(i)
        return []
