"""The fault file of ``deploy/launch --faults`` (deploy/faults.py) and its wall-clock application.

Parser: every bad input is refused with one message naming the file, the key and the value;
``link_schedule`` turns windows into phases. Wall clock: the launcher refuses what a profile
cannot apply (exit 2, before anything starts), moves the senders to the fault proxies, applies
process faults through the supervisor's pids, and (slow) runs the sim profile with 10 % loss on
the camera link and the controller killed at 5 s.
"""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from support import REPO, free_port, launch_argv, stop, truth_hz, wait_until

from components.core.faults import FaultModel, FaultParams, FaultSchedule, Phase
from deploy.faultproxy import FaultProxy
from deploy.faults import (
    LINKS,
    ConfigError,
    FaultPlan,
    LinkFault,
    Occlusion,
    ProcessFault,
    chaos_action,
    load_faults,
)

LAUNCH = REPO / "deploy" / "launch"
NAMES = ("firmware-sim", "gateway", "camera-sim", "vision-bridge", "estimator", "controller")
#: Fault-free bound of STA on the circle, realistic camera (test_sim_tracking.py).
STA_CIRCLE_BOUND_M = 0.020

FULL = """
[[link]]
name = "camera"
loss = 0.1
duplicate = 0.05
reorder = 0.1
delay_ms = 2.0
jitter_ms = 1.0

[[link]]
name = "wheels"
loss = 0.5
start_s = 2.0
stop_s = 4.0

[[link]]
name = "wheels"
delay_ms = 30
start_s = 4.0

[[process]]
at_s = 20.0
action = "kill"
name = "controller"

[[process]]
at_s = 5
action = "freeze"
name = "gateway"
freeze_s = 1.5

[[process]]
at_s = 7
action = "freeze"
name = "estimator"

[[process]]
at_s = 9
action = "thaw"
name = "estimator"

[[occlusion]]
at_s = 12.0
for_s = 1.0
"""


