"""Bus message schemas: valid messages round-trip, every kind of bad one is rejected by reason."""

from __future__ import annotations

import math

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from components.core import messages as m

GOOD = {
    "vision/pose": dict(
        seq=3, t_capture=1, t=2, x=0.1, y=-0.2, theta=7.0, n_fiducials=1, valid=True, held=False
    ),
    "estimate": dict(
        seq=3,
        t_capture=1,
        t=2,
        a=[0.1, 0.2],
        theta=0.3,
        a_dot=[0.0, 0.1],
        theta_dot=0.0,
        p=[0.2, 0.2],
        p_dot=[0.0, 0.1],
        method="kf",
    ),
    "reference": dict(
        t=5, p_d=[0.7, 0.0], p_d_dot=[0.0, 0.07], p_d_ddot=[-0.007, 0.0], trajectory="circle"
    ),
    "cmd/wheels": dict(
        seq=1,
        t_capture=1,
        t=2,
        kind="voltage",
        right=3.0,
        left=-2.5,
        law="cta",
        e1=[0.01, 0.0],
        e2=[0.0, 0.0],
    ),
    "gateway/sent": dict(seq=1, t_capture=1, t=3, bytes=[64, 191], saturated=True, stopped=False),
    "sim/truth": dict(
        t=9,
        x=0.0,
        y=0.0,
        theta=0.0,
        p=[0.1, 0.0],
        wheel_speed=[1.0, 1.0],
        current=[0.2, 0.2],
        voltage=[3.0, 3.0],
        encoder=[-5, 12],
        md25=[128] * 17,
    ),
}


@pytest.mark.parametrize("topic", sorted(GOOD))
def test_valid_message_round_trips(topic):
    assert m.decode(topic, m.encode(topic, GOOD[topic])) == GOOD[topic]


@pytest.mark.parametrize(
    ("topic", "field", "value", "reason"),
    [
        ("cmd/wheels", "right", math.nan, "nan"),
        ("cmd/wheels", "left", math.inf, "nan"),
        ("cmd/wheels", "right", "1.0", "type"),
        ("cmd/wheels", "right", True, "type"),
        ("cmd/wheels", "kind", "torque", "range"),
        ("cmd/wheels", "e1", [0.0], "type"),
        ("cmd/wheels", "t", -1, "range"),
        ("cmd/wheels", "right", 1e9, "range"),
        ("gateway/sent", "bytes", [128, 256], "range"),
        ("vision/pose", "valid", 1, "type"),
        ("estimate", "p", [0.0, math.nan], "nan"),
    ],
)
def test_bad_field_is_rejected_with_its_reason(topic, field, value, reason):
    msg = dict(GOOD[topic], **{field: value})
    payload = msgpack.packb(msg)
    with pytest.raises(m.MessageError) as err:
        m.decode(topic, payload)
    assert err.value.reason == reason
    assert field in err.value.detail
    with pytest.raises(m.MessageError):
        m.encode(topic, msg)


def test_missing_field_is_named():
    msg = dict(GOOD["cmd/wheels"])
    del msg["left"]
    with pytest.raises(m.MessageError, match=r"cmd/wheels\.left is missing"):
        m.decode("cmd/wheels", msgpack.packb(msg))


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (b"", "msgpack"),
        (b"\xc1", "msgpack"),
        (msgpack.packb([1, 2]), "type"),
        (msgpack.packb({1: 2}), "msgpack"),
        (msgpack.packb(GOOD["estimate"]) + b"\x00", "msgpack"),
        (b"\x00" * (m.MAX_PAYLOAD + 1), "size"),
    ],
)
def test_malformed_payload_is_rejected(payload, reason):
    with pytest.raises(m.MessageError) as err:
        m.decode("estimate", payload)
    assert err.value.reason == reason


def test_unknown_topic_is_rejected():
    with pytest.raises(m.MessageError) as err:
        m.decode("cmd/teleport", msgpack.packb({}))
    assert err.value.reason == "topic"


