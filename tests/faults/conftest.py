"""Fault-suite harness: the real emulated stack under ``deploy/launch`` with fault proxies.

:func:`fault_profile` derives a profile from ``deploy/profiles/sim.toml``: a UDP fault proxy
(``deploy.faultproxy``) is put on each UDP link (camera -> bridge, gateway -> ESPino) by
pointing the sender at the proxy, and restart policies can be changed per process. The
profile is written to the test's directory and started with ``deploy/launch`` on free ports.
An observer session records every message of the robot with its arrival time.
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import threading
import time
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import msgpack
import pytest
from support import free_port

from components.core import metrics

REPO = Path(__file__).resolve().parents[2]
SIM = REPO / "deploy" / "profiles" / "sim.toml"
COMPONENTS = ("firmware_sim", "gateway", "camera_sim", "vision_bridge", "estimator", "controller")


# -- profile writing ---------------------------------------------------------------------------
def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {v!r} as TOML")


def dump_profile(doc: Mapping[str, Any]) -> str:
    """TOML text of a profile document (tables of scalars/lists, ``[[process]]`` array)."""
    out = []
    for table in ("profile", "bus", "vars"):
        if table in doc:
            out.append(f"[{table}]")
            out += [f"{k} = {_toml_value(v)}" for k, v in doc[table].items()]
            out.append("")
    for proc in doc["process"]:
        out.append("[[process]]")
        out += [f"{k} = {_toml_value(v)}" for k, v in proc.items()]
        out.append("")
    return "\n".join(out)


def _proxy_args(
    name: str, listen_var: str, forward_var: str, faults: Mapping[str, Any], schedule: str | None
) -> list[str]:
    args = [
        "-m",
        "deploy.faultproxy",
        "--listen",
        f"127.0.0.1:{{{listen_var}}}",
        "--forward",
        f"127.0.0.1:{{{forward_var}}}",
        "--stats",
        f"{{run_dir}}/{name}.json",
    ]
    for key, value in faults.items():
        args += [f"--{key.replace('_', '-')}", str(value)]
    if schedule:
        args += ["--schedule", schedule]
    return args


def fault_profile(
    path: Path,
    camera_faults: Mapping[str, Any] | None = None,
    wheel_faults: Mapping[str, Any] | None = None,
    camera_schedule: str | None = None,
    process_overrides: Mapping[str, Mapping[str, Any]] | None = None,
    extra_args: Mapping[str, list[str]] | None = None,
) -> Path:
    """Write the sim profile with fault proxies on both UDP links to ``path``."""
    doc = tomllib.loads(SIM.read_text())
    doc["profile"]["name"] = "sim-faults"
    procs = []
    for name, listen, forward, faults, sched in (
        ("proxy-camera", "tuio_proxy_port", "tuio_port", camera_faults or {}, camera_schedule),
        ("proxy-wheels", "espino_proxy_port", "espino_port", wheel_faults or {}, None),
    ):
        procs.append(
            {
                "name": name,
                "component": name.replace("-", "_"),
                "command": [sys.executable, *_proxy_args(name, listen, forward, faults, sched)],
                "ready": "started",
                "restart": "no",
                "critical": True,
            }
        )
    for proc in doc["process"]:
        proc = dict(proc)
        proc.update((process_overrides or {}).get(proc["component"], {}))
        proc["args"] = list(proc.get("args", [])) + list(
            (extra_args or {}).get(proc["component"], [])
        )
        procs.append(proc)
    doc["process"] = procs
    doc["vars"]["tuio_proxy_port"] = 0
    doc["vars"]["espino_proxy_port"] = 0
    # The senders' destinations (sim.toml's camera_dest_port / gateway_dest_port) -> the proxies.
    doc["vars"]["camera_dest_port"] = "{tuio_proxy_port}"
    doc["vars"]["gateway_dest_port"] = "{espino_proxy_port}"
    path.write_text(dump_profile(doc))
    return path


# -- the running stack ---------------------------------------------------------------------------
class Stack:
    """``deploy/launch <profile>`` on free ports plus an observer recording every message."""

    def __init__(
        self, profile: Path, run_dir: Path, robot: str = "ddr1", launch_args: tuple[str, ...] = ()
    ) -> None:
        from components import bus

        self.bus = bus
        self.robot = robot
        self.run_dir = run_dir
        self.port = free_port()
        udp = [free_port(socket.SOCK_DGRAM) for _ in range(4)]
        self.ports = dict(
            zip(
                ("tuio_port", "espino_port", "tuio_proxy_port", "espino_proxy_port"),
                udp,
                strict=True,
            )
        )
        sets = [f"--set={k}={v}" for k, v in self.ports.items()]
        self.log = open(run_dir / "launch.log", "w")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(
            [
                str(REPO / "deploy" / "launch"),
                str(profile),
                "--port",
                str(self.port),
                "--robot",
                robot,
                "--run-dir",
                str(run_dir),
                *sets,
                *launch_args,
            ],
            cwd=REPO,
            stdout=self.log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        self.entries: list[tuple[int, str, dict[str, Any]]] = []
        self._lock = threading.Lock()
        ep = f"tcp/127.0.0.1:{self.port}"
        self.node = bus.Node(
            "faulttest", bus.BusOptions(robot=robot, connect=(ep,), listen=("tcp/127.0.0.1:0",))
        )
        prefix = f"ddr/{robot}/"
        self.node.subscribe_raw(f"ddr/{robot}/**", lambda k, p, t: self._on(k[len(prefix) :], p, t))

    def _on(self, topic: str, payload: bytes, t_recv: int) -> None:
        try:
            msg = msgpack.unpackb(payload, raw=False)
        except (ValueError, msgpack.ExtraData):
            return
        if isinstance(msg, dict):
            with self._lock:
                self.entries.append((t_recv, topic, msg))

    def wait_ready(self, timeout: float = 90.0) -> bool:
        return self.bus.wait_alive(self.node, COMPONENTS, timeout=timeout)

    def wait_tracking(self, timeout: float = 60.0) -> bool:
        """Until the controller publishes references (tracking has started)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.select("reference"):
                return True
            time.sleep(0.1)
        return False

    def select(self, topic: str, t0: int = 0, t1: int | None = None) -> list[tuple[int, dict]]:
        """(arrival ns, msg) of ``topic`` with ``t0 <= arrival < t1``."""
        with self._lock:
            return [
                (t, m)
                for t, tp, m in self.entries
                if tp == topic and t >= t0 and (t1 is None or t < t1)
            ]

    def pid_of(self, component: str) -> int | None:
        status = self.bus.query_status(self.node, component, timeout=2.0)
        return None if status is None else int(status["pid"])

    def status(self, component: str) -> dict | None:
        return self.bus.query_status(self.node, component, timeout=2.0)

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            rc = self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait()
        self.node.close()
        self.log.close()
        return rc


