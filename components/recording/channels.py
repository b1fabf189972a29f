"""The channels of a recording and of the live bridge, defined once for both.

Every topic of the contract (:data:`components.contract.TOPICS`) is one channel named by its key
``ddr/<robot>/<topic>``, JSON-encoded, with a JSON Schema generated from the topic's schema in
:data:`components.contract.SCHEMAS` (:func:`topic_schema`), so Foxglove can plot every field.

The views (:data:`components.contract.VIEWS`) are derived from those messages
(:class:`Views`) in Foxglove's well-known schemas, so its 3D panel draws them without
configuration: ``view/truth_pose`` and ``view/estimate_pose`` (``foxglove.PoseInFrame`` of point
a), ``view/fiducial`` (the camera's fiducial as the bridge saw it: valid, not held
``vision/pose``), ``view/tf`` (``foxglove.FrameTransforms`` world -> ``<robot>/truth``,
``<robot>/estimated`` and ``<robot>/follow``, :data:`FOLLOW`), ``view/scene``
(``foxglove.SceneUpdate``: the reference, truth and estimate paths as line strips in their
:data:`PATH_STYLES`, the robot's body to scale and a label beside each robot frame),
``view/latency`` (``ddr.Latency``: ``gateway/sent`` ``t - t_capture`` per packet that carried a
command) and ``view/truth`` (``sim/truth`` thinned to 25 Hz for the panels that do not need its
200 Hz). The JSON Schemas of the Foxglove types follow the published Foxglove schemas
(``foxglove/schemas``, ``schemas/jsonschema``) for the fields used here.

Every schema is one that Foxglove's and Lichtblick's JSON Schema readers take whole: one
``type`` per field, enumerations as numbered ``const`` alternatives, every object with its
``properties``; a field that is nil on the bus is left out of the JSON view
(:func:`json_view`, undone by :func:`from_json_view`) rather than typed ``["array", "null"]``,
which those readers refuse, dropping the whole channel.

A view message's log time is the ``t`` of the message it came from; the truth's pose,
transforms and ``view/truth`` are thinned to 25 Hz (the emulator's 200 Hz truth stays whole on
its own channel). The paths are bounded (:class:`Views`): a point is added when the robot
moved ``path_step_m`` from the last one, and only the last ``path_points`` are kept (to the
millimetre), and a scene goes out at most once a second, so a long run neither grows memory
nor the scene messages without bound (our choice: 1000 points of 1 cm are two laps of the
thesis circle).
"""

from __future__ import annotations

import json
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from components import contract
from components.contract import Field
from components.core.robot import RobotParams

#: MCAP / Foxglove encodings of every channel.
MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"

#: The fixed frame of the views.
WORLD = "world"
#: ``<robot>/follow``: a frame on point a of the robot (the truth's, else the estimate's) that
#: keeps the world's orientation, for a viewer's camera to follow the robot without turning.
FOLLOW = "follow"

_JSON_KIND: dict[str, dict[str, Any]] = {
    "int": {"type": "integer"},
    "time": {"type": "integer", "minimum": 0, "description": "ns since the Unix epoch"},
    "float": {"type": "number"},
    "vec2": {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2},
    # nil on the bus; left out of the JSON view instead (json_view), since the viewers' JSON
    # Schema reader takes one type per field
    "vec2_or_nil": {
        "type": "array",
        "items": {"type": "number"},
        "minItems": 2,
        "maxItems": 2,
        "description": "left out when the bus message has nil here",
    },
    "bool": {"type": "boolean"},
    "str": {"type": "string"},
    "bytes2": {
        "type": "array",
        "items": {"type": "integer", "minimum": 0, "maximum": 255},
        "minItems": 2,
        "maxItems": 2,
    },
    "ints": {"type": "array", "items": {"type": "integer"}},
    "floats": {"type": "array", "items": {"type": "number"}},
    "strs": {"type": "array", "items": {"type": "string"}},
    "map": {"type": "object", "properties": {}},
}


def schema_name(topic: str) -> str:
    """``vision/pose`` -> ``ddr.VisionPose`` (the MCAP schema name and JSON Schema title)."""
    return "ddr." + "".join(w[:1].upper() + w[1:] for w in topic.replace("_", "/").split("/"))


