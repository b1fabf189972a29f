"""The thesis's camera chain emulated: Microsoft LifeCam Studio + reacTIVision (appendix A.3).

:class:`CameraModel` is pure and steppable: ``capture(t, pose)`` turns the true pose of point a
into one camera frame (mapping of :class:`~firmware_sim.config.CameraMapping`, Gaussian noise,
pixel quantisation, image bounds, lost-fiducial bursts, session ids and TUIO velocities).
:meth:`CameraModel.tuio_bundle` encodes it as reacTIVision does (python-osc, one immediate
bundle ``source, alive, set*, fseq`` on ``/tuio/2Dobj``), :meth:`CameraModel.m_frame` as the
thesis's C++ bridge does ('M', x px, y px, theta, count; ``'<cfffB'``, 14 bytes, optionally
rotated as fig. A.6 shows). :class:`CameraSim` runs it as a component on a clock: frames at ``fps``,
datagrams sent ``latency_s`` after capture, to UDP 3333 (TUIO) and/or 666 ('M').

reacTIVision behaviour kept (TUIO 1.1 specification; reacTIVision's TuioServer.cpp): fseq
counts processed camera frames and skips frames in which nothing was sent; while the fiducial
is visible every frame carries its ``set``; when it is lost one bundle with an empty ``alive``
is sent and then nothing until it is found again, with a new session id ('every_frame' sends
the empty bundle each frame).
'M' frames are sent every frame; a lost fiducial gives count 0 and x = y = theta = 0.

Several fiducials (``robots`` N > 1, a fleet under one camera): robot i's fiducial has id
i + 1; every frame is one bundle ``source, alive (the session ids of all fiducials in view),
set (one per fiducial in view, class id = fiducial id), fseq``, as reacTIVision's TuioServer
(TUIO11_CPP ``commitFrame``) sends several markers; a frame whose sets do not fit in
``max_datagram`` bytes goes out as several such bundles with the same alive list and fseq.
Each fiducial has its own loss bursts and velocities; session ids come from one counter.
With one fiducial the stream is the single robot's, byte for byte.

Fault switches (:class:`~firmware_sim.config.CameraConfig`), times in seconds since the camera
started streaming (``t`` of :meth:`CameraModel.capture`, 0 at the runner's first frame):
``occlude_at``/``occlude_for`` hide the fiducial (``occlude_robot``'s only, if set) for the
frames captured in [at, at + for) (and in each [at + k every, at + k every + for) with
``occlude_every``), through the same path as a random loss (one empty-alive bundle, then
nothing, a new session id when it reappears); ``jump_at``/``jump_m``/``jump_frames`` add
(dx, dy[, dtheta]) to the pose of the first ``jump_frames`` visible frames captured at or
after ``jump_at`` (an outlier reading; of each fiducial).
"""

from __future__ import annotations

import logging
import math
import random
import struct
import threading
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

from components.contract import TRUTH, fleet_fiducial, fleet_robot_ids
from firmware_sim.config import CameraConfig

log = logging.getLogger("firmware_sim.camera")

TWO_PI = 2 * math.pi
TUIO_ADDRESS = "/tuio/2Dobj"
M_FORMAT = "<cfffB"  # thesis table A.2, 14 bytes


@dataclass(frozen=True)
class Observation:
    """One camera frame. Pixel and normalised values are what is sent (noise + quantisation)."""

    t: float  # capture time, s (runner's clock)
    fseq: int
    visible: bool
    session_id: int
    u: float = 0.0  # px
    v: float = 0.0  # px
    angle: float = 0.0  # rad in [0, 2 pi)
    x_n: float = 0.0
    y_n: float = 0.0
    X: float = 0.0  # TUIO velocities: axis lengths/s, turns/s, accelerations
    Y: float = 0.0
    A: float = 0.0
    m: float = 0.0
    r: float = 0.0
    lost_by_loss: bool = False
    occluded: bool = False  # hidden by the occlusion fault
    jumped: bool = False  # reported with the jump fault's offset
    class_id: int = 0  # the fiducial id (TUIO class id)


class _Track:
    """One fiducial's tracker state: its loss burst, its session, its last visible frame."""

    def __init__(self, class_id: int, jumps: int) -> None:
        self.class_id = class_id
        self.burst_left = 0
        self.session_id = 0
        self.prev: Observation | None = None
        self.was_visible = False
        self.jumps_left = jumps


