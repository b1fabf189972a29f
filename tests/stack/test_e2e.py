"""End to end: firmware_sim, camera emulator, bridge, estimator, controller, gateway as real
processes on loopback (free ports), tracking the thesis circle (R = 0.7 m, T = 60 s).

The error is the true point p (``sim/truth``, 200 Hz, interpolated) against the reference
``p_d`` at the reference's wall time ``t`` (the capture time of the frame it was computed for,
plus the controller's prediction horizon ``predict_ms``), over the second half of the run.
Bounds (issue 4): STA with the realistic camera (30 fps, 1 px quantisation, noise, 30 ms
latency, lost frames) < 20 mm; STA with an ideal camera at 200 Hz < 2 mm; CTA through voltages
(MD25 regulation off) with the Kalman filter < 12 mm (measured 6.3-7.7 mm; the issue asks for
a stated bound).

The processes get the sim profile's live tuning (``deploy/config``: controller gains and
prediction per law, estimator and bridge latency per camera; the reasons are in
deploy/config/README.md), its camera scale and its start pose, so these tests measure what
``make run`` runs.
"""

from __future__ import annotations

import json
import socket
import threading
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from support import free_port, wait_until

from components import bus

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "deploy" / "config"
_VARS = tomllib.loads((ROOT / "deploy" / "profiles" / "sim.toml").read_text())["vars"]
# Second half of a 30 s run: 15 s, a quarter of the circle.
DURATION_S = 30.0
# The sim profile's start: at rest, point p on p_d(0) = (0.7, 0), heading +y.
START = ("--x", str(_VARS["x0"]), "--y", str(_VARS["y0"]), "--theta", str(_VARS["theta0"]))
# The sim profile's camera scale, given to the camera and the bridge alike.
SCALE = ("--px-per-m", str(_VARS["px_per_m"]))


class Recorder:
    """Keeps (t, p) of sim/truth and (t, p_d) of reference, and gateway/sent stamps."""

    def __init__(self, node: bus.Node) -> None:
        self.lock = threading.Lock()
        self.truth: list[tuple[int, float, float]] = []
        self.ref: list[tuple[int, float, float]] = []
        self.latency: list[int] = []
        self.stops = 0
        self.cmd: list[tuple[int, int, float, float, float, float]] = []
        self.wheels: list[tuple[int, float, float, float]] = []
        node.subscribe(bus.CMD_WHEELS, self._cmd)
        node.subscribe(bus.TRUTH, self._truth)
        node.subscribe(bus.REFERENCE, self._ref)
        node.subscribe(bus.GATEWAY_SENT, self._sent)

    def _truth(self, m: dict) -> None:
        with self.lock:
            self.truth.append((m["t"], m["p"][0], m["p"][1]))
            self.wheels.append((m["t"], *m["wheel_speed"], m["theta"]))

    def _cmd(self, m: dict) -> None:
        if not m["stopped"]:
            with self.lock:
                self.cmd.append((m["t"], m["t_capture"], m["right"], m["left"], *m["e1"]))

    def _ref(self, m: dict) -> None:
        with self.lock:
            self.ref.append((m["t"], m["p_d"][0], m["p_d"][1]))

    def _sent(self, m: dict) -> None:
        with self.lock:
            if m["stopped"]:
                self.stops += 1
            else:
                self.latency.append(m["t"] - m["t_capture"])

    def errors(self, t_from: int) -> tuple[np.ndarray, np.ndarray]:
        """(t [ns], |p - p_d| [m]) for the references from ``t_from`` inside the truth span."""
        with self.lock:
            truth = np.array(sorted(self.truth), dtype=float).reshape(-1, 3)
            ref = np.array([r for r in self.ref if r[0] >= t_from], dtype=float).reshape(-1, 3)
        if len(truth) < 2:
            return np.zeros(0), np.zeros(0)
        ref = ref[(ref[:, 0] >= truth[0, 0]) & (ref[:, 0] <= truth[-1, 0])]
        px = np.interp(ref[:, 0], truth[:, 0], truth[:, 1])
        py = np.interp(ref[:, 0], truth[:, 0], truth[:, 2])
        return ref[:, 0], np.hypot(px - ref[:, 1], py - ref[:, 2])


