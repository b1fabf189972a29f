"""``ddr-camera-sim``: the LifeCam + reacTIVision emulator.

Films the true pose from ``ddr/<robot>/sim/truth`` (or a fixed ``--static X Y THETA`` pose
without the bus) and sends TUIO 1.1 bundles to UDP 3333 and/or 'M' frames to UDP 666.
``--robots N`` films robots ``r01``..``rNN`` (``ddr/<rid>/sim/truth``, fiducial ids 1..N) in
one TUIO stream (``--occlude-robot rXX`` hides one of them); its view is ``--px-per-m``,
``--h-a``, ``--k-a`` (the fleet's 6.4 x 4.0 m arena: 100, 320, 240).
Liveliness ``ddr/<robot>/alive/camera_sim``; status ``ddr/<robot>/camera_sim/status``.
"""

from __future__ import annotations

import logging
import sys
from dataclasses import dataclass
from typing import Any

from components import settings
from components.settings import ConfigError, Flag, Shell, check, setting
from components.shell import entry_points
from firmware_sim.camera import CameraModel, CameraSim
from firmware_sim.config import CameraConfig, preset_values

log = logging.getLogger("firmware_sim.camera")
COMPONENT = "camera_sim"


@dataclass(frozen=True)
class RunOptions:
    """The run's own flags (not TOML keys)."""

    static: tuple[float, float, float] | None = setting(
        None,
        help="film this fixed pose, without the bus",
        flag=Flag("", nargs=3, metavar=("X", "Y", "THETA")),
    )
    duration: float | None = setting(
        None, help="stop after S seconds", minimum=0, flag=Flag("", metavar="S")
    )

    def __post_init__(self) -> None:
        check(self)


def _make(data: dict[str, Any], where: str, **kw: Any) -> CameraConfig:
    """The preset's values <- the file and the flags."""
    try:
        base = preset_values(data.get("preset", "realistic"))
    except ConfigError as exc:
        raise exc.located(where, kw.get("source")) from None
    return settings.build(CameraConfig, {**base, **data}, where, **kw)


SHELL = Shell(
    "ddr-camera-sim",
    "Emulated LifeCam + reacTIVision (TUIO 1.1 / 'M'). Fault times are seconds since the "
    "camera started streaming (its first frame).",
    CameraConfig,
    COMPONENT,
    options=RunOptions,
    config_help="TOML file with the camera parameters ([camera_sim] table or top level)",
    make=_make,
)


def _camera(config: CameraConfig, run: RunOptions) -> CameraSim:
    if run.static is not None and config.robots > 1:
        raise ConfigError(f"films the single robot's pose: not with --robots {config.robots}",
                          key="--static")  # fmt: skip
    return CameraSim(CameraModel(config), run.static)


build, main = entry_points(SHELL, _camera, lambda run: run.static is not None)


if __name__ == "__main__":
    sys.exit(main())
