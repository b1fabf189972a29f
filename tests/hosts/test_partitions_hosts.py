"""Partitions during a multihost run across three network stacks.

Each case cuts one link (or kills the router) a few seconds into tracking and measures, from
the control group's recording (``gateway/sent``, ``sim/truth``, ``reference``) and the
processes' logs, when the wheels were told to stop, when they stopped and when tracking was
back within 20 mm. ``-s`` prints one README table row per case.
"""

from __future__ import annotations

import os
import re
import signal
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest
from netns import HostRun, Network, run_profile_on_hosts

from components.core.metrics import WHOLE_SPAN, tracking_error_of
from components.monitor.collect import load_recording

pytestmark = pytest.mark.hosts

#: Tracking counts as back once the error stays within this for the rest of the run (m).
BACK_M = 0.020
#: Wheels count as stopped below this speed (rad/s), both of them.
STILL_RAD_S = 0.05
RUN_S = 22.0
CUT_AFTER_S = 5.0
CUT_S = 3.0


@dataclass
class Timeline:
    """When, after the fault's start ``t0`` and end ``t1`` (ns), things happened (seconds)."""

    stop_sent_s: float | None  # first gateway/sent stop after t0
    wheels_still_s: float | None  # first sim/truth with both wheels still after t0
    commands_back_s: float | None  # first gateway/sent non-stop after t1
    tracking_back_s: float  # from t1 to the last truth sample with e > BACK_M
    tail_s: float  # how long the run went on after that (the error stayed within BACK_M)
    e_rms_tail_m: float  # rms error over that tail


def timeline(run: HostRun, t0: int, t1: int) -> Timeline:
    entries = load_recording(run.record)
    sent = [m for _, topic, m in entries if topic == "gateway/sent"]
    truth = [m for _, topic, m in entries if topic == "sim/truth"]
    refs = [m for _, topic, m in entries if topic == "reference"]

    def first(msgs, pred, after: int) -> float | None:
        ts = [m["t"] for m in msgs if m["t"] >= after and pred(m)]
        return (min(ts) - after) / 1e9 if ts else None

    stop_sent = first(sent, lambda m: m["stopped"], t0)
    still = first(truth, lambda m: max(map(abs, m["wheel_speed"])) < STILL_RAD_S, t0)
    back_cmd = first(sent, lambda m: not m["stopped"], t1)
    err = tracking_error_of(refs, [m for m in truth if m["t"] >= t1], window=WHOLE_SPAN)
    t, e = np.asarray(err.t), np.asarray(err.e)
    over = t[e > BACK_M]
    t_back = int(over.max()) if over.size else t1
    tail = e[t > t_back]
    return Timeline(
        stop_sent,
        still,
        back_cmd,
        (t_back - t1) / 1e9,
        (int(t.max()) - t_back) / 1e9 if tail.size else 0.0,
        float(np.sqrt(np.mean(tail**2))) if tail.size else np.nan,
    )


def _print_row(case: str, stop_s: float | None, stopped_by: str, tl: Timeline, note: str) -> None:
    """Prints one line of the README table (``-s`` shows it): the case, when the wheels were
    told to stop (``stop_s`` after the fault, by ``stopped_by``), the timeline, a note."""

    def f(v: float | None) -> str:
        return "-" if v is None else f"{v:.2f} s"

    stop = "-" if stop_s is None else f"{f(stop_s)} ({stopped_by})"
    print(
        f"\n| {case} | {stop} | {f(tl.wheels_still_s)} | {f(tl.commands_back_s)} "
        f"| {f(tl.tracking_back_s)} | {tl.e_rms_tail_m * 1000:.1f} mm over {tl.tail_s:.1f} s "
        f"| {note} |"
    )


def _since(times: list[int], t0: int) -> float | None:
    """Seconds from ``t0`` to the first of ``times`` at or after it."""
    later = [t for t in times if t >= t0]
    return (min(later) - t0) / 1e9 if later else None


def _log_times(text: str, pattern: str) -> list[int]:
    """Wall-clock ns of the log lines matching ``pattern`` (the components' asctime format)."""
    out = []
    for line in text.splitlines():
        if re.search(pattern, line):
            stamp = datetime.strptime(line[:23], "%Y-%m-%d %H:%M:%S,%f")
            out.append(int(stamp.timestamp() * 1e9))
    return out


def _assert_clean(run: HostRun) -> None:
    assert run.returncodes == {"control": 0, "vision": 0, "emulators": 0}, run.outputs


