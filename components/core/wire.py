"""Byte formats on the three UDP links (thesis appendix A, DESIGN.md section 4).

* 'M' frames (camera -> bridge, port 666; thesis table A.2): 14 bytes, little-endian
  ``'<cfffB'`` = ``'M'``, x float32, y float32, theta float32, count uint8. A receiver finds
  ``'M'`` and rotates a shifted frame back (thesis fig. A.6).
* Wheel packets (gateway -> ESPino, port 8888): exactly 2 bytes ``[motor1, motor2]``,
  MD25 mode-0 speed bytes, motor 1 = right wheel.
* TUIO 1.1 ``/tuio/2Dobj`` bundles (reacTIVision -> bridge, port 3333), layout
  ``[source] alive set* fseq`` exactly as reacTIVision's TuioServer writes: parsed with
  ``struct`` (python-osc is the reference parser the tests compare with), built with
  python-osc. As the reference TuioClient, messages are taken by address: other profiles'
  messages in the same bundle are ignored, and a NaN/inf velocity or acceleration (TuioServer
  divides by a zero time step) is read as 0.0 and counted, not rejected.

Every decoder takes arbitrary bytes and either returns a valid value or raises
:class:`WireError` whose ``reason`` is one of :data:`REASONS` (a short machine-readable word
for counters such as ``rejected.<reason>``). No other exception escapes a decoder.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from numbers import Integral, Real
from typing import NamedTuple

from pythonosc import osc_message
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder
from pythonosc.parsing import osc_types

from components.core.checks import number_fault

__all__ = [
    "M_FRAME_LEN",
    "M_FRAME_MAX_ABS",
    "REASONS",
    "TUIO_2DOBJ",
    "TUIO_ANGLE_RANGE",
    "TUIO_MAX_DGRAM",
    "TUIO_XY_RANGE",
    "WHEEL_PACKET_LEN",
    "MFrame",
    "TuioBundle",
    "TuioObject",
    "WireError",
    "build_tuio",
    "decode_m_frame",
    "decode_wheel_packet",
    "encode_m_frame",
    "encode_wheel_packet",
    "parse_plain_tuio",
    "parse_tuio",
    "parse_tuio_general",
    "parse_tuio_osc",
]

#: Every value a :class:`WireError` ``reason`` can take.
REASONS = (
    "type",  # not bytes-like / wrong Python type given to an encoder
    "length",  # wrong or impossible datagram length
    "no_sync",  # 'M' frame without any 'M' byte
    "nan",  # NaN or +-inf value (in a TUIO set: in x, y or angle)
    "range",  # finite value outside its sane range
    "not_bundle",  # OSC datagram that is not a '#bundle'
    "osc_parse",  # malformed OSC framing (sizes, strings, type tags)
    "nested",  # nested OSC bundle (reacTIVision never nests)
    "address",  # no TUIO message (address /tuio/...) in the bundle
    "command",  # unknown or missing TUIO command string
    "args",  # wrong OSC type tags / argument count for a TUIO command
    "order",  # messages not in [source] alive set* fseq order
    "duplicate",  # repeated source/alive/fseq, repeated id in alive or in set
    "missing_alive",
    "missing_fseq",
    "set_not_alive",  # 'set' for a session id that is not in 'alive'
)


class WireError(ValueError):
    """Malformed bytes on a wire; ``reason`` is one of :data:`REASONS`."""

    def __init__(self, reason: str, message: str) -> None:
        assert reason in REASONS, reason
        super().__init__(f"{reason}: {message}")
        self.reason = reason


def _as_bytes(data) -> bytes:
    if isinstance(data, bytes):
        return data
    if isinstance(data, bytearray | memoryview):
        return bytes(data)
    raise WireError("type", f"expected bytes, got {type(data).__name__}")


_FLOAT32_MAX = float.fromhex("0x1.fffffep+127")


def _check_int(value, lo: int, hi: int, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise WireError("type", f"{what} must be an integer, got {value!r}")
    if not lo <= value <= hi:
        raise WireError("range", f"{what} must be in {lo}..{hi}, got {value!r}")
    return int(value)


#: What a rejected float32 field's message says, by reason.
_FLOAT32_FAULTS = {
    "type": "must be a real number, got",
    "nan": "must be finite, got",
    "range": "does not fit a float32:",
}


def _check_float32(value, what: str) -> float:
    fault = number_fault(value, _FLOAT32_MAX, Real)
    if fault is not None:
        raise WireError(fault, f"{what} {_FLOAT32_FAULTS[fault]} {value!r}")
    return float(value)


# --------------------------------------------------------------------------------------------
# 'M' frames (table A.2, fig. A.6)

M_FRAME_LEN = 14
_M = 0x4D  # 'M', 77 decimal
_M_STRUCT = struct.Struct("<cfffB")
#: Largest |x|, |y|, |theta| a decoded frame may carry (the thesis sends camera pixels and an
#: angle in 0..2pi; 1e6 keeps every real value and rejects float garbage from a wrong resync).
M_FRAME_MAX_ABS = 1.0e6


@dataclass(frozen=True)
class MFrame:
    """One camera frame: fiducial position x, y, angle theta (as sent), fiducial count."""

    x: float
    y: float
    theta: float
    count: int


def encode_m_frame(x: float, y: float, theta: float, count: int) -> bytes:
    """Pack an 'M' frame: ``struct.pack('<cfffB', b'M', x, y, theta, count)`` (14 bytes)."""
    values = [_check_float32(v, n) for v, n in ((x, "x"), (y, "y"), (theta, "theta"))]
    count = _check_int(count, 0, 255, "count")
    return _M_STRUCT.pack(b"M", *values, count)


def decode_m_frame(data, *, max_abs: float = M_FRAME_MAX_ABS) -> MFrame:
    """Unpack an 'M' frame, resynchronising a rotated one (thesis fig. A.6).

    The thesis finds the index AUX of the start-of-frame byte 'M' (77) and rebuilds the frame
    as ``data[AUX:] + data[:AUX]`` (Part I then Part II). A float can itself contain the byte
    77, so several candidates may exist. Rule: candidates are tried in ascending index order
    (the first one is the thesis's choice; an unshifted frame has 'M' at index 0); the first
    whose x, y, theta are finite and within ``max_abs`` wins. If none is acceptable the frame
    is rejected with reason ``nan`` when some candidate had a non-finite value and none was
    merely out of range first, else ``range``.

    Raises
    ------
    WireError
        reason ``type``, ``length`` (not 14 bytes), ``no_sync`` (no 'M'), ``nan`` or ``range``.
    """
    data = _as_bytes(data)
    if len(data) != M_FRAME_LEN:
        raise WireError("length", f"'M' frame must be {M_FRAME_LEN} bytes, got {len(data)}")
    candidates = [i for i, b in enumerate(data) if b == _M]
    if not candidates:
        raise WireError("no_sync", "no start-of-frame 'M' in the frame")
    reason = "nan"
    for aux in candidates:
        rotated = data[aux:] + data[:aux]  # Part I + Part II (fig. A.6)
        _, x, y, theta, count = _M_STRUCT.unpack(rotated)
        if not all(math.isfinite(v) for v in (x, y, theta)):
            continue
        if any(abs(v) > max_abs for v in (x, y, theta)):
            reason = "range" if reason == "nan" else reason
            continue
        return MFrame(x, y, theta, count)
    raise WireError(reason, f"no 'M' candidate of {len(candidates)} decodes to sane values")


# --------------------------------------------------------------------------------------------
# wheel packets

WHEEL_PACKET_LEN = 2


def encode_wheel_packet(m1: int, m2: int) -> bytes:
    """Two MD25 speed bytes ``[motor1 (right), motor2 (left)]``, each 0..255."""
    if type(m1) is int and type(m2) is int and 0 <= m1 <= 255 and 0 <= m2 <= 255:
        return bytes((m1, m2))  # the common case, without the checks' calls
    return bytes((_check_int(m1, 0, 255, "motor1"), _check_int(m2, 0, 255, "motor2")))


def decode_wheel_packet(data) -> tuple[int, int]:
    """Strict decode of a wheel packet: exactly 2 bytes -> (motor1, motor2).

    What the real ESPino firmware does with datagrams of another size (reads the first two
    bytes, keeps a stale second byte for a 1-byte datagram) is emulated in firmware_sim; here
    any length other than 2 is rejected with reason ``length``.
    """
    data = _as_bytes(data)
    if len(data) != WHEEL_PACKET_LEN:
        raise WireError("length", f"wheel packet must be 2 bytes, got {len(data)}")
    return data[0], data[1]


# --------------------------------------------------------------------------------------------
# TUIO 1.1 /tuio/2Dobj

TUIO_2DOBJ = "/tuio/2Dobj"
#: Largest datagram accepted (the largest UDP payload).
TUIO_MAX_DGRAM = 65507
#: Sane range of the normalised x and y (0..1 on the sensor; calibration may overshoot).
TUIO_XY_RANGE = (-1.0, 2.0)
#: Sane range of the angle (0..2pi in TUIO; inverted or rounded values stay inside this).
TUIO_ANGLE_RANGE = (-2.0 * math.pi, 4.0 * math.pi)
_INT32 = (-(2**31), 2**31 - 1)
_SET_TAGS = "siiffffffff"
_BUNDLE_PREFIX = b"#bundle\x00"


class TuioObject(NamedTuple):
    """A ``/tuio/2Dobj set`` message (TUIO 1.1 spec, table 1).

    session_id s, class_id i (fiducial id), x, y (0..1), angle (rad, 0..2pi), vx, vy (axis
    lengths per second), va (turns per second), accel m, rot_accel r. A named tuple (this
    project's choice): built once per object of every camera frame, at a sixth of a frozen
    dataclass's cost.
    """

    session_id: int
    class_id: int
    x: float
    y: float
    angle: float
    vx: float = 0.0
    vy: float = 0.0
    va: float = 0.0
    accel: float = 0.0
    rot_accel: float = 0.0


class TuioBundle(NamedTuple):
    """One ``/tuio/2Dobj`` bundle: source (or None), alive ids, updated objects, frame id.

    ``nonfinite`` lists the session ids whose ``set`` carried a NaN or inf in a velocity or
    acceleration (X, Y, A, m, r), read as 0.0: the reference TuioServer sends them when two
    frames share a time (0/0, x/0), e.g. on a fiducial's first frames. A named tuple, as
    :class:`TuioObject` (one per camera frame).
    """

    source: str | None
    alive: tuple[int, ...]
    objects: dict[int, TuioObject]
    fseq: int = -1
    nonfinite: tuple[int, ...] = ()


def _osc_string(elem: bytes, start: int) -> tuple[bytes, int]:
    """An OSC-string at ``start``: (raw bytes, index after padding); WireError if malformed."""
    end = elem.find(b"\x00", start)
    if end < 0:
        raise WireError("osc_parse", "unterminated OSC string")
    nxt = start + ((end - start) // 4 + 1) * 4
    if nxt > len(elem):
        raise WireError("osc_parse", "OSC string padding runs past the element")
    return elem[start:end], nxt


def _split_bundle(dgram: bytes) -> list[tuple[str, str, bytes, int]]:
    """Check the bundle framing; return (address, type tags, element, index of the first
    argument) of each element.

    Done before python-osc sees the datagram: python-osc 1.10 loops forever on a negative
    element size, recurses on nested bundles, and logs a warning per unknown type tag.
    """
    if len(dgram) > TUIO_MAX_DGRAM:
        raise WireError("length", f"datagram of {len(dgram)} bytes exceeds {TUIO_MAX_DGRAM}")
    if not dgram.startswith(_BUNDLE_PREFIX):
        raise WireError("not_bundle", "TUIO datagram must be an OSC '#bundle'")
    if len(dgram) < 16 or len(dgram) % 4:
        raise WireError("length", f"OSC bundle length {len(dgram)} is not 16 + 4k")
    heads = []
    index = 16  # '#bundle\0' + 64-bit time tag
    while index < len(dgram):
        (size,) = struct.unpack_from(">i", dgram, index)  # len % 4 == 0: 4 bytes are there
        index += 4
        if size <= 0 or size % 4 or index + size > len(dgram):
            raise WireError("osc_parse", f"bad bundle element size {size}")
        elem = dgram[index : index + size]
        index += size
        if elem.startswith(b"#bundle"):
            raise WireError("nested", "nested OSC bundles are not TUIO")
        if not elem.startswith(b"/"):
            raise WireError("osc_parse", "bundle element is not an OSC message")
        address, pos = _osc_string(elem, 0)
        tags, _ = _osc_string(elem, pos) if pos < len(elem) else (b",", pos)
        if not (address.isascii() and tags.isascii() and tags.startswith(b",")):
            raise WireError("osc_parse", "OSC address or type tags not ASCII / no ','")
        tags = tags[1:].decode("ascii")
        argpos = pos + (len(tags) + 1 + 4) // 4 * 4
        if tags and set(tags) <= {"s", "i", "f"}:
            _check_arg_bytes(elem, argpos, tags)
        heads.append((address.decode("ascii"), tags, elem, argpos))
    return heads


def _check_arg_bytes(elem: bytes, pos: int, tags: str) -> None:
    """The arguments must fill the element exactly: python-osc pads a truncated float with
    zeros and ignores trailing bytes, so a cut ``set`` would otherwise read as zeros."""
    for tag in tags:
        pos = _osc_string(elem, pos)[1] if tag == "s" else pos + 4
        if pos > len(elem):
            raise WireError("args", "OSC arguments run past the element")
    if pos != len(elem):
        raise WireError("args", f"{len(elem) - pos} trailing bytes after the OSC arguments")


def _check_tags(command: str, tags: str) -> None:
    ok = {
        "source": tags == "ss",
        "alive": tags[:1] == "s" and set(tags[1:]) <= {"i"},
        "set": tags == _SET_TAGS,
        "fseq": tags == "si",
    }.get(command)
    if ok is None:
        raise WireError("command", f"unknown /tuio/2Dobj command {command!r}")
    if not ok:
        raise WireError("args", f"/tuio/2Dobj {command} with type tags ',{tags}'")


def _make_object(params: list) -> tuple[TuioObject, bool]:
    """The object of a ``set`` and whether a velocity or acceleration was non-finite (then
    read as 0.0). A non-finite x, y or angle rejects the bundle."""
    _, sid, cid, x, y, angle, *rest = params
    # Sums of float32 values cannot overflow a float64: finite iff every term is finite.
    if not math.isfinite(x + y + angle):
        raise WireError("nan", f"non-finite x, y or angle in set for session {sid}")
    nonfinite = not math.isfinite(sum(rest))
    if nonfinite:
        rest = [v if math.isfinite(v) else 0.0 for v in rest]
    obj = TuioObject(sid, cid, x, y, angle, *rest)
    lo, hi = TUIO_XY_RANGE
    if not (lo <= obj.x <= hi and lo <= obj.y <= hi):
        raise WireError("range", f"x, y = {obj.x!r}, {obj.y!r} outside {TUIO_XY_RANGE}")
    lo, hi = TUIO_ANGLE_RANGE
    if not lo <= obj.angle <= hi:
        raise WireError("range", f"angle {obj.angle!r} outside {TUIO_ANGLE_RANGE}")
    return obj, nonfinite


def _check_heads(dgram) -> list[tuple[str, str, bytes, int]] | None:
    """Framing, profile and command pre-checks shared by both parsers: the heads of the
    ``/tuio/2Dobj`` messages (None: a TUIO bundle without any).

    Like the reference TuioClient, which handles each message by its address, messages of
    other addresses (``/tuio/2Dcur``, ``/tuio/2Dblb``, ...) are skipped, framing checked only.
    """
    dgram = _as_bytes(dgram)
    heads = _split_bundle(dgram)
    if not heads:
        raise WireError("missing_alive", "empty bundle")
    ours = [h for h in heads if h[0] == TUIO_2DOBJ]
    if not ours:
        if any(h[0].startswith("/tuio/") for h in heads):
            return None
        addresses = sorted({h[0] for h in heads})
        raise WireError("address", f"no TUIO message in the bundle: {addresses!r}")
    heads = ours
    for _, tags, _, _ in heads:  # so that no parser ever meets odd tags
        if not tags.startswith("s") or set(tags) - set("sif"):
            raise WireError("command", f"/tuio/2Dobj message without command: ,{tags}")
    return heads


_SET_ARGS = struct.Struct(">ii8f")


def _struct_params(elem: bytes, pos: int, tags: str) -> list:
    """Decode the arguments of one message (tags in s, i, f; their bytes checked to fill the
    element exactly by :func:`_split_bundle`), as python-osc would: strings UTF-8, big-endian
    int32 and float32."""
    if tags == _SET_TAGS and elem[pos : pos + 4] == b"set\x00":
        return ["set", *_SET_ARGS.unpack_from(elem, pos + 4)]  # the hot path: one struct call
    params: list = []
    for tag in tags:
        if tag == "s":
            raw, pos = _osc_string(elem, pos)
            params.append(raw.decode("utf-8"))
        else:
            params.append(struct.unpack_from(">i" if tag == "i" else ">f", elem, pos)[0])
            pos += 4
    return params


def parse_tuio(dgram) -> TuioBundle | None:
    """Parse one TUIO 1.1 datagram (an OSC bundle) with ``struct``.

    Returns a :class:`TuioBundle` of the bundle's ``/tuio/2Dobj`` messages, and ``None`` for a
    well-framed bundle with none but other TUIO profiles' (``/tuio/2Dcur``, ``/tuio/2Dblb``,
    ...: reacTIVision sends each profile in its own bundle; these are not errors and are
    simply not ours). Messages of other addresses in a bundle that has ``/tuio/2Dobj`` ones
    are skipped, as the reference TuioClient does. The ``/tuio/2Dobj`` messages must be
    ``[source] alive set* fseq``: at most one ``source`` (first, optional), exactly one
    ``alive`` before any ``set``, exactly one ``fseq`` (last, any int32, -1 included); ``set``
    type tags exactly ``,siiffffffff``, finite x and y in :data:`TUIO_XY_RANGE`, finite angle
    in :data:`TUIO_ANGLE_RANGE`; a NaN or inf velocity or acceleration is read as 0.0 and the
    session listed in ``TuioBundle.nonfinite``; ids unique in ``alive``, each ``set`` id alive
    and set once. The bundle's time tag is ignored (reacTIVision sends "immediately").

    The OSC framing is decoded here with ``struct`` (about 4x faster than python-osc's
    ``OscBundle``, which the bridge paid on every camera frame); :func:`parse_tuio_osc` is the
    same parser on python-osc, and the tests check that both agree, on valid bundles and on
    mutated ones. The common layout takes a one-pass fast path, :func:`parse_plain_tuio`
    (about 4x cheaper again), and every other datagram :func:`parse_tuio_general`.

    Raises
    ------
    WireError
        For anything else; never another exception, whatever the bytes.
    """
    if type(dgram) is bytes:
        bundle = parse_plain_tuio(dgram)
        if bundle is not None:
            return bundle
    return parse_tuio_general(dgram)


def parse_tuio_general(dgram) -> TuioBundle | None:
    """:func:`parse_tuio` without its fast path (:func:`parse_plain_tuio`): any layout."""
    heads = _check_heads(dgram)
    if heads is None:
        return None
    try:
        params = [_struct_params(elem, pos, tags) for _, tags, elem, pos in heads]
    except (UnicodeDecodeError, struct.error) as exc:
        raise WireError("osc_parse", f"OSC arguments: {exc}") from exc
    return _interpret(params, heads)


_ADDR = TUIO_2DOBJ.encode() + b"\x00"  # 12 bytes: no padding
_SOURCE_HEAD = _ADDR + b",ss\x00source\x00\x00"
_ALIVE_ARG = b"alive\x00\x00\x00"
_SET_HEAD = _ADDR + b",siiffffffff\x00\x00\x00\x00set\x00"
_SET_LEN = len(_SET_HEAD) + _SET_ARGS.size
_FSEQ_HEAD = _ADDR + b",si\x00fseq\x00\x00\x00\x00"
_FSEQ_LEN = len(_FSEQ_HEAD) + 4
_SIZE = struct.Struct(">i")


def parse_plain_tuio(d: bytes) -> TuioBundle | None:
    """The common datagram's bundle in one pass, or None: :func:`parse_tuio`'s fast path.

    Takes only a bundle of ``/tuio/2Dobj`` messages ``[source] alive set* fseq`` laid out as
    reacTIVision and the camera emulator send them (each element's address, type tags and
    command with zero padding, every check of :func:`parse_tuio` passed). Anything else,
    valid or not, gives None and :func:`parse_tuio` takes its general route, which gives the
    same bundle or the error (this project's choice: the general route stays the reference,
    and ``tests/core/test_wire_properties.py`` holds the two to the same result, on valid,
    mutated and random datagrams).
    """
    n = len(d)
    if n > TUIO_MAX_DGRAM or n % 4 or not d.startswith(_BUNDLE_PREFIX):
        return None
    unpack, starts = _SIZE.unpack_from, d.startswith
    i, state = 16, 0  # state: 0 before alive, 1 after it, 2 after fseq
    source: str | None = None
    alive: tuple[int, ...] = ()
    alive_set: frozenset[int] = frozenset()
    objects: dict[int, TuioObject] = {}
    nonfinite: list[int] = []
    fseq = -1
    while i < n:
        if i + 4 > n or state == 2:
            return None
        (size,) = unpack(d, i)
        i += 4
        end = i + size
        if size <= 0 or size % 4 or end > n or not starts(_ADDR, i):
            return None
        if state == 1 and size == _SET_LEN and starts(_SET_HEAD, i):
            sid, cid, x, y, angle, *rest = _SET_ARGS.unpack_from(d, i + len(_SET_HEAD))
            if sid not in alive_set or sid in objects:
                return None
            try:
                obj, bad = _make_object(["set", sid, cid, x, y, angle, *rest])
            except WireError:
                return None
            objects[sid] = obj
            if bad:
                nonfinite.append(sid)
        elif state == 1 and size == _FSEQ_LEN and starts(_FSEQ_HEAD, i):
            (fseq,) = unpack(d, i + len(_FSEQ_HEAD))
            state = 2
        elif state == 0 and starts(b",s", i + 12) and d[i + 14 : i + 15] in (b"i", b"\x00"):
            tags_end = d.find(b"\x00", i + 14, end)
            k = tags_end - (i + 14)  # the number of ids
            if k < 0 or d[i + 14 : tags_end] != b"i" * k:
                return None
            argpos = i + 12 + (k + 2) // 4 * 4 + 4
            if d[tags_end:argpos].count(0) != argpos - tags_end or not starts(_ALIVE_ARG, argpos):
                return None
            if argpos + 8 + 4 * k != end:
                return None
            alive = struct.unpack_from(f">{k}i", d, argpos + 8)
            alive_set = frozenset(alive)
            if len(alive_set) != k:
                return None
            state = 1
        elif state == 0 and source is None and starts(_SOURCE_HEAD, i):
            pos = i + len(_SOURCE_HEAD)
            zero = d.find(b"\x00", pos, end)
            if zero < 0 or pos + ((zero - pos) // 4 + 1) * 4 != end:
                return None
            try:
                source = d[pos:zero].decode("utf-8")
            except UnicodeDecodeError:
                return None
        else:
            return None
        i = end
    if state != 2:
        return None
    return TuioBundle(source, alive, objects, fseq, tuple(nonfinite))


def parse_tuio_osc(dgram) -> TuioBundle | None:
    """:func:`parse_tuio` with python-osc decoding the messages (the reference parser)."""
    heads = _check_heads(dgram)
    if heads is None:
        return None
    try:
        params = [osc_message.OscMessage(elem).params for _, _, elem, _ in heads]
    except (
        osc_message.ParseError,
        osc_types.ParseError,
        UnicodeDecodeError,
        struct.error,
        IndexError,
        OverflowError,
    ) as exc:
        raise WireError("osc_parse", f"python-osc: {exc}") from exc
    return _interpret(params, heads)


def _interpret(messages: list[list], heads: list[tuple[str, str, bytes, int]]) -> TuioBundle:
    source: str | None = None
    alive: tuple[int, ...] | None = None
    objects: dict[int, TuioObject] = {}
    fseq: int | None = None
    seen_source = False
    nonfinite: list[int] = []
    for params, (_, tags, _, _) in zip(messages, heads, strict=True):
        command = params[0]
        _check_tags(command, tags)
        if fseq is not None:
            raise WireError("order", f"{command} after fseq")
        if command == "source":
            if seen_source:
                raise WireError("duplicate", "two source messages")
            if alive is not None:
                raise WireError("order", "source after alive")
            seen_source, source = True, params[1]
        elif command == "alive":
            if alive is not None:
                raise WireError("duplicate", "two alive messages")
            alive = tuple(params[1:])
            if len(set(alive)) != len(alive):
                raise WireError("duplicate", "repeated session id in alive")
        elif command == "set":
            if alive is None:
                raise WireError("order", "set before alive")
            obj, bad = _make_object(params)
            if obj.session_id not in alive:
                raise WireError("set_not_alive", f"set for session {obj.session_id} not alive")
            if obj.session_id in objects:
                raise WireError("duplicate", f"two sets for session {obj.session_id}")
            objects[obj.session_id] = obj
            if bad:
                nonfinite.append(obj.session_id)
        else:  # fseq
            if alive is None:
                raise WireError("missing_alive", "fseq without alive")
            fseq = params[1]
    if alive is None:
        raise WireError("missing_alive", "bundle without alive")
    if fseq is None:
        raise WireError("missing_fseq", "bundle without fseq")
    return TuioBundle(source, alive, objects, fseq, tuple(nonfinite))


def _message(args: list[tuple[object, str]]) -> object:
    builder = OscMessageBuilder(address=TUIO_2DOBJ)
    for value, tag in args:
        builder.add_arg(value, tag)
    return builder.build()


def build_tuio(
    source: str | None,
    objects: Mapping[int, TuioObject] | Iterable[TuioObject],
    fseq: int,
    alive: Iterable[int] | None = None,
) -> bytes:
    """Build one reacTIVision-style ``/tuio/2Dobj`` bundle: ``[source] alive set* fseq``.

    ``alive`` defaults to the session ids of ``objects`` (reacTIVision lists every current id
    in ``alive`` and sends ``set`` only for objects updated in the frame, so pass ``alive`` to
    include ids without a ``set``). The time tag is "immediately" (1), as reacTIVision's
    ``BeginBundleImmediate``. One bundle is built whatever the number of objects (reacTIVision
    would split at its UDP size). Values are sent as float32. Raises :class:`WireError`
    (``type``, ``range``, ``nan``) for values that cannot be sent.
    """
    objs = list(objects.values() if isinstance(objects, Mapping) else objects)
    for obj in objs:
        if not isinstance(obj, TuioObject):
            raise WireError("type", f"expected TuioObject, got {type(obj).__name__}")
    ids = [o.session_id for o in objs] if alive is None else list(alive)
    bb = OscBundleBuilder(IMMEDIATELY)
    if source is not None:
        if not isinstance(source, str) or not source.isascii() or "\x00" in source:
            raise WireError("type", f"source must be an ASCII string, got {source!r}")
        bb.add_content(_message([("source", "s"), (source, "s")]))
    alive_args = [(_check_int(i, *_INT32, "alive id"), "i") for i in ids]
    bb.add_content(_message([("alive", "s"), *alive_args]))
    for obj in objs:
        ints = [_check_int(v, *_INT32, "id") for v in (obj.session_id, obj.class_id)]
        floats = (obj.x, obj.y, obj.angle, obj.vx, obj.vy, obj.va, obj.accel, obj.rot_accel)
        args = [("set", "s")] + [(v, "i") for v in ints]
        args += [(_check_float32(v, "set value"), "f") for v in floats]
        bb.add_content(_message(args))
    bb.add_content(_message([("fseq", "s"), (_check_int(fseq, *_INT32, "fseq"), "i")]))
    return bb.build().dgram
