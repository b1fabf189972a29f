"""The bridge's decisions, without sockets: datagram -> ``vision/pose`` bodies.

TUIO (reacTIVision, TUIO 1.1 ``/tuio/2Dobj``): one datagram is one bundle
``[source] alive set* fseq`` (:func:`components.core.wire.parse_tuio`); state is kept per
``source``. Frames are ordered like the reference TuioClient (TUIO11_CPP): a bundle with
``fseq > 0`` is applied when ``fseq >= current`` or ``current - fseq > 100`` (wrap-around or a
restarted tracker), else it is a late frame and is dropped (``rejected.late``); ``fseq <= 0``
(-1, "immediate") is always applied. At most one pose is published per frame: a second bundle
of an already published frame is a duplicate (``rejected.duplicate``), unless it carries the
marker's ``set`` for the first time (reacTIVision splits large frames into several bundles
with the same fseq, each with the whole alive list: when the marker was not yet tracked and
the first bundle, listing sessions it had no ``set`` for, gave a lost pose, the bundle with
the marker's ``set`` gives the frame's pose after it). The tracked marker is the ``set`` of
class id ``fiducial`` (the lowest session id if several; it stays with that session while it
is alive). A bundle whose ``alive`` list lacks the tracked session (and has no other marker of
that class) publishes ``valid: false`` (lost) once per frame.

As the reference TuioClient, only the ``/tuio/2Dobj`` messages of a bundle count (a bundle
that also carries ``/tuio/2Dcur`` or ``/tuio/2Dblb`` ones still delivers its objects), and
``source`` is optional (state under ``localhost``). The bridge uses x, y and the angle only:
a NaN or inf velocity or acceleration, which TuioServer sends when two frames share a time,
does not cost the frame; the body then carries ``nonfinite_unused`` (how many of the bundle's
``set`` messages had one), which the shell counts as ``warned.nonfinite_unused``.

'M' frames: :func:`components.core.wire.decode_m_frame` with the fig. A.6 resync; ``count``
(NUM, fiducials detected) 0 means lost.

Every accepted reading is mapped to metres (:class:`BridgeConfig`), theta is unwrapped (fig.
A.7), and x, y, theta pass the threshold gate (fig. A.8); a held or lost frame carries the
last accepted value with ``held: true``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from components.core import wire
from components.core.estimation import OutlierGate, Unwrapper
from components.vision_bridge.config import BridgeConfig

#: TUIO11_CPP TuioClient: a frame older than this many frames is a restarted tracker.
_FSEQ_WINDOW = 100


class FrameError(ValueError):
    """A datagram or frame the bridge drops; ``reason`` is the counter tag."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


@dataclass
class _Source:
    current: int = 0  # last applied fseq > 0
    published: int | None = None  # fseq of the last frame a pose was published for
    published_valid: bool = False  # whether that pose had the marker
    published_partial: bool = False  # its bundle listed alive sessions without their set
    session: int | None = None  # tracked session id


def parse_bundle(data: bytes) -> wire.TuioBundle | None:
    """A TUIO datagram's ``/tuio/2Dobj`` bundle (None: another profile); raises FrameError."""
    try:
        return wire.parse_tuio(data)
    except wire.WireError as exc:
        raise FrameError(exc.reason, str(exc)) from None


