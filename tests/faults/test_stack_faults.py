"""The fault suite: the real emulated stack (deploy/launch, sim profile) under faults.

Each test prints its figures and asserts them (issue 5, "Done when"):

* 10 % loss and 10 % reordering on both UDP links: STA on the circle tracks within twice its
  fault-free error bound (issue 4: 20 mm max, so 40 mm), and its rms error stays within twice
  the fault-free run's (same windows, same machine, back-to-back runs);
* the fiducial lost for 1 s (the camera link drops every frame for 1 s, which is what
  reacTIVision does when it sees no fiducial: it sends no bundles): stop commanded within
  300 ms of the estimate going stale, tracking back within 5 s after the fiducial reappears;
* the controller killed: the gateway sends (128, 128) within 300 ms, the wheels (sim/truth
  ``wheel_speed``) are at rest within 1.5 s; the launcher restarts it and the loop converges;
* the gateway killed while the robot moves: the emulated MD25 stops the motors by its own 2 s
  timeout; the launcher restarts the gateway and the loop converges.

Slow (a minute or more each): ``pytest -m slow tests/faults``.
"""

from __future__ import annotations

import itertools
import time

import pytest

from deploy.chaos import ChaosAction, ChaosRunner

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]

S = 1_000_000_000  # ns per second
SETTLE_S = 15.0  # initial transient excluded from the error windows
#: Fault-free bound of STA on the circle, realistic camera (issue 4, tests/stack/test_e2e.py).
STA_CIRCLE_BOUND_M = 0.020


def _converged_after(stack, harness, t0: int, pre_rms: float) -> tuple[int | None, dict]:
    """First time within 60 s of ``t0`` that the last 3 s track within 2 x ``pre_rms``
    (``None`` if never), and the last 3 s error seen."""
    e: dict = {}
    while time.time_ns() < t0 + 60 * S:
        time.sleep(0.5)
        now = time.time_ns()
        e = harness.tracking_error(stack, now - 3 * S, now)
        if e["samples"] and e["e_rms"] <= 2.0 * pre_rms:
            return now, e
    return None, e


WINDOW_S = 20.0  # error window length


def _start_tracking(stack) -> int:
    assert stack.wait_ready(), "stack did not come up"
    assert stack.wait_tracking(), "controller never started tracking"
    return stack.select("reference")[0][0]


def _kill(stack, component: str) -> int:
    """SIGKILL ``component`` (pid from its status) with deploy.chaos; the wall time (ns)."""
    done: list[int] = []
    runner = ChaosRunner([ChaosAction(0.0, "kill", component)], resolve=stack.pid_of)
    (ev,) = runner.run(lambda ev: done.append(time.time_ns()))
    assert ev.ok, ev
    return done[0]


def _windowed(harness, stack, t_start: int) -> dict:
    t0 = t_start + int(SETTLE_S * S)
    t1 = t0 + int(WINDOW_S * S)
    while time.time_ns() < t1 + S // 2:
        time.sleep(0.2)
    return harness.tracking_error(stack, t0, t1)


def test_loss_and_reordering_keep_sta_within_twice_its_fault_free_error(
    stack_factory, harness, tmp_path
):
    clean = stack_factory(
        harness.fault_profile(tmp_path / "clean.toml"), "--law", "sta", "--trajectory", "circle"
    )
    base = _windowed(harness, clean, _start_tracking(clean))
    clean.stop()
    faults = {"loss": 0.1, "reorder": 0.1, "seed": 5}
    faulty = stack_factory(
        harness.fault_profile(tmp_path / "faulty.toml", camera_faults=faults, wheel_faults=faults),
        "--law",
        "sta",
        "--trajectory",
        "circle",
    )
    hit = _windowed(harness, faulty, _start_tracking(faulty))
    cam = faulty.status("vision_bridge")
    print(
        f"\nfault-free STA circle: e_rms {base['e_rms'] * 100:.2f} cm, e_max "
        f"{base['e_max'] * 100:.2f} cm ({base['samples']} samples)\n"
        f"10 % loss + 10 % reorder on both links: e_rms {hit['e_rms'] * 100:.2f} cm, e_max "
        f"{hit['e_max'] * 100:.2f} cm ({hit['samples']} samples); bridge counters "
        f"{cam and cam['counters']}"
    )
    assert base["samples"] > 100 and hit["samples"] > 100
    assert hit["e_rms"] <= 2.0 * base["e_rms"]  # measured 1.3-1.6x
    assert hit["e_max"] <= 2.0 * STA_CIRCLE_BOUND_M  # measured 8-13 mm (fault-free 3.4-4.6 mm)


