"""End-to-end latency: camera packet in -> wheel packet out, through the four processes.

    camera (this script) --TUIO/UDP--> ddr-vision-bridge --zenoh--> ddr-estimator --zenoh-->
    ddr-controller --zenoh--> ddr-gateway --UDP 2 bytes--> sink (this script)

The four processes are the ``sim`` profile's (``deploy/profiles/sim.toml``: its arguments and
tuning files, e.g. the controller's prediction), resolved and supervised as ``deploy/launch``
does (:mod:`deploy.profile`, :class:`deploy.supervisor.Supervisor`, readiness by liveliness),
with the variables a ``--set`` would give: a free port, robot ``bench``, the bridge's
``tuio_port``, the gateway's destination ``espino_host``/``espino_port``/``gateway_dest_port``
(the sink), and ``camera = ideal`` (the bench's frames have no capture latency). Their logs go
to ``--logs`` (one file per process name of the profile).

against, in the same run, a chain of four plain UDP forwarder processes between the same two
sockets (camera -> f1 -> f2 -> f3 -> f4 -> sink), and a chain of four bare zenoh forwarders
with the stack's topology and session settings (camera -UDP-> z1 -zenoh-> z2 -zenoh-> z3
-zenoh-> z4 -UDP-> sink: no decoding, no validation, no logic), which is the floor any stack
of four zenoh-python processes has on this machine. Latency of a frame = arrival of its wheel
packet at the sink - sending of its camera packet, both on this script's wall clock
(``time.time_ns()`` just before ``sendto``; the kernel's receive stamp, SO_TIMESTAMPNS, at the
sink). The sender sleeps between frames instead of spinning, so that it does not take CPU from
the processes under test on a small machine; the first ``--warmup`` seconds of each rate are
dropped.

Frames are matched to wheel packets through the bus: the gateway publishes ``gateway/sent``
right after each datagram it sends (same order as the datagrams), with the ``seq`` the bridge
gave the pose; the bridge numbers the poses it publishes 1, 2, ... in arrival order, so the
frame of seq s is the s-th frame it received (checked: the bridge's ``t_capture`` of seq s
must lie between the sending of frame s and of frame s + 1 ... within the run).

``--stages`` runs the stack's processes through ``bench/stage_probe.py``, which stamps each
frame at every stage inside each process (receive, decode, validation, the hand-off to the
component's handler, the logic, encoding, the put, the gateway's datagram) on the same wall clock
as the bench, and prints the p50/p99 of each step of one frame's path at each rate, from the
camera datagram to the wheel datagram (the steps add up to the whole). The stamps cost a few
microseconds a frame, so the end-to-end figures of such a run are slightly pessimistic.

Each stack run also prints the CPU time each process spent per frame while the frames were
sent (all its threads, zenoh's included; Linux ``/proc``).

``--baseline DIR`` also runs the stack from another source tree (for example
``git archive main``), its processes started the same way, and measures it right after this
tree's stack at each rate: a change against the code before it, in the same call.

Usage: ``python bench/bench_latency.py [--seconds S] [--rates 30,500] [--stages]
[--baseline DIR] [--json OUT]``. Prints p50/p99/max per path and rate and the ratios to the
bare zenoh and the UDP chains; the goals (p50 < 1 ms and p99 < 3 ms at 500 Hz, p50 at most
1.6x the bare zenoh chain's, each on a run that matched 90 % of its frames to their wheel
datagrams) are reported PASS/FAIL; exit status 1 on a failed goal only with ``--strict``.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import os
import queue
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))

from support import UdpSink, free_port, stop_all  # noqa: E402

from components import bus, zenoh_transport  # noqa: E402
from components.core import wire  # noqa: E402
from deploy.profile import fill, load_profile, resolve, resolve_vars  # noqa: E402
from deploy.supervisor import StartError, Supervisor  # noqa: E402
from deploy.wallrun import BusWatch  # noqa: E402

GOAL_P50_MS = 1.0
GOAL_P99_MS = 3.0
#: Goal on the stack's p50 over the bare zenoh chain's, measured in the same run.
GOAL_RATIO = 1.6
PROBE = Path(__file__).resolve().parent / "stage_probe.py"


def forwarder(in_port: int, out_port: int) -> int:
    """A plain UDP forwarder: every datagram on ``in_port`` goes on to ``out_port``."""
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", in_port))
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    dst = ("127.0.0.1", out_port)
    while True:
        data, _ = rx.recvfrom(65535)
        tx.sendto(data, dst)


#: Linux SO_TIMESTAMPNS (= SCM_TIMESTAMPNS): the kernel stamps each datagram on arrival with
#: CLOCK_REALTIME, the clock of time.time_ns() (not exported by Python's socket module).
_SO_TIMESTAMPNS = 35
_TIMESPEC = struct.Struct("@qq")


#: A gateway stamps its ``gateway/sent`` just after the ``sendto``; the sink's kernel stamps
#: the datagram at that ``sendto`` (loopback). A datagram counts as a message's when it came
#: from this long before the message's stamp on, and before the next message's (this
#: project's choice: a tenth of a frame at 500 Hz, a stamp late by more loses its frame).
MATCH_SLACK_NS = 200_000


def match_arrivals(msgs: list[dict], arrivals: list[tuple[int, bytes]]) -> list[tuple]:
    """Each ``gateway/sent`` with the sink's ``(t_arr, data)`` of its datagram, or
    ``(None, None)`` when none came in its window (:data:`MATCH_SLACK_NS`): by time, not by
    position, so a message or a datagram lost on the way costs its own frame only (matched by
    position, one lost message had shifted every later pair, and a run matched 4 frames of
    4000)."""
    out, j = [], 0
    for k, m in enumerate(msgs):
        start = m["t"] - MATCH_SLACK_NS
        end = msgs[k + 1]["t"] - MATCH_SLACK_NS if k + 1 < len(msgs) else math.inf
        while j < len(arrivals) and arrivals[j][0] < start:
            j += 1  # the datagram of a message that did not come
        if j < len(arrivals) and arrivals[j][0] < end:
            out.append((m, arrivals[j]))
            j += 1
        else:
            out.append((m, (None, None)))
    return out


class Sink(UdpSink):
    """UDP socket recording the arrival time of every datagram (ns, wall clock).

    The time is the kernel's receive stamp (SO_TIMESTAMPNS) where available, so it does not
    include the wake-up of this thread or its wait for the GIL (the bench's own zenoh
    subscriber decodes ``gateway/sent`` messages in the same process while the stack runs,
    which would otherwise delay the stamps of the stack's packets and not the UDP chain's).
    Elsewhere it falls back to ``time.time_ns()`` after ``recvfrom``.
    """

    def __init__(self) -> None:
        super().__init__(rcvbuf=1 << 20, timeout=0.2)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
            self.kernel_stamps = sys.platform.startswith("linux")
        except OSError:
            self.kernel_stamps = False

    def receive(self) -> tuple[int, bytes]:
        data, anc, _, _ = self.sock.recvmsg(2048, 64)
        t = time.time_ns()
        for level, kind, raw in anc:
            if (level, kind) == (socket.SOL_SOCKET, _SO_TIMESTAMPNS) and len(raw) >= _TIMESPEC.size:
                sec, nsec = _TIMESPEC.unpack_from(raw)
                t = sec * 1_000_000_000 + nsec
        return t, data


def frame(k: int) -> bytes:
    """A reacTIVision bundle: marker 0 near the middle of the image, a little motion."""
    u = 318.0 + 3.0 * math.sin(0.01 * k)
    obj = wire.TuioObject(1, 0, u / 640.0, 225.0 / 480.0, 0.0)
    return wire.build_tuio("rtv@127.0.0.1", [obj], k)


def send_frames(port: int, rate: float, seconds: float, first: int) -> list[int]:
    """Send frames first, first + 1, ... at ``rate``; return their send times (ns)."""
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    n = int(rate * seconds)
    period = 1.0 / rate
    frames = [frame(first + i) for i in range(n)]
    sent = []
    start = time.perf_counter()
    for i, data in enumerate(frames):
        # Plain sleep, no busy wait: on a 2-core machine a spinning sender takes CPU from the
        # processes under test. The send time is taken after the sleep, so oversleeping only
        # shifts the frame, it does not enter the latency.
        left = start + i * period - time.perf_counter()
        if left > 0:
            time.sleep(left)
        sent.append(time.time_ns())
        tx.sendto(data, ("127.0.0.1", port))
    tx.close()
    return sent


def percentiles(values_ns: list[int]) -> dict[str, float]:
    v = sorted(values_ns)
    if not v:
        return {"n": 0, "p50": math.nan, "p99": math.nan, "max": math.nan}

    def q(p: float) -> float:
        return v[min(len(v) - 1, round(p * (len(v) - 1)))] / 1e6

    return {"n": len(v), "p50": q(0.5), "p99": q(0.99), "max": v[-1] / 1e6}


def zenoh_forwarder(endpoint: str, stage: int, in_port: int, out_port: int) -> int:
    """Stage 0..3 of the bare zenoh chain: 0 reads UDP ``in_port`` and puts, 1-2 forward,
    3 sends UDP to ``out_port``. Sessions and publishers as :mod:`components.bus` makes them
    (peer, explicit loopback endpoints, express, real-time priority)."""
    import zenoh

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    options = bus.BusOptions(connect=(endpoint,), listen=("tcp/127.0.0.1:0",))
    with zenoh.open(zenoh_transport.zenoh_config(options)) as session:
        if stage < 3:
            pub = session.declare_publisher(
                f"bench/zchain/{stage}",
                congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.REAL_TIME,
                express=True,
            )
        if stage == 0:
            rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            rx.bind(("127.0.0.1", in_port))
            rx.settimeout(0.2)
            while not stop.is_set():
                try:
                    pub.put(rx.recvfrom(65535)[0])
                except TimeoutError:
                    continue
            return 0
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        dst = ("127.0.0.1", out_port)

        def on_sample(sample) -> None:
            data = sample.payload.to_bytes()
            if stage == 3:
                tx.sendto(data, dst)
            else:
                pub.put(data)

        session.declare_subscriber(f"bench/zchain/{stage - 1}", on_sample)
        stop.wait()
    return 0


def run_chain(
    rate: float, seconds: float, warmup: float, logs: Path, zenoh_endpoint: str | None = None
) -> dict:
    """The UDP forwarder chain, or with ``zenoh_endpoint`` the bare zenoh chain."""
    sink = Sink()
    ports = [free_port(socket.SOCK_DGRAM) for _ in range(4)] + [sink.port]
    if zenoh_endpoint is None:
        cmds = [["--forwarder", str(ports[i]), str(ports[i + 1])] for i in range(4)]
    else:
        cmds = [
            ["--zenoh-forwarder", zenoh_endpoint, str(i), str(ports[0]), str(sink.port)]
            for i in range(4)
        ]
    procs = [subprocess.Popen([sys.executable, __file__, *c], cwd=REPO) for c in cmds]
    try:
        # Wait until the chain passes a datagram.
        deadline = time.monotonic() + 20
        while not sink.snapshot() and time.monotonic() < deadline:
            send_frames(ports[0], 100, 0.05, 0)
            time.sleep(0.1)
        time.sleep(0.2)
        sink.take()
        sent = send_frames(ports[0], rate, seconds + warmup, 0)
        time.sleep(0.5)
        got = sink.take()
    finally:
        stop_all(procs)
        sink.close()
    # frames are unique (their fseq): match each arrival to its frame's send time
    sent_at = {frame(i): t for i, t in enumerate(sent)}
    skip = int(rate * warmup)
    lat = [t - sent_at[data] for t, data in got if data in sent_at and sent_at[data] >= sent[skip]]
    out = percentiles(lat)
    out["lost"] = len(sent) - len(got)
    return out


#: The processes under test, by their names in the ``sim`` profile.
STACK_PROCESSES = ("vision-bridge", "estimator", "controller", "gateway")


def _process_steps(name: str, first: str, last: str) -> list[tuple[str, tuple, tuple]]:
    """The steps inside process ``name`` from its stamp ``first`` to ``last``: what it does
    between receiving a frame's input and passing the frame on."""
    short = name.removeprefix("vision-")
    stages = {
        "recv": "unpack",
        "unpacked": "validate",
        "decoded": "hand-off to the handler",
        "handler": "logic",
        "put": "validate + pack",
    }
    order = ["recv", "unpacked", "decoded", "handler", "put", "encoded", "sendto"]
    if name == "vision-bridge":  # a datagram, parsed by the logic
        order.remove("unpacked")
        order.remove("decoded")
        stages["recv"] = "hand-off to the handler"
    marks = order[order.index(first) : order.index(last) + 1]
    return [(f"{short}: {stages[a]}", (name, a), (name, b)) for a, b in itertools.pairwise(marks)]


