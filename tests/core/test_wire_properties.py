"""Property tests of the wire formats and of eq. A.1 (hypothesis, derandomised)."""

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from components.core.actuation import ActuationError, ActuationParams, speed_to_byte
from components.core.wire import (
    REASONS,
    TuioBundle,
    TuioObject,
    WireError,
    build_tuio,
    decode_m_frame,
    decode_wheel_packet,
    encode_m_frame,
    encode_wheel_packet,
    parse_plain_tuio,
    parse_tuio,
    parse_tuio_general,
    parse_tuio_osc,
)

settings.register_profile(
    "ddr",
    derandomize=True,
    max_examples=300,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("ddr")

f32 = st.floats(width=32, allow_nan=False, allow_infinity=False)
sane = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, width=32)
u8 = st.integers(0, 255)
i32 = st.integers(-(2**31), 2**31 - 1)


# ---------------------------------------------------------------- 'M' frames


@given(sane, sane, sane, u8)
def test_m_frame_round_trip(x, y, theta, count):
    data = encode_m_frame(x, y, theta, count)
    assert len(data) == 14 and data[0] == ord("M")
    frame = decode_m_frame(data)
    assert (frame.x, frame.y, frame.theta, frame.count) == (x, y, theta, count)


@given(sane, sane, sane, u8)
def test_m_frame_resync_for_all_14_shifts(x, y, theta, count):
    data = encode_m_frame(x, y, theta, count)
    for shift in range(14):
        rotated = data[shift:] + data[:shift]
        if rotated.count(b"M") == 1:
            # a single 'M': the resync of fig. A.6 recovers the frame exactly
            frame = decode_m_frame(rotated)
            assert (frame.x, frame.y, frame.theta, frame.count) == (x, y, theta, count)
        else:
            # a payload byte equals 'M': ambiguous, must still be a valid frame or a WireError
            try:
                frame = decode_m_frame(rotated)
            except WireError as exc:
                assert exc.reason in REASONS
            else:
                assert all(math.isfinite(v) for v in (frame.x, frame.y, frame.theta))


@given(st.binary(max_size=40))
def test_any_bytes_give_m_frame_or_wire_error(data):
    try:
        frame = decode_m_frame(data)
    except WireError as exc:
        assert exc.reason in REASONS
    else:
        assert len(data) == 14 and b"M" in data
        assert all(math.isfinite(v) and abs(v) <= 1e6 for v in (frame.x, frame.y, frame.theta))
        assert 0 <= frame.count <= 255


@given(st.binary(min_size=14, max_size=14))
def test_any_14_bytes_give_m_frame_or_wire_error(data):
    try:
        decode_m_frame(data)
    except WireError as exc:
        assert exc.reason in ("no_sync", "nan", "range")


# ---------------------------------------------------------------- wheel packets


@given(u8, u8)
def test_wheel_packet_round_trip(m1, m2):
    assert decode_wheel_packet(encode_wheel_packet(m1, m2)) == (m1, m2)


@given(st.binary(max_size=8))
def test_any_bytes_give_wheel_packet_or_wire_error(data):
    try:
        m1, m2 = decode_wheel_packet(data)
    except WireError as exc:
        assert exc.reason == "length" and len(data) != 2
    else:
        assert bytes((m1, m2)) == data


# ---------------------------------------------------------------- TUIO


objects = st.builds(
    TuioObject,
    session_id=i32,
    class_id=i32,
    x=st.floats(-1.0, 2.0, width=32),
    y=st.floats(-1.0, 2.0, width=32),
    angle=st.floats(0.0, 6.28125, width=32),
    vx=f32,
    vy=f32,
    va=f32,
    accel=f32,
    rot_accel=f32,
)
sources = st.none() | st.text(st.characters(min_codepoint=1, max_codepoint=127), max_size=40)


@given(sources, st.lists(objects, max_size=8, unique_by=lambda o: o.session_id), i32)
def test_tuio_round_trip(source, objs, fseq):
    bundle = parse_tuio(build_tuio(source, objs, fseq))
    expected = {o.session_id: o for o in objs}
    assert bundle == TuioBundle(
        source=source, alive=tuple(o.session_id for o in objs), objects=expected, fseq=fseq
    )


def _check_tuio(data: bytes) -> None:
    try:
        bundle = parse_tuio(data)
    except WireError as exc:
        assert exc.reason in REASONS
        return
    if bundle is None:
        return
    assert isinstance(bundle, TuioBundle)
    assert set(bundle.objects) <= set(bundle.alive)
    for obj in bundle.objects.values():
        assert -1.0 <= obj.x <= 2.0 and -1.0 <= obj.y <= 2.0
        assert np.all(np.isfinite([obj.angle, obj.vx, obj.vy, obj.va, obj.accel, obj.rot_accel]))


@given(st.binary(max_size=300))
def test_any_bytes_give_tuio_bundle_or_wire_error(data):
    _check_tuio(data)
    _check_tuio(b"#bundle\x00" + data)


