"""Hosts on separate network stacks: one Linux network namespace per host group.

:class:`Network` makes a switch namespace with a bridge and one namespace per host, each
joined to the bridge by a veth pair and given ``10.77.<n>.<i>/24`` (``n`` picked free per run,
so runs can go side by side). Nothing is routed out of these namespaces: the addresses exist
only on their own veths. :meth:`Network.close` stops every process started in them (by pid),
then deletes the namespaces, which deletes their links; the ``network`` fixture calls it even
when the test fails.

:func:`run_profile_on_hosts` runs one profile (``multihost`` or ``secure``) the way the README's
"Several machines" section says: the ``control`` group first (router, estimator, controller,
gateway), then ``vision`` and ``emulators``, each as ``deploy/launch <profile> --host-group G``
in its own namespace, with only the address variables set. :func:`run_fleet_on_hosts` runs
the ``fleet`` profile the same way over its two host groups (``FLEET_GROUPS``): the README's
"Fleet over two machines" commands.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from support import wait_until

ROOT = Path(__file__).resolve().parents[2]
LAUNCH = ROOT / "deploy" / "launch"
#: The host groups of multihost and secure, in start order.
GROUPS = ("control", "vision", "emulators")
#: The fleet profile's host groups ([fleet].host_groups): the arena's machine first.
FLEET_GROUPS = ("a", "b")


def skip_reason() -> str | None:
    """Why the namespace harness cannot run here, or None."""
    if sys.platform != "linux":
        return "network namespaces need Linux"
    if os.geteuid() != 0:
        return "network namespaces need root (ip netns add)"
    if shutil.which("ip") is None:
        return "no `ip` command (iproute2)"
    probe = f"ddrprobe{os.getpid()}"
    made = ip("netns", "add", probe, check=False)
    if made.returncode != 0:
        return f"cannot create a network namespace: {made.stderr.strip()}"
    ip("netns", "del", probe, check=False)
    return None


def ip(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    """Run ``ip ARGS``; a failure raises with ip's own message."""
    proc = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=20)
    if check and proc.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {proc.stderr.strip()}")
    return proc


@dataclass
class Host:
    """One host: its namespace, address and the switch-side end of its veth."""

    name: str
    ns: str
    addr: str
    switch_port: str