def test_fiducial_lost_for_one_second_stops_then_resumes(stack_factory, harness, tmp_path):
    # The camera link drops everything from 25 s to 26 s after the proxy starts (the proxy
    # starts first; tracking starts some seconds later). Times below are measured, not assumed.
    sched = tmp_path / "occlude.toml"
    sched.write_text("[[phase]]\nstart_s = 25.0\nend_s = 26.0\nloss = 1.0\n")
    stack = stack_factory(harness.fault_profile(tmp_path / "occl.toml", camera_schedule=str(sched)))
    t_track = _start_tracking(stack)
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:  # wait for the gap and 6 s after it
        poses = stack.select("vision/pose", t_track)
        gaps = [(a, b) for (a, _), (b, _) in itertools.pairwise(poses) if b - a > 0.5 * S]
        if gaps and time.time_ns() > gaps[0][1] + 6 * S:
            break
        time.sleep(0.2)
    assert gaps, "no 1 s gap in the poses"
    t_gone, t_back = gaps[0]
    estimates = stack.select("estimate", t_gone)
    stale = [t for t, m in estimates if m.get("stale")]
    fresh_before = [
        t for t, m in stack.select("estimate", t_track, t_gone + S // 2) if not m.get("stale")
    ]
    stale_ms = 150.0  # the controller's --stale-ms default
    t_stale = min([*stale[:1], fresh_before[-1] + int(stale_ms * 1e6)])
    stops = [t for t, m in stack.select("cmd/wheels", t_gone) if m.get("stopped")]
    assert stops, "the controller never commanded stop"
    t_stop = stops[0]
    moving_again = [t for t, m in stack.select("cmd/wheels", t_back) if not m.get("stopped")]
    pre = harness.tracking_error(stack, t_gone - 8 * S, t_gone)
    recovered = None
    for k in range(0, 50):
        t = t_back + k * S // 10
        e = harness.tracking_error(stack, t, t + S // 2)
        if e["samples"] and e["e_max"] <= 2.0 * pre["e_max"] + 0.01:
            recovered = t
            break
    print(
        f"\nfiducial lost {(t_back - t_gone) / 1e6:.0f} ms: estimate stale at +"
        f"{(t_stale - t_gone) / 1e6:.0f} ms, stop commanded {(t_stop - t_stale) / 1e6:.0f} ms "
        f"after stale; commands again {(moving_again[0] - t_back) / 1e6:.0f} ms after "
        f"reappearing; error back under 2 x pre-fault e_max + 1 cm ({pre['e_max'] * 100:.2f} cm) "
        f"{'never' if recovered is None else f'{(recovered - t_back) / 1e9:.2f} s'} after"
    )
    assert t_stop - t_stale <= 300_000_000
    assert moving_again and moving_again[0] - t_back <= 5 * S
    assert recovered is not None and recovered - t_back <= 5 * S


def test_controller_killed_gateway_stops_wheels_rest_then_restart_converges(
    stack_factory, harness, tmp_path
):
    prof = harness.fault_profile(
        tmp_path / "kill.toml",
        process_overrides={
            "controller": {"restart": "on-failure", "backoff_s": 4.0, "max_restarts": 2}
        },
    )
    stack = stack_factory(prof)
    t_track = _start_tracking(stack)
    while time.time_ns() < t_track + 20 * S:
        time.sleep(0.2)
    pre = harness.tracking_error(stack, t_track + 10 * S, t_track + 20 * S)
    t_kill = _kill(stack, "controller")
    time.sleep(3.0)
    sent = stack.select("gateway/sent", t_kill)
    stop_pkts = [t for t, m in sent if list(m["bytes"]) == [128, 128]]
    t_rest = harness.wheels_at_rest_since(stack, t_kill)
    assert stop_pkts, "gateway sent no stop"
    t_gw_stop = stop_pkts[0]
    # The launcher restarts it after its 4 s backoff; the loop must converge again.
    assert stack.bus.wait_alive(stack.node, ["controller"], timeout=30.0)
    t_again = time.time_ns()
    converged, e = _converged_after(stack, harness, t_again, pre["e_rms"])
    refs_after = stack.select("reference", t_again)
    print(
        f"\nafter the restart: {len(refs_after)} references, last error {e}, t_ref "
        f"{[round(m.get('t_ref', -1), 2) for _, m in refs_after[::100]]}"
    )
    print(
        f"\ncontroller killed: gateway stop (128, 128) after {(t_gw_stop - t_kill) / 1e6:.0f} "
        f"ms, wheels at rest after "
        f"{'never' if t_rest is None else f'{(t_rest - t_kill) / 1e6:.0f} ms'}; restarted by "
        f"the launcher, error back under 2 x pre-fault e_rms ({pre['e_rms'] * 100:.2f} cm) "
        f"{'never' if converged is None else f'{(converged - t_again) / 1e9:.1f} s'} after"
    )
    assert t_gw_stop - t_kill <= 300_000_000
    assert t_rest is not None and t_rest - t_kill <= 1_500_000_000
    assert converged is not None


def test_gateway_killed_md25_timeout_stops_motors_then_restart_converges(
    stack_factory, harness, tmp_path
):
    prof = harness.fault_profile(
        tmp_path / "killgw.toml",
        process_overrides={
            "gateway": {"restart": "on-failure", "backoff_s": 5.0, "max_restarts": 2}
        },
    )
    stack = stack_factory(prof)
    t_track = _start_tracking(stack)
    while time.time_ns() < t_track + 20 * S:
        time.sleep(0.2)
    pre = harness.tracking_error(stack, t_track + 10 * S, t_track + 20 * S)
    t_kill = _kill(stack, "gateway")
    time.sleep(4.0)
    last_pkt = stack.select("gateway/sent", t_kill - S, t_kill)
    t_rest = harness.wheels_at_rest_since(stack, t_kill)
    still_moving = [
        m
        for t, m in stack.select("sim/truth", t_kill + S, t_kill + 3 * S // 2)
        if max(abs(w) for w in m["wheel_speed"]) > 0.05
    ]
    assert stack.bus.wait_alive(stack.node, ["gateway"], timeout=30.0)
    t_again = time.time_ns()
    converged, _ = _converged_after(stack, harness, t_again, pre["e_rms"])
    print(
        f"\ngateway killed while moving (last bytes "
        f"{last_pkt[-1][1]['bytes'] if last_pkt else None}): wheels still turning 1.0-1.5 s "
        f"after: {bool(still_moving)}; at rest after "
        f"{'never' if t_rest is None else f'{(t_rest - t_kill) / 1e6:.0f} ms'} (MD25 timeout "
        f"2 s); restarted, error back under 2 x pre-fault e_rms {pre['e_rms'] * 100:.2f} cm "
        f"{'never' if converged is None else f'{(converged - t_again) / 1e9:.1f} s'} after"
    )
    assert still_moving, "wheels stopped before the MD25 timeout: something else stopped them"
    assert t_rest is not None and t_rest - t_kill <= 3 * S  # 2 s timeout + deceleration
    assert converged is not None
