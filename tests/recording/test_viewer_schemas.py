"""Every JSON Schema that the recorder writes and ``ddr-foxglove`` advertises is one that
Foxglove's and Lichtblick's JSON Schema readers take whole, and no recorded message holds a nil.

The readers (``parseJsonSchema`` in foxglove/studio and lichtblick-suite/lichtblick) turn a
schema into message definitions field by field and drop the whole channel at the first field
they cannot map: a ``type`` that is not one of boolean, string, number, integer, object or array
(a list such as ``["array", "null"]``, or ``"null"``), an array without one typed ``items``
schema or of arrays, a ``oneOf`` other than numbered constants, a ``contentEncoding`` other than
base64, an object without ``properties`` (the older reader iterates them unguarded). Keywords
they do not read (``$ref``, ``anyOf``, ``allOf``, ``additionalProperties``, ...) would describe a
structure the viewer never sees, so only the ones listed in :data:`KEYWORDS` are allowed.
"""

from __future__ import annotations

import json
import time
from typing import Any

import pytest
from mcap.reader import make_reader
from support import record_sim_run
from websockets.sync.client import connect

from components import contract
from components.recording import live
from components.recording.channels import channel_defs, from_json_view, json_view
from components.recording.mcap_file import iter_mcap

#: JSON Schema keywords the viewers read, or that only annotate or validate a value the reader
#: maps anyway.
KEYWORDS = frozenset(
    {
        "$schema",
        "title",
        "description",
        "type",
        "properties",
        "required",
        "items",
        "minimum",
        "maximum",
        "exclusiveMinimum",
        "exclusiveMaximum",
        "minItems",
        "maxItems",
        "enum",
        "oneOf",
        "contentEncoding",
    }
)
SCALARS = frozenset({"boolean", "string", "number", "integer"})


def viewer_problems(schema: Any, path: str = "") -> list[str]:
    """What a Foxglove or Lichtblick JSON Schema reader refuses in ``schema``, an object
    schema; each problem names its field path. Empty when the viewers take it whole."""
    where = path or "<root>"
    if not isinstance(schema, dict):
        return [f"{where}: not a schema object"]
    problems = [
        f"{where}: keyword {k!r} is not read by the viewers" for k in schema.keys() - KEYWORDS
    ]
    if schema.get("type") != "object":
        return [*problems, f"{where}: type must be 'object', got {schema.get('type')!r}"]
    props = schema.get("properties")
    if not isinstance(props, dict):
        return [*problems, f"{where}: an object needs 'properties'"]
    for name, field in props.items():
        problems += _field_problems(field, f"{path}.{name}" if path else name)
    return problems


def _field_problems(field: Any, path: str) -> list[str]:
    if not isinstance(field, dict):
        return [f"{path}: not a schema object"]
    problems = [
        f"{path}: keyword {k!r} is not read by the viewers" for k in field.keys() - KEYWORDS
    ]
    if "oneOf" in field:
        alts = field["oneOf"]
        ok = isinstance(alts, list) and all(
            isinstance(a, dict)
            and type(a.get("const")) in (int, float)
            and isinstance(a.get("title"), str)
            for a in alts
        )
        return problems + ([] if ok else [f"{path}: oneOf must list titled numeric consts"])
    kind = field.get("type")
    if isinstance(kind, list):
        return [*problems, f"{path}: a list of types {kind!r} (one type per field)"]
    if kind == "object":
        return [p for p in viewer_problems(field, path) if p not in problems] + problems
    if kind == "array":
        items = field.get("items")
        if not isinstance(items, dict):
            return [*problems, f"{path}: an array needs one 'items' schema"]
        item_kind = items.get("type")
        if item_kind == "object":
            return problems + viewer_problems(items, f"{path}[]")
        if not isinstance(item_kind, str) or item_kind not in SCALARS:
            return [*problems, f"{path}[]: unsupported item type {item_kind!r}"]
        extra = items.keys() - KEYWORDS
        problems += [f"{path}[]: keyword {k!r} is not read by the viewers" for k in extra]
        if "contentEncoding" in items:
            problems.append(f"{path}[]: contentEncoding on array items")
        return problems
    if not isinstance(kind, str) or kind not in SCALARS:
        return [*problems, f"{path}: unsupported type {kind!r}"]
    if field.get("contentEncoding") not in (None, "base64"):
        problems.append(f"{path}: contentEncoding {field['contentEncoding']!r}")
    return problems


# ---------------------------------------------------------------- the checker itself