class CameraModel:
    """Pure camera + tracker model; all randomness from ``random.Random(config.seed)``.

    It films ``config.robots`` fiducials: one (class id ``class_id``) for the single robot,
    or robot i's fiducial ``i + 1`` (:func:`components.contract.fleet_fiducial`) in a fleet.
    Each fiducial has its own loss bursts and TUIO velocities; session ids are handed out by
    one counter, in the order the fiducials are found, as reacTIVision does. The random
    stream is drawn fiducial by fiducial in robot order, so one fiducial's frames are the
    single-robot camera's, draw for draw.
    """

    def __init__(self, config: CameraConfig | None = None) -> None:
        self.config = config or CameraConfig()
        c = self.config
        self.rng = random.Random(c.seed)
        self.fseq = 0
        self.session_id = 0  # the last session id handed out
        self._alive: tuple[tuple[int, ...], bytes] = ((), _alive(()))  # the last one built
        self.frames = 0
        self.lost_frames = 0
        self.occluded_frames = 0
        self.jumped_frames = 0
        jumps = c.jump_frames if c.jump_at is not None else 0
        ids = [c.class_id] if c.robots == 1 else [fleet_fiducial(i) for i in range(c.robots)]
        self.tracks = [_Track(fid, jumps) for fid in ids]
        self._occluded_track = (
            None if not c.occlude_robot else fleet_robot_ids(c.robots).index(c.occlude_robot)
        )
        self._source = _element(_ADDRESS + _osc_string(",ss") + _osc_string("source")
                                + _osc_string(c.source))  # fmt: skip
        # start probability of a burst so that the long-run lost fraction is loss_rate:
        # q B / (1 + q B) = L  =>  q = L / (B (1 - L))
        self._q = c.loss_rate / (c.loss_burst * (1.0 - c.loss_rate)) if c.loss_rate else 0.0

    def _lost(self, track: _Track) -> bool:
        if track.burst_left > 0:
            track.burst_left -= 1
            return True
        if self._q and self.rng.random() < self._q:
            track.burst_left = self.config.loss_burst - 1
            return True
        return False

    def _quantise(self, value: float) -> float:
        q = self.config.quant_px
        return round(value / q) * q if q > 0 else value

    def capture(self, t: float, pose: tuple[float, float, float] | None) -> Observation:
        """Frame captured at ``t`` of the single robot at ``pose`` (x, y, theta of point a), or
        of an empty scene when ``pose`` is None."""
        return self.capture_all(t, (pose,))[0]

    def capture_all(
        self, t: float, poses: Sequence[tuple[float, float, float] | None]
    ) -> tuple[Observation, ...]:
        """One frame captured at ``t`` of every fiducial: ``poses[i]`` is robot i's point a
        and heading (None: not in the scene). One observation per fiducial, one fseq."""
        if len(poses) != len(self.tracks):
            raise ValueError(f"{len(poses)} poses for a camera of {len(self.tracks)} fiducials")
        c = self.config
        self.fseq += 1
        self.frames += 1
        occluded = False
        if c.occlude_at is not None and t >= c.occlude_at:
            since = t - c.occlude_at
            occluded = (since % c.occlude_every if c.occlude_every else since) < c.occlude_for
        target = self._occluded_track
        return tuple(
            self._observe(t, track, pose, occluded and (target is None or target == i))
            for i, (track, pose) in enumerate(zip(self.tracks, poses, strict=True))
        )

    def _observe(
        self,
        t: float,
        track: _Track,
        pose: tuple[float, float, float] | None,
        occluded: bool,
    ) -> Observation:
        c, mp = self.config, self.config.mapping
        lost = self._lost(track)  # drawn every frame, so the faults do not shift the stream
        if occluded:
            self.occluded_frames += 1
        jumped = False
        if pose is not None and track.jumps_left and t >= c.jump_at and not (lost or occluded):
            dx, dy, dth = c.jump
            pose = (pose[0] + dx, pose[1] + dy, pose[2] + dth)
            jumped = True
        visible = False
        u = v = angle = 0.0
        if pose is not None and not lost and not occluded:
            u, v, angle = mp.to_pixels(*pose)
            if c.noise_px:
                u += self.rng.gauss(0.0, c.noise_px)
                v += self.rng.gauss(0.0, c.noise_px)
            if c.noise_rad:
                angle = (angle + self.rng.gauss(0.0, c.noise_rad)) % TWO_PI
            u, v = self._quantise(u), self._quantise(v)
            visible = 0.0 <= u < mp.width_px and 0.0 <= v < mp.height_px
        if jumped:  # counted even if the offset pose falls outside the image
            track.jumps_left -= 1
            self.jumped_frames += 1
        if not visible:
            self.lost_frames += 1
            track.was_visible = False
            track.prev = None
            return Observation(
                t,
                self.fseq,
                False,
                track.session_id,
                lost_by_loss=lost,
                occluded=occluded,
                jumped=jumped,
                class_id=track.class_id,
            )
        if not track.was_visible and (c.new_session_on_loss or track.session_id == 0):
            self.session_id += 1
            track.session_id = self.session_id
        track.was_visible = True
        x_n, y_n = u / mp.width_px, v / mp.height_px
        X = Y = A = m = r = 0.0
        prev = track.prev
        if prev is not None and t > prev.t:
            dt = t - prev.t
            X, Y = (x_n - prev.x_n) / dt, (y_n - prev.y_n) / dt
            da = (angle - prev.angle + math.pi) % TWO_PI - math.pi
            A = da / TWO_PI / dt
            m = (math.hypot(X, Y) - math.hypot(prev.X, prev.Y)) / dt
            r = (A - prev.A) / dt
        obs = Observation(
            t, self.fseq, True, track.session_id, u, v, angle, x_n, y_n, X, Y, A, m, r,
            jumped=jumped, class_id=track.class_id,
        )  # fmt: skip
        track.prev = obs
        return obs

    # ------------------------------------------------------------------ encodings
    def tuio_bundle(self, obs: Observation, first_lost: bool = True) -> bytes | None:
        """The TUIO 1.1 bundle for the single robot's ``obs``; None when reacTIVision would
        send nothing (the fiducial is still lost and ``empty_bundles`` is 'once'; pass
        ``first_lost``)."""
        bundles = self.tuio_bundles((obs,), first_lost)
        return bundles[0] if bundles else None

    def tuio_bundles(self, frame: Sequence[Observation], first_lost: bool = True) -> list[bytes]:
        """The TUIO 1.1 datagrams of one frame, as reacTIVision's TuioServer sends them: one
        bundle ``source, alive (every visible session id), set (one per visible fiducial),
        fseq``; when the next ``set`` would not fit in ``max_datagram`` bytes, the bundle is
        sent and a new one begins with the same ``source`` and ``alive`` (the same fseq).
        Nothing while no fiducial is visible, but the first such frame's empty ``alive`` (with
        ``empty_bundles`` 'once'; ``first_lost``: the previous frame had one in view)."""
        seen = [o for o in frame if o.visible]
        if not seen and not first_lost and self.config.empty_bundles == "once":
            return []
        ids = tuple(o.session_id for o in seen)
        if ids != self._alive[0]:  # the same sessions from frame to frame, as a rule
            self._alive = (ids, _alive(ids))
        alive = self._alive[1]
        head = [_BUNDLE_HEAD, self._source, _INT.pack(len(alive)), alive]
        fseq = (_FSEQ_HEAD, _INT.pack(frame[0].fseq))
        room = self.config.max_datagram - len(_FSEQ_HEAD) - _INT.size
        out: list[bytes] = []
        parts, size = list(head), sum(map(len, head))
        for obs in seen:
            if size + _SET_SIZE > room and len(parts) > len(head):
                out.append(b"".join((*parts, *fseq)))
                parts, size = list(head), sum(map(len, head))
            parts.append(_SET_HEAD)
            parts.append(
                _SET.pack(
                    obs.session_id, obs.class_id, obs.x_n, obs.y_n, obs.angle,
                    obs.X, obs.Y, obs.A, obs.m, obs.r,
                )
            )  # fmt: skip
            size += _SET_SIZE
        out.append(b"".join((*parts, *fseq)))
        return out

    def m_frame(self, obs: Observation) -> bytes:
        """The thesis's 14-byte 'M' frame (pixels), rotated at ``m_rotate_rate``."""
        if obs.visible:
            frame = struct.pack(M_FORMAT, b"M", obs.u, obs.v, obs.angle, 1)
        else:
            frame = struct.pack(M_FORMAT, b"M", 0.0, 0.0, 0.0, 0)
        rate = self.config.m_rotate_rate
        if rate and self.rng.random() < rate:
            k = self.rng.randint(1, len(frame) - 1)
            frame = frame[-k:] + frame[:-k]  # 'M' lands at index k (fig. A.6)
        return frame