def _write(tmp_path: Path, text: str, name: str = "faults.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# -- the parser ----------------------------------------------------------------------------------
def test_a_full_file_parses_into_the_plan(tmp_path):
    path = _write(tmp_path, FULL)
    plan = load_faults(path, NAMES)
    assert plan.path == path
    assert plan.links == (
        LinkFault("camera", FaultParams(0.1, 0.05, 0.1, 2.0, 1.0), 0.0, math.inf),
        LinkFault("wheels", FaultParams(loss=0.5), 2.0, 4.0),
        LinkFault("wheels", FaultParams(delay_ms=30.0), 4.0, math.inf),
    )
    assert plan.processes == (
        ProcessFault(20.0, "kill", "controller"),
        ProcessFault(5.0, "freeze", "gateway", 1.5),
        ProcessFault(7.0, "freeze", "estimator"),
        ProcessFault(9.0, "thaw", "estimator"),
    )
    assert plan.occlusions == (Occlusion(12.0, 1.0),)
    assert len(plan.describe()) == 3 + 4 + 1


def test_an_empty_file_is_an_empty_plan(tmp_path):
    plan = load_faults(_write(tmp_path, "# nothing\n"), NAMES)
    assert plan == FaultPlan((), (), (), tmp_path / "faults.toml")
    assert all(plan.link_schedule(name) is None for name in LINKS)


def test_link_schedule_turns_windows_into_phases(tmp_path):
    plan = load_faults(_write(tmp_path, FULL), NAMES)
    cam = plan.link_schedule("camera")
    assert cam == FaultSchedule(
        FaultParams(), [Phase(0.0, math.inf, FaultParams(0.1, 0.05, 0.1, 2.0, 1.0))]
    )
    wheels = plan.link_schedule("wheels")
    assert wheels is not None
    # Before the run is ready (negative time) and outside every window: no faults.
    assert wheels.at(-1.0) == FaultParams()
    assert wheels.at(1.999) == FaultParams()
    assert wheels.at(2.0) == FaultParams(loss=0.5)
    assert wheels.at(3.999) == FaultParams(loss=0.5)
    assert wheels.at(4.0) == FaultParams(delay_ms=30.0)
    assert wheels.at(1e12) == FaultParams(delay_ms=30.0)
    assert cam.at(-0.5) == FaultParams()
    with pytest.raises(ValueError, match="lidar"):
        plan.link_schedule("lidar")


def test_link_schedule_drives_the_model_in_its_windows(tmp_path):
    plan = load_faults(
        _write(tmp_path, '[[link]]\nname = "camera"\nloss = 1.0\nstart_s = 1.0\nstop_s = 2.0\n'),
        NAMES,
    )
    model = FaultModel(plan.link_schedule("camera"), seed=0)
    out = []
    for i in range(300):  # t = 0.00 .. 2.99 s
        out += model.due(i * 0.01)
        model.on_packet(i * 0.01, str(i).encode())
    out += model.flush()
    assert [int(d) for d in out] == list(range(100)) + list(range(200, 300))


def test_schedule_shift_moves_every_phase():
    sched = FaultSchedule(FaultParams(), [Phase(1.0, 2.0, FaultParams(loss=1.0))])
    moved = sched.shifted(10.0)
    assert moved.at(2.0) == FaultParams() and moved.at(11.0) == FaultParams(loss=1.0)
    assert moved.at(12.0) == FaultParams()
    with pytest.raises(ValueError):
        sched.shifted(-1.0)


# (file text, the key the message must name, the value it must show)
BAD = [
    # unknown tables and keys
    ("[[links]]\nname = 'camera'\n", "links", "'camera'"),
    ("[[link]]\nname = 'camera'\nlos = 0.1\n", "link[0].los", "0.1"),
    ("[[process]]\nat_s = 1\naction = 'kill'\nname = 'controller'\nsignal = 9\n", "signal", "9"),
    ("[[occlusion]]\nat_s = 1\nfor_s = 1\nwhere = 'left'\n", "occlusion[0].where", "'left'"),
    ("link = 3\n", "link", "3"),
    # unknown names
    ("[[link]]\nname = 'lidar'\nloss = 0.1\n", "link[0].name", "'lidar'"),
    ("[[process]]\nat_s = 1\naction = 'kill'\nname = 'planner'\n", "process[0].name", "'planner'"),
    ("[[process]]\nat_s = 1\naction = 'explode'\nname = 'gateway'\n", "action", "'explode'"),
    # probabilities outside 0..1 (or not numbers)
    ("[[link]]\nname = 'camera'\nloss = 1.5\n", "link[0].loss", "1.5"),
    ("[[link]]\nname = 'wheels'\nduplicate = -0.1\n", "link[0].duplicate", "-0.1"),
    ("[[link]]\nname = 'camera'\nreorder = nan\n", "link[0].reorder", "nan"),
    ("[[link]]\nname = 'camera'\nloss = '0.1'\n", "link[0].loss", "'0.1'"),
    ("[[link]]\nname = 'camera'\nloss = true\n", "link[0].loss", "True"),
    # negative (or non-finite) times
    ("[[link]]\nname = 'camera'\nloss = 0.1\nstart_s = -1.0\n", "link[0].start_s", "-1.0"),
    ("[[link]]\nname = 'camera'\nloss = 0.1\nstop_s = -3\n", "link[0].stop_s", "-3"),
    ("[[link]]\nname = 'camera'\ndelay_ms = -5\n", "link[0].delay_ms", "-5"),
    ("[[link]]\nname = 'camera'\njitter_ms = inf\n", "link[0].jitter_ms", "inf"),
    ("[[link]]\nname = 'camera'\ndelay_ms = 2e6\n", "link[0].delay_ms", "2000000.0"),
    ("[[process]]\nat_s = -2\naction = 'kill'\nname = 'controller'\n", "process[0].at_s", "-2"),
    (
        "[[process]]\nat_s = 1\naction = 'freeze'\nname = 'gateway'\nfreeze_s = -1.5\n",
        "process[0].freeze_s",
        "-1.5",
    ),
    ("[[occlusion]]\nat_s = -1.0\nfor_s = 1.0\n", "occlusion[0].at_s", "-1.0"),
    ("[[occlusion]]\nat_s = 1.0\nfor_s = -1.0\n", "occlusion[0].for_s", "-1.0"),
    ("[[occlusion]]\nat_s = 1.0\nfor_s = 0\n", "occlusion[0].for_s", "0"),
    ("[[occlusion]]\nat_s = inf\nfor_s = 1\n", "occlusion[0].at_s", "inf"),
    ("[[occlusion]]\nat_s = 1.0\nfor_s = 2\nevery_s = 2\n", "occlusion[0].every_s", "2"),
    ("[[occlusion]]\nat_s = 1.0\nfor_s = 2\nevery_s = -5\n", "occlusion[0].every_s", "-5"),
    # windows
    ("[[link]]\nname = 'camera'\nstart_s = 5\nstop_s = 5\n", "link[0].stop_s", "5"),
    (
        "[[link]]\nname = 'camera'\nloss = 0.1\nstop_s = 10\n"
        "[[link]]\nname = 'camera'\ndelay_ms = 9\nstart_s = 9.5\n",
        "link[1].start_s",
        "9.5",
    ),
    # freeze_s only with freeze; required keys
    (
        "[[process]]\nat_s = 1\naction = 'kill'\nname = 'gateway'\nfreeze_s = 1\n",
        "process[0].freeze_s",
        "1",
    ),
    ("[[link]]\nloss = 0.1\n", "link[0].name", "missing"),
    ("[[process]]\naction = 'kill'\nname = 'gateway'\n", "process[0].at_s", "missing"),
    ("[[occlusion]]\nat_s = 1\n", "occlusion[0].for_s", "missing"),
]


@pytest.mark.parametrize(("text", "key", "value"), BAD, ids=[b[1] + "=" + b[2] for b in BAD])
def test_bad_input_is_refused_naming_file_key_and_value(tmp_path, text, key, value):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_faults(path, NAMES)
    msg = str(info.value)
    assert str(path) in msg and key in msg and value in msg, msg
    assert "\n" not in msg  # one message


def test_bad_toml_and_missing_file_name_the_file(tmp_path):
    path = _write(tmp_path, "[[link]\nname = 'camera'\n")
    with pytest.raises(ConfigError, match="not valid TOML") as info:
        load_faults(path, NAMES)
    assert str(path) in str(info.value)
    with pytest.raises(ConfigError, match="cannot read"):
        load_faults(tmp_path / "nope.toml", NAMES)


def test_process_faults_map_onto_chaos_actions(tmp_path):
    plan = load_faults(_write(tmp_path, FULL), NAMES)
    got = [(a.at_s, a.action, a.name, a.freeze_s) for a in map(chaos_action, plan.processes)]
    assert got == [
        (20.0, "kill", "controller", None),
        (5.0, "freeze", "gateway", 1.5),
        (7.0, "freeze", "estimator", None),
        (9.0, "thaw", "estimator", None),
    ]


# -- the proxy's schedule start ------------------------------------------------------------------
def test_proxy_forwards_unfaulted_until_its_schedule_starts():
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(0.5)
    proxy = FaultProxy(("127.0.0.1", 0), sink.getsockname(), FaultModel(FaultParams(), seed=0))
    thread = threading.Thread(target=proxy.run, daemon=True)
    thread.start()
    send = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for i in range(20):
            send.sendto(b"%d" % i, proxy.address)
        got = [int(sink.recv(64)) for _ in range(20)]
        assert got == list(range(20))
        time.sleep(0.3)  # the schedule's time 0 is when it starts, not the proxy's start
        proxy.start_schedule(FaultSchedule(FaultParams(), [Phase(0.0, 0.2, FaultParams(1.0))]))
        for i in range(20, 30):
            send.sendto(b"%d" % i, proxy.address)
        assert wait_until(lambda: proxy.model.counters["dropped"] == 10, 2.0)
        time.sleep(0.3)
        for i in range(30, 35):
            send.sendto(b"%d" % i, proxy.address)
        assert [int(sink.recv(64)) for _ in range(5)] == list(range(30, 35))
    finally:
        proxy.stop()
        thread.join(2.0)
        send.close()
        sink.close()
    assert dict(proxy.model.counters) == {"received": 35, "forwarded": 25, "dropped": 10}


# -- the launcher: refusals before anything starts -----------------------------------------------
def _launch(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(LAUNCH), *args], cwd=REPO, capture_output=True, text=True, timeout=timeout
    )