@dataclass
class Network:
    """A bridge and one namespace per host; :meth:`close` removes everything it made."""

    names: Sequence[str]
    hosts: dict[str, Host] = field(default_factory=dict)
    switch: str = ""
    procs: list[subprocess.Popen] = field(default_factory=list)

    def __post_init__(self) -> None:
        try:
            self._create()
        except BaseException:
            self.close()
            raise

    def _create(self) -> None:
        # The switch namespace's name is the lock on subnet n: `ip netns add` fails if it exists.
        for n in [*range(os.getpid() % 200 + 20, 250), *range(20, 250)]:
            if ip("netns", "add", f"ddr{n}sw", check=False).returncode == 0:
                break
        else:
            raise RuntimeError("no free 10.77.<n>.0/24 subnet (ddr<n>sw namespaces all taken)")
        self.switch = f"ddr{n}sw"
        ip("-n", self.switch, "link", "add", "br0", "type", "bridge")
        ip("-n", self.switch, "link", "set", "br0", "up")
        for i, name in enumerate(self.names, 1):
            host = Host(name, f"ddr{n}{name}", f"10.77.{n}.{i}", f"p{i}")
            ip("netns", "add", host.ns)
            self.hosts[name] = host
            ip("-n", host.ns, "link", "set", "lo", "up")
            ip(
                "-n",
                self.switch,
                "link",
                "add",
                host.switch_port,
                "type",
                "veth",
                "peer",
                "name",
                "eth0",
                "netns",
                host.ns,
            )
            ip("-n", self.switch, "link", "set", host.switch_port, "master", "br0", "up")
            ip("-n", host.ns, "addr", "add", f"{host.addr}/24", "dev", "eth0")
            ip("-n", host.ns, "link", "set", "eth0", "up")

    def addr(self, name: str) -> str:
        return self.hosts[name].addr

    def spawn(self, name: str, argv: Sequence[str], **kw) -> subprocess.Popen:
        """Start ``argv`` inside host ``name``'s namespace (remembered for :meth:`close`)."""
        p = subprocess.Popen(["ip", "netns", "exec", self.hosts[name].ns, *argv], **kw)
        self.procs.append(p)
        return p

    def cut(self, name: str) -> None:
        """Take host ``name``'s link down at the switch: it reaches no other host."""
        ip("-n", self.switch, "link", "set", self.hosts[name].switch_port, "down")

    def mend(self, name: str) -> None:
        """Bring host ``name``'s link back up."""
        ip("-n", self.switch, "link", "set", self.hosts[name].switch_port, "up")

    def block(self, a: str, b: str) -> None:
        """Cut only the path between hosts ``a`` and ``b`` (blackhole routes on both)."""
        ip("-n", self.hosts[a].ns, "route", "add", "blackhole", f"{self.addr(b)}/32")
        ip("-n", self.hosts[b].ns, "route", "add", "blackhole", f"{self.addr(a)}/32")

    def unblock(self, a: str, b: str) -> None:
        ip("-n", self.hosts[a].ns, "route", "del", "blackhole", f"{self.addr(b)}/32")
        ip("-n", self.hosts[b].ns, "route", "del", "blackhole", f"{self.addr(a)}/32")

    def pids(self) -> list[int]:
        """Every process still running in one of this network's namespaces."""
        out: list[int] = []
        for host in self.hosts.values():
            res = ip("netns", "pids", host.ns, check=False)
            out.extend(int(x) for x in res.stdout.split())
        return out

    def close(self) -> None:
        """Stop what was started here (SIGTERM, then SIGKILL), then delete the namespaces."""
        for p in self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + 15
        for p in self.procs:
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5)
        # Anything left in the namespaces was started by this network (a launcher's child).
        for pid in self.pids():
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        wait_until(lambda: not self.pids(), 5)
        for host in self.hosts.values():
            ip("netns", "del", host.ns, check=False)
        if self.switch:
            ip("netns", "del", self.switch, check=False)


def address_sets(net: Network, profile: str, certs: Path | None = None) -> dict[str, list[str]]:
    """Each group's ``--set`` words: the README's "Several machines" commands."""
    a, b, c = (net.addr(g) for g in GROUPS)
    if profile == "secure":
        assert certs is not None
        router = [f"host={a}", f"certs={certs}"]
        control = [*router, "router_listen=tls/0.0.0.0:7447"]
    else:
        router = [f"router=tcp/{a}:7447"]
        control = [*router, "router_listen=tcp/0.0.0.0:7447"]
    words = {
        "control": [*control, f"espino_host={c}"],
        "vision": [*router, "bridge_bind=0.0.0.0"],
        "emulators": [*router, "espino_bind=0.0.0.0", f"tuio_host={b}"],
    }
    return {g: [w for s in sets for w in ("--set", s)] for g, sets in words.items()}


@dataclass
class HostRun:
    """What one run across the hosts left: the control group's summary and recording."""

    summary: dict
    record: Path
    returncodes: dict[str, int]
    outputs: dict[str, str]
    run_dir: Path

    def log(self, group: str, name: str) -> str:
        path = self.run_dir / group / "logs" / f"{name}.log"
        return path.read_text() if path.exists() else ""


