"""The bus contract (DESIGN.md section 3), in one place: topics, key layout, schemas, laws.

Every other module takes these names from here; none writes a topic name, a ``ddr/...`` key
or a law list of its own. This module is pure: standard library only, no I/O, no zenoh, and
it imports nothing from :mod:`components.core` (the core may import it).

* Topics: :data:`POSE` ... :data:`TRUTH`, all of them in :data:`TOPICS`; the fleet's own
  (:data:`CONTACT`) in :data:`FLEET_TOPICS`, on ``ddr/fleet/<topic>``.
* Key layout: ``ddr/<robot>/<topic>`` (:func:`key`), ``ddr/<robot>/alive/<component>``
  (:func:`alive_key`), ``ddr/<robot>/<component>/status`` (:func:`status_key`), everything of
  one robot (:func:`robot_keys`), and back from a key to its robot and topic
  (:func:`parse_key`, :func:`topic_of`).
* Message schemas: :class:`Field` and :data:`SCHEMAS` (checked by
  :mod:`components.core.messages`).
* Law registry: :class:`Law`, :data:`LAWS`, :data:`LAW_NAMES`; trajectory names
  :data:`TRAJECTORY_NAMES`.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal

# ---------------------------------------------------------------- topics and keys

DEFAULT_ROBOT = "ddr1"

#: Key prefix of every robot's keys.
ROOT = "ddr"

POSE = "vision/pose"
ESTIMATE = "estimate"
REFERENCE = "reference"
CMD_WHEELS = "cmd/wheels"
GATEWAY_SENT = "gateway/sent"
TRUTH = "sim/truth"

#: Every message topic, in the order of the loop (DESIGN.md section 1).
TOPICS = (POSE, ESTIMATE, REFERENCE, CMD_WHEELS, GATEWAY_SENT, TRUTH)

#: The fleet's own keys sit under this robot segment: ``ddr/fleet/<topic>`` (the key layout
#: ``ddr/<robot>/<topic>`` kept, with ``fleet`` as the robot; this project's choice).
FLEET = "fleet"
#: ``ddr/fleet/sim/contact``: one message per start of an overlap between two bodies, or
#: between a body and the arena's wall (the arena emulation, ``ddr-firmware-sim --robots N``).
CONTACT = "sim/contact"
#: ``ddr/fleet/vision/poses``: one message per camera frame from a fleet's vision bridge, every
#: marker it saw in that frame (robot ids and poses as in their ``vision/pose``): how a
#: formation controller finds the robots near it without hearing every robot's estimate
#: (DESIGN.md section 5; this project's choice).
FLEET_POSES = "vision/poses"
#: The fleet-level topics (published on ``key(FLEET, topic)``).
FLEET_TOPICS = (CONTACT, FLEET_POSES)
#: ``b`` of a contact with the arena's wall.
WALL = "wall"

#: What the controller takes besides estimates, and the curve it tracks (DESIGN.md section 3,
#: "Commands to the controller"): the ROS 2 bridge's cmd_vel, goals and plans, the mode
#: switch. Not recorded or replayed with :data:`TOPICS`.
CMD_VEL = "cmd/vel"
CMD_PLAN = "cmd/plan"
CMD_MODE = "cmd/mode"
REFERENCE_PATH = "reference/path"
COMMAND_TOPICS = (CMD_VEL, CMD_PLAN, CMD_MODE, REFERENCE_PATH)
#: The mission's time origin, a queryable (not a topic): ``{"epoch_ns": int | nil}``, the camera
#: time at which the reference time was 0, as the last ``reference`` gives it. The launcher
#: keeps it (:class:`components.mission.EpochKeeper`) and a starting controller asks for it, so
#: a restarted controller resumes the mission where it is now (DESIGN.md section 7).
REFERENCE_EPOCH = "reference/epoch"
#: The controller's modes: the tracking laws, or driving by cmd/vel.
MODES = ("tracking", "teleop")
PLAN_KINDS = ("goal", "plan")


#: Views derived from the topics for Foxglove (recordings and the live bridge only, never
#: published on the bus; DESIGN.md, "Recording, replay and live view").
VIEW_TRUTH_POSE = "view/truth_pose"
VIEW_ESTIMATE_POSE = "view/estimate_pose"
VIEW_FIDUCIAL = "view/fiducial"
VIEW_TF = "view/tf"
VIEW_SCENE = "view/scene"
VIEW_LATENCY = "view/latency"
VIEW_TRUTH = "view/truth"  # sim/truth thinned for the panels that do not need its full rate
VIEWS = (
    VIEW_TRUTH_POSE,
    VIEW_ESTIMATE_POSE,
    VIEW_FIDUCIAL,
    VIEW_TF,
    VIEW_SCENE,
    VIEW_LATENCY,
    VIEW_TRUTH,
)
#: The fleet's own view (recordings only): the formation graph's edges between the robots'
#: points p, on ``ddr/fleet/view/graph`` (DESIGN.md section 8).
VIEW_GRAPH = "view/graph"


def key(robot: str, topic: str) -> str:
    """Key expression ``ddr/<robot>/<topic>`` (DESIGN.md section 3)."""
    return f"{ROOT}/{robot}/{topic}"


def alive_key(robot: str, component: str) -> str:
    """Liveliness token of one component: ``ddr/<robot>/alive/<component>``."""
    return key(robot, f"alive/{component}")


def status_key(robot: str, component: str) -> str:
    """Status queryable of one component: ``ddr/<robot>/<component>/status``."""
    return key(robot, f"{component}/status")


def robot_keys(robot: str) -> str:
    """Wildcard of every key of one robot: ``ddr/<robot>/**``."""
    return key(robot, "**")


def parse_key(key_expr: str) -> tuple[str, str] | None:
    """``ddr/<robot>/<rest>`` -> ``(robot, rest)`` (None for a key outside the layout)."""
    parts = key_expr.split("/", 2)
    if len(parts) != 3 or parts[0] != ROOT or not parts[1] or not parts[2]:
        return None
    return parts[1], parts[2]


def topic_of(key_expr: str, robot: str) -> str | None:
    """``ddr/<robot>/<topic>`` -> ``<topic>`` (None for another robot's key)."""
    prefix = key(robot, "")
    return key_expr[len(prefix) :] if key_expr.startswith(prefix) else None


# ---------------------------------------------------------------- fleet naming

#: Fleet naming rule (this project's choice; README, "Fleet"): robot i (0-based, the i-th row
#: of a formation file) is ``r`` + i+1 zero-padded to at least two digits (``r01``..``rNN``),
#: so that ids sort in robot order; it carries fiducial id i+1 and its ESPino listens on the
#: fleet's base UDP port + i.
FLEET_PREFIX = "r"


def fleet_robot_ids(n: int) -> tuple[str, ...]:
    """The ids of an N-robot fleet, in robot order: ``r01``..``rNN`` (``r001``.. from 100)."""
    if n < 1:
        raise ValueError(f"a fleet needs at least one robot, got {n}")
    width = max(2, len(str(n)))
    return tuple(f"{FLEET_PREFIX}{i + 1:0{width}d}" for i in range(n))


def fleet_fiducial(index: int) -> int:
    """The fiducial id of robot ``index`` (0-based) of a fleet."""
    return index + 1


def fleet_port(base: int, index: int) -> int:
    """The UDP port of robot ``index``'s ESPino, from the fleet's base port."""
    return base + index


# ---------------------------------------------------------------- message schemas

#: Values of ``cmd/wheels.kind``: wheel speeds [rad/s] or motor voltages [V].
COMMAND_KINDS = ("velocity", "voltage")


@dataclass(frozen=True)
class Field:
    """One field of a schema.

    ``kind`` is one of ``int``, ``time`` (non-negative int ns), ``float`` (finite), ``vec2``
    (two finite floats), ``vec2_or_nil``, ``bool``, ``str``, ``bytes2`` (two ints 0-255),
    ``ints`` (list of ints), ``floats`` (list of finite floats), ``strs`` (list of strings),
    ``map`` (any map).
    """

    name: str
    kind: str
    required: bool = True
    choices: tuple[str, ...] = ()


def _f(name: str, kind: str, required: bool = True, choices: tuple[str, ...] = ()) -> Field:
    return Field(name, kind, required, choices)


SCHEMAS: dict[str, tuple[Field, ...]] = {
    POSE: (
        _f("seq", "int"),
        _f("t_capture", "time"),
        _f("t", "time"),
        _f("x", "float"),
        _f("y", "float"),
        _f("theta", "float"),
        _f("n_fiducials", "int"),
        _f("valid", "bool"),
        _f("held", "bool"),
    ),
    ESTIMATE: (
        _f("seq", "int"),
        _f("t_capture", "time"),
        _f("t", "time"),
        _f("a", "vec2"),
        _f("theta", "float"),
        _f("a_dot", "vec2"),
        _f("theta_dot", "float"),
        _f("p", "vec2"),
        _f("p_dot", "vec2"),
        _f("method", "str"),
        _f("stale", "bool", required=False),
    ),
    REFERENCE: (
        _f("t", "time"),
        _f("p_d", "vec2"),
        _f("p_d_dot", "vec2"),
        _f("p_d_ddot", "vec2"),
        _f("trajectory", "str"),
        _f("t_ref", "float", required=False),
    ),
    CMD_WHEELS: (
        _f("seq", "int"),
        _f("t_capture", "time"),
        _f("t", "time"),
        _f("kind", "str", choices=COMMAND_KINDS),
        _f("right", "float"),
        _f("left", "float"),
        _f("law", "str"),
        _f("e1", "vec2_or_nil"),
        _f("e2", "vec2_or_nil"),
        _f("stopped", "bool", required=False),
        _f("reason", "str", required=False),
    ),
    GATEWAY_SENT: (
        _f("seq", "int"),
        _f("t_capture", "time"),
        _f("t", "time"),
        _f("bytes", "bytes2"),
        _f("saturated", "bool"),
        _f("stopped", "bool"),
        _f("reason", "str", required=False),
    ),
    TRUTH: (
        _f("t", "time"),
        _f("x", "float"),
        _f("y", "float"),
        _f("theta", "float"),
        _f("p", "vec2"),
        _f("wheel_speed", "vec2"),
        _f("current", "vec2"),
        _f("voltage", "vec2"),
        _f("encoder", "ints"),
        _f("md25", "ints"),
    ),
    FLEET_POSES: (
        _f("seq", "int"),
        _f("t_capture", "time"),
        _f("t", "time"),
        _f("robots", "strs"),
        _f("x", "floats"),
        _f("y", "floats"),
        _f("theta", "floats"),
    ),
    CONTACT: (
        _f("t", "time"),
        _f("a", "str"),
        _f("b", "str"),
        _f("distance", "float"),
        _f("sim_time", "float", required=False),
    ),
    CMD_VEL: (
        _f("t", "time"),
        _f("v", "float"),
        _f("omega", "float"),
        _f("source", "str"),
    ),
    CMD_PLAN: (
        _f("t", "time"),
        _f("kind", "str", choices=PLAN_KINDS),
        _f("x", "floats"),
        _f("y", "floats"),
        _f("speed", "float"),
    ),
    CMD_MODE: (
        _f("t", "time"),
        _f("mode", "str", choices=MODES),
    ),
    REFERENCE_PATH: (
        _f("t", "time"),
        _f("x", "floats"),
        _f("y", "floats"),
        _f("trajectory", "str"),
    ),
}

#: Per topic, list fields that must have one length: one entry per robot of the message.
SAME_LENGTH: dict[str, tuple[str, ...]] = {FLEET_POSES: ("robots", "x", "y", "theta")}


# ---------------------------------------------------------------- laws and trajectories


@dataclass(frozen=True)
class Law:
    """One control law of the registry.

    Relative degree 1 (thesis ch. 3) laws command wheel speeds (``velocity``, MD25 speed
    regulation on); relative degree 2 (ch. 4) laws command motor voltages (``voltage``,
    regulation off).
    """

    name: str
    relative_degree: Literal[1, 2]
    command: Literal["velocity", "voltage"]


LAWS = MappingProxyType(
    {
        law.name: law
        for law in (
            Law("sta", 1, "velocity"),
            Law("sgn", 1, "velocity"),
            Law("lin", 1, "velocity"),
            Law("cta", 2, "voltage"),
            Law("twa", 2, "voltage"),
            Law("ber", 2, "voltage"),
        )
    }
)
LAW_NAMES = tuple(LAWS)

#: ``--law teleop``: the controller starts in teleop mode (wheel speeds from ``cmd/vel``).
TELEOP = Law("teleop", 1, "velocity")
#: What a controller, a profile and the launcher accept as ``--law``.
CONTROLLER_LAWS = MappingProxyType({**LAWS, TELEOP.name: TELEOP})

#: Reference trajectories (:mod:`components.core.trajectories` builds them).
TRAJECTORY_NAMES = ("regulation", "line", "circle", "lemniscate")
