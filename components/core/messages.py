"""Bus message checks (DESIGN.md section 3): MessagePack maps, validated on both sides.

The schemas themselves (:class:`Field`, :data:`SCHEMAS`) are the contract's
(:mod:`components.contract`); they are re-exported here.

Every message on the bus is a MessagePack map with string keys. ``encode`` checks a message
before it leaves a process and ``decode`` checks it on arrival; a message that fails either
raises :class:`MessageError`, whose ``reason`` is a short, countable tag. A bad message is
never turned into a default value: it is rejected as a whole.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import msgpack

from components.contract import SAME_LENGTH, SCHEMAS, Field
from components.core.checks import number_fault

__all__ = [
    "MAX_ABS",
    "MAX_PAYLOAD",
    "SCHEMAS",
    "Field",
    "MessageError",
    "SharedPayload",
    "decode",
    "encode",
    "encode_shared",
    "validate",
]

#: Largest payload accepted on any key, in bytes (a truth snapshot is about 400 B).
MAX_PAYLOAD = 16 * 1024

#: Bound on any length in metres and any speed in m/s or rad/s on the bus: far beyond a
#: table-top robot, small enough that an absurd value is caught before it reaches the motors.
MAX_ABS = 1.0e6


class MessageError(ValueError):
    """A message that does not match its topic's schema.

    Parameters
    ----------
    reason : str
        Short tag for counters (``"msgpack"``, ``"missing"``, ``"type"``, ``"nan"``, ...).
    detail : str
        What was wrong, naming the field and the value.
    """

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


#: What a rejected number field's detail says, by reason.
_NUMBER_FAULTS = {
    "type": "must be a number, got",
    "nan": "is not finite:",
    "range": "out of range:",
}


def _finite(topic: str, name: str, value: Any) -> float:
    fault = number_fault(value, MAX_ABS)
    if fault is not None:
        raise MessageError(fault, f"{topic}.{name} {_NUMBER_FAULTS[fault]} {value!r}")
    return float(value)


def _vec2(topic: str, name: str, value: Any) -> list[float]:
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise MessageError("type", f"{topic}.{name} must be a list of 2 numbers, got {value!r}")
    return [_finite(topic, f"{name}[{i}]", v) for i, v in enumerate(value)]


def _int(topic: str, name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise MessageError("type", f"{topic}.{name} must be an integer, got {value!r}")
    return value


def _check(topic: str, field: Field, value: Any) -> Any:
    name, kind = field.name, field.kind
    if kind == "int":
        return _int(topic, name, value)
    if kind == "time":
        if _int(topic, name, value) < 0:
            raise MessageError("range", f"{topic}.{name} must be >= 0, got {value!r}")
        return value
    if kind == "float":
        return _finite(topic, name, value)
    if kind == "vec2":
        return _vec2(topic, name, value)
    if kind == "vec2_or_nil":
        return None if value is None else _vec2(topic, name, value)
    if kind == "bool":
        if not isinstance(value, bool):
            raise MessageError("type", f"{topic}.{name} must be a bool, got {value!r}")
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise MessageError("type", f"{topic}.{name} must be a string, got {value!r}")
        if field.choices and value not in field.choices:
            raise MessageError(
                "range", f"{topic}.{name} must be one of {field.choices}, got {value!r}"
            )
        return value
    if kind == "bytes2":
        if not isinstance(value, list | tuple) or len(value) != 2:
            raise MessageError("type", f"{topic}.{name} must be 2 integers, got {value!r}")
        for i, b in enumerate(value):
            if _int(topic, f"{name}[{i}]", b) not in range(256):
                raise MessageError("range", f"{topic}.{name}[{i}] must be 0..255, got {b!r}")
        return list(value)
    if kind == "ints":
        if not isinstance(value, list | tuple):
            raise MessageError("type", f"{topic}.{name} must be a list of integers, got {value!r}")
        return [_int(topic, f"{name}[{i}]", v) for i, v in enumerate(value)]
    if kind == "floats":
        if not isinstance(value, list | tuple):
            raise MessageError("type", f"{topic}.{name} must be a list of numbers, got {value!r}")
        return [_finite(topic, f"{name}[{i}]", v) for i, v in enumerate(value)]
    if kind == "strs":
        if not isinstance(value, list | tuple) or not all(isinstance(v, str) for v in value):
            raise MessageError("type", f"{topic}.{name} must be a list of strings, got {value!r}")
        return list(value)
    raise AssertionError(f"unknown field kind {kind!r}")  # a schema bug, not bad input


def _fast_list(v: Any, item: type) -> bool:
    """``v`` is a list whose items are all exactly of type ``item`` (ints, strings)."""
    if type(v) is not list:
        return False
    for x in v:  # noqa: SIM110 - a loop: faster than all() over a generator
        if type(x) is not item:
            return False
    return True


def _fast_floats(v: Any) -> bool:
    if type(v) is not list:
        return False
    for x in v:  # noqa: SIM110 - a loop: faster than all(); a NaN fails both comparisons
        if type(x) is not float or not -MAX_ABS <= x <= MAX_ABS:
            return False
    return True


_VEC2 = (
    "type(v) is list and len(v) == 2 and type(v[0]) is float and type(v[1]) is float "
    "and -MAX_ABS <= v[0] <= MAX_ABS and -MAX_ABS <= v[1] <= MAX_ABS"
)
_BYTES2 = (
    "type(v) is list and len(v) == 2 and type(v[0]) is int and type(v[1]) is int "
    "and 0 <= v[0] <= 255 and 0 <= v[1] <= 255"
)
#: Per field kind: a Python expression in ``v``, true if ``v`` is certainly valid and
#: :func:`_check` would return it unchanged (floats as float, vectors as a list of floats).
_FAST_EXPR = {
    "float": "type(v) is float and -MAX_ABS <= v <= MAX_ABS",  # NaN fails, +-inf too
    "int": "type(v) is int",
    "time": "type(v) is int and v >= 0",
    "bool": "type(v) is bool",
    "str": "type(v) is str",
    "vec2": _VEC2,
    "vec2_or_nil": f"v is None or ({_VEC2})",
    "bytes2": _BYTES2,
    "ints": "_fast_list(v, int)",
    "floats": "_fast_floats(v)",
    "strs": "_fast_list(v, str)",
}


def _fast_check(topic: str, schema: tuple[Field, ...]) -> Callable[[dict[str, Any]], bool]:
    """One function for the whole of ``topic``'s schema, true if a map certainly passes
    :func:`validate` unchanged: the common case, checked in one call without building error
    messages (one generated function per message type rather than a call per field, as
    :func:`collections.namedtuple` builds its classes; this project's choice, measured by
    ``bench/bench_simclock.py``). Anything else goes field by field through :func:`_check`."""
    lines = ["def fast(m):"]
    for i, field in enumerate(schema):
        expr = _FAST_EXPR[field.kind]
        if field.choices:
            expr += f" and v in _CHOICES[{i}]"
        if field.required:  # a missing field is _MISSING, which no expression accepts
            lines += [f"    v = m.get({field.name!r}, _MISSING)", f"    if not ({expr}):"]
        else:
            lines += [
                f"    v = m.get({field.name!r}, _MISSING)",
                f"    if v is not _MISSING and not ({expr}):",
            ]
        lines.append("        return False")
    same = SAME_LENGTH.get(topic)
    if same:
        lines += [
            f"    if not ({' == '.join(f'len(m[{n!r}])' for n in same)}):",
            "        return False",
        ]
    lines.append("    return True")
    scope: dict[str, Any] = {
        "MAX_ABS": MAX_ABS,
        "_MISSING": _MISSING,
        "_CHOICES": [f.choices for f in schema],
        "_fast_list": _fast_list,
        "_fast_floats": _fast_floats,
    }
    exec(compile("\n".join(lines), f"<validate {topic}>", "exec"), scope)
    return scope["fast"]


_MISSING = object()
#: Per topic: its schema and its generated whole-message check.
_FAST = {topic: (schema, _fast_check(topic, schema)) for topic, schema in SCHEMAS.items()}


#: Field kinds whose checked values are lists (of plain numbers).
_LIST_KINDS = frozenset({"vec2", "vec2_or_nil", "bytes2", "ints", "floats"})
#: Per topic: its fields' names, and those whose checked values are lists.
_SHAPE = {
    topic: (
        frozenset(f.name for f in schema),
        tuple(f.name for f in schema if f.kind in _LIST_KINDS),
    )
    for topic, schema in SCHEMAS.items()
}


def validate(topic: str, msg: Any) -> dict[str, Any]:
    """Check ``msg`` against the schema of ``topic``; return it with vectors as lists.

    Fields beyond the schema are kept (forward compatible); missing required fields, wrong
    types, non-finite or out-of-range numbers raise :class:`MessageError`.
    """
    try:
        schema, fast = _FAST[topic]
    except KeyError:
        raise MessageError("topic", f"no schema for topic {topic!r}") from None
    if type(msg) is dict and fast(msg):
        return dict(msg)
    if not isinstance(msg, dict):
        raise MessageError("type", f"{topic} message must be a map, got {type(msg).__name__}")
    out = dict(msg)
    for field in schema:
        name = field.name
        if name not in msg:
            if field.required:
                raise MessageError("missing", f"{topic}.{name} is missing")
            continue
        out[name] = _check(topic, field, msg[name])
    same = SAME_LENGTH.get(topic)
    if same and len({len(out[n]) for n in same}) > 1:
        lengths = ", ".join(f"{n} {len(out[n])}" for n in same)
        names = ", ".join(same)
        raise MessageError("shape", f"{topic}: {names} must have one length, got {lengths}")
    return out


def encode(topic: str, msg: dict[str, Any]) -> bytes:
    """Validate ``msg`` and pack it as a MessagePack map."""
    entry = _FAST.get(topic)
    if entry is not None and type(msg) is dict and entry[1](msg):
        return msgpack.packb(msg, use_bin_type=True)  # valid as it is: no checked copy
    return msgpack.packb(validate(topic, msg), use_bin_type=True)


#: Value types that MessagePack gives back as the same type and value (floats as doubles,
#: bit for bit): a map of these, or of flat lists of these, with string keys, unpacks to an
#: equal map.
_PLAIN = frozenset({int, float, str, bool, bytes, type(None)})


def encode_shared(topic: str, msg: dict[str, Any]) -> bytes:
    """:func:`encode`, for receivers in this process: when ``msg`` is valid as it is and
    plain (string keys, values of :data:`_PLAIN` types or flat lists of them), the payload
    is a :class:`SharedPayload` that already holds its decoded map, a copy of ``msg`` with
    its own lists, which is exactly what unpacking and validating the bytes would give; so
    :func:`decode` of it does neither. Anything else is :func:`encode`'s plain bytes.

    The simulated bus's publishers use it (:class:`components.simbus.MemoryTransport`):
    each message was unpacked and checked again by its first receiver, about a third of a
    message's cost on that bus (this project's choice, measured by
    ``bench/bench_against.py``)."""
    entry = _FAST.get(topic)
    if entry is None or type(msg) is not dict or not entry[1](msg):
        return msgpack.packb(validate(topic, msg), use_bin_type=True)
    payload = msgpack.packb(msg, use_bin_type=True)
    if len(payload) > MAX_PAYLOAD:
        return payload  # its receivers reject it, as they would the bytes
    names, lists = _SHAPE[topic]
    copy = dict(msg)
    for k in msg.keys() - names:  # fields beyond the schema, which the check did not see
        v = msg[k]
        if type(k) is not str or not (
            type(v) in _PLAIN or (type(v) is list and set(map(type, v)) <= _PLAIN)
        ):
            return payload
        if type(v) is list:
            copy[k] = v[:]
    for k in lists:  # the receivers' own lists: the publisher may reuse its own
        v = copy.get(k)
        if v is not None:
            copy[k] = v[:]
    shared = SharedPayload(payload)
    shared.decoded = (topic, copy)
    return shared


class SharedPayload(bytes):
    """A payload that several receivers decode: the first :func:`decode` of it for a topic
    unpacks and validates it, the others get a copy of that result (a new map, whose vectors
    are the first one's lists: no receiver changes a message in place). A payload that fails
    is not kept, so that each receiver rejects it and counts it.

    The simulated bus hands one to every subscriber of a sample
    (:meth:`components.simbus.MemoryBus.put`): each one's decoding was a fifth of a run's
    CPU (this project's choice, measured by ``bench/bench_simclock.py``); its publishers
    make one that already holds its map (:func:`encode_shared`), so none unpacks it."""

    def __init__(self, data: bytes) -> None:
        self.decoded: tuple[str, dict[str, Any]] | None = None  # (topic, its checked map)


def decode(topic: str, payload: bytes) -> dict[str, Any]:
    """Unpack and validate one payload received on ``topic``."""
    if type(payload) is SharedPayload:
        done = payload.decoded
        if done is None or done[0] != topic:
            done = payload.decoded = (topic, _decode(topic, payload))
        return dict(done[1])
    return _decode(topic, payload)


def _decode(topic: str, payload: bytes) -> dict[str, Any]:
    if len(payload) > MAX_PAYLOAD:
        raise MessageError("size", f"{topic} payload of {len(payload)} B exceeds {MAX_PAYLOAD} B")
    try:
        msg = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except (
        ValueError,
        TypeError,
        msgpack.ExtraData,
        msgpack.FormatError,
        msgpack.StackError,
    ) as exc:
        raise MessageError("msgpack", f"{topic}: {type(exc).__name__}: {exc}") from None
    if isinstance(msg, dict):
        for k in msg:  # a loop: faster than all() over a generator
            if type(k) is not str:
                raise MessageError("type", f"{topic} message keys must be strings")
    return validate(topic, msg)