@settings(max_examples=500, derandomize=True, deadline=None)
@given(topic=st.sampled_from(sorted(GOOD)), payload=st.binary(max_size=300))
def test_any_bytes_decode_or_raise_message_error(topic, payload):
    try:
        msg = m.decode(topic, payload)
    except m.MessageError:
        return
    assert m.validate(topic, msg) == msg


json_like = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**63), 2**64 - 1)
    | st.floats()
    | st.text(max_size=5),
    lambda kids: (
        st.lists(kids, max_size=3) | st.dictionaries(st.text(max_size=5), kids, max_size=3)
    ),
    max_leaves=8,
)


@settings(max_examples=500, derandomize=True, deadline=None)
@given(topic=st.sampled_from(sorted(GOOD)), field=st.text(max_size=12), value=json_like)
def test_any_field_mutation_is_valid_or_rejected(topic, field, value):
    name = field if field else next(iter(GOOD[topic]))
    msg = dict(GOOD[topic], **{name: value})
    try:
        out = m.decode(topic, msgpack.packb(msg))
    except m.MessageError:
        return
    # Accepted: every schema field is still finite and well-typed.
    for f in m.SCHEMAS[topic]:
        if f.kind in ("float", "vec2") and f.name in out:
            vals = out[f.name] if isinstance(out[f.name], list) else [out[f.name]]
            assert all(math.isfinite(v) for v in vals)


def _validate_slow(topic, msg):
    """The reference: every field through the full check (validate skips it when certain)."""
    out = dict(msg)
    for f in m.SCHEMAS[topic]:
        if f.name in msg:
            out[f.name] = m._check(topic, f, msg[f.name])
        elif f.required:
            raise m.MessageError("missing", f.name)
    return out


@settings(max_examples=500, derandomize=True, deadline=None)
@given(topic=st.sampled_from(sorted(GOOD)), field=st.text(max_size=12), value=json_like)
def test_validate_fast_path_equals_the_full_check(topic, field, value):
    name = field if field else next(iter(GOOD[topic]))
    for msg in (dict(GOOD[topic], **{name: value}), GOOD[topic]):
        out, ref = _both_checks(topic, msg)
        if out is not None:
            assert [type(v) for v in out.values()] == [type(v) for v in ref.values()]


def _both_checks(topic: str, msg: dict) -> tuple[dict | None, dict | None]:
    """The fast check's and the full check's results, held equal: the same output, or the
    same rejection reason (then ``(None, None)``)."""
    try:
        ref = _validate_slow(topic, msg)
    except m.MessageError as exc:
        with pytest.raises(m.MessageError) as got:
            m.validate(topic, msg)
        assert got.value.reason == exc.reason
        return None, None
    out = m.validate(topic, msg)
    assert out == ref
    return out, ref


def test_validate_converts_ints_and_tuples_like_the_full_check():
    msg = dict(GOOD["estimate"], theta=1, a=(1, 2.0), p_dot=[0, 0])
    out = m.validate("estimate", msg)
    assert out["theta"] == 1.0 and type(out["theta"]) is float
    assert out["a"] == [1.0, 2.0] and out["p_dot"] == [0.0, 0.0]
    assert all(type(v) is float for v in out["a"] + out["p_dot"])


@pytest.mark.parametrize(
    "xs",
    [[0.0, 1.5, -2.25], [], [1, 2.0], [0.5, math.nan], [math.inf], [2e6], [True], (0.1, 0.2)],
)
@pytest.mark.parametrize("topic", ["reference/path", "cmd/plan"])
def test_lists_of_numbers_take_the_same_path_as_the_full_check(topic, xs):
    msg = {"t": 5, "x": xs, "y": [0.0] * len(xs), "trajectory": "plan", "kind": "plan"}
    msg["speed"] = 0.1
    out, _ = _both_checks(topic, msg)
    if out is not None:
        assert all(type(v) is float for v in out["x"])
