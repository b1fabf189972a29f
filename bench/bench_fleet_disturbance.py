"""What sliding modes buy on the emulated stack: the six-robot hexagon under a bounded drift
per robot (``deploy/faults/fleet-drift.toml``: 3 cm/s from 10 s, robot i towards 60 i
degrees), STA against the linear baseline (LIN as the proportional consensus law,
``deploy/config/controller-fleet-lin.toml``), the same seeds, on the simulated clock.

Printed per law and seed: the table of ``bench_fleet_seeds.py`` (``final`` is the max edge
error over the last 5 s, ``rms`` over edges and the second half). Exit 1 when STA missed
the bounds on a seed.

Run: ``.venv/bin/python bench/bench_fleet_disturbance.py [--seeds 1-3] [--duration S]``.
"""

from __future__ import annotations

import sys

import bench_fleet_seeds

FAULTS = "deploy/faults/fleet-drift.toml"
LAWS = {
    "sta": ["--faults", FAULTS],
    "lin": [
        "--faults", FAULTS, "--law", "lin",
        "--set", "controller_config=deploy/config/controller-fleet-lin.toml",
    ],
}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    worst = 0
    for law, extra in LAWS.items():
        print(f"law {law}, drift 3 cm/s per robot ({FAULTS})", flush=True)
        code = bench_fleet_seeds.main([*argv, "--", *extra])
        worst = max(worst, code) if law == "sta" else worst
    return worst


if __name__ == "__main__":
    sys.exit(main())
