"""The mission's epoch (components/mission.py): the launcher's keeper answers, over real zenoh
sessions on loopback, the epoch of the last reference it heard; a controller that starts with
that epoch continues the reference time instead of starting it at 0."""

from __future__ import annotations

from support import wait_until

from components import bus
from components.contract import REFERENCE, REFERENCE_EPOCH, key
from components.controller.config import ControllerConfig
from components.controller.logic import ControllerLogic
from components.mission import EpochKeeper, epoch_of

S = 1_000_000_000


def estimate(seq: int, t_capture: int) -> dict:
    return {
        "seq": seq,
        "t_capture": t_capture,
        "t": t_capture,
        "a": [0.5, 0.0],
        "theta": 1.5708,
        "a_dot": [0.0, 0.0],
        "theta_dot": 0.0,
        "p": [0.5, 0.1],
        "p_dot": [0.0, 0.0],
        "method": "kalman",
    }


def test_the_keeper_answers_the_epoch_of_the_last_reference(zenoh_port):
    ep = f"tcp/127.0.0.1:{zenoh_port}"
    with bus.open_node("launcher", bus.BusOptions(robot="rm", listen=(ep,))) as held:
        keeper = EpochKeeper(held)  # the launcher's, there before any controller
        with bus.open_node("controller", bus.BusOptions(robot="rm", connect=(ep,))) as ctl:
            asked = key("rm", REFERENCE_EPOCH)
            assert bus.query(ctl, asked, 5.0) == {"epoch_ns": None}  # no reference yet
            pub = ctl.publisher(REFERENCE)
            assert wait_until(lambda: ctl.matched(REFERENCE), 10)
            ref = {
                "t": 50 * S + 40_000_000,
                "p_d": [0.5, 0.0],
                "p_d_dot": [0.0, 0.1],
                "p_d_ddot": [0.0, 0.0],
                "trajectory": "circle",
                "t_ref": 12.04,  # 12 s into the mission, 40 ms of delay compensation on both
            }
            pub.put(ref)
            assert wait_until(lambda: keeper.epoch_ns is not None, 10)
            assert bus.query(ctl, asked, 5.0) == {"epoch_ns": 38 * S}
    assert epoch_of(ref) == 38 * S


def test_a_controller_started_on_a_running_mission_continues_its_reference_time():
    fresh, resumed = ControllerLogic(ControllerConfig()), ControllerLogic(ControllerConfig())
    resumed.resume_at(30 * S)
    t_cap = 47 * S + 250_000_000
    ref_fresh = fresh.on_estimate(estimate(1, t_cap), 0.0)[1]
    ref_resumed = resumed.on_estimate(estimate(1, t_cap), 0.0)[1]
    assert ref_fresh["t_ref"] == 0.0  # a new mission starts at p_d(0)
    assert ref_resumed["t_ref"] == 17.25  # 47.25 s - 30 s: where the mission is now
    assert epoch_of(ref_resumed) == 30 * S
    # its next estimates run on from there
    ref_next = resumed.on_estimate(estimate(2, t_cap + S // 10), 0.1)[1]
    assert abs(ref_next["t_ref"] - 17.35) < 1e-9
