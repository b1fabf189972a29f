"""The whole stack on the simulated clock: every law, both cameras, held to tracking bounds.

The stack is the ``sim`` profile (``deploy.simrun.run_profile``, what ``deploy/launch sim
--clock sim`` runs): firmware_sim, the camera emulator, bridge, estimator, controller and
gateway built from the profile's own command lines and tuning, on the in-memory bus and links.
The error is the run summary's (``components.core.metrics``): the true point p
(``sim/truth``) against the reference p_d at equal time, over the second half of a 30 s run
(15 s with the ideal camera: its 200 Hz loop costs twice the events per second, and the robot
starts on the path, so the second half is settled either way).

Bounds (this project's, on the wall clock): STA and LIN with the realistic camera < 20 mm; STA
with an ideal camera at 200 Hz < 2 mm; CTA through voltages < 12 mm. The measured figures
(``-s`` prints them; seed 0, deterministic) are docs/RESULTS.md's table in "The distributed
stack on the emulated robot". The tuning (``ddr-experiment tune``, deploy/config/README.md)
brought SGN from 120-160 mm to a few mm and made TWA and BER track (before it they never moved:
their volts stayed below the motors' breakaway): SGN, TWA and BER < 20 mm, the bound of the
robot experiment (`ddr-experiment robot`).
"""

from __future__ import annotations

import json

import pytest
from support import truth_hz

from deploy.simrun import run_profile

DURATION_S = {"realistic": 30.0, "ideal": 15.0}

CASES = [
    # law, camera, e_max bound [m]
    ("sta", "realistic", 0.020),
    ("sta", "ideal", 0.002),
    ("lin", "realistic", 0.020),
    ("lin", "ideal", 0.020),
    ("sgn", "realistic", 0.020),
    ("sgn", "ideal", 0.020),
    ("cta", "realistic", 0.012),
    ("cta", "ideal", 0.012),
    ("twa", "realistic", 0.020),
    ("ber", "realistic", 0.020),
]


def _run(law: str, camera: str, seed: int = 0, duration: float | None = None) -> dict:
    duration = DURATION_S[camera] if duration is None else duration
    return run_profile("sim", {"law": law, "camera": camera}, duration=duration, seed=seed).summary


@pytest.mark.parametrize(("law", "camera", "bound"), CASES)
def test_every_law_tracks_the_circle_on_the_simulated_clock(law, camera, bound):
    s = _run(law, camera)
    print(
        f"\n{law} {camera}: e_rms {s['e_rms'] * 1e3:.2f} mm, e_max {s['e_max'] * 1e3:.2f} mm, "
        f"{s['samples']} samples, latency p50 {s['latency_ms']['p50']} ms, frames {s['frames']}"
    )
    assert s["error_source"] == "sim/truth"
    duration = DURATION_S[camera]
    assert s["samples"] >= 0.9 * truth_hz(camera) * duration / 2  # truth over the second half
    assert s["frames"]["received"] > 0.9 * duration * (30 if camera == "realistic" else 200)
    assert s["e_max"] < bound


def test_same_seed_same_run_bit_for_bit_other_seed_other_noise(tmp_path):
    def run(seed: int) -> tuple[str, bytes]:
        path = tmp_path / f"rec-{seed}-{len(list(tmp_path.iterdir()))}.jsonl"
        with open(path, "w") as rec:
            out = run_profile("sim", {"law": "sta"}, duration=8.0, seed=seed, record=rec)
        return json.dumps(out.summary, sort_keys=True), path.read_bytes()

    a, b, c = run(3), run(3), run(4)
    assert a == b  # the summary
    assert a[1] == b[1] and len(a[1]) > 100_000  # the recording, every message and stamp
    assert c[0] != a[0] and c[1] != a[1]  # camera noise and losses follow the seed
    assert json.loads(a[0])["seed"] == 3
