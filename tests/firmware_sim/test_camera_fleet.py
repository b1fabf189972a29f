"""The fleet's camera: one TUIO 1.1 stream for N fiducials, as reacTIVision sends several
markers (one alive list, one set per fiducial with its id, one fseq per frame), decoded with
python-osc; a frame too large for one packet goes out in bundles of the same fseq; the
occlusion fault hides one robot's fiducial when told which; every robot's truth is filmed."""

from __future__ import annotations

import math

import pytest
from pythonosc.osc_bundle import OscBundle

from components.bus import Node
from components.clock import SimClock
from components.contract import TRUTH, fleet_robot_ids
from components.restart import RestartPolicy
from components.runtime import SimRuntime, Spec
from components.settings import ConfigError
from components.simbus import MemoryBus, SimNetwork
from firmware_sim.camera import CameraModel, CameraSim
from firmware_sim.camera_main import main as camera_main
from firmware_sim.config import CameraConfig, CameraMapping

# The fleet's view: the 6.4 x 4.0 m arena at 100 px/m, its centre at pixel (320, 240)
FLEET_MAP = CameraMapping(h_a=320.0, k_a=240.0, px_per_m=100.0)
POSES = [(-1.0, 0.5, 0.0), (0.0, 0.0, math.pi / 2), (2.0, -1.5, -1.0)]


def messages(dgram: bytes) -> list[list]:
    assert OscBundle.dgram_is_bundle(dgram)
    msgs = list(OscBundle(dgram))
    assert all(m.address == "/tuio/2Dobj" for m in msgs)
    return [m.params for m in msgs]


def fleet_camera(n: int, **kw) -> CameraModel:
    return CameraModel(CameraConfig.from_preset("ideal", robots=n, mapping=FLEET_MAP, **kw))


def test_three_fiducials_go_out_in_one_bundle_with_one_alive_list_and_three_sets():
    cam = fleet_camera(3)
    (dgram,) = cam.tuio_bundles(cam.capture_all(0.0, POSES))
    msgs = messages(dgram)
    assert [m[0] for m in msgs] == ["source", "alive", "set", "set", "set", "fseq"]
    alive = msgs[1][1:]
    assert sorted(alive) == [1, 2, 3]  # three session ids, found in robot order
    sets = {m[2]: m for m in msgs[2:5]}  # by fiducial (class) id
    assert set(sets) == {1, 2, 3}
    assert {m[1] for m in sets.values()} == set(alive)
    for i, (x, y, theta) in enumerate(POSES):
        _, _sid, _fid, x_n, y_n, angle = sets[i + 1][:6]
        # hand-derived pixels: u = 320 + 100 x, v = 240 - 100 y, angle = -theta mod 2 pi
        assert x_n * 640 == pytest.approx(320 + 100 * x, abs=1e-3)
        assert y_n * 480 == pytest.approx(240 - 100 * y, abs=1e-3)
        assert angle == pytest.approx((-theta) % (2 * math.pi), abs=1e-5)
    assert msgs[-1] == ["fseq", 1]


def test_a_lost_fiducial_leaves_the_alive_list_and_all_lost_sends_one_empty_bundle():
    cam = fleet_camera(3)
    cam.tuio_bundles(cam.capture_all(0.0, POSES))
    (dgram,) = cam.tuio_bundles(cam.capture_all(0.01, [POSES[0], None, POSES[2]]))
    msgs = messages(dgram)
    assert msgs[1] == ["alive", 1, 3] and [m[2] for m in msgs if m[0] == "set"] == [1, 3]
    (empty,) = cam.tuio_bundles(cam.capture_all(0.02, [None] * 3), first_lost=True)
    assert messages(empty)[1] == ["alive"]
    assert cam.tuio_bundles(cam.capture_all(0.04, [None] * 3), first_lost=False) == []
    back = cam.capture_all(0.05, [None, POSES[1], None])
    assert back[1].session_id == 4  # found again: the next session id of the one counter


