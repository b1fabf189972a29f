"""The Foxglove views of a stream: the transforms a seeking viewer needs, the follow frame, the
thinned truth, the body to scale and the paths' drawing order."""

from __future__ import annotations

import math

from components import contract
from components.core.robot import RobotParams
from components.recording.channels import FOLLOW, PATH_STYLES, Views

S = 1_000_000_000


def truth(t: int, x: float, y: float, theta: float) -> dict:
    return {
        "t": t, "x": x, "y": y, "theta": theta, "p": [x + 0.1, y], "wheel_speed": [1.0, 1.0],
        "current": [0.1, 0.1], "voltage": [3.0, 3.0], "encoder": [0, 0], "md25": [0] * 17,
    }  # fmt: skip


def estimate(t: int, x: float, y: float, theta: float) -> dict:
    return {
        "seq": 0, "t_capture": t, "t": t, "a": [x, y], "theta": theta, "a_dot": [0.0, 0.0],
        "theta_dot": 0.0, "p": [x + 0.1, y], "p_dot": [0.0, 0.0], "method": "kf",
    }  # fmt: skip


def test_each_transform_message_places_every_frame_and_follow_keeps_the_world_orientation():
    views = Views("r1")
    tfs = []
    for k in range(400):  # 2 s of 200 Hz truth, a 30 Hz estimate beside it
        t = k * S // 200
        out = views.feed(contract.TRUTH, truth(t, 0.5, 0.2 + k * 1e-3, 1.0))
        if k % 7 == 0:
            out += views.feed(contract.ESTIMATE, estimate(t, 0.51, 0.2 + k * 1e-3, 0.9))
        tfs += [m for v, _, m in out if v == contract.VIEW_TF]
    last = {tf["child_frame_id"]: tf for tf in tfs[-1]["transforms"]}
    assert set(last) == {"r1/truth", "r1/estimated", f"r1/{FOLLOW}"}
    follow, robot = last[f"r1/{FOLLOW}"], last["r1/truth"]
    assert follow["translation"] == robot["translation"]
    assert follow["rotation"] == {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
    assert math.isclose(robot["rotation"]["z"], math.sin(0.5))  # theta 1.0 about z
    # truth transforms at 25 Hz (50 in 2 s), estimate ones at every estimate (58)
    assert len(tfs) == 50 + 58


def test_truth_is_thinned_to_25_hz_and_kept_whole():
    views = Views("r1")
    sent = [truth(k * S // 200, 0.0, 0.0, 0.0) for k in range(200)]
    thinned = [m for msg in sent for v, _, m in views.feed(contract.TRUTH, msg)]
    thinned = [m for m in thinned if m in sent]
    assert len(thinned) == 25 and thinned[1] == sent[8]  # every 8th of 200 Hz


def test_body_is_drawn_to_the_robots_scale_and_paths_stack_reference_truth_estimate():
    views = Views("r1", body=RobotParams(r=0.05, d=0.272, h=0.1))
    views.feed(contract.TRUTH, truth(0, 0.0, 0.0, 0.0))
    views.feed(contract.REFERENCE, {"t": S, "p_d": [0.1, 0.0]})
    scene = views.scene(S)
    ents = {e["id"]: e for e in scene["entities"]}
    body = ents["robot"]
    assert body["frame_id"] == "r1/truth" and body["frame_locked"]
    wheels = sorted(c["pose"]["position"]["y"] for c in body["cylinders"])
    assert wheels == [-0.136, 0.136]
    assert all(c["size"]["x"] == c["size"]["y"] == 0.1 for c in body["cylinders"])  # 2 r
    assert body["spheres"][0]["pose"]["position"]["x"] == 0.1  # point p, h ahead
    assert ents["label_truth"]["texts"][0]["text"] == "r1/truth"
    ref = ents["reference_path"]["lines"][0]
    assert ref["scale_invariant"] and ref["points"][0]["z"] == 0.0
    # the reference widest and lowest, the estimate thinnest and highest
    order = sorted(PATH_STYLES, key=lambda n: PATH_STYLES[n].z)
    assert order == ["reference_path", "path_truth", "path_estimate"]
    widths = [PATH_STYLES[n].width_px for n in order]
    assert widths == sorted(widths, reverse=True)
