"""The fleet's vision bridge: one TUIO stream of several markers -> each fiducial's pose on its
robot's ``ddr/<robot>/vision/pose`` and the frame's markers on ``ddr/fleet/vision/poses``; a
fiducial no robot owns is counted and ignored; the
mapping comes from --robots N (the naming rule) or --fiducials; a duplicate is an error.

Hand mapping with the fleet's view (h_a = 320, k_a = 240, 100 px/m, flip_y): the world point
(x, y) is seen at u = 320 + 100 x, v = 240 - 100 y, TUIO x_n = u / 640, y_n = v / 480.
"""

from __future__ import annotations

import math
import socket

import pytest
from support import free_port, wait_until

from components import bus
from components.contract import FLEET, FLEET_POSES, POSE
from components.core import wire
from components.settings import ConfigError
from components.vision_bridge.config import BridgeConfig
from components.vision_bridge.logic import FleetLogic, FrameError
from components.vision_bridge.main import main as bridge_main

MODULE = "components.vision_bridge.main"
VIEW = ["--px-per-m", "100", "--h-a", "320", "--k-a", "240"]
WORLD = {1: (-1.0, 0.5, 0.2), 2: (0.0, 0.0, 1.5), 3: (2.0, -1.5, -1.0), 9: (1.0, 1.0, 0.0)}


def _obj(session: int, fid: int) -> wire.TuioObject:
    x, y, theta = WORLD[fid]
    return wire.TuioObject(
        session, fid, (320 + 100 * x) / 640, (240 - 100 * y) / 480, (-theta) % (2 * math.pi)
    )


def _stream(fseq: int, fids=(1, 2, 3, 9)) -> bytes:
    objs = [_obj(10 + fid, fid) for fid in fids]
    return wire.build_tuio("rtv@127.0.0.1", objs, fseq)


def _logic(n: int = 3) -> FleetLogic:
    cfg = BridgeConfig(robots=n, px_per_m=100.0, h_a=320.0, k_a=240.0)
    return FleetLogic(cfg, cfg.fleet)


def test_each_fiducial_of_one_bundle_maps_to_its_robot_and_an_unknown_one_is_reported():
    poses, dropped, unknown = _logic().on_tuio(_stream(1), 5)
    assert dropped == [] and unknown == [9]
    assert [rid for rid, _ in poses] == ["r01", "r02", "r03"]
    for (_rid, body), fid in zip(poses, (1, 2, 3), strict=True):
        assert (body["x"], body["y"], body["theta"]) == pytest.approx(WORLD[fid], abs=1e-5)
        assert body["valid"] and body["n_fiducials"] == 4 and body["t_capture"] == 5


def test_the_frame_lists_the_markers_seen_in_robot_order():
    logic = _logic()
    poses, _, _ = logic.on_tuio(_stream(1), 5)
    frame = logic.frame(poses, 5)
    assert frame["robots"] == ["r01", "r02", "r03"] and frame["seq"] == 1
    for k, fid in enumerate((1, 2, 3)):
        got = (frame["x"][k], frame["y"][k], frame["theta"][k])
        assert got == pytest.approx(WORLD[fid], abs=1e-5)
    poses, _, _ = logic.on_tuio(_stream(2, fids=(3,)), 6)  # r01, r02 lost: not in the frame
    assert logic.frame(poses, 6)["robots"] == ["r03"]
    poses, _, _ = logic.on_tuio(_stream(3, fids=()), 7)
    assert logic.frame(poses, 7) is None  # no marker seen: no frame


def test_a_robot_whose_fiducial_left_the_alive_list_is_lost_while_the_others_are_seen():
    logic = _logic()
    logic.on_tuio(_stream(1), 0)
    poses, _, _ = logic.on_tuio(_stream(2, fids=(1, 3)), 1)
    valid = {rid: body["valid"] for rid, body in poses}
    assert valid == {"r01": True, "r02": False, "r03": True}


def test_a_late_frame_is_one_rejection_for_the_whole_stream():
    logic = _logic()
    logic.on_tuio(_stream(5), 0)
    with pytest.raises(FrameError) as err:
        logic.on_tuio(_stream(4), 1)
    assert err.value.reason == "late"