def _field_schema(field: Field) -> dict[str, Any]:
    out = dict(_JSON_KIND[field.kind])
    if field.choices:
        out["enum"] = list(field.choices)
    return out


#: Per topic, the fields that may be nil on the bus (kind ``vec2_or_nil``).
_NILABLE: dict[str, tuple[str, ...]] = {
    topic: tuple(f.name for f in fields if f.kind == "vec2_or_nil")
    for topic, fields in contract.SCHEMAS.items()
}


def json_view(topic: str, msg: dict[str, Any]) -> dict[str, Any]:
    """A topic's bus message as its JSON channel carries it: a nil field is left out.

    Foxglove's and Lichtblick's JSON Schema reader takes exactly one ``type`` per field (a
    ``["array", "null"]`` list drops the whole channel), so the JSON view never holds a nil;
    :func:`from_json_view` restores the bus message.
    """
    names = _NILABLE.get(topic)
    if not names or all(msg.get(n) is not None for n in names):
        return msg
    return {k: v for k, v in msg.items() if not (v is None and k in names)}


def from_json_view(topic: str, msg: Any) -> Any:
    """The bus message of a decoded JSON view (:func:`json_view`): the nil fields put back.
    A recording written before nil fields were left out holds ``null`` and reads the same."""
    names = _NILABLE.get(topic)
    if names and isinstance(msg, dict):
        for n in names:
            msg.setdefault(n, None)
    return msg


def topic_schema(topic: str) -> dict[str, Any]:
    """The JSON Schema of one topic's JSON view (:func:`json_view`), generated from
    :data:`components.contract.SCHEMAS`: a field that may be nil is not required."""
    fields = contract.SCHEMAS[topic]
    return {
        "title": schema_name(topic),
        "description": contract.key("<robot>", topic) + " (components/contract.py SCHEMAS)",
        "type": "object",
        "properties": {f.name: _field_schema(f) for f in fields},
        "required": [f.name for f in fields if f.required and f.name not in _NILABLE[topic]],
    }


# ---------------------------------------------------------------- Foxglove well-known schemas


def _obj(title: str, **props: dict[str, Any]) -> dict[str, Any]:
    return {"title": title, "type": "object", "properties": props}


_NUM = {"type": "number"}
_STR = {"type": "string"}
_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
    },
}
_DURATION = {
    "type": "object",
    "title": "duration",
    "properties": {
        "sec": {"type": "integer"},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
    },
}
_VECTOR3 = _obj("foxglove.Vector3", x=_NUM, y=_NUM, z=_NUM)
_POINT3 = _obj("foxglove.Point3", x=_NUM, y=_NUM, z=_NUM)
_QUATERNION = _obj("foxglove.Quaternion", x=_NUM, y=_NUM, z=_NUM, w=_NUM)
_POSE = _obj("foxglove.Pose", position=_VECTOR3, orientation=_QUATERNION)
_COLOR = _obj("foxglove.Color", r=_NUM, g=_NUM, b=_NUM, a=_NUM)


def _array(items: dict[str, Any]) -> dict[str, Any]:
    return {"type": "array", "items": items}


def _consts(*names: str) -> dict[str, Any]:
    """An enumeration as the published Foxglove schemas write it (``oneOf`` of numbered
    ``const``), which the viewers show by name."""
    return {"oneOf": [{"title": n, "const": i} for i, n in enumerate(names)]}


