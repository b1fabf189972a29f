"""Fuzz the wire parsers and the bus message decoder with a deterministic seed.

For each parser (``decode_m_frame``, ``decode_wheel_packet``, ``parse_tuio`` of
components.core.wire, and ``messages.decode`` over every bus topic) it feeds N inputs
(default 100,000) drawn from a mix of generators: random bytes of random length, mutations of
valid encodings (byte overwrites, bit flips, truncation, extension, splices, rotations),
valid encodings with NaN/inf/huge floats written in, and valid encodings. Each input must give
a valid value or a ``WireError`` / ``MessageError``; any other exception, or an accepted value
that breaks the parser's guarantees (finite values, ranges, alive/set consistency), is a failure.

Prints, per parser, how many inputs were accepted and rejected by reason, and the time taken;
exits 1 on any failure.

    .venv/bin/python bench/fuzz_parsers.py [--n 100000] [--seed 2017]
"""

from __future__ import annotations

import argparse
import logging
import math
import random
import struct
import sys
import time
from collections import Counter
from collections.abc import Callable

import msgpack

from components.core import messages
from components.core.messages import MessageError
from components.core.wire import (
    M_FRAME_MAX_ABS,
    TUIO_ANGLE_RANGE,
    TUIO_XY_RANGE,
    TuioBundle,
    TuioObject,
    WireError,
    build_tuio,
    decode_m_frame,
    decode_wheel_packet,
    encode_m_frame,
    parse_tuio,
)

SPECIAL_F32 = [
    struct.pack(">f", v) for v in (math.nan, math.inf, -math.inf, 1e30, -1e30, 0.0, -0.0, 5.0)
] + [b"\x7f\xc0\x00\x01", b"\xff\xff\xff\xff", b"\x00\x00\x00\x01"]


class _CountingHandler(logging.Handler):
    def __init__(self) -> None:
        super().__init__()
        self.count = 0

    def emit(self, record: logging.LogRecord) -> None:
        self.count += 1


def _mutate(rng: random.Random, data: bytes) -> bytes:
    d = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        op = rng.randrange(7)
        if op == 0 and d:  # overwrite a byte
            d[rng.randrange(len(d))] = rng.randrange(256)
        elif op == 1 and d:  # flip a bit
            d[rng.randrange(len(d))] ^= 1 << rng.randrange(8)
        elif op == 2 and d:  # truncate
            del d[rng.randrange(len(d)) :]
        elif op == 3:  # extend
            d += rng.randbytes(rng.choice((1, 2, 3, 4, 8, 16)))
        elif op == 4 and len(d) > 1:  # cut a slice out
            a = rng.randrange(len(d))
            del d[a : a + rng.randint(1, 16)]
        elif op == 5 and len(d) >= 4:  # write a special float / int at an aligned offset
            pos = rng.randrange(len(d) // 4) * 4
            ints = (-1, 0, 1, 2**31 - 1, -(2**31), 4, 8, 1000, -4)
            d[pos : pos + 4] = rng.choice([*SPECIAL_F32, struct.pack(">i", rng.choice(ints))])
        elif op == 6 and len(d) > 1:  # rotate
            k = rng.randrange(1, len(d))
            d = d[k:] + d[:k]
    return bytes(d)


# ---------------------------------------------------------------- generators


def _rand_m_frame(rng: random.Random) -> bytes:
    return encode_m_frame(
        rng.uniform(-1000, 1000),
        rng.uniform(-1000, 1000),
        rng.uniform(0, 2 * math.pi),
        rng.randrange(256),
    )


def gen_m_frame(rng: random.Random) -> bytes:
    kind = rng.random()
    if kind < 0.15:
        return _rand_m_frame(rng)
    if kind < 0.35:  # rotated, as UDP reordering in fig. A.6
        f = _rand_m_frame(rng)
        k = rng.randrange(14)
        return f[k:] + f[:k]
    if kind < 0.55:  # 14 random bytes with an 'M' somewhere
        d = bytearray(rng.randbytes(14))
        d[rng.randrange(14)] = 0x4D
        return bytes(d)
    if kind < 0.65:  # NaN/inf/huge payloads
        vals = [rng.choice((math.nan, math.inf, -math.inf, 1e20, 1.0)) for _ in range(3)]
        return struct.pack("<cfffB", b"M", *vals, rng.randrange(256))
    if kind < 0.85:
        return _mutate(rng, _rand_m_frame(rng))
    return rng.randbytes(rng.choice((0, 1, 13, 14, 14, 15, 28, rng.randrange(64))))


def gen_wheel(rng: random.Random) -> bytes:
    kind = rng.random()
    if kind < 0.4:
        return rng.randbytes(2)
    if kind < 0.8:
        return rng.randbytes(rng.choice((0, 1, 3, 4)))
    return rng.randbytes(rng.randrange(1500))


def _rand_obj(rng: random.Random, sid: int) -> TuioObject:
    return TuioObject(
        sid,
        rng.randrange(216),
        rng.random(),
        rng.random(),
        rng.uniform(0, 2 * math.pi),
        rng.uniform(-1, 1),
        rng.uniform(-1, 1),
        rng.uniform(-1, 1),
        rng.uniform(-5, 5),
        rng.uniform(-5, 5),
    )


def _rand_tuio(rng: random.Random) -> bytes:
    ids = rng.sample(range(1, 1000), rng.randint(0, 4))
    objs = [_rand_obj(rng, s) for s in ids if rng.random() < 0.9]
    source = rng.choice((None, "rtv@127.0.0.1", "rtv", "camera-sim@10.0.0.2"))
    return build_tuio(source, objs, rng.choice((-1, rng.randrange(2**31))), alive=ids)


def _osc_str(s: bytes) -> bytes:
    s += b"\x00"
    return s + b"\x00" * (-len(s) % 4)


def _rand_osc_message(rng: random.Random) -> bytes:
    address = rng.choice((b"/tuio/2Dobj", b"/tuio/2Dcur", b"/tuio/2Dblb", b"/x", b"/tuio/"))
    command = rng.choice((b"alive", b"set", b"fseq", b"source", b"bogus", b""))
    tags = (
        b","
        + rng.choice((b"s", b"si", b"ss", b"siiffffffff", b"sifffff", b"sfi", b"sb", b""))
        + (b"i" * rng.randrange(3))
    )
    body = b""
    for t in tags[1:]:
        if t == ord("s"):
            body += _osc_str(command if not body else rng.choice((b"rtv", b"\xff\xfe", b"")))
        elif t == ord("b"):
            body += struct.pack(">i", rng.choice((-8, 0, 4, 100))) + rng.randbytes(4)
        else:
            body += rng.choice([*SPECIAL_F32, rng.randbytes(4)])
    return _osc_str(address) + _osc_str(tags) + body


def _elements(dgram: bytes) -> list[bytes]:
    out, i = [], 16
    while i < len(dgram):
        (size,) = struct.unpack_from(">i", dgram, i)
        out.append(dgram[i + 4 : i + 4 + size])
        i += 4 + size
    return out


def _reshuffled_tuio(rng: random.Random) -> bytes:
    """Well-framed bundle whose valid messages are permuted, duplicated or dropped."""
    elems = _elements(_rand_tuio(rng)) + _elements(_rand_tuio(rng))[: rng.randint(0, 2)]
    op = rng.randrange(3)
    if op == 0:
        rng.shuffle(elems)
    elif op == 1 and elems:
        elems.insert(rng.randrange(len(elems) + 1), rng.choice(elems))
    elif elems:
        del elems[rng.randrange(len(elems))]
    return (
        b"#bundle\x00"
        + b"\x00" * 7
        + b"\x01"
        + b"".join(struct.pack(">i", len(e)) + e for e in elems)
    )


def gen_tuio(rng: random.Random) -> bytes:
    kind = rng.random()
    if kind < 0.15:
        return _rand_tuio(rng)
    if kind < 0.45:
        return _mutate(rng, _rand_tuio(rng))
    if kind < 0.6:
        return _reshuffled_tuio(rng)
    if kind < 0.85:  # structurally plausible bundles of random messages
        out = b"#bundle\x00" + rng.choice((b"\x00" * 7 + b"\x01", rng.randbytes(8)))
        for _ in range(rng.randint(0, 6)):
            m = _rand_osc_message(rng) if rng.random() < 0.9 else _rand_tuio(rng)
            size = len(m) if rng.random() < 0.9 else rng.choice((-4, 0, 3, len(m) + 4, 2**31 - 1))
            out += struct.pack(">i", size) + m
        return out
    if kind < 0.93:
        return b"#bundle\x00" + rng.randbytes(rng.randrange(0, 200))
    return rng.randbytes(rng.randrange(0, 300))


_MSG_TOPICS = sorted(messages.SCHEMAS)
_SAMPLE_VALUES = (
    0,
    1,
    -1,
    2**40,
    0.5,
    -3.0,
    math.nan,
    math.inf,
    True,
    None,
    "x",
    "velocity",
    [0.1, 0.2],
    [1],
    [128, 128],
    [0.0, math.nan],
    {},
    b"\x00",
)


def _valid_message(rng: random.Random, topic: str) -> dict:
    msg: dict = {}
    n = rng.choice((1, 5))  # one length for the lists of a message (contract.SAME_LENGTH)
    for f in messages.SCHEMAS[topic]:
        if not f.required and rng.random() < 0.5:
            continue
        msg[f.name] = {
            "int": rng.randrange(2**31),
            "time": rng.randrange(2**62),
            "float": rng.uniform(-10, 10),
            "vec2": [rng.uniform(-5, 5), rng.uniform(-5, 5)],
            "vec2_or_nil": rng.choice((None, [rng.random(), rng.random()])),
            "bool": rng.random() < 0.5,
            "str": rng.choice(f.choices) if f.choices else rng.choice(("sta", "kf", "circle")),
            "bytes2": [rng.randrange(256), rng.randrange(256)],
            "ints": [rng.randrange(-(2**31), 2**31) for _ in range(rng.choice((2, 17)))],
            "floats": [rng.uniform(-5, 5) for _ in range(n)],
            "strs": [rng.choice(("r01", "r02", "fleet")) for _ in range(n)],
        }[f.kind]
    return msg


def gen_message(rng: random.Random) -> tuple[str, bytes]:
    topic = rng.choice(_MSG_TOPICS)
    msg = _valid_message(rng, topic)
    kind = rng.random()
    if kind < 0.15:
        return topic, msgpack.packb(msg)
    if kind < 0.55:  # a field replaced by a value of any type, or removed, or added
        name = rng.choice([*msg, "extra"])
        if rng.random() < 0.2:
            msg.pop(name, None)
        else:
            msg[name] = rng.choice(_SAMPLE_VALUES)
        return topic, msgpack.packb(msg)
    if kind < 0.85:
        return topic, _mutate(rng, msgpack.packb(msg))
    return topic, rng.randbytes(rng.randrange(0, 300))


def decode_message(data: tuple[str, bytes]) -> dict:
    return messages.decode(*data)


# ---------------------------------------------------------------- invariants of accepted values


def check_m_frame(data: bytes, frame) -> None:
    assert len(data) == 14 and 0x4D in data
    assert all(
        math.isfinite(v) and abs(v) <= M_FRAME_MAX_ABS for v in (frame.x, frame.y, frame.theta)
    )
    assert 0 <= frame.count <= 255


def check_wheel(data: bytes, value) -> None:
    assert len(data) == 2 and bytes(value) == data


def check_tuio(data: bytes, bundle) -> None:
    if bundle is None:
        return
    assert isinstance(bundle, TuioBundle)
    assert len(set(bundle.alive)) == len(bundle.alive)
    assert set(bundle.objects) <= set(bundle.alive)
    for sid, obj in bundle.objects.items():
        assert sid == obj.session_id
        assert TUIO_XY_RANGE[0] <= obj.x <= TUIO_XY_RANGE[1]
        assert TUIO_XY_RANGE[0] <= obj.y <= TUIO_XY_RANGE[1]
        assert TUIO_ANGLE_RANGE[0] <= obj.angle <= TUIO_ANGLE_RANGE[1]
        assert all(math.isfinite(v) for v in (obj.vx, obj.vy, obj.va, obj.accel, obj.rot_accel))
    assert isinstance(bundle.fseq, int)


def check_message(data: tuple[str, bytes], msg) -> None:
    topic = data[0]
    for f in messages.SCHEMAS[topic]:
        if f.required:
            assert f.name in msg
        value = msg.get(f.name)
        if f.kind in ("float", "vec2", "vec2_or_nil") and value is not None:
            values = value if isinstance(value, list) else [value]
            assert all(math.isfinite(v) and abs(v) <= messages.MAX_ABS for v in values)


PARSERS: list[tuple[str, Callable, Callable, Callable]] = [
    ("m_frame", gen_m_frame, decode_m_frame, check_m_frame),
    ("wheel_packet", gen_wheel, decode_wheel_packet, check_wheel),
    ("tuio", gen_tuio, parse_tuio, check_tuio),
    ("bus_message", gen_message, decode_message, check_message),
]


def fuzz(name, gen, parse, check, n: int, seed: int) -> tuple[Counter, float, list[str]]:
    rng = random.Random(f"{seed}:{name}")
    counts: Counter = Counter()
    failures: list[str] = []
    t0 = time.perf_counter()
    for _ in range(n):
        data = gen(rng)
        try:
            value = parse(data)
        except (WireError, MessageError) as exc:
            counts[f"rejected.{exc.reason}"] += 1
            continue
        except Exception as exc:  # the point of a fuzz run is to catch these
            counts["CRASH"] += 1
            if len(failures) < 5:
                failures.append(f"{type(exc).__name__}: {exc} on {data!r}")
            continue
        try:
            check(data, value)
        except AssertionError:
            counts["INVALID"] += 1
            if len(failures) < 5:
                failures.append(f"accepted invalid value {value!r} from {data!r}")
            continue
        counts["ignored (other profile)" if value is None else "accepted"] += 1
    return counts, time.perf_counter() - t0, failures


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100_000, help="inputs per parser (100000)")
    ap.add_argument("--seed", type=int, default=2017, help="random seed (2017)")
    args = ap.parse_args(argv)
    handler = _CountingHandler()
    logging.getLogger().addHandler(handler)
    logging.getLogger().setLevel(logging.WARNING)
    bad = 0
    total_t = 0.0
    for name, gen, parse, check in PARSERS:
        counts, elapsed, failures = fuzz(name, gen, parse, check, args.n, args.seed)
        total_t += elapsed
        print(f"{name}: {args.n} inputs in {elapsed:.1f} s ({1e6 * elapsed / args.n:.1f} us each)")
        for key, count in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])):
            print(f"  {key:28s} {count:8d}")
        for f in failures:
            print(f"  FAILURE {f}")
        bad += counts["CRASH"] + counts["INVALID"]
    print(f"log records emitted by the parsers: {handler.count}")
    print(f"total {total_t:.1f} s, seed {args.seed}: {'OK' if bad == 0 else f'{bad} FAILURES'}")
    return 0 if bad == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
