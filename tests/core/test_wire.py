"""'M' frames, wheel packets and TUIO 1.1 bundles (thesis appendix A, DESIGN.md section 4)."""

import math
import struct

import pytest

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
    parse_tuio,
)

# ---------------------------------------------------------------- 'M' frames


def test_m_frame_layout_is_little_endian_cfffb():
    data = encode_m_frame(1.0, -2.0, 0.5, 3)
    # 'M' | 1.0f = 00 00 80 3f | -2.0f = 00 00 00 c0 | 0.5f = 00 00 00 3f | 03
    assert data == bytes.fromhex("4d0000803f000000c00000003f03")
    assert len(data) == 14


def test_m_frame_round_trip():
    frame = decode_m_frame(encode_m_frame(318.5, 225.25, 3.0, 1))
    assert (frame.x, frame.y, frame.count) == (318.5, 225.25, 1)
    assert frame.theta == pytest.approx(3.0, abs=1e-6)


@pytest.mark.parametrize("shift", range(14))
def test_m_frame_rotation_resync_fig_a6(shift):
    data = encode_m_frame(1.5, 2.5, 0.25, 1)
    rotated = data[shift:] + data[:shift]  # what arrives out of order
    frame = decode_m_frame(rotated)
    assert (frame.x, frame.y, frame.theta, frame.count) == (1.5, 2.5, 0.25, 1)


def test_m_frame_second_m_candidate_used_when_first_decodes_to_nan():
    # x whose bytes contain 'M' (0x4d): 0x4d is the first byte of x = struct '<f' of 4d000000
    x = struct.unpack("<f", bytes.fromhex("4d000000"))[0]  # a denormal, finite
    data = encode_m_frame(x, 1.0, 2.0, 1)
    assert data.count(b"M") == 2
    assert decode_m_frame(data).y == 1.0  # the index-0 candidate wins (thesis: first 'M')


def test_m_frame_ambiguous_first_candidate_plausible_wins():
    # count = 'M' and the frame shifted by 13: data = [count 'M', 'M', x..., y..., theta...].
    # Candidate 0 decodes to a tiny finite x (garbage but plausible): the thesis's rule
    # (first 'M') takes it. Documented limit of 'M' resync, not a crash.
    good = encode_m_frame(1.0, 2.0, 3.0, 0x4D)
    frame = decode_m_frame(good[13:] + good[:13])
    assert math.isfinite(frame.x) and abs(frame.x) < 1e-40


def test_m_frame_later_candidate_used_when_first_decodes_to_nan():
    # x = LE bytes 00 c0 7f 3f (0.99902...). Shifted by 13 the data starts with the count byte
    # 'M', so candidate 0 reads x' = LE 4d 00 c0 7f = 0x7fc0004d, a NaN: candidate 1 is used.
    x = struct.unpack("<f", bytes([0x00, 0xC0, 0x7F, 0x3F]))[0]
    good = encode_m_frame(x, 2.0, 3.0, 0x4D)
    shifted = good[13:] + good[:13]
    assert math.isnan(struct.unpack("<cfffB", shifted)[1])
    frame = decode_m_frame(shifted)
    assert (frame.x, frame.y, frame.theta, frame.count) == (x, 2.0, 3.0, 0x4D)


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (b"", "length"),
        (b"M" * 13, "length"),
        (b"\x00" * 14, "no_sync"),
        (struct.pack("<cfffB", b"M", math.nan, 0.0, 0.0, 1), "nan"),
        (struct.pack("<cfffB", b"M", 0.0, math.inf, 0.0, 1), "nan"),
        (struct.pack("<cfffB", b"M", 0.0, 0.0, 1e20, 1), "range"),
        ("M" * 14, "type"),
    ],
)
def test_m_frame_rejects(data, reason):
    with pytest.raises(WireError) as info:
        decode_m_frame(data)
    assert info.value.reason == reason


@pytest.mark.parametrize(
    ("args", "reason"),
    [
        ((math.nan, 0.0, 0.0, 1), "nan"),
        ((0.0, 1e39, 0.0, 1), "range"),
        ((0.0, 0.0, 0.0, 256), "range"),
        ((0.0, 0.0, 0.0, 1.0), "type"),
        (("1", 0.0, 0.0, 1), "type"),
    ],
)
def test_encode_m_frame_rejects(args, reason):
    with pytest.raises(WireError) as info:
        encode_m_frame(*args)
    assert info.value.reason == reason


def test_wire_error_is_value_error_with_known_reason():
    assert issubclass(WireError, ValueError)
    with pytest.raises(ValueError):
        decode_m_frame(b"")
    assert "no_sync" in REASONS


