"""TUIO as the real camera host sends it.

Bundles are built with python-osc the way the reference TuioServer (TUIO11_CPP, used by
reacTIVision) writes them: one immediate bundle per profile, ``[source] alive set* fseq``,
``fseq -1`` on an empty frame, velocities computed as a difference over the frame time (NaN
or inf when two frames share a time). The reference TuioClient handles each message by its
address, so bundles of other senders that mix profiles, or carry no ``source``, are accepted.
"""

from __future__ import annotations

import math

import pytest
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder

from components.bus import Node
from components.clock import SimClock
from components.contract import POSE
from components.core.wire import TuioObject, WireError, parse_tuio, parse_tuio_osc
from components.restart import RestartPolicy
from components.runtime import SimRuntime, Spec
from components.simbus import MemoryBus, SimNetwork
from components.vision_bridge.config import BridgeConfig
from components.vision_bridge.logic import BridgeLogic, FrameError
from components.vision_bridge.main import VisionBridge

SOURCE = "REACTIVISION@127.0.0.1"
NAN, INF = math.nan, math.inf
# The world pose (0.5 m, -0.2 m, 0.3 rad) with the bridge's defaults (see test_bridge.py).
X, Y, A = 468.0 / 640, 285.0 / 480, 2 * math.pi - 0.3


def _msg(address: str, *args: tuple[object, str]):
    b = OscMessageBuilder(address=address)
    for value, tag in args:
        b.add_arg(value, tag)
    return b.build()


def _obj_messages(source, sets, fseq, alive=None):
    """TuioServer's startObjectBundle / addObjectMessage / sendObjectBundle, in order."""
    alive = [s[0] for s in sets] if alive is None else alive
    out = []
    if source is not None:
        out.append(_msg("/tuio/2Dobj", ("source", "s"), (source, "s")))
    out.append(_msg("/tuio/2Dobj", ("alive", "s"), *((s, "i") for s in alive)))
    for sid, cid, *floats in sets:
        out.append(
            _msg("/tuio/2Dobj", ("set", "s"), (sid, "i"), (cid, "i"), *((v, "f") for v in floats))
        )
    out.append(_msg("/tuio/2Dobj", ("fseq", "s"), (fseq, "i")))
    return out


def _cur_messages(source, fseq):
    """TuioServer's cursor bundle: ``set s x y X Y m`` (tags ``sifffff``)."""
    out = [] if source is None else [_msg("/tuio/2Dcur", ("source", "s"), (source, "s"))]
    out.append(_msg("/tuio/2Dcur", ("alive", "s"), (3, "i")))
    floats = (0.1, 0.2, 0.0, 0.0, 0.0)
    out.append(_msg("/tuio/2Dcur", ("set", "s"), (3, "i"), *((v, "f") for v in floats)))
    out.append(_msg("/tuio/2Dcur", ("fseq", "s"), (fseq, "i")))
    return out


def _bundle(messages) -> bytes:
    bb = OscBundleBuilder(IMMEDIATELY)  # TuioServer: osc::BeginBundleImmediate
    for m in messages:
        bb.add_content(m)
    return bb.build().dgram


def _server_frame(fseq, vel, source=SOURCE, x=X):
    """A fiducial (session 12, class 0) at the reference pose with velocities ``vel``."""
    return _bundle(_obj_messages(source, [(12, 0, x, Y, A, *vel)], fseq))


FRESH_VEL = (NAN, NAN, INF, NAN, -INF)  # 0/0 and da/0 on a zero frame time


def test_tuioserver_nan_velocities_give_the_object_and_flag_it():
    dgram = _server_frame(2, FRESH_VEL)
    bundle = parse_tuio(dgram)
    assert bundle == parse_tuio_osc(dgram)
    assert bundle.nonfinite == (12,)
    obj = bundle.objects[12]
    assert (obj.x, obj.y, obj.angle) == pytest.approx((X, Y, A))
    assert (obj.vx, obj.vy, obj.va, obj.accel, obj.rot_accel) == (0.0,) * 5
    assert parse_tuio(_server_frame(3, (0.1, 0.0, 0.0, 0.0, 0.0))).nonfinite == ()


@pytest.mark.parametrize("field", range(5))
def test_each_unused_field_alone_may_be_non_finite(field):
    vel = [0.0] * 5
    vel[field] = -INF
    assert parse_tuio(_server_frame(2, vel)).nonfinite == (12,)


@pytest.mark.parametrize(
    "pose", [(NAN, Y, A), (X, INF, A), (X, Y, NAN), (-INF, Y, A), (X, Y, -INF)]
)
def test_non_finite_x_y_or_angle_is_still_rejected(pose):
    dgram = _bundle(_obj_messages(SOURCE, [(12, 0, *pose, 0.0, 0.0, 0.0, 0.0, 0.0)], 2))
    for parse in (parse_tuio, parse_tuio_osc):
        with pytest.raises(WireError) as info:
            parse(dgram)
        assert info.value.reason == "nan"