_LINE = _obj(
    "foxglove.LinePrimitive",
    type=_consts("LINE_STRIP", "LINE_LOOP", "LINE_LIST"),
    pose=_POSE,
    thickness=_NUM,
    scale_invariant={"type": "boolean"},
    points=_array(_POINT3),
    color=_COLOR,
    colors=_array(_COLOR),
    indices=_array({"type": "integer", "minimum": 0}),
)
_CUBE = _obj("foxglove.CubePrimitive", pose=_POSE, size=_VECTOR3, color=_COLOR)
_SPHERE = _obj("foxglove.SpherePrimitive", pose=_POSE, size=_VECTOR3, color=_COLOR)
_CYLINDER = _obj(
    "foxglove.CylinderPrimitive",
    pose=_POSE,
    size=_VECTOR3,
    bottom_scale=_NUM,
    top_scale=_NUM,
    color=_COLOR,
)
_TEXT = _obj(
    "foxglove.TextPrimitive",
    pose=_POSE,
    billboard={"type": "boolean"},
    font_size=_NUM,
    scale_invariant={"type": "boolean"},
    color=_COLOR,
    text=_STR,
)
#: Primitives this project never draws (always empty lists).
_ANY_ARRAY = {"type": "array", "items": {"type": "object", "properties": {}}}
_ENTITY = _obj(
    "foxglove.SceneEntity",
    timestamp=_TIME,
    frame_id=_STR,
    id=_STR,
    lifetime=_DURATION,
    frame_locked={"type": "boolean"},
    metadata=_array(_obj("foxglove.KeyValuePair", key=_STR, value=_STR)),
    arrows=_ANY_ARRAY,
    cubes=_array(_CUBE),
    spheres=_array(_SPHERE),
    cylinders=_array(_CYLINDER),
    lines=_array(_LINE),
    triangles=_ANY_ARRAY,
    texts=_array(_TEXT),
    models=_ANY_ARRAY,
)
_DELETION = _obj(
    "foxglove.SceneEntityDeletion",
    timestamp=_TIME,
    type=_consts("MATCHING_ID", "ALL"),
    id=_STR,
)

FOXGLOVE_SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.PoseInFrame": _obj(
        "foxglove.PoseInFrame", timestamp=_TIME, frame_id=_STR, pose=_POSE
    ),
    "foxglove.FrameTransforms": _obj(
        "foxglove.FrameTransforms",
        transforms=_array(
            _obj(
                "foxglove.FrameTransform",
                timestamp=_TIME,
                parent_frame_id=_STR,
                child_frame_id=_STR,
                translation=_VECTOR3,
                rotation=_QUATERNION,
            )
        ),
    ),
    "foxglove.SceneUpdate": _obj(
        "foxglove.SceneUpdate", deletions=_array(_DELETION), entities=_array(_ENTITY)
    ),
    "ddr.Latency": {
        **_obj(
            "ddr.Latency",
            t={"type": "integer", "minimum": 0},
            seq={"type": "integer"},
            latency_ms=_NUM,
        ),
        "description": "gateway/sent t - t_capture of one packet that carried a command",
        "required": ["t", "seq", "latency_ms"],
    },
}

#: Schema name of each view.
VIEW_SCHEMA = {
    contract.VIEW_TRUTH_POSE: "foxglove.PoseInFrame",
    contract.VIEW_ESTIMATE_POSE: "foxglove.PoseInFrame",
    contract.VIEW_FIDUCIAL: "foxglove.PoseInFrame",
    contract.VIEW_TF: "foxglove.FrameTransforms",
    contract.VIEW_SCENE: "foxglove.SceneUpdate",
    contract.VIEW_LATENCY: "ddr.Latency",
    contract.VIEW_TRUTH: schema_name(contract.TRUTH),
}


def _view_schema(view: str) -> dict[str, Any]:
    if view == contract.VIEW_TRUTH:
        return topic_schema(contract.TRUTH)
    return FOXGLOVE_SCHEMAS[VIEW_SCHEMA[view]]


@dataclass(frozen=True)
class ChannelDef:
    """One channel: the topic (or view) after ``ddr/<robot>/``, its schema name and schema."""

    topic: str
    schema_name: str
    schema: dict[str, Any]

    @property
    def is_view(self) -> bool:
        return self.topic in VIEW_SCHEMA


def channel_defs() -> tuple[ChannelDef, ...]:
    """Every channel of a recording and of the live bridge: the topics, then the views."""
    topics = tuple(ChannelDef(t, schema_name(t), topic_schema(t)) for t in contract.TOPICS)
    views = tuple(ChannelDef(v, VIEW_SCHEMA[v], _view_schema(v)) for v in contract.VIEWS)
    return topics + views


_ENCODER = json.JSONEncoder(separators=(",", ":"), allow_nan=False)


