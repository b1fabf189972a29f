"""``ddr-vision-bridge``: camera datagrams (TUIO 1.1 or 'M' frames) -> ``vision/pose``.

Listens on UDP (``--udp-port``, default 3333 for ``--format tuio``, 666 for ``--format m``),
selects the robot's marker (``--fiducial``), maps pixels or normalised coordinates to metres
(centring h_a, k_a and scale of appendix A.3.3), unwraps theta (fig. A.7), holds outliers with
the threshold gate (fig. A.8) and publishes one pose per frame, ``valid: false`` when the
marker is lost. ``t_capture`` is the time the datagram was received minus the camera's latency
(``--latency-ms``, default 0), in ns of the wall clock.

A fleet's bridge (``--robots N``: fiducial i+1 is robot r01..rNN; or ``--fiducials
"1=r01,2=r02"``) reads one TUIO stream of several markers and publishes each fiducial's pose
on its robot's ``ddr/<robot>/vision/pose``, and once per frame all the markers it saw on
``ddr/fleet/vision/poses`` (how a formation controller finds the robots near it); a fiducial
that no robot owns is counted (``rejected.unknown_fiducial``) and ignored.
"""

from __future__ import annotations

import logging
import sys

from components import bus
from components.contract import FLEET, FLEET_POSES
from components.runtime import Context, Reactive
from components.settings import Shell
from components.shell import entry_points
from components.vision_bridge.config import BridgeConfig
from components.vision_bridge.logic import BridgeLogic, FleetLogic, FrameError

log = logging.getLogger("ddr.vision_bridge")

#: The name of the camera's datagrams among the inputs watched for silence (``status`` ``silent``).
CAMERA_INPUT = "camera"


class VisionBridge(Reactive, name="vision_bridge", logic=BridgeLogic):
    """The bridge's steps: each datagram -> at most one ``vision/pose``."""

    def on_start(self, ctx: Context) -> None:
        mapping = self.config.fleet
        self.fleet = None if mapping is None else FleetLogic(self.config, mapping)
        self._latency_ns = int(self.config.latency_ms * 1e6)
        self._valid: bool | None = None
        self._valid_of: dict[str, bool] = {}
        c = self.config
        sock = ctx.udp(bind=(c.udp_host, c.port), on_receive=self.on_datagram)
        self.pub = ctx.publisher(bus.POSE) if self.fleet is None else None
        self._handle = self.logic.on_tuio if c.format == "tuio" else self.logic.on_m_frame
        mapping = c.fleet or {}
        self.pubs = {rid: ctx.publisher(bus.POSE, robot=rid) for rid in mapping.values()}
        self.frame_pub = ctx.publisher(FLEET_POSES, robot=FLEET) if mapping else None
        host, port = sock.getsockname()[:2]
        fiducials = {str(fid): rid for fid, rid in mapping.items()}
        ctx.add_status(
            lambda: {"udp": f"{host}:{port}", "format": c.format, "fiducials": fiducials}
        )
        ctx.watch(
            CAMERA_INPUT,
            f"{c.format} datagrams on udp {host}:{port}",
            "is the camera (reacTIVision or ddr-camera-sim) running and sending to this address?",
        )
        log.info(
            "vision_bridge: %s on udp %s:%d, %s -> vision/pose",
            c.format,
            host,
            port,
            f"fiducial {c.fiducial}"
            if not mapping
            else f"fiducials {', '.join(f'{f}={r}' for f, r in mapping.items())}",
        )

    def on_datagram(self, data: bytes, _source: tuple) -> None:
        ctx = self.ctx
        t_capture = self.clock.now_ns() - self._latency_ns
        ctx.count("received")
        ctx.heard(CAMERA_INPUT)
        if self.fleet is not None:
            self._fleet_datagram(data, t_capture)
            return
        try:
            body = self._handle(data, t_capture)
        except FrameError as exc:
            ctx.reject(exc.reason, str(exc))
            return
        if body is None:
            ctx.count("ignored")
            return
        if body["valid"] != self._valid:
            self._valid = body["valid"]
            log.info("vision_bridge: marker %s", "found" if self._valid else "lost")
        if body["held"]:
            ctx.count("held")
        if not body["valid"]:
            ctx.count("lost")
        ctx.count("warned.nonfinite_unused", body.get("nonfinite_unused", 0))
        self.send(self.pub, body)

    def _fleet_datagram(self, data: bytes, t_capture: int) -> None:
        """One datagram of a fleet's stream: each robot's pose on its own key; a fiducial no
        robot owns is counted (``rejected.unknown_fiducial``) and ignored."""
        ctx = self.ctx
        try:
            poses, dropped, unknown = self.fleet.on_tuio(data, t_capture)
        except FrameError as exc:
            ctx.reject(exc.reason, str(exc))
            return
        for fid in unknown:
            ctx.reject("unknown_fiducial", f"fiducial {fid} belongs to no robot: ignored")
        for rid, exc in dropped:
            ctx.reject(exc.reason, f"{rid}: {exc}")
        if not poses:
            ctx.count("ignored")
        t = self.clock.now_ns()
        for rid, body in poses:
            if body["valid"] != self._valid_of.get(rid):
                self._valid_of[rid] = body["valid"]
                log.info("vision_bridge: %s marker %s", rid, "found" if body["valid"] else "lost")
            if body["held"]:
                ctx.count("held")
            if not body["valid"]:
                ctx.count("lost")
            ctx.count("warned.nonfinite_unused", body.get("nonfinite_unused", 0))
            body["t"] = t
            self.pubs[rid].put(body)
        frame = self.fleet.frame(poses, t_capture)
        if frame is not None:
            frame["t"] = t
            self.frame_pub.put(frame)


SHELL = Shell("ddr-vision-bridge", __doc__.splitlines()[0], BridgeConfig, VisionBridge.name)
build, main = entry_points(SHELL, VisionBridge)


if __name__ == "__main__":
    sys.exit(main())
