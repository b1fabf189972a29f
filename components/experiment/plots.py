"""PNG figures of the thesis's simulation sections 3.3-3.4 and 4.3 (matplotlib, Agg)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from components.core.robot import RobotParams, wheel_positions
from components.core.simulate import SimResult

__all__ = ["precision_figure", "robot_figures", "scenario_figures", "zero_dynamics_figures"]


def _save(fig, path: Path) -> Path:
    # fixed margins: tight_layout's extra layout pass was 40 % of a figure's time
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.1, top=0.92, hspace=0.35, wspace=0.3)
    # zlib level 1: the files are ~20 % larger and encoding is 5x cheaper than the default 6
    fig.savefig(path, dpi=110, pil_kwargs={"compress_level": 1})
    plt.close(fig)
    return path


def _draw_robot(ax, a, theta, robot: RobotParams, color) -> None:
    """Axle with the two wheels (section 3.4) and the offset point p."""
    right, left = wheel_positions(a, theta, robot.d)
    ax.plot([right[0], left[0]], [right[1], left[1]], color=color, lw=1)
    for w in (right, left):
        dx, dy = robot.r * np.cos(theta), robot.r * np.sin(theta)
        ax.plot([w[0] - dx, w[0] + dx], [w[1] - dy, w[1] + dy], color=color, lw=3)
    p = a + robot.h * np.array([np.cos(theta), np.sin(theta)])
    ax.plot([a[0], p[0]], [a[1], p[1]], color=color, lw=0.8)
    ax.plot(*p, "o", color=color, ms=3)


def scenario_figures(
    results: Sequence[SimResult], out: Path, prefix: str, robot: RobotParams | None = None
) -> list[Path]:
    """XY plane with wheels, outputs, theta, controls, errors, errors after convergence."""
    robot = RobotParams() if robot is None else robot
    out.mkdir(parents=True, exist_ok=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    paths = []
    ref = results[0]

    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(*ref.p_d, "k--", lw=1, label="p_d")
    for i, r in enumerate(results):
        col = colors[i % len(colors)]
        ax.plot(*r.p, color=col, lw=1, label=r.law.upper())
        for k in np.linspace(0, len(r.t) - 1, 6).astype(int):
            _draw_robot(ax, r.a[:, k], r.theta[k], robot, col)
    ax.set(xlabel="x [m]", ylabel="y [m]", title="XY plane (point p, wheels)", aspect="equal")
    ax.legend()
    paths.append(_save(fig, out / f"{prefix}_xy.png"))

    def per_channel(name, key, ylabel, title, start=0.0):
        fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
        for j, ch in enumerate(("x", "y")):
            for i, r in enumerate(results):
                data = getattr(r, key)
                if data is None:
                    continue
                k0 = int(len(r.t) * start)
                axes[j].plot(
                    r.t[k0:],
                    data[j, k0:],
                    color=colors[i % len(colors)],
                    lw=0.8,
                    label=r.law.upper(),
                )
            if key == "p":
                axes[j].plot(ref.t, ref.p_d[j], "k--", lw=0.8, label="ref")
            axes[j].set_ylabel(ylabel.format(ch=ch))
        axes[0].set_title(title)
        axes[1].set_xlabel("t [s]")
        axes[0].legend(fontsize=7)
        paths.append(_save(fig, out / f"{prefix}_{name}.png"))

    per_channel("outputs", "p", "{ch} [m]", "Controlled outputs")
    per_channel("errors", "e1", "e_{ch} [m]", "Position errors e1 = p - p_d")
    per_channel("errors_converged", "e1", "e_{ch} [m]", "Errors after convergence", start=0.5)
    if ref.e2 is not None:
        per_channel("velocity_errors", "e2", "e2_{ch} [m/s]", "Velocity errors e2", start=0.5)

    fig, ax = plt.subplots(figsize=(8, 3.5))
    for i, r in enumerate(results):
        ax.plot(r.t, r.theta, color=colors[i % len(colors)], lw=0.8, label=r.law.upper())
    ax.set(xlabel="t [s]", ylabel="theta [rad]", title="Measured output theta (zero dynamics)")
    ax.legend(fontsize=7)
    paths.append(_save(fig, out / f"{prefix}_theta.png"))

    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    unit = "rad/s" if ref.kind == "velocity" else "V"
    for j, wheel in enumerate(("right", "left")):
        for i, r in enumerate(results):
            axes[j].plot(
                r.t, r.control[j], color=colors[i % len(colors)], lw=0.8, label=r.law.upper()
            )
        axes[j].set_ylabel(f"{wheel} [{unit}]")
    axes[0].set_title("Control signals (wheel speeds)" if unit == "rad/s" else "Motor voltages")
    axes[1].set_xlabel("t [s]")
    axes[0].legend(fontsize=7)
    paths.append(_save(fig, out / f"{prefix}_controls.png"))
    return paths


def precision_figure(results: Sequence[SimResult], out: Path, prefix: str) -> Path:
    """|e| after convergence for each law and tau (figures 3.25, 4.9, 4.10)."""
    out.mkdir(parents=True, exist_ok=True)
    laws = list(dict.fromkeys(r.law for r in results))
    keys = ["e1"] + (["e2"] if any(r.e2 is not None for r in results) else [])
    fig, axes = plt.subplots(
        len(keys), len(laws), figsize=(4 * len(laws), 3 * len(keys)), squeeze=False
    )
    for col, law in enumerate(laws):
        for row, key in enumerate(keys):
            ax = axes[row][col]
            for r in (r for r in results if r.law == law):
                data = getattr(r, key)
                k0 = len(r.t) // 2
                err = np.max(np.abs(data[:, k0:]), axis=0)
                ax.semilogy(r.t[k0:], np.maximum(err, 1e-300), lw=0.8, label=f"tau={r.tau:g}")
            ax.set_title(f"{law.upper()} max|{key}| after convergence")
            ax.set_xlabel("t [s]")
            ax.legend(fontsize=7)
    return _save(fig, out / f"{prefix}_precision.png")


def zero_dynamics_figures(cases: dict, out: Path) -> list[Path]:
    """Figure 3.3 (theta vs theta_d, theta_1, theta_2) and figure 3.4 (h/R cases).

    ``cases`` maps h/R to dict(t, theta, theta_d, theta_1, theta_2, p, a, p_d).
    """
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    fig, axes = plt.subplots(len(cases), 1, figsize=(8, 2.6 * len(cases)), squeeze=False)
    for ax, (ratio, c) in zip(axes[:, 0], cases.items(), strict=True):
        ax.plot(c["t"], c["theta"], lw=1.2, label="theta")
        ax.plot(c["t"], c["theta_d"], "k--", lw=0.8, label="theta_d")
        ax.plot(c["t"], c["theta_1"], lw=0.8, label="theta_1")
        ax.plot(c["t"], c["theta_2"], ":", lw=0.8, label="theta_2")
        ax.set(ylabel="[rad]", title=f"h/R = {ratio:g}")
        ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel("t [s]")
    paths.append(_save(fig, out / "zero_dynamics_theta.png"))
    fig, axes = plt.subplots(1, len(cases), figsize=(4 * len(cases), 4), squeeze=False)
    for ax, (ratio, c) in zip(axes[0], cases.items(), strict=True):
        ax.plot(*c["p_d"], "k--", lw=0.8, label="p_d")
        ax.plot(*c["p"], lw=1, label="p")
        ax.plot(*c["a"], lw=1, label="a")
        ax.set(title=f"h/R = {ratio:g}", aspect="equal", xlabel="x [m]")
        ax.legend(fontsize=7)
    paths.append(_save(fig, out / "zero_dynamics_xy.png"))
    return paths


def robot_figures(run: dict, out: Path) -> list[Path]:
    """One robot experiment (``ddr-experiment robot``): the xy path, the errors, theta and the
    wheel commands, as the thesis's figures of sections 3.5 and 4.4."""
    out.mkdir(parents=True, exist_ok=True)
    s, prefix = run["series"], f"{run['case']}_{run['setup']}"
    title = f"{run['case']} ({run['setup']}, seed {run['seed']})"
    paths = []
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(*s["p_d"].T, "k--", lw=1, label="p_d")
    ax.plot(*s["p"].T, lw=1, label="p (truth)")
    ax.set(xlabel="x [m]", ylabel="y [m]", title=f"XY plane: {title}", aspect="equal")
    ax.legend()
    paths.append(_save(fig, out / f"{prefix}_xy.png"))
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for j, ch in enumerate(("x", "y")):
        axes[j].plot(s["t"], s["e"][:, j] * 1e3, lw=0.8)
        axes[j].set_ylabel(f"e_{ch} [mm]")
    axes[0].set_title(f"Errors e1 = p - p_d: {title}")
    axes[1].set_xlabel("t [s]")
    paths.append(_save(fig, out / f"{prefix}_errors.png"))
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(s["t"], s["theta"], lw=0.8)
    ax.set(xlabel="t [s]", ylabel="theta [rad]", title=f"Measured output theta: {title}")
    paths.append(_save(fig, out / f"{prefix}_theta.png"))
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    unit = "rad/s" if run["kind"] == "velocity" else "V"
    for j, wheel in enumerate(("right", "left")):
        axes[j].plot(s["t_cmd"], s["cmd"][:, j], lw=0.6)
        axes[j].set_ylabel(f"{wheel} [{unit}]")
    axes[0].set_title(f"Wheel commands: {title}")
    axes[1].set_xlabel("t [s]")
    paths.append(_save(fig, out / f"{prefix}_wheels.png"))
    return paths
