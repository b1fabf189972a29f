"""The ROS 2 bridge component: our bus <-> a ROS 2 graph over rmw_zenoh, per robot.

Out, under the namespace ``/<robot>`` (frames of :mod:`components.ros2.messages`):

==================  =================================  ===================================
ROS topic           type                               from
==================  =================================  ===================================
``odom``            nav_msgs/Odometry                  ``estimate`` (point a, stamped
                                                       ``t_capture``)
``/tf``             tf2_msgs/TFMessage                 ``estimate``: odom -> base_link,
                                                       base_link -> control_point
``/tf_static``      TFMessage, transient local         map -> ``<robot>/odom`` (identity)
``reference_path``  nav_msgs/Path, transient local     ``reference/path`` (the whole curve)
``reference``       geometry_msgs/PoseStamped          ``reference``
``smc/error``       geometry_msgs/Vector3Stamped       ``cmd/wheels`` ``e1`` (frame map)
``wheel_commands``  sensor_msgs/JointState             ``cmd/wheels``
``/diagnostics``    diagnostic_msgs/DiagnosticArray    1 Hz: liveliness of the robot's
                                                       components, the bridge's counters
``ground_truth``    nav_msgs/Odometry                  ``sim/truth`` (emulated robot only),
                                                       at most 50 Hz
``/clock``          rosgraph_msgs/Clock                the simulated clock (``--sim-time``)
==================  =================================  ===================================

In: ``cmd_vel`` (TwistStamped, or Twist with ``twist_unstamped``) -> ``cmd/vel``;
``/goal_pose`` (PoseStamped) -> ``cmd/plan`` kind ``goal``; ``plan`` (nav_msgs/Path) ->
``cmd/plan`` kind ``plan`` at ``plan_speed``; ``control_mode`` (std_msgs/String,
``tracking`` or ``teleop``) -> ``cmd/mode``. A sample without the attachment, with a wrong
type hash, or whose CDR does not decode is counted under ``rejected`` (and
``rejected.<reason>``) and goes no further. ROS samples arrive on zenoh's threads; the
component takes them in its own steps (every ``poll_s``), so the bus side stays
single-threaded on both clocks.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass
from typing import Any

from components import contract
from components.ros2 import rmw
from components.ros2.messages import (
    CLOCK,
    DIAGNOSTICS,
    JOINT_STATE,
    ODOMETRY,
    PATH,
    POSE_STAMPED,
    STRING,
    TF,
    TWIST,
    TWIST_STAMPED,
    VECTOR3_STAMPED,
    Codec,
    RosDecodeError,
    RosType,
    ros_type,
    yaw,
)
from components.runtime import Context
from components.settings import ConfigError, Flag, check, rate_hz, setting

log = logging.getLogger("ddr.ros2")

COMPONENT = "ros2"
NODE_NAME = "ddr_bridge"

#: The outbound topics: (ROS name, type, QoS).
OUT_TOPICS = (
    ("odom", ODOMETRY, rmw.QOS_DEFAULT),
    ("/tf", TF, rmw.QOS_TF),
    ("/tf_static", TF, rmw.QOS_LATCHED),
    ("reference_path", PATH, rmw.QOS_LATCHED),
    (contract.REFERENCE, POSE_STAMPED, rmw.QOS_DEFAULT),  # the ROS topic has our topic's name
    ("smc/error", VECTOR3_STAMPED, rmw.QOS_DEFAULT),
    ("wheel_commands", JOINT_STATE, rmw.QOS_DEFAULT),
    ("/diagnostics", DIAGNOSTICS, rmw.QOS_DEFAULT),
    ("ground_truth", ODOMETRY, rmw.QOS_DEFAULT),
)
CLOCK_TOPIC = ("/clock", CLOCK, rmw.QoS(reliability=rmw.BEST_EFFORT, depth=1))
#: Shortest spacing of ``ground_truth`` [ns of the truth's t] (diff_drive_controller's 50 Hz).
TRUTH_SPACING_NS = 20_000_000


def _endpoint(text: str) -> None:
    from components.bus_options import BusError, BusOptions

    try:
        BusOptions(connect=(text,))
    except BusError as exc:
        raise ConfigError(f"must be a zenoh endpoint: {exc}") from None


@dataclass(frozen=True)
class BridgeConfig:
    """Parameters of ``ddr-ros2``; each field's declaration gives its flag, unit and help.

    ``robot`` is the bus's ``--robot`` (the ROS namespace is ``/<robot>``). ``plan_speed``:
    this project's choice of 0.1 m/s, a third of the thesis robot's top speed at W_SAT =
    100 rpm. ``twist_unstamped``: ``cmd_vel`` as geometry_msgs/Twist (Nav2 on Jazzy) instead
    of TwistStamped. Humble has no type hashes (``distro``).
    """

    robot: str = setting(contract.DEFAULT_ROBOT, help="our robot id (the bus's --robot)")
    ros_connect: str = setting(
        "tcp/127.0.0.1:7447",
        help="the ROS graph's zenoh router (rmw_zenohd's default)",
        check=_endpoint,
        flag=Flag("", metavar="ENDPOINT"),
    )
    distro: str = setting(
        rmw.DEFAULT_DISTRO, help="ROS 2 distro (type hashes)", choices=rmw.DISTROS, flag=True
    )
    domain: int = setting(0, help="ROS_DOMAIN_ID", minimum=0, maximum=232, flag=True)
    twist_unstamped: bool = setting(
        False,
        help="cmd_vel is geometry_msgs/Twist (default TwistStamped)",
        flag=Flag("", action="store_true"),
    )
    plan_speed: float = setting(
        0.1, help="speed a plan is timed at", unit="m/s", above=0, flag=True
    )
    sim_time: bool = setting(
        False,
        help="publish /clock (the launcher sets it on --clock sim)",
        flag=Flag("", action="store_true"),
    )
    clock_hz: float = rate_hz(100.0, "rate of /clock")
    record_ros2: str = setting(
        "",
        help="write a rosbag2 bag (MCAP) of the outbound topics here ('' none)",
        flag=Flag("", metavar="DIR"),
    )
    poll_s: float = setting(
        0.01, help="period at which inbound ROS samples are taken", unit="s", above=0
    )

    def __post_init__(self) -> None:
        check(self, "ros2")

    @property
    def namespace(self) -> str:
        return f"/{self.robot}"


def _frames(robot: str) -> dict[str, str]:
    return {
        "map": "map",
        "odom": f"{robot}/odom",
        "base": f"{robot}/base_link",
        "point": f"{robot}/control_point",
        "truth": f"{robot}/ground_truth",
    }


class Ros2Bridge:
    """The bridge's steps (see the module docstring). ``graph_factory(config)`` opens the ROS
    side (:class:`~components.ros2.graph.RosGraph`); ``bag_factory()`` opens a
    :class:`~components.ros2.bag.BagWriter` (None: no bag). Both open at :meth:`start`."""

    name = COMPONENT

    def __init__(self, config: BridgeConfig, graph_factory: Any, bag_factory: Any = None) -> None:
        self.config = config
        self.codec = Codec(config.distro)
        self._graph_factory = graph_factory
        self.graph: Any = None
        self._bag_factory = bag_factory
        self.bag: Any = None
        self.f = _frames(config.robot)
        self.inbox: deque[tuple[str, bytes | None, str, bytes]] = deque(maxlen=256)
        self.out: dict[str, tuple[Any, RosType]] = {}
        self.sent: dict[str, int] = {}
        self.received: dict[str, int] = {}
        self.gaps = rmw.GapCounter()
        self.alive: dict[str, bool] = {}
        self._last_path: tuple | None = None
        self._last_truth: tuple[int, float, float, float] | None = None
        self._next_diag = 0.0
        self._next_clock = 0.0
        twist = TWIST if config.twist_unstamped else TWIST_STAMPED
        self.in_types = {
            "cmd_vel": ros_type(config.distro, twist),
            "/goal_pose": ros_type(config.distro, POSE_STAMPED),
            "plan": ros_type(config.distro, PATH),
            "control_mode": ros_type(config.distro, STRING),
        }

    # ------------------------------------------------------------------ start
    def start(self, ctx: Context) -> None:
        self.clock, self.ctx = ctx.clock, ctx
        c = self.config
        self.graph = self._graph_factory(c)
        if self._bag_factory is not None:
            self.bag = self._bag_factory()
        self.pubs = {
            CMD: ctx.publisher(CMD)
            for CMD in (contract.CMD_VEL, contract.CMD_PLAN, contract.CMD_MODE)
        }
        topics = [*OUT_TOPICS, *([CLOCK_TOPIC] if c.sim_time else [])]
        for topic, type_name, qos in topics:
            rtype = ros_type(c.distro, type_name)
            self.out[topic] = (self.graph.publisher(topic, rtype, qos), rtype)
            self.sent[topic] = 0
            if self.bag is not None:
                self.bag.add(rmw.qualified(c.namespace, topic), rtype)
        for topic, rtype in self.in_types.items():
            self.received[topic] = 0
            self.graph.subscribe(
                topic,
                rtype,
                rmw.QOS_DEFAULT,
                lambda att, h, payload, topic=topic: self.inbox.append((topic, att, h, payload)),
            )
        self._publish(
            "/tf_static",
            self.codec.tf_message(
                [self.codec.transform(self.clock.now_ns(), "map", self.f["odom"], 0, 0, 0)]
            ),
            self.clock.now_ns(),
        )
        ctx.add_status(
            lambda: {
                "ros_sent": dict(self.sent),
                "ros_received": dict(self.received),
                "ros_lost": self.gaps.lost,
                "node": f"{c.namespace}/{NODE_NAME}",
                "distro": c.distro,
            }
        )
        ctx.subscribe(contract.ESTIMATE, self.on_estimate)
        ctx.subscribe(contract.REFERENCE, self.on_reference)
        ctx.subscribe(contract.CMD_WHEELS, self.on_wheels)
        ctx.subscribe(contract.TRUTH, self.on_truth)
        ctx.subscribe(contract.REFERENCE_PATH, self.on_path)
        ctx.watch_alive(self.on_alive)
        log.info(
            "ros2: node %s/%s on %s (%s, domain %d)",
            c.namespace,
            NODE_NAME,
            c.ros_connect,
            c.distro,
            c.domain,
        )

    def _publish(self, topic: str, msg: Any, t_ns: int) -> None:
        pub, _ = self.out[topic]
        data = self.codec.encode(msg)
        pub.put(data, t_ns)
        self.sent[topic] += 1
        if self.bag is not None:
            self.bag.write(rmw.qualified(self.config.namespace, topic), data, t_ns)

    # ------------------------------------------------------------------ out
    def on_estimate(self, msg: dict) -> None:
        cd, f = self.codec, self.f
        t = int(msg["t_capture"])
        (ax, ay), th = msg["a"], msg["theta"]
        c, s = math.cos(th), math.sin(th)
        v = msg["a_dot"][0] * c + msg["a_dot"][1] * s
        self._publish(
            "odom", cd.odometry(t, f["odom"], f["base"], ax, ay, th, v, msg["theta_dot"]), t
        )
        dx, dy = msg["p"][0] - ax, msg["p"][1] - ay  # point p in the body frame
        tfs = [
            cd.transform(t, f["odom"], f["base"], ax, ay, th),
            cd.transform(t, f["base"], f["point"], c * dx + s * dy, -s * dx + c * dy, 0.0),
        ]
        self._publish("/tf", cd.tf_message(tfs), t)

    def on_reference(self, msg: dict) -> None:
        t = int(msg["t"])
        (x, y), (vx, vy) = msg["p_d"], msg["p_d_dot"]
        heading = math.atan2(vy, vx) if vx or vy else 0.0
        self._publish(contract.REFERENCE, self.codec.pose_stamped(t, "map", x, y, heading), t)

    def on_wheels(self, msg: dict) -> None:
        t = int(msg["t"])
        if msg["e1"] is not None:
            e1 = msg["e1"]
            self._publish("smc/error", self.codec.vector3_stamped(t, "map", e1[0], e1[1]), t)
        pair = [float(msg["right"]), float(msg["left"])]
        names = [f"{self.config.robot}/right_wheel", f"{self.config.robot}/left_wheel"]
        velocity, effort = (pair, []) if msg["kind"] == "velocity" else ([], pair)
        self._publish("wheel_commands", self.codec.joint_state(t, names, velocity, effort), t)

    def on_truth(self, msg: dict) -> None:
        t, x, y, th = int(msg["t"]), msg["x"], msg["y"], msg["theta"]
        v = w = 0.0
        if self._last_truth is not None:
            t0, x0, y0, th0 = self._last_truth
            if t - t0 < TRUTH_SPACING_NS:
                return
            dt = (t - t0) / 1e9
            v = ((x - x0) * math.cos(th) + (y - y0) * math.sin(th)) / dt
            w = (th - th0) / dt
        self._last_truth = (t, x, y, th)
        self._publish(
            "ground_truth", self.codec.odometry(t, "map", self.f["truth"], x, y, th, v, w), t
        )

    def on_path(self, msg: dict) -> None:
        key = (tuple(msg["x"]), tuple(msg["y"]))
        if key == self._last_path:
            return
        self._last_path = key
        t = int(msg["t"])
        self._publish("reference_path", self.codec.path(t, "map", msg["x"], msg["y"]), t)

    def on_alive(self, component: str, alive: bool) -> None:
        self.alive[component] = alive

    def _diagnostics(self, t_ns: int) -> None:
        robot = self.config.robot
        statuses = [
            (0 if up else 2, contract.key(robot, comp), "alive" if up else "not alive", {})
            for comp, up in sorted(self.alive.items())
            if comp != COMPONENT
        ]
        own = {k: v for k, v in self.ctx.status().items() if isinstance(v, int | float | str)}
        own.update({f"sent.{k}": v for k, v in self.sent.items()})
        own.update({f"received.{k}": v for k, v in self.received.items()})
        level = 1 if own.get("rejected", 0) else 0
        statuses.append((level, contract.key(robot, COMPONENT), "bridge", own))
        self._publish("/diagnostics", self.codec.diagnostics(t_ns, statuses), t_ns)

    # ------------------------------------------------------------------ in
    def _take(self, topic: str, att: bytes | None, hash_: str, payload: bytes) -> None:
        rtype = self.in_types[topic]
        if att is None:
            self.ctx.reject("no_attachment", f"{topic}: a sample without rmw_zenoh's attachment")
            return
        try:
            attachment = rmw.Attachment.decode(att)
        except rmw.RmwError as exc:
            self.ctx.reject("attachment", f"{topic}: {exc}")
            return
        expected = rtype.wire_hash(self.config.distro)
        if hash_ != expected:
            self.ctx.reject("type_hash", f"{topic}: type hash {hash_}, expected {expected}")
            return
        try:
            msg = self.codec.decode(payload, rtype.name)
        except RosDecodeError as exc:
            self.ctx.reject("cdr", f"{topic}: {exc}")
            return
        lost = self.gaps.see(attachment)
        if lost:
            self.ctx.count("ros_lost", lost)
        self.received[topic] += 1
        handler = {
            "cmd_vel": self._cmd_vel,
            "/goal_pose": self._goal,
            "plan": self._plan,
            "control_mode": self._mode,
        }[topic]
        handler(msg)

    def _cmd_vel(self, msg: Any) -> None:
        twist = msg if self.config.twist_unstamped else msg.twist
        v, w = float(twist.linear.x), float(twist.angular.z)
        if not (math.isfinite(v) and math.isfinite(w)):
            self.ctx.reject("nan", f"cmd_vel: non-finite twist ({v}, {w})")
            return
        self.pubs[contract.CMD_VEL].put(
            {"t": self.clock.now_ns(), "v": v, "omega": w, "source": "ros2"}
        )

    def _points(self, kind: str, poses: list[Any]) -> None:
        xs = [float(p.position.x) for p in poses]
        ys = [float(p.position.y) for p in poses]
        if not xs or not all(map(math.isfinite, xs + ys)):
            self.ctx.reject("plan", f"{kind}: empty or non-finite points")
            return
        self.pubs[contract.CMD_PLAN].put(
            {
                "t": self.clock.now_ns(),
                "kind": kind,
                "x": xs,
                "y": ys,
                "speed": self.config.plan_speed,
            }
        )

    def _goal(self, msg: Any) -> None:
        self._points("goal", [msg.pose])
        log.info("ros2: goal (%.3f, %.3f) heading %.2f", *_xy(msg.pose), yaw(msg.pose.orientation))

    def _plan(self, msg: Any) -> None:
        self._points("plan", [ps.pose for ps in msg.poses])

    def _mode(self, msg: Any) -> None:
        if msg.data not in contract.MODES:
            self.ctx.reject("mode", f"control_mode {msg.data!r}; expected {contract.MODES}")
            return
        self.pubs[contract.CMD_MODE].put({"t": self.clock.now_ns(), "mode": msg.data})

    # ------------------------------------------------------------------ steps
    def tick(self, mono: float) -> float:
        while self.inbox:
            self._take(*self.inbox.popleft())
        now_ns = self.clock.now_ns()
        if mono >= self._next_diag:
            self._next_diag = mono + 1.0
            self._diagnostics(now_ns)
        if self.config.sim_time and mono >= self._next_clock:
            self._next_clock = mono + 1.0 / self.config.clock_hz
            self._publish("/clock", self.codec.clock(now_ns), now_ns)
        deadline = min(self._next_diag, mono + self.config.poll_s)
        if self.config.sim_time:
            deadline = min(deadline, self._next_clock)
        return deadline

    def close(self) -> None:
        try:
            if self.graph is not None:
                self.graph.close()
        finally:
            if self.bag is not None:
                self.bag.close()


def _xy(pose: Any) -> tuple[float, float]:
    return float(pose.position.x), float(pose.position.y)
