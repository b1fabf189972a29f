"""The emulated ESPino on real loopback UDP: wheels and encoders move as commanded, bad
datagrams are counted and dropped, and the console script publishes sim/truth on zenoh."""

from __future__ import annotations

import math
import socket
import subprocess
import sys

import pytest
from support import stop, wait_until

from components.bus import Node
from components.clock import SimClock
from components.contract import TRUTH
from components.core import messages
from components.runtime import WallThread
from components.simbus import MemoryBus, MemoryTransport
from firmware_sim.body import World
from firmware_sim.config import EspinoConfig, MD25Config, SimConfig
from firmware_sim.espino import EspinoFirmware
from firmware_sim.main import COMPONENT, FirmwareSim

RPM = math.pi / 30


class TruthRecorder(MemoryTransport):
    """A bus end that keeps what is published on sim/truth, decoded (and so validated)."""

    def __init__(self, truths: list[dict]) -> None:
        super().__init__(MemoryBus(SimClock()))
        self.truths = truths

    def publisher(self, key, blocking):
        if key.endswith("/" + TRUTH):
            return lambda payload: self.truths.append(messages.decode(TRUTH, payload))
        return super().publisher(key, blocking)


@pytest.fixture
def truths() -> list[dict]:
    return []


@pytest.fixture
def sim(truths):
    """The firmware on a thread, in real time, on a real UDP port (a free one)."""
    node = Node(COMPONENT, TruthRecorder(truths))
    host = WallThread(FirmwareSim(SimConfig(espino=EspinoConfig(udp_port=0))), node).start()
    yield host.component
    host.stop()
    node.close()


@pytest.fixture
def sender():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        yield s


def test_datagrams_move_wheels_and_encoders_as_commanded(sim, truths, sender):
    addr = ("127.0.0.1", sim.port)

    def forward() -> bool:
        sender.sendto(bytes([64, 64]), addr)  # eq. A.1: +100 rpm forward on both wheels
        return all(w > 90 * RPM for w in sim.world.w)

    assert wait_until(forward, timeout=10.0, interval=0.1)
    truth = truths[-1]
    assert truth["wheel_speed"][0] > 0 and truth["wheel_speed"][1] > 0
    assert truth["encoder"][0] < -50 and truth["encoder"][1] < -50  # MD25 sense counts
    assert truth["md25"][:2] == [64, 64]
    assert sim.world.x > 0.02
    assert sim.firmware.counters["accepted"] >= 1

    def stop() -> bool:
        sender.sendto(bytes([128, 128]), addr)
        return sim.world.w == [0.0, 0.0]

    assert wait_until(stop, timeout=10.0, interval=0.1)


def test_bad_datagrams_are_counted_and_dropped(sim, sender):
    addr = ("127.0.0.1", sim.port)
    sender.sendto(bytes([100, 150]), addr)
    assert wait_until(lambda: sim.firmware.counters["accepted"] == 1, 5.0)
    for bad in (b"", b"\x01", b"\x01\x02\x03", bytes(1000)):
        sender.sendto(bad, addr)
    c = sim.firmware.counters
    assert wait_until(lambda: c["datagrams"] == 5, 5.0)
    assert (c["rejected"], c["rejected.empty"], c["rejected.short"], c["rejected.long"]) == (
        4,
        1,
        1,
        2,
    )
    assert sim.world.md25.speed == [100, 150]  # the last good command stands
    sender.sendto(bytes([120, 130]), addr)  # still serving
    assert wait_until(lambda: sim.world.md25.speed == [120, 130], 5.0)
    st = sim.status()
    assert st["espino"]["rejected.length"] == 4
    assert st["physics"]["steps"] > 0


def test_compat_mode_uses_first_two_bytes_and_a_stale_second_byte():
    world = World(SimConfig())
    fw = EspinoFirmware(world.bus, compat=True)
    fw.setup(MD25Config())
    assert fw.handle_datagram(b"\x10\x20\x30")  # first 2 bytes
    assert world.md25.speed == [0x10, 0x20]
    assert fw.handle_datagram(b"\x40")  # buf[1] stale
    assert world.md25.speed == [0x40, 0x20]
    assert not fw.handle_datagram(b"")  # parsePacket() == 0
    assert (fw.counters["truncated"], fw.counters["stale_byte"], fw.counters["rejected.empty"]) == (
        1,
        1,
        1,
    )


def test_boot_configuration_is_written_over_i2c():
    world = World(SimConfig())
    fw = EspinoFirmware(world.bus)
    assert fw.setup(MD25Config(mode=1, accel=3, regulation=False, timeout=False))
    md = world.md25
    assert (md.mode, md.accel, md.regulation, md.timeout_enabled) == (1, 3, False, False)
    assert md.speed == [0, 0]  # stop value of the signed mode
    assert fw.revision == 4


def test_missing_md25_is_counted_not_fatal():
    world = World(SimConfig())
    fw = EspinoFirmware(world.bus, address=0x59)
    assert fw.setup(MD25Config()) is False
    assert fw.handle_datagram(b"\x40\x40") is False
    assert fw.counters["i2c_errors"] >= 3


def test_console_script_publishes_truth_on_zenoh(udp_port, tcp_port):
    from components.bus import TRUTH, BusOptions, open_node, query_status, wait_alive

    endpoint = f"tcp/127.0.0.1:{tcp_port}"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "firmware_sim.main",
            "--listen",
            endpoint,
            "--udp-port",
            str(udp_port),
            "--truth-hz",
            "100",
            "--log-level",
            "WARNING",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    truths: list[dict] = []
    try:
        with open_node("test_listener", BusOptions(connect=(endpoint,))) as node:
            node.subscribe(TRUTH, truths.append)
            assert wait_alive(node, ["firmware_sim"], timeout=20.0)
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:

                def moving() -> bool:
                    s.sendto(bytes([64, 64]), ("127.0.0.1", udp_port))
                    return bool(truths) and truths[-1]["wheel_speed"][0] > 50 * RPM

                assert wait_until(moving, timeout=20.0, interval=0.1)
                s.sendto(b"\x01", ("127.0.0.1", udp_port))
            assert truths[-1]["encoder"][0] < 0 and len(truths[-1]["md25"]) == 17
            status = None

            def has_status() -> bool:
                nonlocal status
                status = query_status(node, "firmware_sim")
                return bool(status) and status["espino"].get("rejected.short") == 1

            assert wait_until(has_status, timeout=10.0, interval=0.2)
            assert status["udp_port"] == udp_port
    finally:
        rc = stop(proc)
    assert rc == 0, proc.stderr.read().decode()