def test_checker_refuses_a_type_list_and_the_other_constructs():
    def obj(**props):
        return {"type": "object", "properties": props}

    vec = {"type": "array", "items": {"type": "number"}}
    assert viewer_problems(obj(e1=vec, n={"type": "integer", "minimum": 0})) == []
    assert viewer_problems(obj(e2={**vec, "type": ["array", "null"]})) == [
        "e2: a list of types ['array', 'null'] (one type per field)"
    ]
    assert viewer_problems(obj(x={"type": "null"})) == ["x: unsupported type 'null'"]
    assert viewer_problems(obj(a={"type": "array"})) == ["a: an array needs one 'items' schema"]
    assert viewer_problems(obj(a={"type": "array", "items": vec})) == [
        "a[]: unsupported item type 'array'"
    ]
    assert viewer_problems(obj(a={"anyOf": [vec, {"type": "null"}]})) == [
        "a: keyword 'anyOf' is not read by the viewers",
        "a: unsupported type None",
    ]
    assert viewer_problems(obj(k={"oneOf": [{"title": "A", "const": "a"}]})) == [
        "k: oneOf must list titled numeric consts"
    ]
    assert viewer_problems(obj(o=obj(deep={"$ref": "#/x"}))) == [
        "o.deep: keyword '$ref' is not read by the viewers",
        "o.deep: unsupported type None",
    ]
    assert viewer_problems(obj(m={"type": "object"})) == ["m: an object needs 'properties'"]
    assert viewer_problems(obj(s={"type": "string", "contentEncoding": "hex"})) == [
        "s: contentEncoding 'hex'"
    ]
    assert viewer_problems({"type": ["object"], "properties": {}}) == [
        "<root>: type must be 'object', got ['object']"
    ]


# ---------------------------------------------------------------- what is published


def test_every_channel_definition_is_read_whole_by_the_viewers():
    for cd in channel_defs():
        assert viewer_problems(cd.schema) == [], cd.topic


@pytest.fixture(scope="module")
def published(tmp_path_factory):
    """A 3 s simulated run into the recorder and the live bridge at once: the schemas as the
    recording holds them (read with the ``mcap`` library), as the bridge advertises them over
    the WebSocket, and the recorded messages."""
    tmp = tmp_path_factory.mktemp("viewer")
    bridge = live.FoxgloveBridge("ddr1", port=0)
    try:
        with connect(bridge.url, subprotocols=["foxglove.sdk.v1"], open_timeout=10) as ws:
            advertised: dict[str, dict] = {}
            want = len(contract.TOPICS) + len(contract.VIEWS)
            deadline = time.monotonic() + 10
            while len(advertised) < want and time.monotonic() < deadline:
                msg = json.loads(ws.recv(timeout=10))
                if msg["op"] == "advertise":
                    advertised.update({c["topic"]: c for c in msg["channels"]})
            record_sim_run(tmp / "run.mcap", 3.0, bridge)
    finally:
        bridge.close()
    with open(tmp / "run.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        recorded = {
            ch.topic: json.loads(summary.schemas[ch.schema_id].data)
            for ch in summary.channels.values()
        }
        messages = [(ch.topic, json.loads(m.data)) for _, ch, m in reader.iter_messages()]
    return recorded, advertised, messages, tmp / "run.mcap"


def test_recorded_and_served_schemas_are_read_whole_by_the_viewers(published):
    recorded, advertised, _, _ = published
    assert len(recorded) == len(advertised) == len(contract.TOPICS) + len(contract.VIEWS)
    for topic, schema in recorded.items():
        assert viewer_problems(schema) == [], topic
    for topic, ch in advertised.items():
        assert (ch["encoding"], ch["schemaEncoding"]) == ("json", "jsonschema")
        assert viewer_problems(json.loads(ch["schema"])) == [], topic
        assert json.loads(ch["schema"]) == recorded[topic], topic


def _nils(value: Any, path: str) -> list[str]:
    if value is None:
        return [path]
    if isinstance(value, dict):
        return [n for k, v in value.items() for n in _nils(v, f"{path}.{k}")]
    if isinstance(value, list):
        return [n for i, v in enumerate(value) for n in _nils(v, f"{path}[{i}]")]
    return []


def test_no_recorded_message_holds_a_nil_and_the_bus_message_comes_back(published):
    _, _, messages, path = published
    wheels = contract.key("ddr1", contract.CMD_WHEELS)
    nils = [n for topic, msg in messages for n in _nils(msg, topic)]
    assert nils == []
    cmds = [msg for topic, msg in messages if topic == wheels]
    # STA is relative degree 1: e1 in every command that is not a stop, e2 never
    assert len(cmds) > 60 and all("e2" not in m for m in cmds)
    assert all(("e1" in m) == (not m.get("stopped")) for m in cmds)
    assert sum("e1" in m for m in cmds) > 60
    back = [msg for _, topic, msg in iter_mcap(path) if topic == contract.CMD_WHEELS]
    assert len(back) == len(cmds) and all(m["e2"] is None for m in back)
    assert all(json_view(contract.CMD_WHEELS, m) == c for m, c in zip(back, cmds, strict=True))


def test_json_view_leaves_out_nil_only():
    stop = {"seq": 1, "t": 5, "e1": None, "e2": None, "right": 0.0}
    view = json_view(contract.CMD_WHEELS, stop)
    assert view == {"seq": 1, "t": 5, "right": 0.0} and stop["e1"] is None
    assert from_json_view(contract.CMD_WHEELS, dict(view)) == stop
    moving = {"seq": 2, "t": 6, "e1": [0.1, -0.2], "e2": None}
    assert json_view(contract.CMD_WHEELS, moving) == {"seq": 2, "t": 6, "e1": [0.1, -0.2]}
    assert json_view(contract.ESTIMATE, {"p": [1.0, 2.0]}) == {"p": [1.0, 2.0]}