def encode_json(msg: dict[str, Any]) -> bytes:
    """One message as compact JSON (the validated messages hold finite numbers only)."""
    return _ENCODER.encode(msg).encode()


# ---------------------------------------------------------------- the views


def _stamp(t_ns: int) -> dict[str, int]:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def _quat(theta: float) -> dict[str, float]:
    return {"x": 0.0, "y": 0.0, "z": math.sin(theta / 2), "w": math.cos(theta / 2)}


def _pose(x: float, y: float, theta: float) -> dict[str, Any]:
    return {"position": {"x": x, "y": y, "z": 0.0}, "orientation": _quat(theta)}


_IDENTITY = _pose(0.0, 0.0, 0.0)


@dataclass(frozen=True)
class PathStyle:
    """How one path is drawn (our choice): a colour, a width in pixels at any zoom, and a
    height above the ground that sets the drawing order in the top-down view. The reference is
    widest and lowest, the truth above it, the estimate thinnest and on top, so all three stay
    visible where they lie millimetres apart."""

    rgb: tuple[float, float, float]
    width_px: float
    z: float


PATH_STYLES = {
    "reference_path": PathStyle((0.15, 0.85, 0.25), 7.0, 0.000),  # green
    "path_truth": PathStyle((0.25, 0.5, 1.0), 4.0, 0.002),  # blue
    "path_estimate": PathStyle((1.0, 0.6, 0.0), 1.5, 0.004),  # orange
}

#: Colours of the body (r, g, b, a).
_CHASSIS = (0.75, 0.75, 0.75, 0.45)
_WHEEL = (0.5, 0.5, 0.5, 1.0)
_POINT_P = (1.0, 1.0, 1.0, 1.0)
_LABEL = (0.95, 0.95, 0.95, 1.0)

#: Parts of the body not in the thesis's table (m; our choice): chassis length and height,
#: wheel width, the marker of point p.
CHASSIS_LENGTH = 0.16
CHASSIS_HEIGHT = 0.05
WHEEL_WIDTH = 0.025
POINT_P_SIZE = 0.02
#: Labels: pixels, and where they sit beside their frame (m, in the robot's frame): the truth's
#: to the left of the robot, the estimate's to the right, so they never overlap.
LABEL_PX = 14.0
LABEL_OFFSET_M = 0.2


def _at(x: float, y: float, z: float) -> dict[str, Any]:
    return {"position": {"x": x, "y": y, "z": z}, "orientation": _quat(0.0)}


def _rgba(c: tuple[float, ...]) -> dict[str, float]:
    return dict(zip("rgba", c, strict=True))


def _entity(t_ns: int, frame: str, ident: str, **prims: list[dict[str, Any]]) -> dict[str, Any]:
    ent: dict[str, Any] = {
        "timestamp": _stamp(t_ns),
        "frame_id": frame,
        "id": ident,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": frame != WORLD,
        "metadata": [],
    }
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts"):
        ent[kind] = prims.get(kind, [])
    ent["models"] = []
    return ent


def body_primitives(robot: RobotParams) -> dict[str, list[dict[str, Any]]]:
    """The robot drawn to scale in its own frame (origin at point a, x forward): the two
    wheels of radius ``r`` at ``+-d/2`` (thesis table A.1), the chassis between them and a
    marker on point p, ``h`` ahead of a."""
    half = robot.d / 2
    chassis = {
        "pose": _at(0.0, 0.0, robot.r),
        "size": {"x": CHASSIS_LENGTH, "y": robot.d - WHEEL_WIDTH, "z": CHASSIS_HEIGHT},
        "color": _rgba(_CHASSIS),
    }
    # a cylinder's axis is its z: turned a quarter about x to lie along the axle
    axle = {"x": math.sin(math.pi / 4), "y": 0.0, "z": 0.0, "w": math.cos(math.pi / 4)}
    wheels = [
        {
            "pose": {"position": {"x": 0.0, "y": y, "z": robot.r}, "orientation": axle},
            "size": {"x": 2 * robot.r, "y": 2 * robot.r, "z": WHEEL_WIDTH},
            "bottom_scale": 1.0,
            "top_scale": 1.0,
            "color": _rgba(_WHEEL),
        }
        for y in (half, -half)
    ]
    point_p = {
        "pose": _at(robot.h, 0.0, robot.r),
        "size": dict.fromkeys("xyz", POINT_P_SIZE),
        "color": _rgba(_POINT_P),
    }
    return {"cubes": [chassis], "cylinders": wheels, "spheres": [point_p]}