def test_fifty_fiducials_split_into_bundles_of_one_fseq_that_each_carry_the_alive_list():
    n = 50
    poses = [(-3.0 + 0.6 * (i % 10), -1.8 + 0.8 * (i // 10), 0.1 * i) for i in range(n)]
    cam = fleet_camera(n)
    dgrams = cam.tuio_bundles(cam.capture_all(0.0, poses))
    assert len(dgrams) == 2 and all(len(d) <= 4096 for d in dgrams)
    seen = []
    for d in dgrams:
        msgs = messages(d)
        assert msgs[0][0] == "source" and msgs[-1] == ["fseq", 1]
        assert sorted(msgs[1][1:]) == list(range(1, n + 1))
        seen += [m[2] for m in msgs if m[0] == "set"]
    assert sorted(seen) == list(range(1, n + 1))


def test_one_fiducial_keeps_the_single_robot_stream_byte_for_byte():
    single = CameraModel(CameraConfig.from_preset("realistic", seed=3, class_id=0))
    fleet = CameraModel(CameraConfig.from_preset("realistic", seed=3, class_id=0, robots=1))
    for k in range(200):
        pose = None if 50 <= k < 60 else (0.01 * k, -0.2, 0.03 * k)
        a, b = single.capture(k / 30, pose), fleet.capture_all(k / 30, (pose,))[0]
        assert single.tuio_bundle(a, k != 50) == fleet.tuio_bundle(b, k != 50)


def test_occlusion_hides_only_the_robot_it_names():
    cam = fleet_camera(3, occlude_at=0.1, occlude_for=0.2, occlude_robot="r02")
    during = cam.capture_all(0.15, POSES)
    assert [o.visible for o in during] == [True, False, True]
    assert during[1].occluded and cam.occluded_frames == 1
    assert all(o.visible for o in cam.capture_all(0.35, POSES))
    every = fleet_camera(3, occlude_at=0.1, occlude_for=0.2)
    assert not any(o.visible for o in every.capture_all(0.15, POSES))


def test_the_camera_films_every_robots_truth_from_its_own_key():
    clock = SimClock()
    rt = SimRuntime(clock, MemoryBus(clock, jitter_s=0.0), SimNetwork(clock, jitter_s=0.0))
    rx = rt.net.socket(("127.0.0.1", 0))
    got: list[bytes] = []
    rx.on_receive = lambda data, _src: got.append(data)
    cfg = CameraConfig.from_preset(
        "ideal", robots=3, mapping=FLEET_MAP, port=rx.getsockname()[1], fps=50.0
    )
    rt.add("cam", lambda: Spec(CameraSim(CameraModel(cfg)), None), RestartPolicy())
    rt.start("cam")
    world = Node("truth_source", rt.bus.transport(), clock=clock)
    pubs = [world.publisher(TRUTH, robot=rid) for rid in fleet_robot_ids(3)]

    def publish() -> None:
        for pub, (x, y, th) in zip(pubs, POSES, strict=True):
            pub.put({"t": clock.now_ns(), "x": x, "y": y, "theta": th, "p": [x, y],
                     "wheel_speed": [0.0, 0.0], "current": [0.0, 0.0], "voltage": [0.0, 0.0],
                     "encoder": [0, 0], "md25": [0] * 17})  # fmt: skip

    for k in range(100):
        clock.call_at(0.005 * k, publish)
    clock.run(until=0.5)
    last = messages(got[-1])
    sets = {m[2]: m for m in last if m[0] == "set"}
    assert set(sets) == {1, 2, 3} and len(last[1]) == 4
    for i, (x, y, _th) in enumerate(POSES):
        assert sets[i + 1][3] * 640 == pytest.approx(320 + 100 * x, abs=1e-3)
        assert sets[i + 1][4] * 480 == pytest.approx(240 - 100 * y, abs=1e-3)
    world.close()


@pytest.mark.parametrize(
    ("values", "key"),
    [({"robots": 2, "m_frames": True}, "m_frames"), ({"robots": 3, "occlude_robot": "r04"},
     "occlude_robot")],
)  # fmt: skip
def test_bad_fleet_camera_settings_are_errors(values, key):
    with pytest.raises(ConfigError, match=key):
        CameraConfig.from_preset("ideal", **values)


def test_a_static_pose_with_several_robots_is_a_one_line_error(capsys):
    assert camera_main(["--robots", "2", "--static", "0", "0", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--static" in err and "\n" not in err