def tracking_error(stack: Stack, t0: int, t1: int) -> dict[str, float]:
    """``{"samples", "e_rms", "e_max"}`` of the truth samples true in ``[t0, t1)`` (ns).

    The run summary's definition (:func:`components.core.metrics.tracking_error`): truth ``p``
    at its ``t`` against the ``reference`` ``p_d`` linearly interpolated at that ``t``, inside
    the reference span; the window is the whole span bounded by ``t0 <= t < t1`` instead of
    the summary's second half. No sample gives NaN errors.
    """
    refs = [m for _, m in stack.select("reference")]
    truth = [m for _, m in stack.select("sim/truth")]
    err = metrics.tracking_error_of(refs, truth, window=metrics.WHOLE_SPAN, t_from=t0, t_until=t1)
    if not err.samples:
        return {"samples": 0, "e_rms": float("nan"), "e_max": float("nan")}
    return {"samples": err.samples, "e_rms": err.e_rms, "e_max": err.e_max}


def wheels_at_rest_since(stack: Stack, t0: int, tol: float = 0.05) -> int | None:
    """Arrival time of the first truth sample after t0 from which |wheel_speed| <= tol
    (rad/s) holds for every later sample; None if they never come to rest."""
    truth = stack.select("sim/truth", t0)
    rest = None
    for t, m in truth:
        if max(abs(w) for w in m["wheel_speed"]) <= tol:
            rest = t if rest is None else rest
        else:
            rest = None
    return rest


@pytest.fixture
def harness():
    """The harness functions (a test module cannot import this conftest by name)."""
    import types

    return types.SimpleNamespace(
        fault_profile=fault_profile,
        tracking_error=tracking_error,
        wheels_at_rest_since=wheels_at_rest_since,
    )


@pytest.fixture
def stack_factory(tmp_path):
    """``start(profile_path, *launch_args) -> Stack``; every stack is stopped after the test."""
    stacks: list[Stack] = []

    def start(profile: Path, *launch_args: str) -> Stack:
        run_dir = tmp_path / f"run{len(stacks)}"
        run_dir.mkdir()
        s = Stack(profile, run_dir, launch_args=launch_args)
        stacks.append(s)
        return s

    yield start
    for s in stacks:
        rc = s.stop()
        if rc not in (0, -signal.SIGTERM):
            print(f"launcher exited {rc}; log:\n{(s.run_dir / 'launch.log').read_text()[-3000:]}")
