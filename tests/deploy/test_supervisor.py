"""Supervision with small dummy children: order, readiness, restarts, backoff, clean stop."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from proc_util import IGNORE_TERM, SLEEPER, dummy, pid_alive, with_grandchild
from support import wait_until

from components.restart import RestartPolicy
from deploy.supervisor import StartError, Supervisor


def _settles(sup: Supervisor, name: str, state: str, timeout: float) -> bool:
    """Polls ``sup`` until child ``name`` is in ``state`` (False after ``timeout`` s)."""

    def settled() -> bool:
        sup.poll()
        return sup.child(name).state == state

    return wait_until(settled, timeout)


@pytest.fixture
def supervisors(tmp_path: Path):
    """``supervisors(procs, **kw)``: a Supervisor of ``procs`` logging under ``tmp_path``;
    each is stopped after the test, which then checks that none of its pids is alive."""
    made: list[Supervisor] = []

    def make(procs, log_dir: Path = tmp_path, **kw) -> Supervisor:
        made.append(Supervisor(procs, log_dir, **kw))
        return made[-1]

    yield make
    for s in made:
        s.stop_all(grace_s=1.0)
        assert not [p for p in s.all_pids() if pid_alive(p)]


def test_backoff_doubles_and_caps():
    policy = RestartPolicy(backoff_s=0.5, backoff_max_s=3.0)
    assert [policy.delay(k) for k in range(5)] == [0.5, 1.0, 2.0, 3.0, 3.0]


@pytest.mark.parametrize(
    ("restart", "restarts", "failure", "expected"),
    [
        ("on-failure", 0, True, ("backoff", 0.5)),
        ("on-failure", 2, True, ("backoff", 2.0)),
        ("on-failure", 3, True, ("failed", 0.0)),  # the limit: down for good
        ("on-failure", 0, False, ("exited", 0.0)),  # a clean exit is not restarted
        ("always", 1, False, ("backoff", 1.0)),
        ("always", 3, False, ("failed", 0.0)),
        ("no", 0, True, ("failed", 0.0)),
        ("no", 0, False, ("exited", 0.0)),
    ],
)
def test_restart_policy_decides_what_follows_an_exit(restart, restarts, failure, expected):
    """The one rule both clocks follow (the supervisor and the simulated runtime)."""
    policy = RestartPolicy(restart, max_restarts=3, backoff_s=0.5, backoff_max_s=8.0)
    assert policy.after_exit(restarts, failure) == expected


def test_start_in_order_and_stop_leaves_no_process(tmp_path: Path, supervisors):
    stamp = tmp_path / "order.txt"
    code = (
        "import sys, time\n"
        f"open({str(stamp)!r}, 'a').write(sys.argv[1] + '\\n')\n"
        "while True: time.sleep(0.1)"
    )
    procs = []
    for name in ("a", "b", "c"):
        p = dummy(name, code)
        procs.append(type(p)(spec=p.spec, argv=(*p.argv, name), env={}))
    sup = supervisors(procs, tmp_path / "logs")
    assert sup.start_all()
    assert wait_until(lambda: stamp.exists() and len(stamp.read_text().split()) == 3, 10)
    pids = sup.all_pids()
    assert len(pids) == 3 and all(pid_alive(p) for p in pids)
    codes = sup.stop_all(grace_s=5.0)
    assert codes == {"a": -15, "b": -15, "c": -15}
    assert not [p for p in pids if pid_alive(p)]
    assert sorted(f.name for f in (tmp_path / "logs").iterdir()) == ["a.log", "b.log", "c.log"]


def test_alive_readiness_waits_for_the_token(tmp_path: Path, supervisors):
    flag = tmp_path / "alive"
    code = (
        "import time\n"
        "time.sleep(0.3)\n"
        f"open({str(flag)!r}, 'w').write('1')\n"
        "while True: time.sleep(0.1)"
    )
    first = dummy("first", code, ready="alive")
    second = dummy("second", SLEEPER)
    sup = supervisors([first, second], alive=lambda component: flag.exists())
    assert sup.start_all()
    # "second" is spawned only once "first" is ready, i.e. after the flag appeared.
    assert flag.exists()
    assert sup.child("first").state == "ready" and sup.child("second").state == "ready"


def test_not_ready_in_time_is_a_start_error(tmp_path: Path, supervisors):
    p = dummy("mute", SLEEPER, ready="alive", ready_timeout_s=0.5)
    sup = supervisors([p], alive=lambda component: False)
    with pytest.raises(StartError, match=r"mute: not ready after 0\.5 s"):
        sup.start_all()


def test_crashing_process_is_restarted_with_backoff_up_to_the_limit(tmp_path: Path, supervisors):
    starts = tmp_path / "starts.txt"
    code = (
        "import sys, time\n"
        f"open({str(starts)!r}, 'a').write(repr(time.monotonic()) + '\\n')\n"
        "sys.exit(3)"
    )
    p = dummy(
        "crasher",
        code,
        ready="started",
        max_restarts=2,
        backoff_s=0.2,
        backoff_max_s=5.0,
        restart="on-failure",
    )
    sup = supervisors([p])
    assert sup.start_all()

    assert _settles(sup, "crasher", "failed", 20)
    child = sup.child("crasher")
    assert child.restarts == 2 and sup.restarts == 2
    assert child.exits == [3, 3, 3]
    assert sup.failed_critical() == ["crasher"]
    t = [float(x) for x in starts.read_text().split()]
    assert len(t) == 3
    # Delays are at least the backoff: 0.2 s, then 0.4 s (upper bounds are not asserted:
    # the machine is shared).
    assert t[1] - t[0] >= 0.2 and t[2] - t[1] >= 0.4
    assert child.log_path.read_text().count("=== ") == 3


def test_clean_exit_is_not_restarted_under_on_failure(tmp_path: Path, supervisors):
    p = dummy("once", "print('done')", restart="on-failure")
    sup = supervisors([p])
    sup.start_all()

    assert _settles(sup, "once", "exited", 10)
    assert sup.restarts == 0
    assert "done" in sup.child("once").log_path.read_text()


def test_always_restarts_a_clean_exit(tmp_path: Path, supervisors):
    p = dummy("loop", "print('x')", restart="always", max_restarts=1, backoff_s=0.05)
    sup = supervisors([p])
    sup.start_all()

    assert _settles(sup, "loop", "failed", 10)
    assert sup.restarts == 1 and sup.child("loop").exits == [0, 0]


def test_exit_during_start_without_restart_is_a_start_error(tmp_path: Path, supervisors):
    p = dummy("dies", "import time, sys\ntime.sleep(0.1)\nsys.exit(7)", ready="alive", restart="no")
    sup = supervisors([p], alive=lambda component: False)
    with pytest.raises(StartError, match=r"dies: exited during start \(codes \[7\]\)"):
        sup.start_all()


def test_sigterm_ignoring_process_is_killed_after_the_grace(tmp_path: Path, supervisors):
    p = dummy("stubborn", IGNORE_TERM)
    sup = supervisors([p])
    sup.start_all()
    log = sup.child("stubborn").log_path
    assert wait_until(lambda: "ignoring-1" in log.read_text(), 10)
    t0 = time.monotonic()
    codes = sup.stop_all(grace_s=0.5)
    assert time.monotonic() - t0 >= 0.5
    assert codes == {"stubborn": -9}
    assert not pid_alive(sup.all_pids()[0])


def test_grandchildren_are_stopped_with_their_group(tmp_path: Path, supervisors):
    pidfile = tmp_path / "grandchild.pid"
    p = dummy("parent", with_grandchild(pidfile))
    sup = supervisors([p])
    sup.start_all()
    assert wait_until(lambda: pidfile.exists() and pidfile.read_text().strip(), 10)
    grandchild = int(pidfile.read_text())
    assert pid_alive(grandchild)
    sup.stop_all(grace_s=2.0)
    assert wait_until(lambda: not pid_alive(grandchild), 5)