# The TUIO bundle from pre-encoded parts (OSC 1.0: big-endian int32 and float32, strings
# NUL-terminated and padded to 4 bytes, a bundle is "#bundle", a time tag and size-prefixed
# elements); tests/firmware_sim/test_camera.py holds it to python-osc's builders byte for byte.
def _osc_string(text: str) -> bytes:
    raw = text.encode()
    return raw + b"\0" * (4 - len(raw) % 4)


def _element(message: bytes) -> bytes:
    return struct.pack(">i", len(message)) + message


_INT = struct.Struct(">i")
_ADDRESS = _osc_string(TUIO_ADDRESS)
_BUNDLE_HEAD = b"#bundle\0" + struct.pack(">Q", 1)  # time tag 1: immediately


def _alive(sessions: Iterable[int]) -> bytes:
    """The ``alive`` message of the session ids ``sessions``."""
    ids = list(sessions)
    tags = _osc_string(",s" + "i" * len(ids)) + _osc_string("alive")
    return _ADDRESS + tags + struct.pack(f">{len(ids)}i", *ids)


# set s i x y a X Y A m r: its size prefix, address, tags and "set", then the ten arguments
_SET_BODY = _ADDRESS + _osc_string(",siiffffffff") + _osc_string("set")
_SET = struct.Struct(">iiffffffff")
_SET_HEAD = _INT.pack(len(_SET_BODY) + _SET.size) + _SET_BODY
_SET_SIZE = len(_SET_HEAD) + _SET.size
_FSEQ_BODY = _ADDRESS + _osc_string(",si") + _osc_string("fseq")
_FSEQ_HEAD = _INT.pack(len(_FSEQ_BODY) + _INT.size) + _FSEQ_BODY