@settings(max_examples=500)
@given(
    st.lists(objects, min_size=1, max_size=3, unique_by=lambda o: o.session_id),
    st.lists(st.tuples(st.integers(0, 10_000), u8), min_size=1, max_size=6),
    st.integers(0, 10_000),
)
def test_mutated_tuio_gives_bundle_or_wire_error_and_the_fast_path_agrees(objs, flips, cut):
    data = bytearray(build_tuio("rtv@127.0.0.1", objs, 1))
    for pos, value in flips:
        data[pos % len(data)] = value
    for dgram in (bytes(data), bytes(data[: cut % (len(data) + 1)])):
        _check_tuio(dgram)
        _fast_agrees(dgram)  # parse_plain_tuio: None or the general route's bundle


# ---------------------------------------------------------------- eq. A.1


@given(st.floats(allow_nan=True, allow_infinity=True))
def test_speed_to_byte_is_a_byte_or_an_error(u):
    try:
        byte, saturated = speed_to_byte(u)
    except ActuationError:
        assert not math.isfinite(u)
    else:
        assert 64 <= byte <= 192  # W_SAT = 100 rpm keeps the byte in 64..192
        assert saturated == (abs(u) * 60 / (2 * math.pi) > 100)
        assert (byte < 128) <= (u > 0) and (byte > 128) <= (u < 0)


@given(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3))
def test_speed_to_byte_is_monotonic(a, b):
    p = ActuationParams()
    if a <= b:
        assert speed_to_byte(a, p)[0] >= speed_to_byte(b, p)[0]


def test_fuzz_script_runs_clean_on_a_small_sample():
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "bench" / "fuzz_parsers.py"
    out = subprocess.run(
        [sys.executable, str(script), "--n", "3000"], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "OK" in out.stdout and "CRASH" not in out.stdout


# ---------------------------------------------------------------- struct vs python-osc TUIO


def _fuzz_script():
    """``bench/fuzz_parsers.py`` as a module: its generator of TUIO datagrams."""
    import importlib.util
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "bench" / "fuzz_parsers.py"
    spec = importlib.util.spec_from_file_location("fuzz_parsers", script)
    fuzz = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fuzz)
    return fuzz


def _outcome(parse, data: bytes):
    try:
        return parse(data)
    except WireError as exc:
        return ("error", exc.reason)


def test_struct_tuio_parser_agrees_with_python_osc_on_fuzzed_input():
    # parse_tuio decodes with struct, parse_tuio_osc with python-osc: same bundle or same
    # rejection reason, on the fuzz script's generator (valid bundles, mutations, reshuffled
    # messages, random OSC) with a fixed seed.
    import logging
    import random

    fuzz = _fuzz_script()
    rng = random.Random(2017)
    logging.disable(logging.WARNING)  # python-osc warns on unknown type tags
    try:
        accepted = 0
        for _ in range(5000):
            data = fuzz.gen_tuio(rng)
            got, ref = _outcome(parse_tuio, data), _outcome(parse_tuio_osc, data)
            assert got == ref, data
            accepted += isinstance(got, TuioBundle)
    finally:
        logging.disable(logging.NOTSET)
    assert accepted > 500  # the sample exercises the accepting path too


@given(sources, st.lists(objects, max_size=8, unique_by=lambda o: o.session_id), i32)
def test_struct_tuio_parser_agrees_with_python_osc_on_valid_bundles(source, objs, fseq):
    data = build_tuio(source, objs, fseq)
    assert parse_tuio(data) == parse_tuio_osc(data)
    assert parse_tuio(data).objects.keys() == {o.session_id for o in objs}


# ---------------------------------------------------------------- the TUIO fast path


def _fast_agrees(data: bytes) -> bool:
    """parse_plain_tuio gives None or exactly the general route's bundle; True if it took it."""
    fast = parse_plain_tuio(data)
    if fast is None:
        return False
    assert fast == parse_tuio_general(data), data
    assert parse_tuio(data) is not None
    return True


@given(sources, st.lists(objects, max_size=8, unique_by=lambda o: o.session_id), i32)
def test_fast_tuio_path_takes_every_built_bundle_and_agrees(source, objs, fseq):
    assert _fast_agrees(build_tuio(source, objs, fseq))


def test_fast_tuio_path_takes_the_camera_emulators_bundles():
    # the bundles the bridge meets: the emulated reacTIVision's, marker seen and lost
    from firmware_sim.camera import CameraModel, Observation

    cam = CameraModel()
    seen = Observation(0.1, 7, True, 3, x_n=0.4, y_n=0.6, angle=1.0, X=0.1, class_id=1)
    lost = Observation(0.2, 8, False, 3)
    other = Observation(0.1, 7, True, 4, x_n=0.2, y_n=0.3, angle=6.0, class_id=2)
    for frame in ((seen,), (seen, other), (lost,), (lost, other)):
        for data in cam.tuio_bundles(frame):
            assert _fast_agrees(data)


def test_fast_tuio_path_agrees_with_the_general_route_on_fuzzed_input():
    # the fuzz script's generator (valid bundles, mutations, reshuffled messages, random
    # OSC), fixed seed: the fast path never gives another bundle than the general route
    import random

    fuzz = _fuzz_script()
    rng = random.Random(2018)
    taken = sum(_fast_agrees(fuzz.gen_tuio(rng)) for _ in range(5000))
    assert taken > 500  # it takes a good part of them
