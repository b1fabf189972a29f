"""The filter comparison of thesis section 3.5 (figs. 3.27-3.29) on the emulated robot.

The thesis tuned its two velocity estimators on an open-loop run: both wheels get the same
command ``w = (R w0 / r) sign(cos w0 t) cos(w0 t)`` (w0 = 2 pi / T), a sinusoidal motion along
x, and the discrete Kalman filter (eq. 3.53-3.54) and Levant's second-order differentiator
(eq. 3.51) filter the camera's poses side by side.

Here the same command goes, as MD25 speed bytes (eq. A.1), to the emulated ESPino over its UDP
link; the emulated robot moves, the emulated camera sees it (the ``sim`` profile's camera and
vision bridge, on the simulated clock), and the camera's poses are fed, pose by pose, to two
estimators built from the estimator component's own logic (:class:`EstimatorLogic`, method
``kf`` with the profile's realistic tuning and method ``levant``). Both are compared with the
emulator's truth at each pose's capture time: rms error of position and velocity, and the lag
(the delay of the truth that best matches the estimate). The start pose, T, R, the run's
length and a 3 % slip of the left wheel (so that y and theta move, as on the thesis's robot)
are this project's choices (the thesis gives the command, not its constants).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from components import contract
from components.core.actuation import wheels_to_bytes
from components.estimator.config import EstimatorConfig
from components.estimator.logic import EstimatorLogic, PoseError
from components.experiment.emulated import quiet, with_args
from components.restart import RestartPolicy
from components.runtime import Context, Spec

__all__ = [
    "FilterRun",
    "OpenLoopDriver",
    "compare",
    "figures",
    "run_filters",
    "thesis_command",
]

#: Wheel radius of the thesis's robot (table A.1), m: the command is written with it.
WHEEL_R = 0.05
#: The packet period of the open-loop driver, s (this project's choice; the controller's rate).
PERIOD_S = 1 / 30
#: Skipped at the start of the comparison: the filters' start-up transient, s.
SETTLE_S = 1.0
#: Slip of the left wheel (firmware_sim's disturbance), so that, as on the thesis's robot
#: ("pure x-coordinate motion is not achieved since y-coordinate and theta orientation do not
#: remain constant"), the open-loop run turns a little: this project's choice.
LEFT_SLIP = 0.03
#: Lags searched, s.
MAX_LAG_S = 0.3


def thesis_command(t: float, radius: float, period: float) -> float:
    """The open-loop wheel speed of section 3.5, rad/s (the thesis writes it in rpm)."""
    w0 = 2 * math.pi / period
    c = math.cos(w0 * t)
    return radius * w0 / WHEEL_R * math.copysign(1.0, c) * c


class OpenLoopDriver:
    """Sends ``command(t)`` rad/s to both wheels as MD25 bytes every ``PERIOD_S``, then stop."""

    name = "open_loop"

    def __init__(self, command, addr: tuple[str, int]) -> None:
        self.command = command
        self.addr = addr

    def start(self, ctx: Context) -> None:
        self.sock = ctx.udp(link="wheels")
        self.t0 = ctx.clock.monotonic()
        self.next = self.t0

    def _send(self, right: int, left: int) -> None:
        self.sock.sendto(bytes((right, left)), self.addr)

    def tick(self, mono: float) -> float:
        if mono >= self.next:
            w = self.command(mono - self.t0)
            b1, b2, _ = wheels_to_bytes(w, w)
            self._send(b1, b2)
            self.next += PERIOD_S
        return self.next

    def close(self) -> None:
        self._send(128, 128)


@dataclass
class FilterRun:
    """What one open-loop run left: truth samples and the camera's poses."""

    truth_t: np.ndarray  # s
    truth: np.ndarray  # (n, 3): x, y, theta of point a
    poses: list[dict]  # vision/pose messages in arrival order
    epoch_ns: int  # t of the run's start

    def pose_time(self, msg: dict) -> float:
        return (int(msg["t_capture"]) - self.epoch_ns) / 1e9


def run_filters(
    duration: float, seed: int, radius: float = 0.7, period: float = 60.0, camera="realistic"
) -> FilterRun:
    """The ``sim`` profile's firmware, camera and vision bridge driven open loop, simulated."""
    import sys

    from deploy.profile import load_profile, resolve, resolve_vars
    from deploy.simrun import SimRun

    profile = load_profile("sim")
    start = {"x0": -radius, "y0": 0.0, "theta0": 0.0, "camera": camera, "seed": seed}
    values = resolve_vars(profile, start)
    keep = {"firmware-sim", "camera-sim", "vision-bridge"}
    procs = [p for p in resolve(profile, values, sys.executable) if p.spec.name in keep]
    # truth at 200 Hz whatever the camera's preset: the reference the filters are measured
    # against, interpolated at each capture instant (this project's choice)
    args = ["--slip", "0", f"{LEFT_SLIP:g}", "--truth-hz", "200"]
    procs = quiet(with_args(procs, "firmware-sim", args))
    sim = SimRun(procs, values["robot"], seed, speed=None)
    addr = (values["espino_host"], int(values["espino_port"]))

    def make() -> Spec:
        return Spec(OpenLoopDriver(lambda t: thesis_command(t, radius, period), addr), None)

    sim.rt.add("open-loop", make, RestartPolicy("no", 0))
    sim.order.append("open-loop")
    truth_t, truth, poses = [], [], []
    epoch = sim.clock.now_ns()

    def on_truth(msg: dict) -> None:
        truth_t.append((int(msg["t"]) - epoch) / 1e9)
        truth.append((msg["x"], msg["y"], msg["theta"]))

    sim.observer.subscribe(contract.TRUTH, on_truth)
    sim.observer.subscribe(contract.POSE, poses.append)
    sim.start()
    sim.run(duration, lambda: False)
    sim.stop()
    truth_arr = np.array(truth)
    truth_arr[:, 2] = np.unwrap(truth_arr[:, 2])
    return FilterRun(np.array(truth_t), truth_arr, poses, epoch)


