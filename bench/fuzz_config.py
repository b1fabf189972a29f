"""Seeded fuzz of every config loader: mutations of valid TOML configs (DESIGN.md section 6).

Each loader gets ``--n`` documents (default 100,000) made from its valid default config by
1-3 random mutations. About 85 % are value-level mutations of the parsed table: a value
replaced by NaN, inf, a negative, a huge integer, a wrong type, a date, a list or a table; a
key deleted; an unknown key added; a table replaced by a scalar. The others are byte-level
mutations of the TOML text: truncation, a flipped, inserted or deleted byte, a duplicated
line, bytes that are not UTF-8. Each document goes through the loader's real path:
the generated ``Shell.config`` of the shells and the emulators,
``load_profile`` of the launcher. Only the TOML reader is replaced, by one that parses the
current document.

Each document must give a valid config or the loader's typed error (``ConfigError``,
``ConfigError``). Any other exception is a failure. So is an accepted config that holds a
NaN or an infinity. The script prints counts by outcome, the time per loader and one example
per failure kind. Exit status 1 if any loader failed.

    .venv/bin/python bench/fuzz_config.py [--n 100000] [--seed 1] [--loaders gateway,camera]
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import io
import json
import math
import random
import sys
import tempfile
import time
import tomllib
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# ---------------------------------------------------------------------------- the fake reader


class _Doc:
    """The document under test: TOML bytes, parsed by the real tomllib on each read, or an
    already parsed table (value-level mutations hold only TOML types, so parsing their text
    would give the same table back: skipped for speed)."""

    data: bytes | dict[str, Any] = b""


class _FakeToml:
    TOMLDecodeError = tomllib.TOMLDecodeError

    @staticmethod
    def load(_f) -> dict[str, Any]:
        if isinstance(_Doc.data, dict):
            return _Doc.data
        return tomllib.load(io.BytesIO(_Doc.data))

    @staticmethod
    def loads(_s: str) -> dict[str, Any]:
        if _s:  # a real file the document refers to (a profile's vars_from), not the dummy
            return tomllib.loads(_s)
        if isinstance(_Doc.data, dict):
            return _Doc.data
        try:
            text = _Doc.data.decode()  # as the reader decodes the file's bytes
        except UnicodeDecodeError as exc:
            raise tomllib.TOMLDecodeError(f"not UTF-8: {exc}") from None
        return tomllib.loads(text)


# ---------------------------------------------------------------------------- TOML writer


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, dt.datetime | dt.date | dt.time):
        return v.isoformat()
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def dumps(doc: dict[str, Any]) -> str:
    """TOML text for ``doc``: one ``key = value`` line per top-level key (inline tables)."""
    return "".join(f"{json.dumps(str(k))} = {_value(v)}\n" for k, v in doc.items())


# ---------------------------------------------------------------------------- mutations

NASTY: list[Any] = [
    math.nan,
    math.inf,
    -math.inf,
    0,
    0.0,
    -0.0,
    -1,
    -1.5,
    1,
    2**31,
    2**63 - 1,
    -(2**63),
    5e-324,
    1e308,
    True,
    False,
    "",
    " ",
    "nan",
    "inf",
    "1.0",
    "127.0.0.1:8888",
    "a b",
    "x" * 300,
    "\u00e9\u00e8",
    "tcp/127.0.0.1:7447",
    "127.0.0.1:0",
    ":",
    "[::1]:9",
    [],
    [1],
    [1, 2],
    [1, 2, 3],
    [math.nan, 0],
    ["a", "b"],
    [[1, 2]],
    {},
    {"k": 1},
    {"x": math.nan},
    dt.datetime(2020, 1, 1, 12, 0),
    dt.date(2020, 1, 1),
    dt.time(12, 0),
]
UNKNOWN_KEYS = ["bogus", "mode", "x", "", "Port", "__class__", "gain", "espino ", "é"]


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path to a value inside nested dicts/lists."""
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            out.append((*prefix, k))
            out.extend(_paths(v, (*prefix, k)))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out.append((*prefix, i))
            out.extend(_paths(v, (*prefix, i)))
    return out


def _tables(node: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix] if isinstance(node, dict) else []
    if isinstance(node, dict):
        for k, v in node.items():
            out.extend(_tables(v, (*prefix, k)))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out.extend(_tables(v, (*prefix, i)))
    return out