def run_profile_on_hosts(
    net: Network,
    tmp: Path,
    profile: str,
    duration: float,
    *,
    certs: Path | None = None,
    during: Callable[[], None] | None = None,
    extra: dict[str, Sequence[str]] | None = None,
) -> HostRun:
    """Run ``profile`` across ``net``'s three hosts; ``during()`` runs once tracking started.

    The three launchers start together (a client keeps trying to reach the router until it is
    up). The control group runs for ``duration`` seconds from its readiness, with
    ``--summary`` and ``--record``; the other two groups are stopped (SIGTERM) after it exits.
    """
    sets = address_sets(net, profile, certs)
    summary, record = tmp / "summary.json", tmp / "record.jsonl"
    procs: dict[str, subprocess.Popen] = {}

    def launch(group: str, *more: str) -> None:
        argv = [
            str(LAUNCH),
            profile,
            "--host-group",
            group,
            *sets[group],
            "--run-dir",
            str(tmp / group),
            *(extra or {}).get(group, ()),
            *more,
        ]
        procs[group] = net.spawn(
            group, argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )

    launch(
        "control",
        "--duration",
        str(duration),
        "--summary",
        str(summary),
        "--record",
        str(record),
    )
    launch("vision")
    launch("emulators")
    if during is not None:
        wait_until(lambda: _tracking(record), 60, interval=0.1)
        during()
    outputs: dict[str, str] = {}
    outputs["control"], _ = procs["control"].communicate(timeout=duration + 120)
    for group in ("vision", "emulators"):
        if procs[group].poll() is None:
            procs[group].send_signal(signal.SIGTERM)
        outputs[group], _ = procs[group].communicate(timeout=60)
    codes = {g: p.returncode for g, p in procs.items()}
    data = json.loads(summary.read_text()) if summary.exists() else {}
    return HostRun(data, record, codes, outputs, tmp)


def _tracking(record: Path) -> bool:
    """The control group's recording holds a reference: the controller is tracking."""
    if not record.exists():
        return False
    with open(record) as f:
        return any('/reference"' in line for line in f)


def fleet_address_sets(net: Network) -> dict[str, list[str]]:
    """Each fleet group's ``--set`` words: the README's "Two machines" commands (section "Fleet")
    (the arena's machine ``a`` holds the endpoint and the ESPinos; ``b`` joins it)."""
    a = net.addr("a")
    endpoint = f"endpoint=tcp/{a}:7447"
    words = {
        "a": [endpoint, "espino_bind=0.0.0.0"],
        "b": [endpoint, "bus_listen=", f"bus_connect=tcp/{a}:7447", f"espino_host={a}"],
    }
    return {g: [w for s in sets for w in ("--set", s)] for g, sets in words.items()}


def run_fleet_on_hosts(net: Network, tmp: Path, duration: float, fleet: Sequence[str]) -> HostRun:
    """Run ``deploy/launch fleet FLEET...`` (``--robots N --formation ...``) over ``net``'s
    two hosts ``a`` and ``b``.

    Both launchers start together (a peer keeps trying the endpoint until it is up). Group
    ``a`` runs for ``duration`` seconds from its readiness with ``--summary`` and
    ``--record``; ``b`` is given a longer run and is stopped (SIGTERM) after ``a`` exits.
    """
    sets = fleet_address_sets(net)
    summary, record = tmp / "summary.json", tmp / "record.jsonl"
    runs = {
        "a": [
            "--duration", str(duration), "--summary", str(summary), "--record", str(record),
        ],
        "b": ["--duration", str(duration + 600)],
    }  # fmt: skip
    argv = {
        g: [str(LAUNCH), "fleet", *fleet, "--host-group", g, *sets[g], "--run-dir", str(tmp / g)]
        for g in FLEET_GROUPS
    }
    procs = {
        g: net.spawn(
            g,
            [*argv[g], *runs[g]],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for g in FLEET_GROUPS
    }
    outputs: dict[str, str] = {}
    outputs["a"], _ = procs["a"].communicate(timeout=duration + 240)
    if procs["b"].poll() is None:
        procs["b"].send_signal(signal.SIGTERM)
    outputs["b"], _ = procs["b"].communicate(timeout=60)
    codes = {g: p.returncode for g, p in procs.items()}
    data = json.loads(summary.read_text()) if summary.exists() else {}
    return HostRun(data, record, codes, outputs, tmp)