def test_a_frame_split_over_two_bundles_gives_each_robot_its_pose():
    logic = _logic()
    alive = [11, 12, 13]

    def frame(fseq: int) -> tuple[list, list]:
        first = wire.build_tuio("rtv@127.0.0.1", [_obj(11, 1), _obj(12, 2)], fseq, alive=alive)
        second = wire.build_tuio("rtv@127.0.0.1", [_obj(13, 3)], fseq, alive=alive)
        a, _, _ = logic.on_tuio(first, 0)
        b, dropped, _ = logic.on_tuio(second, 0)
        assert dropped == []
        return a, b

    a, b = frame(1)  # r03 not yet tracked: lost in the first bundle, found in the second
    assert [(r, p["valid"]) for r, p in a] == [("r01", True), ("r02", True), ("r03", False)]
    assert [(r, p["valid"]) for r, p in b] == [("r03", True)]
    a, b = frame(2)  # tracked now: each robot's pose once, from the bundle with its set
    assert [r for r, _ in a] == ["r01", "r02"] and [r for r, _ in b] == ["r03"]
    assert b[0][1]["x"] == pytest.approx(WORLD[3][0], abs=1e-5)


def test_the_mapping_comes_from_fiducials_or_the_naming_rule():
    assert BridgeConfig(robots=3).fleet == {1: "r01", 2: "r02", 3: "r03"}
    assert BridgeConfig(fiducials=("4=alpha", "7=beta")).fleet == {4: "alpha", 7: "beta"}
    assert BridgeConfig().fleet is None  # the single robot's bridge, unchanged


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--fiducials", "1=r01,1=r02"], "vision_bridge.fiducials gives fiducial 1 twice"),
        (["--fiducials", "1=r01,2=r01"], "gives robot r01 two fiducials"),
        (["--fiducials", "one=r01"], "must be ID=ROBOT"),
        (["--robots", "2", "--format", "m"], "'M' frames carry one fiducial"),
        (["--robots", "3", "--fiducials", "1=a,2=b"], "maps 2 fiducials for 3 robots"),
    ],
)
def test_bad_mappings_are_one_line_errors(args, expected, capsys):
    assert bridge_main(args) == 2
    err = capsys.readouterr().err.strip()
    assert expected in err and "\n" not in err and err.startswith("ddr-vision-bridge:")


def test_bad_mapping_in_a_file_names_the_file(tmp_path):
    path = tmp_path / "bridge.toml"
    path.write_text('[vision_bridge]\nfiducials = ["2=r01", "2=r02"]\n')
    from components.vision_bridge.main import SHELL

    with pytest.raises(ConfigError, match="fiducial 2 twice"):
        SHELL.config(SHELL.parse(["--config", str(path)]))


def test_bridge_process_puts_three_fiducials_on_three_robots_keys(hub, procs):
    port = free_port(socket.SOCK_DGRAM)
    procs("bridge", MODULE, *hub.args, "--robots", "3", "--udp-port", port, *VIEW)
    got: dict[str, list[dict]] = {"r01": [], "r02": [], "r03": []}
    for rid, bodies in got.items():
        hub.subscribe(POSE, bodies.append, robot=rid)
    frames: list[dict] = []
    hub.subscribe(FLEET_POSES, frames.append, robot=FLEET)
    assert bus.wait_alive(hub, ["vision_bridge"], timeout=20.0)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        fseq = [0]

        def send() -> bool:
            fseq[0] += 1
            s.sendto(_stream(fseq[0]), ("127.0.0.1", port))
            return all(got.values()) and bool(frames)

        assert wait_until(send, timeout=20.0, interval=0.05)
    for fid, rid in ((1, "r01"), (2, "r02"), (3, "r03")):
        body = got[rid][-1]
        assert body["valid"]
        assert (body["x"], body["y"], body["theta"]) == pytest.approx(WORLD[fid], abs=1e-5)
    assert frames[-1]["robots"] == ["r01", "r02", "r03"]
    assert frames[-1]["x"] == pytest.approx([WORLD[f][0] for f in (1, 2, 3)], abs=1e-5)
    status = bus.query_status(hub, "vision_bridge")
    counters = status["counters"]
    assert counters["rejected.unknown_fiducial"] == counters["received"]  # one per bundle
    assert status["fiducials"] == {"1": "r01", "2": "r02", "3": "r03"}
