"""The fleet profile: each role declared once, instantiated per robot by the naming rule."""

from __future__ import annotations

import pytest

from components.settings import ConfigError
from deploy.profile import grid_starts, load_profile, resolve, resolve_vars


def _argv(proc) -> list[str]:
    return list(proc.argv[4:])  # after: python -m deploy.run <entry>


def _flag(argv: list[str], flag: str) -> str:
    # the last occurrence wins, as argparse reads it
    return argv[len(argv) - 1 - argv[::-1].index(flag) + 1]


def test_three_robots_expand_to_named_instances_with_their_ports():
    profile = load_profile("fleet", robots=3)
    assert profile.robots == ("r01", "r02", "r03")
    procs = {p.name: p for p in resolve(profile, resolve_vars(profile, {}), "py")}
    roles = ("gateway", "estimator", "controller")
    per_robot = [f"{r}@r0{i}" for r in roles for i in (1, 2, 3)]
    assert sorted(procs) == sorted(["firmware-sim", "camera-sim", "vision-bridge", *per_robot])
    # one arena for the three, on the fleet's node; robot i's ESPino on 8888 + i
    fw = _argv(procs["firmware-sim"])
    assert (_flag(fw, "--robot"), _flag(fw, "--robots"), _flag(fw, "--udp-port")) == (
        "fleet",
        "3",
        "8888",
    )
    # the default grid: 2 columns 0.6 m apart around (0, 0), robot 2 on the second row
    assert "--starts=-0.3,-0.3,0;0.3,-0.3,0;-0.3,0.3,0" in fw
    # one camera filming the three fiducials into the one bridge's port
    cam, bridge = _argv(procs["camera-sim"]), _argv(procs["vision-bridge"])
    assert (_flag(cam, "--robots"), _flag(cam, "--port")) == ("3", "3333")
    assert (_flag(bridge, "--robots"), _flag(bridge, "--udp-port")) == ("3", "3333")
    for i, rid in enumerate(("r01", "r02", "r03")):
        assert _flag(_argv(procs[f"gateway@{rid}"]), "--espino") == f"127.0.0.1:{8888 + i}"
        assert _flag(_argv(procs[f"estimator@{rid}"]), "--robot") == rid
        assert procs[f"controller@{rid}"].robot == rid
    # robot 2's goal: point p at the start (h = 0.1 m ahead, heading +x) moved 0.2 m along x
    assert "--goal=0,0.3" in _argv(procs["controller@r03"])


def test_starts_variable_sets_each_robots_pose():
    profile = load_profile("fleet", robots=2)
    values = resolve_vars(profile, {"starts": "1,2,0;3,4,1.5"})
    procs = {p.name: _argv(p) for p in resolve(profile, values, "py")}
    assert "--starts=1,2,0;3,4,1.5" in procs["firmware-sim"]
    # each goal: its start's point p (h = 0.1 m ahead) moved 0.2 m along x
    assert "--goal=1.3,2" in procs["controller@r01"]
    assert "--goal=3.20707,4.09975" in procs["controller@r02"]
    with pytest.raises(ConfigError, match="starts: 1 poses for 2 robots"):
        resolve_vars(profile, {"starts": "1,2,0"})


def test_host_groups_split_four_robots_round_robin():
    profile = load_profile("fleet", robots=4)
    a = {p.name.partition("@")[2] for p in profile.select("a")}
    b = {p.name.partition("@")[2] for p in profile.select("b")}
    # "": the arena, the camera and the bridge, on a
    assert (a, b) == ({"", "r01", "r03"}, {"r02", "r04"})
    assert (len(profile.select("a")), len(profile.select("b"))) == (3 + 6, 6)


def test_grid_starts_are_spaced_and_centred():
    starts = grid_starts(5, 0.6, 1.0, 2.0, 0.5)  # 3 columns, 2 rows
    assert starts[0] == pytest.approx((0.4, 1.7, 0.5))
    assert starts[4] == pytest.approx((1.0, 2.3, 0.5))
    xs = [s[0] for s in starts]
    assert min(xs) + max(xs) == pytest.approx(2.0)


def test_one_robot_fleet_runs_its_arena_as_that_robot():
    profile = load_profile("fleet", robots=1)
    procs = {p.name: p for p in resolve(profile, resolve_vars(profile, {}), "py")}
    assert _flag(_argv(procs["firmware-sim"]), "--robot") == "r01"
    assert procs["camera-sim"].robot == procs["controller@r01"].robot == "r01"


def test_robots_below_one_is_refused():
    with pytest.raises(ConfigError, match="--robots must be >= 1, got 0"):
        load_profile("fleet", robots=0)


def test_robots_on_a_single_robot_profile_is_refused():
    with pytest.raises(ConfigError, match="runs one robot"):
        load_profile("sim", robots=3)


def test_per_robot_without_fleet_table_is_refused(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text('[[process]]\nname = "x"\nentry = "m:f"\nper_robot = true\n', encoding="utf-8")
    with pytest.raises(ConfigError, match=r"per_robot.*needs a \[fleet\] table"):
        load_profile(path)