def _label(text: str, side: float) -> dict[str, Any]:
    return {
        "pose": _at(0.0, side * LABEL_OFFSET_M, 0.1),
        "billboard": True,
        "font_size": LABEL_PX,
        "scale_invariant": True,
        "color": _rgba(_LABEL),
        "text": text,
    }


class _Path:
    """A bounded, decimated path: a point (to the millimetre) when it moved ``step`` from the
    last one."""

    def __init__(self, step: float, maxlen: int) -> None:
        self.step = step
        self.points: deque[tuple[float, float]] = deque(maxlen=maxlen)

    def add(self, x: float, y: float) -> bool:
        if self.points:
            lx, ly = self.points[-1]
            if math.hypot(x - lx, y - ly) < self.step:
                return False
        self.points.append((round(x, 3), round(y, 3)))
        return True

    def line(self, name: str) -> dict[str, Any]:
        style = PATH_STYLES[name]
        return {
            "type": 0,
            "pose": _IDENTITY,
            "thickness": style.width_px,
            "scale_invariant": True,
            "points": [{"x": x, "y": y, "z": style.z} for x, y in self.points],
            "color": _rgba((*style.rgb, 1.0)),
            "colors": [],
            "indices": [],
        }


#: The formation graph's edges (r, g, b, a) and width (px; our choice: thin and light, above
#: the paths).
_GRAPH = (0.9, 0.9, 0.9, 0.6)
_GRAPH_PX = 1.5


def graph_scene(
    t: int, points: Sequence[tuple[float, float]], edges: Sequence[tuple[int, int]]
) -> dict[str, Any]:
    """The formation graph as a ``foxglove.SceneUpdate``: one line list in the world frame,
    a segment between the points p of each edge's robots (an edge to a robot not seen yet is
    left out)."""
    pts = []
    for i, j in edges:
        (xi, yi), (xj, yj) = points[i], points[j]
        if all(math.isfinite(v) for v in (xi, yi, xj, yj)):
            pts += [{"x": xi, "y": yi, "z": 0.006}, {"x": xj, "y": yj, "z": 0.006}]
    line = {
        "type": 2,  # LINE_LIST
        "pose": _IDENTITY,
        "thickness": _GRAPH_PX,
        "scale_invariant": True,
        "points": pts,
        "color": _rgba(_GRAPH),
        "colors": [],
        "indices": [],
    }
    return {"deletions": [], "entities": [_entity(t, WORLD, "graph", lines=[line])]}


View = tuple[str, int, dict[str, Any]]