def test_bridge_publishes_a_fresh_fiducial_and_flags_the_warning():
    logic = BridgeLogic(BridgeConfig())
    first = logic.on_tuio(_server_frame(1, (0.0,) * 5), 1)  # TuioObject(): speeds 0
    pose = logic.on_tuio(_server_frame(2, FRESH_VEL), 2)  # same frame time: NaN, inf
    for body in (first, pose):
        assert body["valid"] and not body["held"]
        assert (body["x"], body["y"], body["theta"]) == pytest.approx((0.5, -0.2, 0.3), abs=1e-5)
    assert "nonfinite_unused" not in first and pose["nonfinite_unused"] == 1


def test_bridge_rejects_nan_x():
    logic = BridgeLogic(BridgeConfig())
    with pytest.raises(FrameError) as err:
        logic.on_tuio(_server_frame(1, (0.0,) * 5, x=NAN), 1)
    assert err.value.reason == "nan"


def test_mixed_cursor_and_object_bundle_gives_the_objects_pose():
    for cur_first in (True, False):
        cur, obj = (
            _cur_messages(SOURCE, 7),
            _obj_messages(SOURCE, [(12, 0, X, Y, A, *[0.0] * 5)], 7),
        )
        dgram = _bundle(cur + obj if cur_first else obj + cur)
        assert parse_tuio(dgram) == parse_tuio_osc(dgram)
        assert set(parse_tuio(dgram).objects) == {12}
        pose = BridgeLogic(BridgeConfig()).on_tuio(dgram, 1)
        assert pose["valid"] and pose["fseq"] == 7
        assert (pose["x"], pose["y"], pose["theta"]) == pytest.approx((0.5, -0.2, 0.3), abs=1e-5)


def test_blob_messages_beside_objects_are_ignored():
    blb = _msg("/tuio/2Dblb", ("alive", "s"), (4, "i"))
    dgram = _bundle([blb, *_obj_messages(None, [(12, 0, X, Y, A, *[0.0] * 5)], 9)])
    assert BridgeLogic(BridgeConfig()).on_tuio(dgram, 1)["valid"]
    # Only other profiles: not ours, not an error.
    assert parse_tuio(_bundle([blb, *_cur_messages(SOURCE, 9)])) is None


def test_fseq_minus_one_is_applied():
    logic = BridgeLogic(BridgeConfig())
    assert logic.on_tuio(_server_frame(500, (0.0,) * 5), 1)["valid"]
    # TuioServer's empty bundle (sendEmptyObjectBundle): alive with no id, fseq -1.
    lost = logic.on_tuio(_bundle(_obj_messages(SOURCE, [], -1)), 2)
    assert not lost["valid"] and lost["fseq"] == -1
    again = logic.on_tuio(_server_frame(-1, (0.0,) * 5), 3)  # -1 is never late nor a duplicate
    assert again["valid"] and again["fseq"] == -1
    assert logic.on_tuio(_server_frame(-1, (0.0,) * 5), 4)["valid"]


def test_bundle_without_source_is_applied():
    dgram = _server_frame(3, (0.0,) * 5, source=None)
    assert parse_tuio(dgram).source is None
    pose = BridgeLogic(BridgeConfig()).on_tuio(dgram, 1)
    assert pose["valid"] and pose["source"] == "localhost"
    assert pose["x"] == pytest.approx(0.5, abs=1e-5)


# ---------------------------------------------------------------- the shell's counter


def test_shell_counts_the_warning_in_its_status_counters():
    """The bridge on the simulated runtime (a real node on the in-memory bus), a second node
    hearing its poses; the datagrams are handed to its step directly."""
    clock = SimClock()
    rt = SimRuntime(clock, MemoryBus(clock), SimNetwork(clock))
    rt.add("bridge", lambda: Spec(VisionBridge(BridgeConfig()), None), RestartPolicy("no", 0))
    published: list[dict] = []
    Node("test", rt.bus.transport(), clock=clock).subscribe(POSE, published.append)
    bridge = rt.start("bridge")
    bridge.on_datagram(_server_frame(1, (0.0,) * 5), ("127.0.0.1", 1))
    bridge.on_datagram(_server_frame(2, FRESH_VEL), ("127.0.0.1", 1))
    bridge.on_datagram(_server_frame(3, FRESH_VEL, x=NAN), ("127.0.0.1", 1))
    clock.run(until=1.0)  # the poses cross the in-memory bus
    c = rt.processes["bridge"].current.node.counters
    assert c["warned.nonfinite_unused"] == 1 and c["rejected.nan"] == 1
    assert [b["valid"] for b in published] == [True, True]


def test_a_tuioobject_is_unchanged_by_the_sanitising():
    # Finite velocities pass through exactly (float32 values).
    vel = (0.5, -0.25, 0.125, 2.0, -4.0)
    obj = parse_tuio(_server_frame(2, vel)).objects[12]
    assert obj == TuioObject(12, 0, obj.x, obj.y, obj.angle, *vel)