class LatestTruth:
    """Thread-safe holder of the latest ``sim/truth`` pose, stale after ``stale_s``.

    :meth:`get` films the world at the instant it is called: the pose of the latest truth
    sample moved on by the time since it arrived, with the velocity of the last two samples
    (the firmware publishes truth at 200 Hz, so a frame would otherwise see the robot 0-5 ms in
    the past and still be stamped as fresh by the bridge). The extrapolation spans at most
    ``max_extrapolate_s``; beyond that the last pose is held. Both spans are on this process's
    monotonic clock: the truth's ``t`` stamps come from the firmware's host, whose clock may
    disagree with this one by seconds, so only their differences are used (the velocity); the
    bus's delivery delay (under 1.5 ms) is not added (our choice).
    """

    def __init__(
        self,
        monotonic: Callable[[], float],
        stale_s: float = 0.5,
        max_extrapolate_s: float = 0.05,
    ):
        self._lock = threading.Lock()
        self._pose: tuple[float, float, float] | None = None
        self._t_ns: int | None = None  # truth time of _pose (the firmware's clock)
        self._rate = (0.0, 0.0, 0.0)  # d(x, y, theta)/dt of the last two samples
        self._at = -math.inf
        self.stale_s = stale_s
        self.max_extrapolate_s = max_extrapolate_s
        self._mono = monotonic
        self.updates = 0

    def update(self, msg: dict) -> None:
        pose = (float(msg["x"]), float(msg["y"]), float(msg["theta"]))
        t_ns = msg.get("t")
        with self._lock:
            prev, prev_t = self._pose, self._t_ns
            self._rate = (0.0, 0.0, 0.0)
            if prev is not None and prev_t is not None and t_ns is not None and t_ns > prev_t:
                dt = (t_ns - prev_t) / 1e9
                dtheta = math.remainder(pose[2] - prev[2], math.tau)
                self._rate = ((pose[0] - prev[0]) / dt, (pose[1] - prev[1]) / dt, dtheta / dt)
            self._pose, self._t_ns = pose, t_ns
            self._at = self._mono()
            self.updates += 1

    def set_pose(self, pose: tuple[float, float, float]) -> None:
        with self._lock:
            self._pose, self._at = pose, math.inf  # never stale
            self._t_ns, self._rate = None, (0.0, 0.0, 0.0)

    def get(self) -> tuple[float, float, float] | None:
        with self._lock:
            if self._pose is None or self._mono() - self._at > self.stale_s:
                return None
            if self._t_ns is None:
                return self._pose
            ahead = min(max(self._mono() - self._at, 0.0), self.max_extrapolate_s)
            x, y, theta = self._pose
            vx, vy, w = self._rate
            return (x + vx * ahead, y + vy * ahead, theta + w * ahead)