@pytest.mark.parametrize(
    ("profile", "text", "words"),
    [
        ("sim", "[[link]]\nname = 'camera'\nloss = 2\n", ["link[0].loss", "2"]),
        ("sim", "[[process]]\nat_s = 1\naction = 'kill'\nname = 'router'\n", ["'router'"]),
        ("sim", "[[occlusion]]\nat_s = 1\nfor_s = 1\n" * 2, ["occlusion[1].at_s", "one occlusion"]),
        ("real", "[[link]]\nname = 'camera'\nloss = 0.1\n", ["link[0].name", "camera_dest_port"]),
        ("real", "[[link]]\nname = 'wheels'\nloss = 0.1\n", ["link[0].name", "gateway_dest_port"]),
        ("real", "[[occlusion]]\nat_s = 1\nfor_s = 1\n", ["occlusion[0].at_s", "camera-sim"]),
    ],
)
def test_launcher_refuses_a_bad_fault_file_before_anything_starts(tmp_path, profile, text, words):
    path = _write(tmp_path, text)
    run_dir = tmp_path / "run"
    r = _launch(profile, "--faults", str(path), "--run-dir", str(run_dir), "--duration", "1")
    assert r.returncode == 2, r.stderr
    assert str(path) in r.stderr and all(w in r.stderr for w in words), r.stderr
    assert not (run_dir / "logs").exists()  # nothing started, not even the logs