class Views:
    """The Foxglove views of one robot's stream (module doc): :meth:`feed` each message.

    Parameters
    ----------
    robot : str
        Robot id (names the frames ``<robot>/truth`` and ``<robot>/estimated``).
    scene_period_s : float
        At most one ``view/scene`` per this many seconds of message time.
    truth_period_s : float
        At most one truth pose, transform and ``view/truth`` per this many seconds (the
        emulator's 200 Hz truth is recorded whole on its own channel; 25 Hz is plenty to watch
        and keeps ``view/tf``, with the estimate's transforms at the camera's 30 Hz, under the
        viewers' 60 Hz high-frequency warning; our choice).
    path_step_m, path_points : float, int
        Decimation and bound of each path.
    body : RobotParams
        The geometry the body is drawn with (the thesis's robot by default).
    """

    def __init__(
        self,
        robot: str,
        scene_period_s: float = 1.0,
        truth_period_s: float = 0.04,
        path_step_m: float = 0.01,
        path_points: int = 1000,
        body: RobotParams | None = None,
    ) -> None:
        self.robot = robot
        self.scene_period_ns = int(scene_period_s * 1e9)
        self.truth_period_ns = int(truth_period_s * 1e9)
        self._next_truth = 0
        self.paths = {name: _Path(path_step_m, path_points) for name in PATH_STYLES}
        self._next_scene = 0
        self._changed = False
        self._body = body_primitives(body or RobotParams())
        self._frames: set[str] = set()
        self._tf: dict[str, dict[str, Any]] = {}

    def frame(self, which: str) -> str:
        return f"{self.robot}/{which}"

    def _transform(self, t: int, child: str, pose: dict[str, Any]) -> dict[str, Any]:
        return {
            "timestamp": _stamp(t),
            "parent_frame_id": WORLD,
            "child_frame_id": self.frame(child),
            "translation": pose["position"],
            "rotation": pose["orientation"],
        }

    def _pose_views(self, t: int, which: str, view: str, x: float, y: float, th: float) -> list:
        pose = _pose(x, y, th)
        if which not in self._frames:
            self._frames.add(which)
            self._changed = True  # the body and the label go on the new frame
        self._tf[which] = self._transform(t, which, pose)
        if which == "truth" or "truth" not in self._frames:
            # the follow frame: on the robot, turned with the world (not with the robot)
            self._tf[FOLLOW] = self._transform(t, FOLLOW, _pose(x, y, 0.0))
        # every frame's latest transform in each message: a viewer that seeks shows the last
        # message of the channel, which then places every frame
        return [
            (view, t, {"timestamp": _stamp(t), "frame_id": WORLD, "pose": pose}),
            (contract.VIEW_TF, t, {"transforms": list(self._tf.values())}),
        ]

    def feed(self, topic: str, msg: dict[str, Any]) -> list[View]:
        """The view messages ``(view, log_time_ns, message)`` that ``msg`` gives."""
        t = int(msg["t"])
        out: list[View] = []
        if topic == contract.TRUTH:
            if t >= self._next_truth:
                self._next_truth = t + self.truth_period_ns
                out += self._pose_views(
                    t, "truth", contract.VIEW_TRUTH_POSE, msg["x"], msg["y"], msg["theta"]
                )
                out.append((contract.VIEW_TRUTH, t, msg))
            self._changed |= self.paths["path_truth"].add(*msg["p"])
        elif topic == contract.ESTIMATE:
            a = msg["a"]
            out += self._pose_views(
                t, "estimated", contract.VIEW_ESTIMATE_POSE, a[0], a[1], msg["theta"]
            )
            self._changed |= self.paths["path_estimate"].add(*msg["p"])
        elif topic == contract.REFERENCE:
            self._changed |= self.paths["reference_path"].add(*msg["p_d"])
        elif topic == contract.POSE and msg["valid"] and not msg["held"]:
            seen = {
                "timestamp": _stamp(int(msg["t_capture"])),
                "frame_id": WORLD,
                "pose": _pose(msg["x"], msg["y"], msg["theta"]),
            }
            out.append((contract.VIEW_FIDUCIAL, t, seen))
        elif topic == contract.GATEWAY_SENT and msg["t_capture"] and not msg["stopped"]:
            lat = {"t": t, "seq": msg["seq"], "latency_ms": (t - msg["t_capture"]) / 1e6}
            out.append((contract.VIEW_LATENCY, t, lat))
        if self._changed and t >= self._next_scene:
            out.append((contract.VIEW_SCENE, t, self.scene(t)))
            self._changed = False
            self._next_scene = t + self.scene_period_ns
        return out

    def scene(self, t: int) -> dict[str, Any]:
        """The ``foxglove.SceneUpdate`` of the paths so far, the body on the truth's frame
        (the estimate's when there is no truth, as on the real robot) and a label beside each
        robot frame."""
        entities = [
            _entity(t, WORLD, name, lines=[path.line(name)])
            for name, path in self.paths.items()
            if path.points
        ]
        body_on = "truth" if "truth" in self._frames else "estimated"
        if body_on in self._frames:
            entities.append(_entity(t, self.frame(body_on), "robot", **self._body))
        for which, side in (("truth", 1.0), ("estimated", -1.0)):
            if which in self._frames:
                label = _label(self.frame(which), side)
                entities.append(_entity(t, self.frame(which), f"label_{which}", texts=[label]))
        return {"deletions": [], "entities": entities}