def _path() -> tuple[tuple[str, tuple[str, str], tuple[str, str]], ...]:
    """One frame's path as (label, from stamp, to stamp), stamps (process, stage) of
    :mod:`stage_probe`; consecutive, so the steps add up to the latency."""
    steps = [("camera -> bridge recvfrom", ("camera", "send"), ("vision-bridge", "recv"))]
    for name, nxt in itertools.pairwise(STACK_PROCESSES):
        steps += _process_steps(name, "recv", "encoded")
        label = f"zenoh put -> {nxt.removeprefix('vision-')} callback"
        steps.append((label, (name, "encoded"), (nxt, "recv")))
    steps += _process_steps("gateway", "recv", "handler")
    steps.append(("gateway: logic", ("gateway", "handler"), ("gateway", "sendto")))
    steps.append(("gateway sendto -> sink", ("gateway", "sendto"), ("sink", "recv")))
    return tuple(steps)


#: One frame's path, camera datagram to wheel datagram, for ``--stages``.
PATH = _path()


class Stack:
    """The four processes under test, started from the ``sim`` profile as the launcher does.

    The profile's own specs of the four (arguments, tuning files, readiness, start order),
    with the variables a ``deploy/launch --set`` would give: a private port and robot id, the
    bridge's UDP port, the gateway's destination (this script's sink) and ``camera = ideal``
    (this script's frames have no capture latency, so the bridge must not take the realistic
    camera's 30 ms off ``t_capture``). The profile's other processes (firmware-sim,
    camera-sim) are not started: this script plays the camera and the ESPino.

    ``source`` is the source tree the processes run from (default this one: a baseline's
    ``git archive``); ``stages`` runs each through :mod:`stage_probe`, whose records
    :meth:`stage_records` reads once the stack is closed.
    """

    def __init__(self, logs: Path, stages: bool = False, source: Path = REPO) -> None:
        self.sink = Sink()
        self.cam_port = free_port(socket.SOCK_DGRAM)
        self.sup: Supervisor | None = None
        self.watch: BusWatch | None = None
        self.logs = logs
        self.frames_sent: list[int] = []  # send time of bridge seq s at index s - 1
        self.frames: dict[float, list[tuple[int, int, int]]] = {}  # rate -> (seq, sent, sink)
        try:
            self._start(logs, stages, source)
        except BaseException:
            self.close()
            raise

    def _start(self, logs: Path, stages: bool, source: Path) -> None:
        profile = load_profile("sim")
        missing = sorted(set(STACK_PROCESSES) - {p.name for p in profile.processes})
        if missing:
            raise RuntimeError(f"{profile.path}: no process {missing}")
        profile = dataclasses.replace(
            profile, processes=tuple(p for p in profile.processes if p.name in STACK_PROCESSES)
        )
        values = resolve_vars(
            profile,
            {
                "robot": "bench",
                "port": free_port(),
                "camera": "ideal",
                "tuio_port": self.cam_port,
                "espino_host": "127.0.0.1",
                "espino_port": self.sink.port,
                "gateway_dest_port": self.sink.port,
                "run_dir": str(logs.resolve()),
            },
        )
        procs = list(resolve(profile, values, sys.executable))
        head = (sys.executable, "-m", "deploy.run")
        for i, proc in enumerate(procs):
            if proc.argv[:3] != head:
                raise RuntimeError(f"{proc.name}: not an entry process: {proc.argv[:3]}")
            # -P: the working directory does not go ahead of PYTHONPATH (``source`` decides)
            run = (str(PROBE), str(self._stage_file(proc.name))) if stages else head[1:]
            procs[i] = dataclasses.replace(proc, argv=(sys.executable, "-P", *run, *proc.argv[3:]))
        # The launcher's own session (the profile's [bus]): readiness, gateway/sent, status.
        self.watch = BusWatch(
            values["robot"],
            profile.bus.mode,
            [fill(e, values) for e in profile.bus.listen],
            [fill(e, values) for e in profile.bus.connect],
            zenoh_config=fill(profile.bus.zenoh_config, values),
        )
        self.watch.open()
        self.node = self.watch.node
        self.endpoint = self.watch.listen[0]  # where the bare zenoh chain meets too
        self.sent_q = self.node.inbox(bus.GATEWAY_SENT, maxsize=100000)
        # As deploy/launch: the source tree on the children's path, whatever the cwd.
        path = [str(source), *filter(None, [os.environ.get("PYTHONPATH")])]
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(path)}
        self.sup = Supervisor(procs, logs, alive=self.watch.alive, env=env)
        try:
            self.sup.start_all()
        except StartError as exc:
            raise RuntimeError(f"the stack did not come up: {exc}") from None
        self._ready_events = len(self.sup.events)

    def _sent(self) -> list[dict]:
        out = []
        while True:
            try:
                out.append(self.sent_q.get_nowait()[1])
            except queue.Empty:
                return out

    def warm(self) -> None:
        """Send frames until commands come out of the gateway."""
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            self.frames_sent += send_frames(self.cam_port, 100, 0.05, len(self.frames_sent) + 1)
            time.sleep(0.05)
            if any(not m["stopped"] for m in self._sent()):
                return
        raise RuntimeError("no command came through the stack")

    def _cpu_s(self) -> dict[str, float]:
        """CPU seconds (user + system, every thread) of each process so far (Linux /proc)."""
        out = {}
        for child in self.sup.children if self.sup is not None else ():
            try:
                fields = Path(f"/proc/{child.pid}/stat").read_text().rpartition(")")[2].split()
            except (OSError, TypeError):
                continue
            out[child.name] = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        return out

    def measure(self, rate: float, seconds: float, warmup: float) -> dict:
        time.sleep(0.5)
        self._sent()
        self.sink.take()
        first = len(self.frames_sent) + 1
        cpu0 = self._cpu_s()
        sent = send_frames(self.cam_port, rate, seconds + warmup, first)
        cpu1 = self._cpu_s()
        self.frames_sent += sent
        time.sleep(1.0)
        msgs = self._sent()
        arrivals = self.sink.take()
        lat, bad = [], 0
        frames = self.frames.setdefault(rate, [])
        skip_before = first + int(rate * warmup)
        for m, (t_arr, data) in match_arrivals(msgs, arrivals):
            if data is None or bytes(m["bytes"]) != data:
                bad += 1
                continue
            if m["stopped"] or m["seq"] < skip_before:
                continue
            t_send = self.frames_sent[m["seq"] - 1]
            if not t_send <= m["t_capture"] <= t_arr:
                bad += 1
                continue
            lat.append(t_arr - t_send)
            frames.append((m["seq"], t_send, t_arr))
        out = percentiles(lat)
        # CPU per frame of each process while the frames were sent (its zenoh threads too)
        out["cpu_us_per_frame"] = {
            name: (cpu1[name] - cpu0[name]) / len(sent) * 1e6 for name in cpu1 if name in cpu0
        }
        out["drops"] = self._drops()
        out["events"] = self.events()
        out["lost"] = int(rate * seconds) - len(lat)
        out["mismatched"] = bad
        return out

    def _drops(self) -> dict[str, int]:
        """Where frames were dropped so far: the components' drop counters (cumulative)."""
        out = {}
        for comp in ("vision_bridge", "estimator", "controller", "gateway"):
            status = bus.query_status(self.node, comp, timeout=2.0) or {}
            for name, n in status.get("counters", {}).items():
                if name in ("dropped", "held", "rejected") or name.startswith("rejected."):
                    out[f"{comp}.{name}"] = n
        return out

    def events(self) -> list[str]:
        """What the supervisor saw since every process was ready (exits, restarts)."""
        if self.sup is None:
            return []
        self.sup.poll()
        return self.sup.events[self._ready_events :]

    def _stage_file(self, name: str) -> Path:
        return self.logs / f"stages-{name}.json"

    def stages(self) -> dict[float, dict[str, dict[str, float]]]:
        """Per rate, the percentiles of each step of a frame's path (:data:`PATH`), from the
        probe's records (``--stages``; read once the stack is closed and they are written)."""
        records = {}
        for name in STACK_PROCESSES:
            by_seq = {}
            path = self._stage_file(name)
            if not path.exists():  # the process did not exit cleanly (see its log)
                raise RuntimeError(f"{name} wrote no stage records ({path})")
            for rec in json.loads(path.read_text()):
                marks: dict[str, int] = {}
                for stage, t in rec["marks"]:
                    marks.setdefault(stage, t)  # the first put: the frame's own output
                if rec["seq"] is not None:
                    by_seq[rec["seq"]] = marks
            records[name] = by_seq
        out = {}
        for rate, frames in self.frames.items():
            steps: dict[str, list[int]] = {label: [] for label, _, _ in PATH}
            for seq, t_send, t_sink in frames:
                times = {("camera", "send"): t_send, ("sink", "recv"): t_sink}
                for name in STACK_PROCESSES:
                    for stage, t in records[name].get(seq, {}).items():
                        times[(name, stage)] = t
                if not all(a in times and b in times for _, a, b in PATH):
                    continue
                for label, a, b in PATH:
                    steps[label].append(times[b] - times[a])
            out[rate] = {label: percentiles(v) for label, v in steps.items()}
        return out

    def close(self) -> None:
        """Stop every process (SIGTERM, SIGKILL after 5 s), then the bus session and the sink."""
        try:
            if self.sup is not None:
                self.sup.stop_all(grace_s=5.0)
        finally:
            try:
                if self.watch is not None:
                    self.watch.close()
            finally:
                self.sink.close()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=10.0, help="measured seconds per rate")
    p.add_argument("--warmup", type=float, default=1.0, help="seconds dropped at each start")
    p.add_argument("--rates", default="30,500", help="frame rates, Hz (default 30,500)")
    p.add_argument("--json", metavar="OUT", help="write the figures as JSON")
    p.add_argument("--logs", default=str(REPO / "out" / "bench"), help="process logs directory")
    p.add_argument(
        "--stages",
        action="store_true",
        help="stamp each frame at every stage inside the processes and print where its time goes",
    )
    p.add_argument(
        "--baseline",
        metavar="DIR",
        help="also measure the stack run from the source tree DIR (e.g. git archive main)",
    )
    p.add_argument("--strict", action="store_true", help="exit 1 if a goal is missed")
    p.add_argument("--forwarder", nargs=2, type=int, metavar=("IN", "OUT"), help=argparse.SUPPRESS)
    p.add_argument(
        "--zenoh-forwarder", nargs=4, metavar=("EP", "STAGE", "IN", "OUT"), help=argparse.SUPPRESS
    )
    args = p.parse_args(argv)
    if args.forwarder:
        return forwarder(*args.forwarder)
    if args.zenoh_forwarder:
        ep, stage, in_port, out_port = args.zenoh_forwarder
        return zenoh_forwarder(ep, int(stage), int(in_port), int(out_port))
    rates = [float(r) for r in args.rates.split(",")]
    # SIGTERM unwinds like Ctrl-C, so the stack's processes are stopped (finally below).
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    logs = Path(args.logs)
    logs.mkdir(parents=True, exist_ok=True)
    started = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    print(
        f"bench_latency: {started}, {args.seconds:g} s per rate, load average "
        f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}"
    )
    results: dict[str, dict] = {"started": {"utc": started}}
    stacks = {"stack": Stack(logs / "stack", stages=args.stages)}
    stage_tables: dict[str, dict] = {}
    try:
        if args.baseline:
            source = Path(args.baseline).resolve()
            stacks["baseline"] = Stack(logs / "baseline", stages=args.stages, source=source)
        for stack in stacks.values():
            stack.warm()
        for rate in rates:
            results[f"udp_chain@{rate:g}"] = run_chain(rate, args.seconds, args.warmup, logs)
            results[f"zenoh_chain@{rate:g}"] = run_chain(
                rate, args.seconds, args.warmup, logs, stacks["stack"].endpoint
            )
            for name, stack in stacks.items():
                results[f"{name}@{rate:g}"] = stack.measure(rate, args.seconds, args.warmup)
    finally:
        for stack in stacks.values():
            stack.close()
    if args.stages:
        stage_tables = {name: stack.stages() for name, stack in stacks.items()}
        for name, table in stage_tables.items():
            for rate, steps in table.items():
                results[f"{name}@{rate:g}"]["stages"] = steps

    labels = {
        "udp_chain": "UDP chain",
        "zenoh_chain": "zenoh chain",
        "stack": "DDR stack",
        "baseline": "baseline stack",
    }
    print(f"{'path':<26}{'rate':>7}{'n':>7}{'p50 ms':>9}{'p99 ms':>9}{'max ms':>9}{'lost':>6}")
    for key, r in results.items():
        if "@" not in key:
            continue
        path, rate = key.split("@")
        label = labels[path] + " (4 procs)"
        print(
            f"{label:<26}{rate + ' Hz':>7}{r['n']:>7}{r['p50']:>9.3f}{r['p99']:>9.3f}"
            f"{r['max']:>9.3f}{r['lost']:>6}"
        )
    for key, r in results.items():
        if r.get("drops"):
            print(
                f"  {key:<14} drop counters so far: "
                + ", ".join(f"{k} {v}" for k, v in sorted(r["drops"].items()))
            )
        if r.get("events"):  # a process of the stack exited or restarted during the run
            print(f"  {key:<14} process events so far: " + "; ".join(r["events"]))
    for key, r in results.items():
        if r.get("cpu_us_per_frame"):
            cpu = r["cpu_us_per_frame"]
            print(
                f"  {key:<14} CPU us per frame: "
                + ", ".join(f"{k} {v:.0f}" for k, v in cpu.items())
                + f"; the four {sum(cpu.values()):.0f}"
            )
    for name, table in stage_tables.items():
        for rate, steps in table.items():
            print(f"{labels[name]} at {rate:g} Hz: one frame's path, us (n = frames matched)")
            total = 0.0
            for label, st in steps.items():
                total += st["p50"]
                print(
                    f"  {label:<38} p50 {st['p50'] * 1e3:8.1f}  p99 {st['p99'] * 1e3:8.1f}"
                    f"  (n {st['n']})"
                )
            print(f"  {'sum of the p50s':<38}     {total * 1e3:8.1f}")
    ok = True
    for rate in rates:
        c, z = results[f"udp_chain@{rate:g}"], results[f"zenoh_chain@{rate:g}"]
        print(f"zenoh chain / UDP chain at {rate:g} Hz: p50 {z['p50'] / c['p50']:.2f}x")
        for name in stacks:
            s = results[f"{name}@{rate:g}"]
            results[f"ratio_{name}@{rate:g}"] = {
                "p50": s["p50"] / c["p50"],
                "p99": s["p99"] / c["p99"],
            }
            ratio = {"p50": s["p50"] / z["p50"], "p99": s["p99"] / z["p99"]}
            results[f"ratio_zenoh_{name}@{rate:g}"] = ratio
            print(
                f"ratio {labels[name]} / bare zenoh chain at {rate:g} Hz: p50 {ratio['p50']:.2f}x, "
                f"p99 {ratio['p99']:.2f}x; / UDP chain p50 {s['p50'] / c['p50']:.2f}x"
            )
        if "baseline" in stacks:
            s, b = results[f"stack@{rate:g}"], results[f"baseline@{rate:g}"]
            print(
                f"stack / baseline stack at {rate:g} Hz: p50 {s['p50'] / b['p50']:.2f}x, "
                f"p99 {s['p99'] / b['p99']:.2f}x"
            )
    if 500.0 in rates:
        s = results["stack@500"]
        ratio = results["ratio_zenoh_stack@500"]["p50"]
        expected = round(500.0 * args.seconds)
        goals = [
            (
                f"{s['n']} of {expected} frames matched at 500 Hz (a run needs 90 %)",
                s["n"] >= 0.9 * expected,
            ),
            (f"p50 {s['p50']:.3f} ms < {GOAL_P50_MS} ms at 500 Hz", s["p50"] < GOAL_P50_MS),
            (f"p99 {s['p99']:.3f} ms < {GOAL_P99_MS} ms at 500 Hz", s["p99"] < GOAL_P99_MS),
            (f"p50 ratio {ratio:.2f}x <= {GOAL_RATIO}x the bare zenoh chain", ratio <= GOAL_RATIO),
        ]
        for text, passed in goals:
            print(f"{'PASS' if passed else 'FAIL'}  {text}")
            ok &= passed
        results["goals_met"] = ok
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0 if ok or not args.strict else 1


if __name__ == "__main__":
    sys.exit(main())
