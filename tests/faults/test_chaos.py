"""deploy.chaos: process faults at given times (fake clock for the schedule, real processes)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from support import REPO, wait_until

from deploy.chaos import ChaosAction, ChaosRunner, ConfigError, expand, load_plan


class FakeTime:
    def __init__(self) -> None:
        self.t = 100.0

    def clock(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += dt


def test_freeze_expands_to_stop_then_cont():
    steps = expand([ChaosAction(5.0, "freeze", "gateway", 1.5), ChaosAction(2.0, "kill", "c")])
    assert steps == [(2.0, "kill", "c"), (5.0, "stop", "gateway"), (6.5, "cont", "gateway")]


def test_runner_sends_each_signal_at_its_time():
    ft = FakeTime()
    sent = []
    runner = ChaosRunner(
        [ChaosAction(1.0, "freeze", "gw", 0.5), ChaosAction(3.0, "kill", "ctl")],
        resolve={"gw": 11, "ctl": 22}.get,
        send=lambda pid, sig: sent.append((round(ft.t - 100.0, 6), pid, sig)),
        clock=ft.clock,
        sleep=ft.sleep,
    )
    events = runner.run()
    assert sent == [(1.0, 11, signal.SIGSTOP), (1.5, 11, signal.SIGCONT), (3.0, 22, signal.SIGKILL)]
    assert all(ev.ok for ev in events)


def test_unknown_target_is_reported_not_raised():
    ft = FakeTime()
    runner = ChaosRunner(
        [ChaosAction(0.0, "term", "ghost")],
        resolve=lambda _: None,
        send=lambda *_: pytest.fail("must not send"),
        clock=ft.clock,
        sleep=ft.sleep,
    )
    (ev,) = runner.run()
    assert not ev.ok and ev.pid is None


@pytest.mark.parametrize(
    "text",
    ["5:explode:x", "x:kill:c", "5:kill", "5:freeze:c:0", "5:kill:c:2", "-1:kill:c", "5:kill::"],
)
def test_bad_action_is_refused(text):
    with pytest.raises(ConfigError):
        ChaosAction.parse(text)


def test_plan_file_speaks_the_fault_files_words(tmp_path, caplog):
    f = tmp_path / "p.toml"
    f.write_text(
        '[[process]]\nat_s = 2\naction = "kill"\nname = "controller"\n\n'
        '[[process]]\nat_s = 1\naction = "freeze"\nname = "gateway"\nfreeze_s = 0.5\n\n'
        '[[process]]\nat_s = 3\naction = "thaw"\nname = "estimator"\n'
    )
    assert load_plan(f) == [
        ChaosAction(2, "kill", "controller"),
        ChaosAction(1, "freeze", "gateway", 0.5),
        ChaosAction(3, "thaw", "estimator"),
    ]
    assert not caplog.records
    assert expand(load_plan(f)) == [
        (1, "stop", "gateway"),
        (1.5, "cont", "gateway"),
        (2, "kill", "controller"),
        (3, "cont", "estimator"),
    ]
    f.write_text('[[process]]\nat_s = 2\naction = "kill"\nname = "c"\nwhen = 3\n')
    with pytest.raises(ConfigError, match="when"):
        load_plan(f)


def test_old_plan_words_are_read_with_a_warning(tmp_path, caplog):
    f = tmp_path / "p.toml"
    f.write_text(
        '[[action]]\nat_s = 2\ndo = "stop"\ntarget = "controller"\n\n'
        '[[action]]\nat_s = 1\ndo = "freeze"\ntarget = "gateway"\nfor_s = 0.5\n\n'
        '[[action]]\nat_s = 3\ndo = "cont"\ntarget = "controller"\nfor_s = 0.0\n'
    )
    assert load_plan(f) == [
        ChaosAction(2, "freeze", "controller"),
        ChaosAction(1, "freeze", "gateway", 0.5),
        ChaosAction(3, "thaw", "controller"),
    ]
    words = " ".join(r.getMessage() for r in caplog.records)
    for old, new in (
        ("[[action]]", "[[process]]"),
        ("do", "action"),
        ("target", "name"),
        ("for_s", "freeze_s"),
        ("stop", "freeze"),
        ("cont", "thaw"),
    ):
        assert f"{old!r} is the old word for {new!r}" in words
    assert ChaosAction.parse("4:cont:gateway") == ChaosAction(4, "thaw", "gateway")


def _state(pid: int) -> str:
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]


def test_chaos_freezes_thaws_and_kills_a_real_process():
    victim = subprocess.Popen([sys.executable, "-c", "import time\nwhile True: time.sleep(0.01)"])
    try:
        chaos = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "deploy.chaos",
                "--pid",
                f"v={victim.pid}",
                "--at",
                "0.2:freeze:v:0.8",
                "--at",
                "1.5:kill:v",
            ],
            cwd=REPO,
            stdout=subprocess.PIPE,
            text=True,
        )
        assert wait_until(lambda: _state(victim.pid) == "T", timeout=5.0, interval=0.01)
        t_frozen = time.monotonic()
        assert wait_until(lambda: _state(victim.pid) != "T", timeout=5.0, interval=0.01)
        frozen_for = time.monotonic() - t_frozen
        assert victim.wait(timeout=10) == -signal.SIGKILL
        out, _ = chaos.communicate(timeout=10)
    finally:
        if victim.poll() is None:
            victim.kill()
            victim.wait()
    events = [json.loads(line)["chaos"] for line in out.splitlines()]
    print(f"\nfrozen for {frozen_for:.2f} s (set 0.8 s); events {[e['do'] for e in events]}")
    assert [e["do"] for e in events] == ["stop", "cont", "kill"]
    assert chaos.returncode == 0
    assert 0.5 < frozen_for < 2.0
