"""Stamps from a host whose clock disagrees: the delay floor, and the gateway's age check on it."""

from __future__ import annotations

import pytest

from components.core.clocksync import DelayFloor
from components.gateway.config import GatewayConfig
from components.gateway.logic import AGE_WINDOW_S, CommandError, GatewayLogic

S = 10**9  # ns per second
WALL0 = 1_800_000_000 * S  # the sender's wall clock at the receiver's monotonic 0


def _cmd(seq: int, t: int) -> dict:
    return dict(seq=seq, t_capture=t, t=t, kind="velocity", right=1.0, left=1.0, law="sta")


@pytest.mark.parametrize("skew_s", [-3.0, 0.0, 3.0, 86400.0])
def test_floor_ignores_the_clock_offset(skew_s):
    """Messages every 33 ms with 1-4 ms of delay: the excess is the delay above the fastest,
    whatever the sender's clock says."""
    floor = DelayFloor(5.0)
    delays = [0.004, 0.001, 0.003, 0.002, 0.001, 0.004]
    got = []
    for i, delay in enumerate(delays):
        sent = i * 0.033
        stamp = WALL0 + round((sent + skew_s) * 1e9)
        got.append(floor.excess_s(stamp, 100.0 + sent + delay))
    assert got == pytest.approx([0.0, 0.0, 0.002, 0.001, 0.0, 0.003], abs=1e-9)


def test_floor_forgets_after_its_window():
    """A sender whose clock steps back by 2 s looks 2 s late until the window has passed."""
    floor = DelayFloor(1.0)
    for i in range(10):
        assert floor.excess_s(WALL0 + i * S // 10, i / 10) == 0.0
    stepped = WALL0 - 2 * S + 10 * S // 10  # the next message, stamped 2 s earlier
    assert floor.excess_s(stepped, 1.0) == pytest.approx(2.0)
    assert floor.excess_s(stepped + S // 10, 1.1) == pytest.approx(2.0)
    assert floor.excess_s(stepped + 12 * S // 10, 2.2) == pytest.approx(0.0)


@pytest.mark.parametrize("skew_s", [-3.0, 3.0])
def test_gateway_accepts_commands_from_a_skewed_clock(skew_s):
    """The measured failure: the controller's clock 3 s ahead made every command "-2999 ms
    old". Judged on the gateway's monotonic receive times, none is rejected, and a backlog
    delivered 1.5 s late still is."""
    logic = GatewayLogic(GatewayConfig())
    t0 = WALL0 + round(skew_s * 1e9)
    for i in range(30):
        pkt = logic.on_command(_cmd(i, t0 + i * S // 30), 50.0 + i / 30 + 0.001)
        assert not pkt.stopped
    # sent 2 s after the first, delivered 3.47 s after it: 1.47 s late, within the window
    assert AGE_WINDOW_S > 3.47
    with pytest.raises(CommandError) as err:
        logic.on_command(_cmd(31, t0 + 2 * S), 50.0 + 29 / 30 + 2.5)
    assert err.value.reason == "stale"
    assert "1466 ms later than the fastest" in str(err.value)
