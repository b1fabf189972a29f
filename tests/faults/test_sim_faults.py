"""The fault table on the simulated clock, from fault files (deploy/faults.py).

The stack is the ``sim`` profile run by ``deploy.simrun.run_profile`` (what ``deploy/launch sim
--clock sim --faults FILE`` runs): the link faults act on the in-memory UDP links, the process
actions on the runtime (a kill discards the component's state; the profile's restart policy
rebuilds it after its backoff), the occlusion through the camera emulator. Times in the files
count from the start of the run (simulated time 0). Each test prints its figures.

Bounds (this project's): under 10 % loss and 10 % reordering on both links STA tracks within twice
its fault-free bound (20 mm, so 40 mm) and within twice the fault-free run's rms; a lost
fiducial stops the wheels within 300 ms of the estimate going stale and tracking is back within
5 s; a killed controller: the gateway sends (128, 128) within 300 ms and the wheels rest within
1.5 s, then the restarted controller converges; a killed gateway: the MD25's own 2 s timeout
stops the motors, then the restarted gateway converges. A frozen controller (SIGSTOP for 1.5 s)
is the gateway watchdog's case: stop within its 200 ms, tracking again after the thaw.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from components.clock import SIM_EPOCH_NS
from components.core import metrics
from deploy.profile import load_profile
from deploy.simrun import Outcome, run_profile

S = 1_000_000_000  # ns per second
#: Fault-free bound of STA on the circle, realistic camera (test_sim_tracking.py).
STA_CIRCLE_BOUND_M = 0.020


def at(seconds: float) -> int:
    """The stamp (ns) of simulated time ``seconds``."""
    return SIM_EPOCH_NS + round(seconds * S)


class Run:
    """An outcome's messages by topic, with the figures the tests ask of them."""

    def __init__(self, out: Outcome) -> None:
        self.out = out
        self.summary = out.summary
        self.by_topic: dict[str, list[tuple[int, dict]]] = {}
        for t, topic, m in out.collector.snapshot():
            self.by_topic.setdefault(topic, []).append((t, m))
        self._refs = [m for _, m in self.by_topic.get("reference", [])]
        self._truth = [m for _, m in self.by_topic.get("sim/truth", [])]

    def select(self, topic: str, t0: int = 0, t1: int | None = None) -> list[tuple[int, dict]]:
        """(receive time, message) of ``topic`` received in [t0, t1)."""
        return [
            (t, m) for t, m in self.by_topic.get(topic, []) if t >= t0 and (t1 is None or t < t1)
        ]

    def error(self, t0: int, t1: int) -> metrics.TrackingMetrics:
        """The summary's tracking error over the truth samples true in [t0, t1)."""
        return metrics.tracking_error_of(
            self._refs, self._truth, window=metrics.WHOLE_SPAN, t_from=t0, t_until=t1
        )

    def at_rest(self, t0: int, t1: int, tol: float = 0.05) -> int | None:
        """Stamp of the first truth in [t0, t1) with both wheels within ``tol`` rad/s."""
        return next(
            (
                m["t"]
                for _, m in self.select("sim/truth", t0, t1)
                if max(abs(w) for w in m["wheel_speed"]) <= tol
            ),
            None,
        )

    def converged_after(self, t0: int, rms: float, until: int) -> int | None:
        """First stamp after t0 where the last 3 s track within 2 x ``rms`` (None if never)."""
        series = self.error(t0, until)
        for t in range(t0 + 3 * S, until, S // 2):
            e = series.e[(series.t >= t - 3 * S) & (series.t < t)]
            if e.size and float((e**2).mean() ** 0.5) <= 2.0 * rms:
                return t
        return None


def sim(
    tmp_path: Path | None = None, text: str = "", backoff: dict[str, float] | None = None, **kw
) -> Run:
    """The sim profile (STA) on the simulated clock, with ``text`` as its fault file and the
    restart backoff of some processes changed (seconds by name)."""
    plan = None
    if text:
        plan = tmp_path / "faults.toml"
        plan.write_text(text)
    profile = load_profile("sim")
    if backoff:
        procs = tuple(
            dataclasses.replace(p, backoff_s=backoff[p.name]) if p.name in backoff else p
            for p in profile.processes
        )
        profile = dataclasses.replace(profile, processes=procs)
    return Run(run_profile(profile, {"law": "sta"}, faults=plan, **kw))


LOSSY_LINKS = """
[[link]]
name = "camera"
loss = 0.1
reorder = 0.1
[[link]]
name = "wheels"
loss = 0.1
reorder = 0.1
"""


def test_loss_reordering_and_a_controller_kill_deterministic_and_within_bounds(tmp_path):
    kill = '[[process]]\nat_s = 20.0\naction = "kill"\nname = "controller"\n'
    base = sim(duration=45.0, seed=5)
    a = sim(tmp_path, LOSSY_LINKS + kill, duration=45.0, seed=5)
    b = sim(tmp_path, LOSSY_LINKS + kill, duration=45.0, seed=5)
    assert json.dumps(a.summary, sort_keys=True) == json.dumps(b.summary, sort_keys=True)
    lost = a.out.sim.net.links["camera"].model.counters
    ok, hit = base.error(at(10), at(20)), a.error(at(10), at(20))
    t_kill = at(20)
    stops = [m["t"] for _, m in a.select("gateway/sent", t_kill) if m["bytes"] == [128, 128]]
    back = [t for t, _ in a.select("reference", t_kill + S // 10)]  # not those in flight
    t_rest = a.at_rest(t_kill, back[0])
    conv = a.converged_after(back[0], ok.e_rms, at(45))
    print(
        f"\nfault-free 10-20 s: rms {ok.e_rms * 1e3:.2f} / max {ok.e_max * 1e3:.2f} mm; 10 % "
        f"loss + reordering: rms {hit.e_rms * 1e3:.2f} / max {hit.e_max * 1e3:.2f} mm (camera "
        f"link {dict(lost)}); controller killed at 20 s: gateway stop after "
        f"{(stops[0] - t_kill) / 1e6:.0f} ms, wheels at rest after "
        f"{t_rest and (t_rest - t_kill) / 1e6} ms, tracking again at "
        f"{(back[0] - at(0)) / S:.2f} s, "
        f"converged: {conv and (conv - back[0]) / S} s after; restarts {a.summary['restarts']}"
    )
    assert lost["dropped"] > 0 and lost["reordered"] > 0
    assert hit.e_max <= 2 * STA_CIRCLE_BOUND_M
    assert hit.e_rms <= 2 * ok.e_rms
    assert stops and stops[0] - t_kill <= 300_000_000
    assert t_rest is not None and t_rest - t_kill <= 1_500_000_000
    assert a.summary["restarts"] == 1 and not a.summary["down"]
    assert conv is not None


def test_fiducial_lost_for_one_second_stops_then_resumes(tmp_path):
    run = sim(tmp_path, "[[occlusion]]\nat_s = 12.0\nfor_s = 1.0\n", duration=25.0, seed=1)
    stale = [m["t"] for _, m in run.select("estimate", at(12)) if m.get("stale")]
    fresh = [m["t"] for _, m in run.select("estimate", 0, at(12.5)) if not m.get("stale")]
    t_stale = min([*stale[:1], fresh[-1] + 150_000_000])  # stale flag, or the controller's 150 ms
    stops = [m["t"] for _, m in run.select("cmd/wheels", at(12)) if m["stopped"]]
    again = [m["t"] for _, m in run.select("cmd/wheels", at(13)) if not m["stopped"]]
    pre = run.error(at(4), at(12))
    recovered = next(
        (
            t
            for t in range(at(13), at(20), S // 10)
            if (e := run.error(t, t + S // 2)).samples and e.e_max <= 2 * pre.e_max + 0.01
        ),
        None,
    )
    print(
        f"\nfiducial lost 12-13 s: stale at +{(t_stale - at(12)) / 1e6:.0f} ms, stop "
        f"{(stops[0] - t_stale) / 1e6:.0f} ms after; commands again "
        f"{(again[0] - at(13)) / 1e6:.0f} ms after it reappears; error back under 2 x "
        f"pre-fault e_max + 1 cm: {recovered and (recovered - at(13)) / S} s after"
    )
    assert stops and stops[0] - t_stale <= 300_000_000
    assert again and again[0] - at(13) <= 5 * S
    assert recovered is not None and recovered - at(13) <= 5 * S


def test_gateway_killed_md25_timeout_stops_the_motors_then_restart_converges(tmp_path):
    kill = '[[process]]\nat_s = 20.0\naction = "kill"\nname = "gateway"\n'
    # a backoff longer than the MD25's 2 s timeout (the profile's 0.5 s would beat it)
    run = sim(tmp_path, kill, backoff={"gateway": 5.0}, duration=50.0, seed=2)
    pre = run.error(at(10), at(20))
    moving = [
        m
        for _, m in run.select("sim/truth", at(21), at(21.5))
        if max(abs(w) for w in m["wheel_speed"]) > 0.05
    ]
    sent = [m["t"] for _, m in run.select("gateway/sent")]
    last_before, first_after = (
        max(t for t in sent if t < at(20)),
        min(t for t in sent if t > at(20)),
    )
    t_rest = run.at_rest(at(20), first_after)
    conv = run.converged_after(first_after, pre.e_rms, at(50))
    print(
        f"\ngateway killed at 20 s (last packet {(at(20) - last_before) / 1e6:.0f} ms before): "
        f"wheels still turning 1-1.5 s after: {bool(moving)}; at rest "
        f"{t_rest and (t_rest - at(20)) / 1e6} ms after (MD25 timeout 2 s); restarted, first "
        f"packet {(first_after - at(20)) / 1e6:.0f} ms after, converged: "
        f"{conv and (conv - first_after) / S} s later; restarts {run.summary['restarts']}"
    )
    assert moving, "wheels stopped before the MD25 timeout: something else stopped them"
    assert t_rest is not None and 2 * S <= t_rest - last_before <= 3 * S  # 2 s timeout + stop
    assert run.summary["restarts"] == 1
    assert conv is not None


def test_frozen_controller_gateway_watchdog_stops_then_tracking_resumes(tmp_path):
    freeze = '[[process]]\nat_s = 15.0\naction = "freeze"\nname = "controller"\nfreeze_s = 1.5\n'
    run = sim(tmp_path, freeze, duration=30.0, seed=4)
    wd = [
        m["t"]
        for _, m in run.select("gateway/sent", at(15), at(16.5))
        if m["stopped"] and "watchdog" in m.get("reason", "")
    ]
    pre, after = run.error(at(8), at(15)), run.error(at(22), at(30))
    print(
        f"\ncontroller frozen 15-16.5 s: gateway watchdog stop after "
        f"{(wd[0] - at(15)) / 1e6:.0f} ms; error 8-15 s max {pre.e_max * 1e3:.2f} mm, "
        f"22-30 s max {after.e_max * 1e3:.2f} mm; restarts {run.summary['restarts']}"
    )
    assert wd and wd[0] - at(15) <= 300_000_000  # watchdog 200 ms + one frame
    assert run.summary["restarts"] == 0
    assert after.e_max <= 2 * STA_CIRCLE_BOUND_M


@pytest.mark.parametrize(
    ("action", "down", "restarts", "t_end"),
    [("term", "exited", 0, 2.0), ("kill", "failed", 3, 14.0)],
)
def test_a_critical_process_down_for_good_ends_the_run(tmp_path, action, down, restarts, t_end):
    # term: a clean exit, not restarted ("on-failure"); kill: restarted 3 times, then down
    faults = "".join(
        f'[[process]]\nat_s = {t}\naction = "{action}"\nname = "estimator"\n'
        for t in (2.0, 4.0, 8.0, 14.0, 22.0)
    )
    run = sim(tmp_path, faults, duration=30.0, seed=0)
    assert run.summary["down"] == {"estimator": down}
    assert run.out.sim.failed_critical() == ["estimator"]
    assert run.summary["restarts"] == restarts
    assert run.summary["duration"] == pytest.approx(t_end, abs=0.01)  # the run stops then


def test_a_restarted_controller_resumes_the_mission_where_it_is_now(tmp_path):
    # The controller killed at 20 s of 40 s: its successor asks the launcher for the mission's
    # epoch (components/mission.py) and continues the reference from there, not from p_d(0).
    kill = '[[process]]\nat_s = 20.0\naction = "kill"\nname = "controller"\n'
    run = sim(tmp_path, kill, duration=40.0, seed=3)
    refs = [m for _, m in run.select("reference")]
    gap = next(
        i
        for i in range(1, len(refs))
        if refs[i - 1]["t"] >= at(19.9) and refs[i]["t"] - refs[i - 1]["t"] > S // 10
    )
    before, after = refs[gap - 1], refs[gap]
    lost_s = (after["t"] - before["t"]) / S
    print(
        f"\nreference before the kill t_ref {before['t_ref']:.2f} s, after the restart "
        f"{after['t_ref']:.2f} s ({lost_s:.2f} s later); e_max {run.summary['e_max'] * 1e3:.1f} "
        f"mm over the second half; {run.summary['reason']}"
    )
    assert run.summary["restarts"] == 1
    # the reference time ran on through the restart, as the clock did
    assert abs((after["t_ref"] - before["t_ref"]) - lost_s) < 1e-6
    assert run.summary["converged"] and run.summary["e_max"] <= 0.2
