"""``ddr-camera-sim``: the LifeCam + reacTIVision emulator.

Films the true pose from ``ddr/<robot>/sim/truth`` (or a fixed ``--static X Y THETA`` pose
without the bus) and sends TUIO 1.1 bundles to UDP 3333 and/or 'M' frames to UDP 666.
Liveliness ``ddr/<robot>/alive/camera_sim``; status ``ddr/<robot>/camera_sim/status``.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
from typing import Any

from components.runtime import Spec
from components.shell import setup_logging, shell_main
from firmware_sim.camera import CameraModel, CameraSim
from firmware_sim.config import (
    PRESETS,
    CameraConfig,
    component_table,
    finite_float,
    load_toml,
    log_level,
    seconds,
)
from firmware_sim.errors import ConfigError

log = logging.getLogger("firmware_sim.camera")
COMPONENT = "camera_sim"


def build_parser() -> argparse.ArgumentParser:
    from components.bus import add_bus_args

    p = argparse.ArgumentParser(
        prog="ddr-camera-sim", description="Emulated LifeCam + reacTIVision (TUIO 1.1 / 'M')."
    )
    add_bus_args(p)
    p.add_argument("--config", metavar="FILE", help="TOML file with the camera parameters")
    p.add_argument("--preset", choices=PRESETS, help="realistic (default) or ideal")
    p.add_argument("--fps", type=float, help="frame rate (realistic 30, ideal 200)")
    p.add_argument("--host", help="destination host (default 127.0.0.1)")
    p.add_argument("--port", type=int, help="TUIO UDP port (default 3333)")
    p.add_argument("--no-tuio", action="store_true", help="do not send TUIO")
    p.add_argument(
        "--m-frames",
        action="store_true",
        default=None,
        help="also send the thesis's 14-byte 'M' frames",
    )
    p.add_argument("--m-port", type=int, help="'M' frame UDP port (default 666)")
    p.add_argument("--m-rotate-rate", type=float, help="fraction of 'M' frames rotated (A.6)")
    p.add_argument("--class-id", type=int, help="fiducial class id (default 0)")
    p.add_argument("--noise-px", type=float, help="position noise std, px")
    p.add_argument("--noise-rad", type=float, help="angle noise std, rad")
    p.add_argument("--quant-px", type=float, help="pixel quantisation step (0 = none)")
    p.add_argument("--latency", type=float, help="capture -> send delay, s")
    p.add_argument("--loss-rate", type=float, help="fraction of frames without the fiducial")
    p.add_argument("--loss-burst", type=int, help="frames per loss burst")
    p.add_argument("--seed", type=int, help="random seed")
    p.add_argument("--px-per-m", type=float, help="scale, pixels per metre (default 300)")
    p.add_argument("--h-a", type=float, help="pixel column of the world origin (default 318)")
    p.add_argument("--k-a", type=float, help="pixel row of the world origin (default 225)")
    p.add_argument(
        "--no-flip-y",
        action="store_true",
        default=None,
        help="image y along world y (default: image y = -world y)",
    )
    p.add_argument(
        "--static",
        type=finite_float,
        nargs=3,
        metavar=("X", "Y", "THETA"),
        help="film this fixed pose, without the bus",
    )
    f = p.add_argument_group(
        "faults", "times are seconds since the camera started streaming (its first frame)"
    )
    f.add_argument("--occlude-at", type=float, metavar="S", help="hide the fiducial at S ...")
    f.add_argument("--occlude-for", type=float, metavar="S", help="... for S seconds (default 1)")
    f.add_argument("--occlude-every", type=float, metavar="S", help="... and again every S seconds")
    f.add_argument("--jump-at", type=float, metavar="S", help="report an offset pose from S on ...")
    f.add_argument(
        "--jump-m",
        type=_jump,
        metavar="DX,DY[,DTHETA]",
        help="... offset by DX, DY metres (and DTHETA rad) ...",
    )
    f.add_argument("--jump-frames", type=int, metavar="N", help="... for N frames (default 1)")
    p.add_argument("--duration", type=seconds, help="stop after S seconds")
    p.add_argument("--log-level", type=log_level, default="INFO", help="logging level")
    return p


def _jump(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected DX,DY[,DTHETA], got {text!r}") from None
    if len(values) not in (2, 3):
        raise argparse.ArgumentTypeError(f"expected DX,DY[,DTHETA], got {text!r}")
    return values


def build_config(args: argparse.Namespace) -> CameraConfig:
    """Preset <- TOML file <- command line."""
    data: dict[str, Any] = component_table(load_toml(args.config), COMPONENT) if args.config else {}
    mapping = data.pop("mapping", {})
    if not isinstance(mapping, dict):
        raise ConfigError("camera config key 'mapping' must be a table")
    preset = args.preset or data.pop("preset", "realistic")
    data.pop("preset", None)
    cli = {
        "fps": args.fps,
        "host": args.host,
        "port": args.port,
        "m_port": args.m_port,
        "m_rotate_rate": args.m_rotate_rate,
        "class_id": args.class_id,
        "noise_px": args.noise_px,
        "noise_rad": args.noise_rad,
        "quant_px": args.quant_px,
        "latency_s": args.latency,
        "loss_rate": args.loss_rate,
        "loss_burst": args.loss_burst,
        "seed": args.seed,
        "m_frames": args.m_frames,
        "occlude_at": args.occlude_at,
        "occlude_for": args.occlude_for,
        "occlude_every": args.occlude_every,
        "jump_at": args.jump_at,
        "jump_m": args.jump_m,
        "jump_frames": args.jump_frames,
    }
    data.update({k: v for k, v in cli.items() if v is not None})
    if args.no_tuio:
        data["tuio"] = False
    for key, value in (("px_per_m", args.px_per_m), ("h_a", args.h_a), ("k_a", args.k_a)):
        if value is not None:
            mapping[key] = value
    if args.no_flip_y:
        mapping["flip_y"] = False
    if mapping:
        data["mapping"] = mapping
    return CameraConfig.from_preset(preset, **data)


def build(argv: list[str] | None) -> Spec:
    from components.bus import BusOptions

    args = build_parser().parse_args(argv)
    setup_logging(args.log_level)
    config = build_config(args)
    static = tuple(args.static) if args.static is not None else None
    return Spec(
        CameraSim(CameraModel(config), static),
        None if static is not None else BusOptions.from_args(args),
        dataclasses.asdict(config),
        duration=args.duration,
    )


def main(argv: list[str] | None = None) -> int:
    return shell_main("ddr-camera-sim", argv, build, usage_errors=(ConfigError,))


if __name__ == "__main__":
    sys.exit(main())