def _copy(node: Any) -> Any:
    """Deep copy of TOML data (dicts, lists, immutable scalars); faster than copy.deepcopy."""
    if isinstance(node, dict):
        return {k: _copy(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_copy(v) for v in node]
    return node


def _get(node: Any, path: tuple) -> Any:
    for p in path:
        node = node[p]
    return node


def _numeric(rng: random.Random, v: float) -> Any:
    return rng.choice(
        [
            -v,
            v * 1e6,
            v * 1e-6,
            v + 1e-9,
            v - 1,
            int(v) if math.isfinite(v) else v,
            float(v),
            v * 1e300,
        ]
    )


def _container(x: Any) -> Any:
    return dict(x) if isinstance(x, dict) else list(x)


def mutate_value(
    rng: random.Random, doc: dict[str, Any], paths: list[tuple], tables: list[tuple]
) -> dict[str, Any]:
    """One mutation of ``doc`` at a path of the base document; copy-on-write along the path
    (``doc`` is not modified). A path that an earlier mutation removed leaves ``doc`` as is."""
    op = rng.random()
    path = (*rng.choice(tables), rng.choice(UNKNOWN_KEYS)) if op < 0.12 else rng.choice(paths)
    root = dict(doc)
    node = root
    try:
        for p in path[:-1]:
            child = _container(node[p])
            node[p] = child
            node = child
        key = path[-1]
        if op < 0.12:  # unknown key in some table
            if not isinstance(node, dict):
                return doc
            node[key] = _copy(rng.choice(NASTY))
            return root
        old = node[key]
    except (KeyError, IndexError, TypeError):
        return doc
    if op < 0.22:  # delete
        del node[key]
    elif op < 0.40 and isinstance(old, int | float) and not isinstance(old, bool):
        node[key] = _numeric(rng, old)
    elif op < 0.45:  # wrap in a list / a table
        node[key] = rng.choice([[old], {"v": old}])
    elif op < 0.50 and isinstance(old, str):
        node[key] = rng.choice(
            [
                old + " ",
                " " + old,
                old[: len(old) // 2],
                old * 40,
                old.upper(),
                old.replace(".", ":"),
                old + ":0",
                old + ":99999",
            ]
        )
    else:  # replace with a nasty value
        node[key] = _copy(rng.choice(NASTY))
    return root


def mutate_bytes(rng: random.Random, text: bytes) -> bytes:
    b = bytearray(text)
    op = rng.randrange(7)
    i = rng.randrange(len(b) + 1)
    if op == 0:
        return bytes(b[:i])
    if op == 1 and b:
        b[min(i, len(b) - 1)] ^= 1 << rng.randrange(8)
    elif op == 2:
        b[i:i] = bytes([rng.choice(b"=[]{}\"'#.,\n\\ 0a\x00\xff")])
    elif op == 3 and b:
        del b[min(i, len(b) - 1)]
    elif op == 4:
        lines = bytes(b).splitlines(keepends=True)
        if lines:
            j = rng.randrange(len(lines))
            lines.insert(j, lines[j])
        return b"".join(lines)
    elif op == 5:
        b[i:i] = rng.choice([b"\xff\xfe", b"\xc3", b"\xed\xa0\x80"])  # not UTF-8
    else:
        b[i:i] = rng.choice([b"nan", b"inf", b"-", b"1e999", b"0x", b"true", b'"""'])
    return bytes(b)


# ---------------------------------------------------------------------------- the loaders


def _non_finite(obj: Any) -> bool:
    if isinstance(obj, float):
        return not math.isfinite(obj)
    if isinstance(obj, str | int | bool) or obj is None:
        return False
    if isinstance(obj, dict):
        return any(_non_finite(v) for v in obj.values())
    if isinstance(obj, list | tuple):
        return any(_non_finite(v) for v in obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return any(_non_finite(getattr(obj, f.name)) for f in dataclasses.fields(obj))
    return False


def _plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    return obj


@dataclasses.dataclass
class Loader:
    name: str
    base: dict[str, Any]  # a valid document
    load: Callable[[], Any]  # reads _Doc, returns the config object
    typed: tuple[type[BaseException], ...]  # the loader's own error types


def loaders(tmp: Path) -> list[Loader]:
    import components.controller.main as controller_main
    import components.estimator.main as estimator_main
    import components.gateway.main as gateway_main
    import components.settings as settings
    import components.vision_bridge.main as bridge_main
    import deploy.profile as profile
    import firmware_sim.camera_main as camera_main
    import firmware_sim.main as firmware_main
    from components.controller.config import ControllerConfig
    from components.estimator.config import EstimatorConfig
    from components.gateway.config import GatewayConfig
    from components.vision_bridge.config import BridgeConfig
    from firmware_sim.config import CameraConfig, SimConfig

    settings.tomllib = _FakeToml
    dummy = tmp / "doc.toml"
    dummy.write_text("")
    cfg = ["--config", str(dummy)]

    def shell_loader(name, module, cls, table, base=None):
        args = module.SHELL.parse(cfg)
        body = base or _plain(dataclasses.asdict(cls()))
        return Loader(
            name, {table: body}, lambda: module.SHELL.config(args), (settings.ConfigError,)
        )

    fw_args = firmware_main.SHELL.parse([*cfg, "--no-bus"])
    cam_args = camera_main.SHELL.parse(cfg)
    controller_base = {
        "law": "sta",
        "trajectory": "circle",
        "stale_ms": 150.0,
        "stop_rate_hz": 20.0,
        "recovery": "resume",
        "first_dt_ms": 10.0,
        "h": 0.1,
        "r": 0.05,
        "d": 0.272,
        "d_right": 187.0,
        "d_left": 187.0,
        "L": 8.0,
        "trajectory_params": {"radius": 0.7, "period": 60.0, "center": [0.0, 0.0]},
        "gains": {"k1": [1.5, 1.5], "k2": 0.5},
    }
    return [
        Loader(
            "firmware_sim",
            _plain(dataclasses.asdict(SimConfig())),
            lambda: firmware_main.SHELL.config(fw_args),
            (settings.ConfigError,),
        ),
        Loader(
            "camera_sim",
            {
                **_plain(dataclasses.asdict(CameraConfig())),
                "occlude_at": 2.0,
                "jump_at": 1.0,
                "jump_m": [0.3, 0.0, 0.1],
            },
            lambda: camera_main.SHELL.config(cam_args),
            (settings.ConfigError,),
        ),
        shell_loader("gateway", gateway_main, GatewayConfig, "gateway"),
        shell_loader(
            "vision_bridge",
            bridge_main,
            BridgeConfig,
            "vision_bridge",
            {**_plain(dataclasses.asdict(BridgeConfig())), "udp_port": 3333},
        ),
        shell_loader("estimator", estimator_main, EstimatorConfig, "estimator"),
        shell_loader(
            "controller", controller_main, ControllerConfig, "controller", controller_base
        ),
        Loader(
            "deploy_profile",
            tomllib.loads((ROOT / "deploy/profiles/sim.toml").read_text()),
            lambda: profile.load_profile(dummy),
            (profile.ConfigError,),
        ),
    ]


# ---------------------------------------------------------------------------- the run


def fuzz(loader: Loader, n: int, seed: int) -> tuple[Counter, dict[str, str], float]:
    rng = random.Random(f"{seed}:{loader.name}")
    snapshot = _copy(loader.base)
    paths, tables = _paths(loader.base), _tables(loader.base)
    base_text = dumps(loader.base).encode()
    _Doc.data = base_text
    loader.load()  # the base document must be valid
    outcomes: Counter[str] = Counter()
    examples: dict[str, str] = {}
    t0 = time.perf_counter()
    for _ in range(n):
        if rng.random() < 0.85:
            doc = loader.base
            for _ in range(rng.choice((1, 1, 2, 3))):
                doc = mutate_value(rng, doc, paths, tables)
            data = _copy(doc) if doc is loader.base else dict(doc)
        else:
            data = base_text
            for _ in range(rng.choice((1, 1, 2, 3))):
                data = mutate_bytes(rng, data)
        _Doc.data = data
        try:
            config = loader.load()
        except loader.typed:
            outcomes["rejected (typed error)"] += 1
            continue
        except SystemExit as exc:
            kind = f"FAIL SystemExit {exc.code}"
        except Exception as exc:  # what the fuzz looks for
            kind = f"FAIL {type(exc).__name__}"
            examples.setdefault(kind, f"{exc!s:.120} <- {_show(data)}")
        else:
            if _non_finite(config):
                kind = "FAIL accepted a NaN/inf"
                examples.setdefault(kind, _show(data))
            else:
                outcomes["valid"] += 1
                continue
        outcomes[kind] += 1
    assert loader.base == snapshot, f"{loader.name}: a loader modified its input in place"
    return outcomes, examples, time.perf_counter() - t0


def _show(data: bytes | dict[str, Any]) -> str:
    text = data if isinstance(data, bytes) else dumps(data).encode()
    return repr(text[:400])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=100_000, help="documents per loader")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--loaders", help="comma-separated subset (default: all)")
    args = p.parse_args(argv)
    import logging

    logging.disable(logging.CRITICAL)
    failed = False
    with tempfile.TemporaryDirectory() as tmp:
        chosen = loaders(Path(tmp))
        if args.loaders:
            names = set(args.loaders.split(","))
            chosen = [ld for ld in chosen if ld.name in names]
        total = 0.0
        for loader in chosen:
            outcomes, examples, secs = fuzz(loader, args.n, args.seed)
            total += secs
            fails = sum(v for k, v in outcomes.items() if k.startswith("FAIL"))
            failed |= fails > 0
            parts = ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items()))
            print(f"{loader.name:15} n={args.n} {secs:6.1f} s  {parts}")
            for kind, example in examples.items():
                print(f"    {kind}: {example}")
        print(f"total {total:.1f} s, {'FAILURES' if failed else 'no failures'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