def run_stack(
    hub, procs, law: str, camera: str, fps: int, regulation: str, duration: float = DURATION_S
) -> dict:
    esp_port = free_port(socket.SOCK_DGRAM)
    cam_port = free_port(socket.SOCK_DGRAM)
    rec = Recorder(hub)
    args = hub.args
    procs(
        "firmware_sim",
        "firmware_sim.main",
        *args,
        "--udp-port",
        esp_port,
        "--regulation",
        regulation,
        *START,
    )
    procs("gateway", "components.gateway.main", *args, "--espino", f"127.0.0.1:{esp_port}")
    procs(
        "controller",
        "components.controller.main",
        *args,
        "--config",
        CONFIG / f"controller-sim-{law}.toml",
        "--law",
        law,
        "--trajectory",
        "circle",
        "--radius",
        "0.7",
        "--period",
        "60",
    )
    procs(
        "estimator",
        "components.estimator.main",
        *args,
        "--config",
        CONFIG / f"estimator-sim-{camera}.toml",
    )
    procs(
        "vision_bridge",
        "components.vision_bridge.main",
        *args,
        "--config",
        CONFIG / f"bridge-sim-{camera}.toml",
        "--udp-port",
        cam_port,
        *SCALE,
    )
    names = ["firmware_sim", "gateway", "controller", "estimator", "vision_bridge"]
    assert bus.wait_alive(hub, names, 30.0), f"not alive: {set(names) - hub.alive()}"
    # The camera last: tracking starts with its first frame.
    procs(
        "camera_sim",
        "firmware_sim.camera_main",
        *args,
        "--preset",
        camera,
        "--fps",
        fps,
        "--port",
        cam_port,
        *SCALE,
    )
    assert wait_until(lambda: rec.ref, 30.0), "no reference: the loop did not start"
    t_start = rec.ref[0][0]
    time.sleep(duration)
    with rec.lock:
        np.savez(
            procs.logs / "run.npz",
            truth=np.array(rec.truth, dtype=float),
            ref=np.array(rec.ref, dtype=float),
            t_start=t_start,
            cmd=np.array(rec.cmd, dtype=float),
            wheels=np.array(rec.wheels, dtype=float),
        )
    _, e = rec.errors(t_start + int(duration / 2 * 1e9))
    lat = np.array(rec.latency, dtype=float) / 1e6
    status = {n: bus.query_status(hub, n) for n in ("vision_bridge", "controller", "gateway")}
    out = {
        "law": law,
        "camera": camera,
        "fps": fps,
        "duration": duration,
        "samples": int(e.size),
        "e_max": float(e.max()) if e.size else float("inf"),
        "e_rms": float(np.sqrt(np.mean(e**2))) if e.size else float("inf"),
        "latency_ms": {
            "p50": float(np.percentile(lat, 50)),
            "p99": float(np.percentile(lat, 99)),
            "max": float(lat.max()),
        },
        "frames": {
            k: status["vision_bridge"]["counters"].get(k, 0)
            for k in ("received", "held", "rejected", "lost")
        },
        "controller_starts": status["controller"]["starts"],
        "controller_dropped": status["controller"]["counters"].get("dropped", 0),
        "gateway_stops": rec.stops,
    }
    print(json.dumps(out, indent=2))
    # Error profile over the whole run, 3 s windows (printed with -s, for diagnosis).
    t_all, e_all = rec.errors(t_start)
    t_all = (t_all - t_start) / 1e9
    for a in range(0, int(duration), 3):
        m = (t_all >= a) & (t_all < a + 3)
        if m.any():
            print(
                f"  {a:3d}-{a + 3:3d} s: e_max {e_all[m].max() * 1e3:8.2f} mm, "
                f"e_mean {e_all[m].mean() * 1e3:7.2f} mm"
            )
    return out


def _save(tmp_path, out):
    (tmp_path / "summary.json").write_text(json.dumps(out, indent=2))


def test_sta_circle_realistic_camera_within_20_mm(hub, procs, tmp_path):
    out = run_stack(hub, procs, "sta", "realistic", 30, "on")
    _save(tmp_path, out)
    assert out["samples"] > 0.4 * DURATION_S * 30
    assert out["e_max"] < 0.020, out  # measured 2.9-3.3 mm
    assert out["controller_starts"] >= 1


def test_sta_circle_ideal_camera_200_hz_within_2_mm(hub, procs, tmp_path):
    out = run_stack(hub, procs, "sta", "ideal", 200, "on")
    _save(tmp_path, out)
    assert out["samples"] > 0.4 * DURATION_S * 200
    assert out["e_max"] < 0.002, out  # measured 0.4-0.6 mm


def test_cta_circle_voltages_kalman_within_15_mm(hub, procs, tmp_path):
    out = run_stack(hub, procs, "cta", "realistic", 30, "off")
    _save(tmp_path, out)
    assert out["samples"] > 0.4 * DURATION_S * 30
    assert out["e_max"] < 0.012, out  # measured 7.4-7.7 mm