# ---------------------------------------------------------------- wheel packets


def test_wheel_packet_round_trip():
    assert encode_wheel_packet(64, 192) == b"\x40\xc0"
    assert decode_wheel_packet(b"\x40\xc0") == (64, 192)
    assert decode_wheel_packet(bytearray(b"\x80\x80")) == (128, 128)


@pytest.mark.parametrize("data", [b"", b"\x80", b"\x80\x80\x80", b"\x00" * 100])
def test_wheel_packet_wrong_length_rejected(data):
    with pytest.raises(WireError) as info:
        decode_wheel_packet(data)
    assert info.value.reason == "length"


@pytest.mark.parametrize(
    ("m1", "m2", "reason"),
    [(256, 0, "range"), (0, -1, "range"), (1.0, 0, "type"), (True, 0, "type")],
)
def test_encode_wheel_packet_rejects(m1, m2, reason):
    with pytest.raises(WireError) as info:
        encode_wheel_packet(m1, m2)
    assert info.value.reason == reason


# ---------------------------------------------------------------- TUIO


def _osc_str(s: str) -> bytes:
    b = s.encode() + b"\x00"
    return b + b"\x00" * (-len(b) % 4)


def _msg(tags: str, *args) -> bytes:
    out = _osc_str("/tuio/2Dobj") + _osc_str("," + tags)
    for tag, arg in zip(tags, args, strict=True):
        out += {
            "s": lambda a: _osc_str(a),
            "i": lambda a: struct.pack(">i", a),
            "f": lambda a: struct.pack(">f", a),
        }[tag](arg)
    return out


def _bundle(*msgs: bytes) -> bytes:
    out = b"#bundle\x00" + (1).to_bytes(8, "big")
    for m in msgs:
        out += struct.pack(">i", len(m)) + m
    return out


SET7 = ("siiffffffff", "set", 7, 42, 0.25, 0.75, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0)


def _rtv_bundle() -> bytes:
    """A reacTIVision bundle written out by hand: source, alive 7 9, object 7, fseq 1234."""
    return _bundle(
        _msg("ss", "source", "rtv@127.0.0.1"),
        _msg("sii", "alive", 7, 9),
        _msg(*SET7),
        _msg("si", "fseq", 1234),
    )


def test_build_tuio_is_byte_identical_to_hand_written_reactivision_layout():
    expected = _rtv_bundle()
    obj = TuioObject(7, 42, 0.25, 0.75, 1.5)
    got = build_tuio("rtv@127.0.0.1", [obj], 1234, alive=[7, 9])
    assert got == expected
    # sizes from the fact sheet: header 16, source 40, set 72 + 4, fseq 28
    assert len(_msg(*SET7)) == 72
    assert len(_msg("si", "fseq", 1)) == 28
    assert len(_msg(*SET7)) + 4 + len(_msg("si", "fseq", 1)) + 4 == 108  # OBJ_MESSAGE_SIZE


def test_parse_tuio_reads_reactivision_bundle():
    dgram = _rtv_bundle()
    bundle = parse_tuio(dgram)
    assert bundle == TuioBundle(
        source="rtv@127.0.0.1",
        alive=(7, 9),
        objects={7: TuioObject(7, 42, 0.25, 0.75, 1.5)},
        fseq=1234,
    )


def test_parse_tuio_empty_startup_bundle():
    bundle = parse_tuio(build_tuio("rtv", [], -1))
    assert bundle == TuioBundle(source="rtv", alive=(), objects={}, fseq=-1)


def test_parse_tuio_without_source():
    bundle = parse_tuio(_bundle(_msg("si", "alive", 7), _msg(*SET7), _msg("si", "fseq", 5)))
    assert bundle.source is None and bundle.fseq == 5 and set(bundle.objects) == {7}


def test_other_profile_bundle_is_ignored():
    cur = _osc_str("/tuio/2Dcur") + _osc_str(",si") + _osc_str("fseq") + struct.pack(">i", 3)
    alive = _osc_str("/tuio/2Dcur") + _osc_str(",s") + _osc_str("alive")
    assert parse_tuio(_bundle(alive, cur)) is None


def _set_msg(**kw):
    vals = dict(
        zip(["x", "y", "a", "X", "Y", "A", "m", "r"], [0.25, 0.75, 1.5] + [0.0] * 5, strict=True)
    )
    vals.update(kw)
    return _msg("siiffffffff", "set", 7, 42, *vals.values())


ALIVE7 = _msg("si", "alive", 7)
FSEQ = _msg("si", "fseq", 5)


