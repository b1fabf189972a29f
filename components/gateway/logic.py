"""The gateway's decisions, without sockets or clocks: command -> bytes, and the watchdog.

Time comes in as an argument: ``mono``, this process's monotonic seconds, for the watchdog and
for the age of a command (its delay beyond the fastest delivery of the last
:data:`AGE_WINDOW_S`, :class:`~components.core.clocksync.DelayFloor`). The controller's ``t``
stamp is never compared with the gateway's own wall clock: the two may be on hosts whose clocks
disagree by seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from components.core.actuation import STOP_BYTE, ActuationError, wheels_to_bytes
from components.core.clocksync import DelayFloor
from components.gateway.config import GatewayConfig

#: Seconds over which the fastest delivery of a command is the age floor (our choice: about 150
#: commands at 30 Hz; a sender whose clock steps back is judged stale for at most this long).
AGE_WINDOW_S = 5.0


class CommandError(ValueError):
    """A command that must not reach the motors; ``reason`` is the counter tag."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


@dataclass(frozen=True)
class Packet:
    """One wheel packet to send and what to report about it on ``gateway/sent``.

    ``t_capture`` is the command's camera time, or 0 for a stop the gateway made itself (no
    camera frame is behind it).
    """

    right: int
    left: int
    seq: int
    t_capture: int
    saturated: bool
    stopped: bool
    reason: str = ""


class GatewayLogic:
    """Maps commands to MD25 bytes (eq. A.1 / voltage map) and brakes when they go stale.

    A wheel pair beyond the limit is scaled together (``saturation = "scale"``, default, this
    project's choice: the path's curvature is kept) or clipped per wheel (``"clip"``, eq. A.1).

    A stop packet is due when no valid command arrived for ``watchdog_ms`` (once at the
    transition, then every ``1/stop_rate_hz``), and at start (until the first command).
    """

    def __init__(self, config: GatewayConfig) -> None:
        self.config = config
        self._params = config.actuation
        self._saturation = config.saturation
        self._watchdog_s = config.watchdog_ms / 1000.0
        self._stop_period = 1.0 / config.stop_rate_hz
        self._max_age_s = config.max_age_ms / 1000.0
        self._age = DelayFloor(AGE_WINDOW_S)
        self.reset()

    def reset(self) -> None:
        self.last_command: float | None = None  # monotonic time of the last valid command
        self.last_stop: float | None = None  # monotonic time of the last watchdog stop
        self.last_seq = 0
        self.stale = True

    def on_command(self, msg: dict, mono: float) -> Packet:
        """The packet for one ``cmd/wheels`` message received at ``mono``; raises
        :class:`CommandError`."""
        kind = msg.get("kind")
        right, left = msg.get("right"), msg.get("left")
        if not (
            type(right) is float
            and type(left) is float
            and math.isfinite(right)
            and math.isfinite(left)
        ):  # the checks in full only off the common case: two finite floats
            for name, v in (("right", right), ("left", left)):
                if isinstance(v, bool) or not isinstance(v, int | float):
                    raise CommandError("type", f"{name} must be a number, got {v!r}")
                if not math.isfinite(v):
                    raise CommandError("nan", f"{name} is not finite: {v!r}")
        late = self._age.excess_s(int(msg.get("t", 0)), mono)
        if self._max_age_s and late > self._max_age_s:
            raise CommandError(
                "stale",
                f"command seq {msg.get('seq')} arrived {late * 1e3:.0f} ms later than the "
                f"fastest of the last {AGE_WINDOW_S:g} s (max_age_ms {self.config.max_age_ms:g})",
            )
        if kind not in ("velocity", "voltage"):
            raise CommandError("kind", f"kind must be 'velocity' or 'voltage', got {kind!r}")
        try:  # motor 1 = right wheel, motor 2 = left wheel; both limited together
            b1, b2, saturated = wheels_to_bytes(
                float(right), float(left), self._params, kind=kind, saturation=self._saturation
            )
        except ActuationError as exc:
            raise CommandError("actuation", str(exc)) from None
        self.last_command = mono
        self.stale = False
        self.last_seq = int(msg.get("seq", 0))
        stopped = bool(msg.get("stopped", False))
        return Packet(
            b1,
            b2,
            self.last_seq,
            int(msg.get("t_capture", 0)),
            saturated,
            stopped,
            str(msg.get("reason", "")) if stopped else "",
        )

    def on_tick(self, mono: float) -> Packet | None:
        """A watchdog stop packet if one is due at ``mono``, else None."""
        if self.last_command is not None and mono - self.last_command <= self._watchdog_s:
            return None
        if self.last_stop is not None and self.stale and mono - self.last_stop < self._stop_period:
            return None
        if self.last_command is None:
            reason = "no command yet"
        else:
            reason = f"watchdog: no command for {(mono - self.last_command) * 1e3:.0f} ms"
        self.stale = True
        self.last_stop = mono
        return self.stop_packet(reason)

    def next_deadline(self, mono: float) -> float:
        """Monotonic time at which :meth:`on_tick` may next have something to send."""
        if not self.stale and self.last_command is not None:
            return self.last_command + self._watchdog_s
        if self.last_stop is None:
            return mono
        return self.last_stop + self._stop_period

    def stop_packet(self, reason: str) -> Packet:
        return Packet(STOP_BYTE, STOP_BYTE, self.last_seq, 0, False, True, reason)
