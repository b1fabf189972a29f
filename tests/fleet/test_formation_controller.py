"""The controller's formation mode: three robots' estimates in, the expected command out;
a stale neighbour holds the robot; a robot outside the fleet, a bad formation: exit 2."""

from __future__ import annotations

import math

import pytest

from components.controller.config import ControllerConfig
from components.controller.formation import FormationLogic
from components.controller.main import build, main
from components.core.formation import D_S
from components.core.messages import encode
from components.core.tracking import MotorParams
from components.settings import ConfigError

T0 = 5_000_000_000
H = 0.1
A2 = 0.05 / 0.272  # r / d of the thesis robot (eq. 2.2)


def chain(tmp_path, **start):
    """r01 - r02 - r03 on a line 1 m apart, r01 leading."""
    path = tmp_path / "chain.toml"
    path.write_text(
        "[formation]\noffsets = [[-1.0, 0.0], [0.0, 0.0], [1.0, 0.0]]\n"
        "edges = [[0, 1], [1, 2]]\nleaders = [0]\n"
    )
    return str(path)


def est(k, p, theta=0.0, p_dot=(0.0, 0.0), stale=False):
    """An estimate of point p = ``p`` at heading ``theta``, sample k (10 ms apart)."""
    a = [p[0] - H * math.cos(theta), p[1] - H * math.sin(theta)]
    msg = dict(
        seq=k,
        t_capture=T0 + k * 10_000_000,
        t=T0 + k * 10_000_000,
        a=a,
        theta=theta,
        a_dot=list(p_dot),
        theta_dot=0.0,
        p=list(p),
        p_dot=list(p_dot),
        method="kf",
        stale=stale,
    )
    encode("estimate", msg)  # a valid estimate of the contract
    return msg


def logic_for(tmp_path, robot="r02", **kw):
    cfg = ControllerConfig(formation=chain(tmp_path), robots=3, gains={"k1": 1.0, "k2": 0.0}, **kw)
    return FormationLogic(cfg, robot)


def test_the_middle_robot_drives_to_the_point_its_neighbours_imply(tmp_path):
    logic = logic_for(tmp_path)
    assert logic.neighbour_ids == ("r01", "r03")
    assert logic.peer_ids == ("r01", "r03")
    logic.on_peer("r01", est(0, (-1.0, 0.0)), 0.0)
    logic.on_peer("r03", est(0, (1.0, 0.0)), 0.0)
    cmd, ref = logic.on_estimate(est(1, (0.0, 0.5)), 0.01)
    # r_2 = ((p_1 + c_2 - c_1) + (p_3 + c_2 - c_3)) / 2 = (0, 0): e1 = p_2 - r_2 = (0, 0.5)
    assert ref["p_d"] == pytest.approx([0.0, 0.0])
    assert cmd["e1"] == pytest.approx([0.0, 0.5])
    # STA (eq. 3.17), eta = 0: nu = -k1 [e1]^(1/2) = (0, -sqrt(0.5)); neighbours at rest:
    # q = nu. Heading 0: point a does not move (v = 0; no barrier to cut), the robot turns:
    # omega = q_y / h, u = M^-1 (0, omega): right = -left = omega / (2 a2)
    omega = -math.sqrt(0.5) / H
    assert cmd["right"] == pytest.approx(omega / (2 * A2))
    assert cmd["left"] == pytest.approx(-omega / (2 * A2))
    assert cmd["stopped"] is False and "reason" not in cmd
    assert ref["trajectory"] == "formation:static"


def test_the_leader_tracks_the_centre_at_its_offset(tmp_path):
    logic = logic_for(tmp_path, robot="r01")
    assert logic.neighbour_ids == ("r02",)
    logic.on_peer("r02", est(0, (0.0, 0.0)), 0.0)
    _, ref = logic.on_estimate(est(1, (-1.0, 0.0)), 0.01)
    # r_1 = ((p_2 + c_1 - c_2) + b (p_d + c_1)) / (1 + b) with p_d = (0, 0): (-1, 0)
    assert ref["p_d"] == pytest.approx([-1.0, 0.0])