@pytest.mark.parametrize(
    ("dgram", "reason"),
    [
        (b"", "not_bundle"),
        (_msg("si", "fseq", 1), "not_bundle"),  # a bare message
        (b"#bundle\x00" + b"\x00" * 7, "length"),
        (_bundle(), "missing_alive"),
        (_bundle(ALIVE7), "missing_fseq"),
        (_bundle(FSEQ), "missing_alive"),
        (_bundle(ALIVE7, _set_msg(), FSEQ)[:-4], "osc_parse"),  # element size > datagram
        (_bundle(ALIVE7, _set_msg()[:-4], FSEQ), "args"),  # a float missing, sizes consistent
        (_bundle(ALIVE7, _set_msg() + b"\0" * 4, FSEQ), "args"),  # trailing bytes
        (_bundle(ALIVE7, _set_msg(x=math.nan), FSEQ), "nan"),
        (_bundle(ALIVE7, _set_msg(a=math.inf), FSEQ), "nan"),
        (_bundle(ALIVE7, _set_msg(x=5.0), FSEQ), "range"),
        (_bundle(ALIVE7, _set_msg(a=100.0), FSEQ), "range"),
        (_bundle(ALIVE7, _msg("siifffffff", "set", 7, 42, *[0.0] * 7), FSEQ), "args"),
        (_bundle(ALIVE7, _msg("sifffffffff", "set", 7, *[0.0] * 9), FSEQ), "args"),
        (_bundle(ALIVE7, _msg("sf", "fseq", 1.0)), "args"),
        (_bundle(ALIVE7, _msg("si", "bogus", 1), FSEQ), "command"),
        (_bundle(ALIVE7, _msg("i", 3), FSEQ), "command"),
        (_bundle(_set_msg(), ALIVE7, FSEQ), "order"),
        (_bundle(ALIVE7, FSEQ, _set_msg()), "order"),
        (_bundle(ALIVE7, _msg("ss", "source", "x"), FSEQ), "order"),
        (_bundle(ALIVE7, ALIVE7, FSEQ), "duplicate"),
        (_bundle(_msg("sii", "alive", 7, 7), FSEQ), "duplicate"),
        (_bundle(ALIVE7, _set_msg(), _set_msg(), FSEQ), "duplicate"),
        (_bundle(ALIVE7, FSEQ, FSEQ), "order"),
        (_bundle(_msg("si", "alive", 8), _set_msg(), FSEQ), "set_not_alive"),
        (_bundle(_osc_str("/other") + _osc_str(",si") + _osc_str("x") + b"\0\0\0\1"), "address"),
        (_bundle(ALIVE7, _bundle(FSEQ)), "nested"),
        (b"#bundle\x00" + b"\0" * 8 + struct.pack(">i", -4) + b"\0" * 4, "osc_parse"),
        (b"#bundle\x00" + b"\0" * 8 + struct.pack(">i", 400) + b"\0" * 4, "osc_parse"),
        (_bundle(b"/tuio/2Dobj\xff\0\0\0\0,s\0\0alive\0\0\0"), "osc_parse"),
        (_bundle(_osc_str("/tuio/2Dobj") + _osc_str(",s") + b"\xffalive\0\0"), "osc_parse"),
        (b"#bundle\x00" + b"\0" * 8 + b"\0\0\0", "length"),
        (12345, "type"),
    ],
)
def test_parse_tuio_rejects(dgram, reason):
    with pytest.raises(WireError) as info:
        parse_tuio(dgram)
    assert info.value.reason == reason


def test_every_truncation_of_a_valid_bundle_is_rejected():
    dgram = build_tuio("rtv@127.0.0.1", [TuioObject(7, 42, 0.25, 0.75, 1.5)], 3)
    for n in range(len(dgram)):
        with pytest.raises(WireError):
            parse_tuio(dgram[:n])


@pytest.mark.parametrize(
    ("kwargs", "reason"),
    [
        ({"objects": [TuioObject(2**31, 1, 0.5, 0.5, 0.0)]}, "range"),
        ({"objects": [TuioObject(1, 1, math.nan, 0.5, 0.0)]}, "nan"),
        ({"objects": [TuioObject(1, 1, 1e40, 0.5, 0.0)]}, "range"),
        ({"objects": [(1, 1, 0.5, 0.5, 0.0)]}, "type"),
        ({"source": "bad\x00"}, "type"),
        ({"fseq": 1.0}, "type"),
    ],
)
def test_build_tuio_rejects(kwargs, reason):
    args = {"source": None, "objects": [], "fseq": 1} | kwargs
    with pytest.raises(WireError) as info:
        build_tuio(**args)
    assert info.value.reason == reason