def test_vision_host_cut_stops_the_wheels_and_tracking_resumes(network: Network, tmp_path: Path):
    span: list[int] = []

    def during() -> None:
        time.sleep(CUT_AFTER_S)
        span.append(time.time_ns())
        network.cut("vision")
        time.sleep(CUT_S)
        network.mend("vision")
        span.append(time.time_ns())

    run = run_profile_on_hosts(network, tmp_path, "multihost", RUN_S, during=during)
    _assert_clean(run)
    tl = timeline(run, *span)
    _print_row("vision host cut 3 s", tl.stop_sent_s, "gateway/sent stop", tl, "no restart")
    # Stale bounds: the controller stops after 150 ms without a fresh estimate (the estimator
    # would report stale after 200 ms of coasting); 0.15 s for the bus, the gateway, the load.
    assert tl.stop_sent_s is not None and tl.stop_sent_s <= 0.15 + 0.15
    assert tl.wheels_still_s is not None and tl.wheels_still_s < 1.0
    assert tl.commands_back_s is not None and tl.commands_back_s < 2.0
    assert tl.tracking_back_s <= 5.0
    assert tl.tail_s >= 4.0  # and the run went on long enough to show it
    assert "restarting" not in run.log("control", "launcher") + run.log("vision", "launcher")
    assert run.summary["restarts"] == 0, run.summary


def test_control_cut_from_emulators_stops_the_wheels_and_they_resume(
    network: Network, tmp_path: Path
):
    span: list[int] = []

    def during() -> None:
        time.sleep(CUT_AFTER_S)
        span.append(time.time_ns())
        network.block("control", "emulators")
        time.sleep(CUT_S)
        network.unblock("control", "emulators")
        span.append(time.time_ns())

    run = run_profile_on_hosts(network, tmp_path, "multihost", RUN_S, during=during)
    _assert_clean(run)
    tl = timeline(run, *span)
    # The gateway's packets cannot reach the ESPino: the MD25's 2 s timeout stops the motors
    # (the controller stops too, once the camera has no truth, but its stops cannot arrive).
    md25_stop = _since(_log_times(run.log("emulators", "firmware-sim"), r"MD25 timeout"), span[0])
    decided = _since(_log_times(run.log("control", "controller"), r"stopping the wheels"), span[0])
    _print_row(
        "control host cut from the emulators' 3 s",
        md25_stop,
        "MD25 timeout",
        tl,
        f"controller stop {decided:.2f} s (cannot arrive)" if decided is not None else "",
    )
    assert md25_stop is not None and md25_stop <= 2.0 + 0.2, run.log("emulators", "firmware-sim")
    assert tl.commands_back_s is not None and tl.commands_back_s < 3.0
    assert tl.tracking_back_s <= 10.0
    assert tl.tail_s >= 4.0


def test_router_restart_every_client_reconnects_and_tracking_resumes(
    network: Network, tmp_path: Path
):
    span: list[int] = []

    def during() -> None:
        time.sleep(CUT_AFTER_S)
        log = (tmp_path / "control" / "logs" / "launcher.log").read_text()
        pid = int(re.findall(r"router: started pid (\d+)", log)[-1])
        span.append(time.time_ns())
        os.kill(pid, signal.SIGKILL)  # the control launcher's child, by its pid

    run = run_profile_on_hosts(network, tmp_path, "multihost", RUN_S, during=during)
    _assert_clean(run)
    assert run.summary["restarts"] == 1, run.summary
    # The launcher restarts the router (its log); the clients' sessions come back by themselves:
    # the first message the control launcher's own session receives after that.
    restarted = _log_times(run.log("control", "launcher"), r"router: started pid")
    restart = [t for t in restarted if t > span[0]]
    assert restart, run.log("control", "launcher")
    t_bus = min((t for t, _, _ in load_recording(run.record) if t > restart[0]), default=None)
    assert t_bus is not None
    tl = timeline(run, span[0], t_bus)
    gw_stop = _since(_log_times(run.log("control", "gateway"), r"-> stop"), span[0])
    _print_row(
        "router killed, restarted by the launcher",
        gw_stop,
        "gateway watchdog",
        tl,
        f"router restarted after {(restart[0] - span[0]) / 1e9:.2f} s, "
        f"bus messages again after {(t_bus - span[0]) / 1e9:.2f} s",
    )
    assert gw_stop is not None and gw_stop <= 0.2 + 0.1
    assert tl.commands_back_s is not None
    # Tracking within 20 mm again within 10 s of the kill.
    assert (t_bus - span[0]) / 1e9 + tl.tracking_back_s <= 10.0
    assert tl.tail_s >= 4.0