def test_a_neighbours_velocity_is_low_passed_before_it_is_fed_forward(tmp_path):
    logic = logic_for(tmp_path, robot="r03", neighbour_velocity_tau_ms=1000.0)
    assert logic.neighbour_ids == ("r02",)
    logic.on_peer("r02", est(0, (0.0, 0.0), p_dot=(0.2, 0.0)), 0.0)
    logic.on_peer("r02", est(1, (0.0, 0.0), p_dot=(0.0, 0.0)), 0.01)
    logic.on_peer("r02", est(1, (0.0, 0.0), p_dot=(-5.0, 0.0)), 0.01)  # same capture: ignored
    _, ref = logic.on_estimate(est(2, (1.0, 0.3)), 0.02)
    # v = 0.2 + (1 - exp(-10 ms / 1 s)) (0 - 0.2) = 0.2 exp(-0.01); r_3' = kappa v (kappa 0.5)
    v = 0.2 * math.exp(-0.01)
    assert ref["p_d_dot"] == pytest.approx([0.5 * v, 0.0])
    # r_3 = p_2 moved from its capture (10 ms) to this one's (20 ms) with v, + c_3 - c_2
    assert ref["p_d"] == pytest.approx([0.01 * v + 1.0, 0.0])


def test_without_the_low_pass_each_estimates_velocity_is_fed_forward(tmp_path):
    logic = logic_for(tmp_path, robot="r03", neighbour_velocity_tau_ms=0.0)
    logic.on_peer("r02", est(0, (0.0, 0.0), p_dot=(0.2, 0.0)), 0.0)
    logic.on_peer("r02", est(1, (0.0, 0.0), p_dot=(0.0, 0.1)), 0.01)
    _, ref = logic.on_estimate(est(2, (1.0, 0.3)), 0.02)
    assert ref["p_d_dot"] == pytest.approx([0.0, 0.05])


def test_a_stale_neighbour_holds_the_robot(tmp_path):
    logic = logic_for(tmp_path)
    logic.on_peer("r01", est(0, (-1.0, 0.0)), 0.0)
    logic.on_peer("r03", est(0, (1.0, 0.0)), 0.0)
    assert logic.on_estimate(est(1, (0.0, 0.5)), 0.01) is not None
    logic.on_peer("r03", est(30, (1.0, 0.0)), 0.31)  # r03 goes on, r01 falls silent at 0
    assert logic.on_estimate(est(31, (0.0, 0.5)), 0.31) is None
    halt = logic.on_tick(0.31)
    assert halt["stopped"] is True and halt["right"] == halt["left"] == 0.0
    assert "neighbour r01" in halt["reason"]
    assert logic.status()["formation"]["holding"].startswith("no fresh estimate of neighbour r01")
    # r01 is heard again: tracking restarts with the next estimate
    logic.on_peer("r01", est(40, (-1.0, 0.0)), 0.4)
    cmd, _ = logic.on_estimate(est(41, (0.0, 0.5)), 0.41)
    assert cmd["stopped"] is False
    assert logic.starts == 2


def test_the_watchdog_holds_between_estimates(tmp_path):
    logic = logic_for(tmp_path)
    logic.on_peer("r01", est(0, (-1.0, 0.0)), 0.0)
    logic.on_peer("r03", est(0, (1.0, 0.0)), 0.0)
    logic.on_estimate(est(1, (0.0, 0.5)), 0.01)
    assert logic.next_deadline(0.01) == pytest.approx(0.01 + 0.15)  # own stale_ms first
    halt = logic.on_tick(0.2)
    assert halt is not None and halt["stopped"]


def test_the_filter_keeps_a_body_at_d_s_ahead_from_coming_closer(tmp_path):
    logic = logic_for(tmp_path)
    # r02's point a at (0, 0) heading +x; r03's point a D_s ahead at (0.4, 0), facing back;
    # r01 off to the side: r02's target (0.4, 0.5) lies beyond r03, up and ahead
    logic.on_peer("r01", est(0, (0.5, 1.0)), 0.0)
    logic.on_peer("r03", est(0, (D_S - H, 0.0), theta=math.pi), 0.0)
    cmd, ref = logic.on_estimate(est(1, (H, 0.0)), 0.01)
    assert ref["p_d"] == pytest.approx([0.4, 0.5])
    v = 0.05 * 0.5 * (cmd["right"] + cmd["left"])  # point a's speed, a1 (w_r + w_l)
    assert v == pytest.approx(0.0, abs=1e-9)  # not one step closer to r03
    assert cmd["right"] > cmd["left"]  # it turns left, round r03 on the side of its target