class BridgeLogic:
    """Datagrams in, pose bodies out (``t`` is stamped by the shell)."""

    def __init__(self, config: BridgeConfig) -> None:
        self.config = config
        self.gate = OutlierGate(config.gate)
        self.unwrap = Unwrapper()
        self._sources: dict[str, _Source] = {}
        self._seq = 0
        self._first_theta = True
        self._last: tuple[float, float, float] | None = None
        self._last_valid_ns: int | None = None
        self._reset_ns = int(config.gate_reset_ms * 1e6)

    # ---------------------------------------------------------------- mapping, gate
    def to_world(self, u: float, v: float, angle: float) -> tuple[float, float, float]:
        """Pixels and camera angle -> metres and raw theta (inverse of the camera mapping)."""
        c = self.config
        x = (u - c.h_a) / c.px_per_m
        if c.flip_y:
            y, theta = (c.k_a - v) / c.px_per_m, -angle
        else:
            y, theta = (v - c.k_a) / c.px_per_m, angle
        return x, y, theta + c.theta_offset

    def _pose(self, u: float, v: float, angle: float, n: int, t_ns: int, extra: dict) -> dict:
        x, y, theta_raw = self.to_world(u, v, angle)
        if self._first_theta:  # start the unwrapped angle in (-pi, pi]
            theta_raw = math.atan2(math.sin(theta_raw), math.cos(theta_raw))
            self._first_theta = False
        theta = self.unwrap.update(theta_raw)  # fig. A.7
        if self._last_valid_ns is not None and t_ns - self._last_valid_ns > self._reset_ns:
            self.gate.reset()  # lost for long: may be elsewhere
        (gx, gy, gt), held = self.gate.step((x, y, theta))  # fig. A.8
        self._last_valid_ns = t_ns
        self._last = (gx, gy, gt)
        return self._body(gx, gy, gt, n, True, any(held), t_ns, extra)

    def _lost(self, n: int, t_ns: int, extra: dict) -> dict:
        x, y, theta = self._last if self._last is not None else (0.0, 0.0, 0.0)
        return self._body(x, y, theta, n, False, self._last is not None, t_ns, extra)

    def _body(self, x, y, theta, n, valid, held, t_ns, extra) -> dict:
        self._seq += 1
        body = {
            "seq": self._seq,
            "t_capture": t_ns,
            "x": x,
            "y": y,
            "theta": theta,
            "n_fiducials": n,
            "valid": valid,
            "held": held,
        }
        body.update(extra)
        return body

    # ---------------------------------------------------------------- 'M' frames
    def on_m_frame(self, data: bytes, t_ns: int) -> dict:
        """One 'M' frame -> one pose; raises :class:`FrameError`."""
        try:
            frame = wire.decode_m_frame(data)
        except wire.WireError as exc:
            raise FrameError(exc.reason, str(exc)) from None
        extra = {"resynced": True} if data[:1] != b"M" else {}
        if frame.count == 0:
            return self._lost(0, t_ns, extra)
        return self._pose(frame.x, frame.y, frame.theta, frame.count, t_ns, extra)

    # ---------------------------------------------------------------- TUIO
    def on_tuio(self, data: bytes, t_ns: int) -> dict | None:
        """One TUIO datagram -> a pose or None (nothing to publish); raises FrameError."""
        bundle = parse_bundle(data)
        return None if bundle is None else self.on_bundle(bundle, t_ns)

    def on_bundle(self, bundle: wire.TuioBundle, t_ns: int) -> dict | None:
        """One parsed TUIO bundle -> a pose or None (nothing to publish); raises FrameError."""
        name = bundle.source or "localhost"
        src = self._sources.setdefault(name, _Source())
        fseq = bundle.fseq
        if fseq > 0:
            if not (fseq >= src.current or src.current - fseq > _FSEQ_WINDOW):
                raise FrameError("late", f"late frame fseq {fseq} < {src.current} from {name}")
            src.current = fseq
        fid = self.config.fiducial
        obj = bundle.objects.get(src.session) if src.session is not None else None
        if obj is not None and obj.class_id != fid:
            obj = None
        if obj is None and src.session in bundle.alive and src.session is not None:
            return None  # tracked marker alive but not updated in this bundle
        if obj is None:
            candidates = sorted(s for s, o in bundle.objects.items() if o.class_id == fid)
            if candidates:
                obj = bundle.objects[candidates[0]]
        extra = {"fseq": fseq, "source": name}
        if bundle.nonfinite:
            extra["nonfinite_unused"] = len(bundle.nonfinite)
        if (
            fseq > 0
            and src.published == fseq
            and (obj is None or src.published_valid or not src.published_partial)
        ):
            raise FrameError("duplicate", f"frame fseq {fseq} from {name} already published")
        if obj is None:
            src.session = None
            if fseq > 0:
                src.published, src.published_valid = fseq, False
                src.published_partial = not set(bundle.alive) <= bundle.objects.keys()
            return self._lost(len(bundle.alive), t_ns, extra)
        src.session = obj.session_id
        if fseq > 0:
            src.published, src.published_valid = fseq, True
        u = obj.x * self.config.width_px
        v = obj.y * self.config.height_px
        return self._pose(u, v, obj.angle, len(bundle.alive), t_ns, extra)


class FleetLogic:
    """One camera stream, several robots: fiducial id -> robot (``BridgeConfig.fleet``).

    Each robot has its own :class:`BridgeLogic` (its marker, session, unwrapper and gate),
    fed every bundle of the stream; all of them see the same frames, so a late frame is late
    for every robot. A ``set`` of a fiducial no robot owns is reported in ``unknown`` (the
    shell counts and ignores it).
    """

    def __init__(self, config: BridgeConfig, mapping: dict[int, str]) -> None:
        self.robots = {
            rid: BridgeLogic(replace(config, fiducial=fid, fiducials=(), robots=1))
            for fid, rid in mapping.items()
        }
        self.fiducials = frozenset(mapping)
        self._frames = 0

    def frame(self, poses: list[tuple[str, dict]], t_capture: int) -> dict | None:
        """The frame's ``ddr/fleet/vision/poses``: every robot whose marker it saw (a valid
        pose, held by the gate or not), in robot order; None when it saw none."""
        seen = [(rid, b) for rid, b in poses if b["valid"]]
        if not seen:
            return None
        self._frames += 1
        return {
            "seq": self._frames,
            "t_capture": t_capture,
            "robots": [rid for rid, _ in seen],
            "x": [b["x"] for _, b in seen],
            "y": [b["y"] for _, b in seen],
            "theta": [b["theta"] for _, b in seen],
        }

    def on_tuio(self, data: bytes, t_ns: int) -> tuple[list[tuple[str, dict]], list, list[int]]:
        """One TUIO datagram -> (robot, pose) pairs to publish, (robot, FrameError) pairs that
        were dropped, and the fiducial ids of its sets that no robot owns. Raises FrameError
        for a datagram that is not TUIO or a late frame (every robot's)."""
        bundle = parse_bundle(data)
        if bundle is None:
            return [], [], []
        unknown = sorted(o.class_id for o in bundle.objects.values()
                         if o.class_id not in self.fiducials)  # fmt: skip
        poses: list[tuple[str, dict]] = []
        dropped: list[tuple[str, FrameError]] = []
        for i, (rid, logic) in enumerate(self.robots.items()):
            try:
                body = logic.on_bundle(bundle, t_ns)
            except FrameError as exc:
                if exc.reason == "late" and i == 0:
                    raise  # the same frames reach every robot: late for all of them
                dropped.append((rid, exc))
                continue
            if body is not None:
                poses.append((rid, body))
        return poses, dropped, unknown