def test_dry_run_points_the_senders_at_the_proxies_and_passes_the_occlusion(tmp_path):
    path = _write(
        tmp_path,
        "[[link]]\nname = 'camera'\nloss = 0.1\n[[link]]\nname = 'wheels'\ndelay_ms = 3\n"
        "[[occlusion]]\nat_s = 12.5\nfor_s = 1.0\n",
    )
    tuio, espino = free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM)
    r = _launch(
        "sim",
        "--dry-run",
        "--faults",
        str(path),
        "--set",
        f"tuio_port={tuio}",
        "--set",
        f"espino_port={espino}",
        "--run-dir",
        str(tmp_path / "run"),
    )
    assert r.returncode == 0, r.stderr
    lines = {ln.split(" ", 1)[0]: ln.split() for ln in r.stdout.splitlines()}
    cam, gw, bridge, fw = (
        lines["camera-sim"],
        lines["gateway"],
        lines["vision-bridge"],
        lines["firmware-sim"],
    )
    cam_port = int(cam[cam.index("--port") + 1])
    gw_host, gw_port = gw[gw.index("--espino") + 1].rsplit(":", 1)
    assert cam_port != tuio and int(gw_port) != espino and gw_host == "127.0.0.1"
    assert bridge[bridge.index("--udp-port") + 1] == str(tuio)  # the receivers stay put
    assert fw[fw.index("--udp-port") + 1] == str(espino)
    assert cam[cam.index("--occlude-at") + 1 :][:3] == ["12.5", "--occlude-for", "1.0"]
    assert "fault: link camera: loss 0.1" in r.stdout
    assert "fault: occlusion at 12.5 s for 1 s" in r.stdout


# -- the launcher: process faults on the supervisor's pids (dummy processes, no bus) -------------
SLEEPER = "import time\nwhile True: time.sleep(0.05)"


def _dummy_profile(tmp_path: Path) -> Path:
    code = json.dumps(SLEEPER)
    body = "".join(
        f"""
[[process]]
name = "{name}"
command = ["{sys.executable}", "-c", {code}]
ready = "started"
restart = "on-failure"
backoff_s = 0.2
"""
        for name in ("one", "two")
    )
    return _write(tmp_path, body, "dummy.toml")


def test_launcher_kills_and_freezes_by_the_supervisors_pids(tmp_path):
    faults = _write(
        tmp_path,
        "[[process]]\nat_s = 0.5\naction = 'kill'\nname = 'one'\n"
        "[[process]]\nat_s = 1.0\naction = 'freeze'\nname = 'two'\nfreeze_s = 0.5\n"
        "[[process]]\nat_s = 2.0\naction = 'freeze'\nname = 'two'\n"  # until the stop
        "[[process]]\nat_s = 60\naction = 'kill'\nname = 'two'\n",  # never reached
    )
    run_dir = tmp_path / "run"
    t0 = time.monotonic()
    r = _launch(
        str(_dummy_profile(tmp_path)),
        "--faults",
        str(faults),
        "--duration",
        "3",
        "--run-dir",
        str(run_dir),
        "--grace",
        "10",
    )
    took = time.monotonic() - t0
    assert r.returncode == 0, r.stderr
    report = json.loads((run_dir / "faults.json").read_text())
    steps = [(ev["do"], ev["target"], ev["ok"]) for ev in report["processes"]]
    assert steps == [
        ("kill", "one", True),
        ("stop", "two", True),
        ("cont", "two", True),
        ("stop", "two", True),
    ]
    log = (run_dir / "logs" / "launcher.log").read_text()
    assert "fault: process one: kill at 0.5 s" in log
    assert "SIGKILL to one" in log and "SIGSTOP to two" in log and "SIGCONT to two" in log
    assert "still frozen at the stop" in log  # thawed so that SIGTERM stops it at once
    assert "1 process action(s) not reached" in log
    assert "one: exited with -9; restart in" in log
    assert "SIGKILL" not in log.split("stopped; exit codes")[0].split("still frozen")[1]
    assert took < 3 + 8  # no 10 s grace spent on a frozen process