def test_the_fleet_peers_are_the_neighbours_then_the_robots_near_by_default(tmp_path):
    cfg = ControllerConfig(formation="hexagon", robots=6)
    logic = FormationLogic(cfg, "r01")
    assert logic.neighbour_ids == ("r02", "r04", "r06")  # the ring and the diagonal
    assert logic.peer_ids == ("r02", "r04", "r06")  # heard from the start
    every = FormationLogic(
        ControllerConfig(formation="hexagon", robots=6, safety_peers="all"), "r01"
    )
    assert every.peer_ids == ("r02", "r03", "r04", "r05", "r06")
    assert every.on_frame(frame({"r01": (0.0, 0.0), "r03": (9.0, 0.0)})) == ([], [])


def frame(markers):
    """A ``ddr/fleet/vision/poses`` of the markers ``{robot: (x, y)}``, as the bridge sends."""
    msg = {
        "seq": 1,
        "t_capture": T0,
        "t": T0,
        "robots": list(markers),
        "x": [float(x) for x, _ in markers.values()],
        "y": [float(y) for _, y in markers.values()],
        "theta": [0.0] * len(markers),
    }
    encode("vision/poses", msg)  # a valid frame of the contract
    return msg


def test_a_robot_is_heard_within_2_m_and_dropped_beyond_2_25_m():
    logic = FormationLogic(ControllerConfig(formation="hexagon", robots=6), "r01")
    # r03 at 1.9 m comes in; r05 at 2.1 m does not; r04, a neighbour, is heard however far
    start, stop = logic.on_frame(
        frame({"r01": (0.0, 0.0), "r03": (1.9, 0.0), "r04": (5.0, 0.0), "r05": (0.0, 2.1)})
    )
    assert (start, stop) == (["r03"], [])
    logic.on_peer("r03", est(0, (1.9, 0.0)), 0.0)
    logic.on_peer("r05", est(0, (0.0, 2.1)), 0.0)  # not heard: a late sample, left alone
    assert set(logic._peers) == {2}
    # at 2.2 m r03 stays (hysteresis); a frame without r01's marker changes nothing
    assert logic.on_frame(frame({"r01": (0.0, 0.0), "r03": (2.2, 0.0)})) == ([], [])
    assert logic.on_frame(frame({"r03": (9.0, 0.0)})) == ([], [])
    # at 2.3 m it is dropped with what was kept of it; r04 stays a neighbour at 9 m
    assert logic.on_frame(frame({"r01": (0.0, 0.0), "r03": (2.3, 0.0), "r04": (9.0, 0.0)})) == (
        [],
        ["r03"],
    )
    assert logic._peers == {} and logic.hearing == {1, 3, 5}
    assert logic.status()["formation"]["hearing"] == ["r02", "r04", "r06"]