class CameraSim:
    """The camera as a component: frames at ``fps`` on its clock, datagrams after the latency.

    Films ``sim/truth`` (:class:`LatestTruth`, moved on to each capture instant; with
    ``robots`` N > 1 every robot's, ``ddr/r01/sim/truth``..``ddr/rNN/sim/truth``, in one
    frame), or a fixed ``static`` pose (the single robot). Sends TUIO to (host, port) and/or
    'M' frames to (host, m_port) on the ``camera`` link. Counters in :attr:`counters`.
    """

    name = "camera_sim"

    def __init__(
        self,
        model: CameraModel,
        static: tuple[float, float, float] | None = None,
        on_frame: Callable[[Observation], None] | None = None,
    ) -> None:
        self.model = model
        self.static = static
        self.on_frame = on_frame
        self.counters: dict[str, int] = {
            "frames": 0,
            "tuio_sent": 0,
            "m_sent": 0,
            "lost_frames": 0,
            "send_errors": 0,
            "late_frames": 0,
            "occluded_frames": 0,
            "jumped_frames": 0,
        }
        self._pending: deque[tuple[float, bytes, int, str]] = deque()
        self._lost_before = False

    def start(self, ctx) -> None:
        n = self.model.config.robots
        self.truths = [LatestTruth(monotonic=ctx.clock.monotonic) for _ in range(n)]
        self.truth = self.truths[0]
        if self.static is not None:
            self.truth.set_pose(self.static)
        elif n == 1:
            ctx.subscribe(TRUTH, self.truth.update)
        else:
            for rid, truth in zip(fleet_robot_ids(n), self.truths, strict=True):
                ctx.subscribe(TRUTH, truth.update, robot=rid)
        self.sock = ctx.udp(link="camera")
        ctx.add_status(
            lambda: {
                "camera": dict(self.counters),
                "truth_updates": sum(t.updates for t in self.truths),
            }
        )
        self._t0 = self._next_frame = self._last_send = ctx.clock.monotonic()
        c = self.model.config
        log.info(
            "camera %s: %.0f fps, TUIO %s -> %s:%d, 'M' %s -> %d",
            c.preset,
            c.fps,
            "on" if c.tuio else "off",
            c.host,
            c.port,
            "on" if c.m_frames else "off",
            c.m_port,
        )

    def _send(self, data: bytes, port: int, counter: str) -> None:
        try:
            self.sock.sendto(data, (self.model.config.host, port))
            self.counters[counter] += 1
        except OSError:
            self.counters["send_errors"] += 1

    def tick(self, now: float) -> float:
        if now >= self._next_frame:
            self._frame(now, self.model.config)
        pending = self._pending
        while pending and pending[0][0] <= now:
            _, data, port, counter = pending.popleft()
            self._send(data, port, counter)
        return min(self._next_frame, pending[0][0]) if pending else self._next_frame

    def _frame(self, now: float, c: CameraConfig) -> None:
        period = 1.0 / c.fps
        if now - self._next_frame > period:
            self.counters["late_frames"] += 1
        frame = self.model.capture_all(now - self._t0, [t.get() for t in self.truths])
        self.counters["frames"] += 1
        for obs in frame:  # per fiducial: a fleet's frame counts each one's loss
            if not obs.visible:
                self.counters["lost_frames"] += 1
            if obs.occluded:
                self.counters["occluded_frames"] += 1
            if obs.jumped:
                self.counters["jumped_frames"] += 1
        delay = c.latency_s
        if c.latency_jitter_s:
            delay = max(0.0, delay + self.model.rng.gauss(0.0, c.latency_jitter_s))
        at = max(now + delay, self._last_send)  # keep the order
        self._last_send = at
        if c.tuio:
            for dgram in self.model.tuio_bundles(frame, first_lost=not self._lost_before):
                self._pending.append((at, dgram, c.port, "tuio_sent"))
        if c.m_frames:  # the single robot's (a fleet's camera sends TUIO only)
            self._pending.append((at, self.model.m_frame(frame[0]), c.m_port, "m_sent"))
        self._lost_before = not any(obs.visible for obs in frame)
        if self.on_frame is not None:
            self.on_frame(frame[0])
        self._next_frame += period
        if now - self._next_frame > 10 * period:
            self._next_frame = now + period  # fell far behind: re-anchor

    def close(self) -> None:
        log.info("stopped: %s", self.counters)