# -- the whole sim stack on the wall clock (slow) -------------------------------------------------
@pytest.mark.slow
@pytest.mark.timeout(240)
def test_sim_with_camera_loss_and_a_controller_kill(tmp_path):
    """10 % loss on the camera link for the whole run, the controller killed at 5 s.

    A restarted controller is a new process that starts the reference over at p_d(0), about
    0.35 m behind the robot: in a 12 s run the summary's second half (6-12 s) held that
    transient (e_max 0.33-0.34 m) and the launcher's convergence judgement (the profile's
    converge_bound_m, 0.2 m) failed the run. The run lasts 20 s, so the second half (10-20 s)
    starts after it (on the simulated clock the same faults give e_max 16 mm there) and the
    run must exit 0 with converged true. The bound of the fault suite (twice STA's fault-free
    20 mm, as test_sim_faults.py judges 10 % loss) is checked with the summary's definition
    (components.core.metrics) on the recorded messages: under loss alone, before the kill
    (measured 10 mm), and once the restarted loop has converged, over the run's last second
    (measured 2 mm).
    """
    faults = _write(
        tmp_path,
        "[[link]]\nname = 'camera'\nloss = 0.1\n"
        "[[process]]\nat_s = 5.0\naction = 'kill'\nname = 'controller'\n",
    )
    summary_path, record = tmp_path / "summary.json", tmp_path / "record.jsonl"
    run_dir = tmp_path / "run"
    args = launch_argv(
        "sim",
        "--duration",
        "20",
        "--faults",
        str(faults),
        "--summary",
        str(summary_path),
        "--record",
        str(record),
        "--run-dir",
        str(run_dir),
    )
    with open(tmp_path / "launch.log", "w") as out:
        proc = subprocess.Popen(
            args, cwd=REPO, stdout=out, stderr=subprocess.STDOUT, start_new_session=True
        )
        try:
            rc = proc.wait(timeout=180)
        finally:
            if proc.poll() is None:  # stop the launcher; it stops its processes
                stop(proc, timeout=30, group=True)
    launch_log = (tmp_path / "launch.log").read_text()
    assert rc == 0, launch_log[-3000:]
    summary = json.loads(summary_path.read_text())
    report = json.loads((run_dir / "faults.json").read_text())

    # The proxy: ~10 % of the camera's datagrams after ready dropped (none before).
    cam, before = report["links"]["camera"], report["links_at_ready"]["camera"]
    n = cam["received"] - before["received"]
    dropped = cam.get("dropped", 0)
    assert before.get("dropped", 0) == 0 and n > 400  # 30 fps for 20 s
    assert abs(dropped - 0.1 * n) <= 4.0 * math.sqrt(n * 0.1 * 0.9), (dropped, n)

    # The kill, by the supervisor's pid, and the restart.
    (kill,) = report["processes"]
    assert (kill["do"], kill["target"], kill["ok"]) == ("kill", "controller", True)
    assert summary["restarts"] >= 1
    assert summary["converged"] is True, summary["reason"]

    # The error bound, the summary's definition on the recorded messages.
    from components.core import metrics
    from components.monitor.collect import load_recording

    t_kill = report["ready_ns"] + int(kill["t"] * 1e9)
    entries = load_recording(record)
    truth = [m for _, topic, m in entries if topic == "sim/truth"]
    refs_before = [m for t, topic, m in entries if topic == "reference" and t < t_kill]
    refs_after = [m for t, topic, m in entries if topic == "reference" and t > t_kill]
    assert refs_before and refs_after, "no tracking before the kill or after the restart"
    pre = metrics.tracking_error_of(refs_before, truth, window=metrics.WHOLE_SPAN)
    end = metrics.tracking_error_of(
        refs_after, truth, window=metrics.WHOLE_SPAN, t_from=refs_after[-1]["t"] - 1_000_000_000
    )
    print(
        f"\n10 % camera loss + controller killed at 5 s: summary e_rms "
        f"{summary['e_rms'] * 100:.2f} cm, e_max {summary['e_max'] * 100:.2f} cm "
        f"({summary['samples']} samples, second half), restarts "
        f"{summary['restarts']}; before the kill e_max {pre.e_max * 1000:.1f} mm "
        f"({pre.samples}), last second e_max {end.e_max * 1000:.1f} mm ({end.samples}); "
        f"camera proxy {dropped} of {n} dropped"
    )
    # the truth of most of the 5 s before the kill, and of the last second
    assert pre.samples > 0.8 * truth_hz() * 5 and end.samples > 0.8 * truth_hz()
    assert pre.e_max <= 2.0 * STA_CIRCLE_BOUND_M
    assert end.e_max <= 2.0 * STA_CIRCLE_BOUND_M