def test_a_robot_outside_the_fleet_is_refused(tmp_path, capsys):
    argv = ["--formation", chain(tmp_path), "--robots", "3", "--robot", "r04"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--robot must be a robot of the 3-robot fleet (r01..r03)" in err


def test_a_bad_formation_file_is_one_line_and_exit_2(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text("[formation]\noffsets = [[0, 0], [1, 0]]\nedges = [[0, 5]]\nleaders = [0]\n")
    assert main(["--formation", str(path), "--robots", "2", "--robot", "r01"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"ddr-controller: {path}: formation.edges[0] names robot 5, which does not "
        "exist (robots 0..1)"
    ]


def test_teleop_is_refused_in_formation_mode():
    with pytest.raises(ConfigError, match=r"controller\.law formation mode needs a tracking law"):
        ControllerConfig(formation="line", robots=2, law="teleop")


def test_cta_commands_the_voltages_of_its_acceleration(tmp_path):
    cfg = ControllerConfig(
        formation=chain(tmp_path),
        robots=3,
        law="cta",
        gains={"k1": 1.0, "k2": 0.0, "k3": 0.0, "k4": 0.0},
        L=1.0,
    )
    logic = FormationLogic(cfg, "r02")
    logic.on_peer("r01", est(0, (-1.0, 0.0)), 0.0)
    logic.on_peer("r03", est(0, (1.0, 0.0)), 0.0)
    # 0.512 mm from r_2 = (0, 0): within the governor's 0.1 m/s x 10 ms (the first sample's
    # step), so the law tracks r_2 itself
    cmd, ref = logic.on_estimate(est(1, (0.0, 0.000512)), 0.01)
    assert cmd["kind"] == "voltage" and cmd["law"] == "cta"
    assert ref["p_d"] == pytest.approx([0.0, 0.0])
    assert cmd["e1"] == pytest.approx([0.0, 0.000512]) and cmd["e2"] == pytest.approx([0.0, 0.0])
    # CTA (eq. 4.19), eta = 0, e2 = 0: nu = -k1 [e1]^(1/3) = (0, -0.08) m/s^2, at rest and
    # heading 0 (f = 0): eq. 4.16, V = D_m^-1 D^-1 nu: no forward part, the turn
    # omega' = nu_y / h split over the wheels by the motor gains d_m
    m = MotorParams()
    turn = -0.08 / (H * A2)
    assert cmd["right"] == pytest.approx(0.5 * turn / m.d_right)
    assert cmd["left"] == pytest.approx(-0.5 * turn / m.d_left)
    assert "reason" not in cmd  # nothing near: the law's own acceleration


def test_build_joins_the_fleet(tmp_path):
    spec = build(["--formation", "wedge", "--robots", "4", "--robot", "r03"])
    assert spec.component.fleet.index == 2
    assert spec.component.fleet.neighbour_ids == ("r01",)


def test_with_an_epoch_the_mission_time_survives_a_restart(tmp_path):
    # the leader of a moving centre: a controller started 2 s into the mission (a restart)
    # takes the reference at 2 s, not at 0
    epoch = T0 - 2_000_000_000
    logic = logic_for(tmp_path, robot="r01", epoch_ns=epoch, formation_trajectory="circle")
    logic.on_peer("r02", est(0, (0.0, 0.0)), 0.0)
    _, ref = logic.on_estimate(est(1, (-1.0, 0.0)), 0.01)
    assert ref["t_ref"] == pytest.approx(2.01)
    fresh = logic_for(tmp_path, robot="r01", formation_trajectory="circle")
    fresh.on_peer("r02", est(0, (0.0, 0.0)), 0.0)
    _, ref0 = fresh.on_estimate(est(1, (-1.0, 0.0)), 0.01)
    assert ref0["t_ref"] == pytest.approx(0.0)
    assert ref["p_d"] != pytest.approx(ref0["p_d"])


def test_a_moving_centre_takes_the_moving_formations_tuning(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(
        "[controller]\n[controller.gains]\nk1 = 0.2\nk2 = 0.024\n"
        "[controller.moving_formation]\nchild_weight = 0.0\nfeedforward = 1.0\n"
        "[controller.moving_formation.gains]\nk2 = 0.012\n"
    )
    args = ["--config", str(path), "--formation", chain(tmp_path), "--robots", "3"]
    moving = build([*args, "--robot", "r02", "--formation-trajectory", "circle"]).component.fleet
    assert moving.law.law.gains.k1 == (0.2, 0.2) and moving.law.law.gains.k2 == (0.012, 0.012)
    assert (moving.law.feedforward, moving.law.a) == (1.0, {0: 1.0, 2: 0.0})
    static = build([*args, "--robot", "r02"]).component.fleet  # the chain's centre is static
    assert static.law.law.gains.k2 == (0.024, 0.024)
    assert (static.law.feedforward, static.law.a) == (0.5, {0: 1.0, 2: 1.0})


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"k9": 1.0}, r"unknown key\(s\) \['k9'\]"),
        ({"feedforward": 1.5}, r"feedforward must be a number in \[0, 1\], got 1.5"),
        ({"gains": {"k9": 1.0}}, "k9"),
    ],
)
def test_a_bad_moving_formation_table_is_a_config_error(tmp_path, table, message):
    with pytest.raises(ConfigError, match=r"controller\.moving_formation .*" + message):
        ControllerConfig(formation=chain(tmp_path), robots=3, moving_formation=table)