def _estimate(run: FilterRun, config: EstimatorConfig) -> dict[str, np.ndarray]:
    logic = EstimatorLogic(config)
    t, pos, vel = [], [], []
    for msg in run.poses:
        try:
            body, _ = logic.on_pose(msg)
        except PoseError:
            continue
        if body is None or body["stale"]:
            continue
        t.append(run.pose_time(msg))
        pos.append((*body["a"], body["theta"]))
        vel.append((*body["a_dot"], body["theta_dot"]))
    return {"t": np.array(t), "pos": np.array(pos), "vel": np.array(vel)}


def _truth_at(run: FilterRun, t: np.ndarray, lag: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Truth position and velocity (central differences at the truth rate) at ``t - lag``."""
    tt = run.truth_t
    vel = np.gradient(run.truth, tt, axis=0)
    at = t - lag
    pos = np.stack([np.interp(at, tt, run.truth[:, i]) for i in range(3)], axis=1)
    v = np.stack([np.interp(at, tt, vel[:, i]) for i in range(3)], axis=1)
    return pos, v


def _rms(err: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(err * err, axis=1))))


def _lag(run: FilterRun, t: np.ndarray, est: np.ndarray, which: int) -> float:
    """The truth delay (0..MAX_LAG_S, 1 ms steps) that minimises the rms xy difference."""
    lags = np.arange(0.0, MAX_LAG_S + 1e-9, 1e-3)
    costs = [_rms(est[:, :2] - _truth_at(run, t, lag)[which][:, :2]) for lag in lags]
    return float(lags[int(np.argmin(costs))])


def compare(run: FilterRun, configs: dict[str, EstimatorConfig]) -> tuple[dict, dict]:
    """Per filter: rms errors against the truth and lags; and the series for the figures."""
    results, series = {}, {}
    for name, config in configs.items():
        est = _estimate(run, config)
        keep = est["t"] >= SETTLE_S
        t, pos, vel = est["t"][keep], est["pos"][keep], est["vel"][keep]
        tpos, tvel = _truth_at(run, t)
        results[name] = {
            "method": config.method,
            "estimates": int(keep.sum()),
            "position_rms_mm": 1e3 * _rms(pos[:, :2] - tpos[:, :2]),
            "theta_rms_mrad": 1e3 * float(np.sqrt(np.mean((pos[:, 2] - tpos[:, 2]) ** 2))),
            "velocity_rms_mm_s": 1e3 * _rms(vel[:, :2] - tvel[:, :2]),
            "theta_dot_rms_mrad_s": 1e3 * float(np.sqrt(np.mean((vel[:, 2] - tvel[:, 2]) ** 2))),
            "position_lag_ms": 1e3 * _lag(run, t, pos, 0),
            "velocity_lag_ms": 1e3 * _lag(run, t, vel, 1),
        }
        series[name] = est
    meas = [m for m in run.poses if m["valid"] and not m["held"]]
    mt = np.array([run.pose_time(m) for m in meas])
    mp = np.array([(m["x"], m["y"], m["theta"]) for m in meas])
    keep = mt >= SETTLE_S
    results["camera"] = {
        "frames": len(run.poses),
        "measured": len(meas),
        "position_rms_mm": 1e3 * _rms(mp[keep, :2] - _truth_at(run, mt[keep])[0][:, :2]),
    }
    series["camera"] = {"t": mt, "pos": mp}
    return results, series


def figures(run: FilterRun, series: dict, out: Path) -> list[Path]:
    """Figs. 3.27-3.29: x, y and theta and their rates, truth against both filters."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    tt, vel = run.truth_t, np.gradient(run.truth, run.truth_t, axis=0)
    paths = []
    for i, (name, unit) in enumerate((("x", "m"), ("y", "m"), ("theta", "rad"))):
        fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        ax0.plot(tt, run.truth[:, i], "k", lw=1, label="truth")
        cam = series["camera"]
        ax0.plot(cam["t"], cam["pos"][:, i], ".", ms=2, color="0.6", label="camera")
        ax1.plot(tt, vel[:, i], "k", lw=1, label="truth")
        for key, color in (("kf", "tab:blue"), ("levant", "tab:red")):
            s = series[key]
            ax0.plot(s["t"], s["pos"][:, i], color=color, lw=0.8, label=key)
            ax1.plot(s["t"], s["vel"][:, i], color=color, lw=0.8, label=key)
        ax0.set_ylabel(f"{name} [{unit}]")
        ax1.set_ylabel(f"d{name}/dt [{unit}/s]")
        ax1.set_xlabel("t [s]")
        ax0.legend(fontsize=7)
        ax0.set_title(f"Filtering the {name} signal (open loop, thesis figs. 3.27-3.29)")
        fig.tight_layout()
        path = out / f"filters_{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths
